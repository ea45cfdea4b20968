"""Typed, validated controller gains (never ``**kwargs`` poured into an object)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from softrigid.envs.validation import check_number

from .policy import MAX_GAIN, as_gain_matrix

__all__ = ["MAX_GAIN", "PDGains", "ForceGains", "gain_view"]


def gain_view(name: str, doc: str) -> Any:
    """A read-only property of a controller that shows ``self.gains.<name>`` (the controller's
    gains live in one validated object; these views keep ``controller.K_P`` and the like)."""

    def get(self: Any) -> Any:
        return getattr(self.gains, name)

    return property(get, doc=doc)


@dataclass(frozen=True, eq=False)
class PDGains:
    """Gains of the collocated PD regulator: ``K_P`` (N m/rad) and ``K_D`` (N m s/rad), each an
    (m, m) symmetric positive definite matrix. Build with :meth:`of` from numbers, diagonals or
    matrices."""

    K_P: NDArray[np.float64]
    K_D: NDArray[np.float64]

    def __post_init__(self) -> None:
        m = np.shape(self.K_P)[0] if np.ndim(self.K_P) == 2 else None
        if m is None:
            raise ValueError(f"K_P={self.K_P!r}: use PDGains.of(m, K_P, K_D) to build from numbers")
        object.__setattr__(self, "K_P", as_gain_matrix("K_P", self.K_P, m))
        object.__setattr__(self, "K_D", as_gain_matrix("K_D", self.K_D, m))

    @classmethod
    def of(cls, m: int, K_P: ArrayLike, K_D: ArrayLike) -> PDGains:
        """Gains for ``m`` actuators from a number, a diagonal (m,) or a matrix (m, m) each."""
        return cls(as_gain_matrix("K_P", K_P, m), as_gain_matrix("K_D", K_D, m))


@dataclass(frozen=True)
class ForceGains:
    """Gains of the sensorless force PID: ``K_P`` (N m/N), ``K_I`` (N m/(N s)), ``K_D``
    (N m s/rad), and the anti-windup bound ``integral_limit`` on ``K_I int e_f`` (N m); all >= 0
    and at most :data:`MAX_GAIN`, the bound every gain of the project shares."""

    K_P: float = 0.02
    K_I: float = 0.2
    K_D: float = 0.01
    integral_limit: float = 1.0

    def __post_init__(self) -> None:
        for name in ("K_P", "K_I", "K_D", "integral_limit"):
            value = check_number(name, getattr(self, name), low=0, high=MAX_GAIN)
            object.__setattr__(self, name, value)
