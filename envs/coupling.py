"""Coupling models of the paper's section "Modeling Parallel Elasticity".

Every model is linear in one stiffness parameter: ``U = k * phi(delta)`` with ``phi(0) = 0`` and
``phi'(0) = 0``, where ``delta`` (rad) is the coupled-coordinate difference of one coupling element.
A model gives ``phi``, ``dphi`` (= phi'), ``ddphi`` (= phi'') and its valid range of ``delta``; each is
vectorized over any leading axes of ``delta``.

Built-in models (docs/models.md, "Coupling models") carry a ``kernel_id`` so that the compiled integrator evaluates them
inline; a user model (a subclass of :class:`CouplingModel`, or one registered with
:func:`register_coupling`) runs through the NumPy integrator instead, with the same results.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CouplingModel",
    "Linear",
    "Distance",
    "Rejection",
    "NeoHookean",
    "register_coupling",
    "make_coupling",
    "coupling_names",
    "CouplingSpec",
]

# Kernel ids understood by the compiled integrator (envs/_kernels.py).
KERNEL_NONE = -1
KERNEL_LINEAR = 0
KERNEL_DISTANCE = 1
KERNEL_REJECTION = 2
KERNEL_NEO_HOOKEAN = 3


class CouplingModel(ABC):
    """One coupling law ``U = k * phi(delta)``.

    Subclass and implement :meth:`phi`, :meth:`dphi` and :meth:`ddphi` (each maps an array of
    ``delta`` in rad to an array of the same shape); override :attr:`valid_range` when the law is
    only defined on an interval. ``k`` itself is not part of the model: the robot sets it from its
    ``coupling_stiffness`` as ``k = coupling_stiffness / ddphi(0)``.
    """

    name: ClassVar[str] = "custom"
    kernel_id: ClassVar[int] = KERNEL_NONE

    @abstractmethod
    def phi(self, delta: ArrayLike) -> NDArray[np.float64]:
        """Energy shape ``phi(delta)`` (energy per unit ``k``)."""

    @abstractmethod
    def dphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        """``d phi / d delta``: the element's generalized force per unit ``k``."""

    @abstractmethod
    def ddphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        """``d^2 phi / d delta^2``: the element's stiffness per unit ``k``."""

    @property
    def valid_range(self) -> tuple[float, float]:
        """Open interval ``(low, high)`` of ``delta`` (rad) where the law holds."""
        return (-math.inf, math.inf)

    @property
    def kernel_param(self) -> float:
        """The one shape constant the compiled kernel needs (0 where there is none)."""
        return 0.0

    @property
    def ddphi0(self) -> float:
        """``phi''(0)``, the small-angle stiffness per unit ``k``."""
        return float(self.ddphi(np.zeros(1))[0])

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Linear(CouplingModel):
    """Paper's linear coupling ``U = 1/2 k delta^2``: ``phi = delta^2 / 2``."""

    name = "linear"
    kernel_id = KERNEL_LINEAR

    def phi(self, delta: ArrayLike) -> NDArray[np.float64]:
        d = np.asarray(delta, dtype=np.float64)
        return 0.5 * d * d

    def dphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(delta, dtype=np.float64).copy()

    def ddphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        return np.ones_like(np.asarray(delta, dtype=np.float64))


@dataclass(frozen=True, repr=True)
class _Segments:
    """Lengths ``L1``, ``L2`` (m) of the two coupled segments sharing one pivot."""

    L1: float = 1.0
    L2: float = 1.0

    def __post_init__(self) -> None:
        for field_name in ("L1", "L2"):
            value = getattr(self, field_name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"{type(self).__name__}: {field_name}={value!r} is not a segment length; "
                    "expected a finite length > 0 in m"
                )


@dataclass(frozen=True, repr=True)
class Distance(_Segments, CouplingModel):
    """Paper's distance-based coupling ``U = int_0^1 ||p1 - p2||^2 ds``.

    Closed form (constant ``(L1 - L2)^2 / 3`` dropped): ``phi = 2 L1 L2 (1 - cos delta) / 3``.
    """

    name: ClassVar[str] = "distance"
    kernel_id: ClassVar[int] = KERNEL_DISTANCE

    @property
    def kernel_param(self) -> float:
        return 2.0 * self.L1 * self.L2 / 3.0

    def phi(self, delta: ArrayLike) -> NDArray[np.float64]:
        return self.kernel_param * (1.0 - np.cos(np.asarray(delta, dtype=np.float64)))

    def dphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        return self.kernel_param * np.sin(np.asarray(delta, dtype=np.float64))

    def ddphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        return self.kernel_param * np.cos(np.asarray(delta, dtype=np.float64))


@dataclass(frozen=True, repr=True)
class Rejection(_Segments, CouplingModel):
    """Paper's rejection-based coupling ``U = int_0^1 ||r1||^2 + ||r2||^2 ds``.

    Closed form: ``phi = (L1^2 + L2^2) sin^2(delta) / 3``; periodic in pi, which is why it fits
    poorly at large angle differences (paper, Discussion).
    """

    name: ClassVar[str] = "rejection"
    kernel_id: ClassVar[int] = KERNEL_REJECTION

    @property
    def kernel_param(self) -> float:
        return (self.L1**2 + self.L2**2) / 3.0

    def phi(self, delta: ArrayLike) -> NDArray[np.float64]:
        s = np.sin(np.asarray(delta, dtype=np.float64))
        return self.kernel_param * s * s

    def dphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        return self.kernel_param * np.sin(2.0 * np.asarray(delta, dtype=np.float64))

    def ddphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        return 2.0 * self.kernel_param * np.cos(2.0 * np.asarray(delta, dtype=np.float64))


class NeoHookean(CouplingModel):
    """Paper's neo-Hookean shear model ``U = k (lambda^2 + lambda^-2 - 2)``.

    Shear ``gamma = tan(delta)`` (this project's choice of kinematics, docs/models.md), principal
    stretch ``lambda = gamma/2 + sqrt(1 + gamma^2/4)``, and ``lambda^2 + lambda^-2 - 2 = gamma^2``, so
    ``phi = tan^2(delta)``. Valid for ``|delta| < pi/2``.
    """

    name = "neo_hookean"
    kernel_id = KERNEL_NEO_HOOKEAN

    @staticmethod
    def stretch(delta: ArrayLike) -> NDArray[np.float64]:
        """Principal stretch ``lambda(delta)`` of the sheared layer (dimensionless)."""
        gamma = np.tan(np.asarray(delta, dtype=np.float64))
        return gamma / 2.0 + np.sqrt(1.0 + gamma * gamma / 4.0)

    def phi(self, delta: ArrayLike) -> NDArray[np.float64]:
        t = np.tan(np.asarray(delta, dtype=np.float64))
        return t * t

    def dphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        d = np.asarray(delta, dtype=np.float64)
        t = np.tan(d)
        return 2.0 * t * (1.0 + t * t)

    def ddphi(self, delta: ArrayLike) -> NDArray[np.float64]:
        t2 = np.tan(np.asarray(delta, dtype=np.float64)) ** 2
        sec2 = 1.0 + t2
        return 2.0 * sec2 * sec2 + 4.0 * t2 * sec2

    @property
    def valid_range(self) -> tuple[float, float]:
        return (-math.pi / 2, math.pi / 2)


# A factory builds the model of one element from the lengths (m) of its two coupled segments.
CouplingFactory = Callable[[float, float], CouplingModel]
CouplingSpec = str | CouplingModel | CouplingFactory

_REGISTRY: dict[str, CouplingFactory] = {
    "linear": lambda L1, L2: Linear(),
    "distance": lambda L1, L2: Distance(L1, L2),
    "rejection": lambda L1, L2: Rejection(L1, L2),
    "neo_hookean": lambda L1, L2: NeoHookean(),
}


def coupling_names() -> list[str]:
    """Names accepted by ``coupling=``, built-in ones first."""
    return list(_REGISTRY)


def register_coupling(name: str, factory: CouplingFactory, *, overwrite: bool = False) -> None:
    """Make ``coupling=name`` available to every robot.

    ``factory(L1, L2)`` gets the lengths (m) of the element's two coupled segments and returns a
    :class:`CouplingModel`. Registering an existing name needs ``overwrite=True``.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_coupling: name={name!r} must be a non-empty string")
    if name in _REGISTRY and not overwrite:
        raise ValueError(
            f"register_coupling: {name!r} is already registered; pass overwrite=True to replace it"
        )
    if not callable(factory):
        raise TypeError(
            f"register_coupling: factory for {name!r} must be callable as factory(L1, L2) "
            f"-> CouplingModel, got {factory!r}"
        )
    _REGISTRY[name] = factory


def make_coupling(spec: CouplingSpec, L1: float, L2: float) -> CouplingModel:
    """The model of one element: ``spec`` is a registered name, a model object, or a factory."""
    if isinstance(spec, CouplingModel):
        model = spec
    elif isinstance(spec, str):
        if spec not in _REGISTRY:
            raise ValueError(
                f"coupling={spec!r} is not a coupling model; choose one of: "
                f"{', '.join(_REGISTRY)} (or pass a CouplingModel object)"
            )
        model = _REGISTRY[spec](L1, L2)
    elif callable(spec):
        model = spec(L1, L2)
    else:
        raise TypeError(
            f"coupling={spec!r} is neither a model name ({', '.join(_REGISTRY)}), "
            "a CouplingModel object, nor a factory(L1, L2) -> CouplingModel"
        )
    if not isinstance(model, CouplingModel):
        raise TypeError(f"coupling factory returned {model!r}, which is not a CouplingModel")
    d2 = model.ddphi0
    if not (math.isfinite(d2) and d2 > 0):
        raise ValueError(
            f"coupling model {model!r} has phi''(0)={d2!r}; a coupling needs phi''(0) > 0 so that "
            "coupling_stiffness = k * phi''(0) defines k"
        )
    return model
