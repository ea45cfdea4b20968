"""The paper's three robots as frozen parameter objects (docs/models.md, "The robots").

Each ``*Params`` holds the physical parameters of one robot, validated at construction, and
``build(coupling)`` turns it into a :class:`~softrigid.envs.multibody.MultibodyModel`. Override a field
with ``dataclasses.replace(params, link_mass=0.2)`` or, through an env,
``gym.make(id, model={"link_mass": 0.2})``. Field names mean the same on every robot:

``gravity`` (m/s^2, along -y), ``link_length`` (m), ``link_mass`` (kg), ``link_com`` (m from the joint,
default ``l/2``), ``link_inertia`` (kg m^2 about the centre of mass, default ``m l^2 / 12``),
``joint_stiffness`` (N m/rad), ``joint_rest`` (rad), ``coupling_stiffness`` (N m/rad, the small-angle
stiffness ``d^2 U / d delta^2`` at rest of every coupling element), ``damping`` (N m s/rad, per joint or
a full matrix), ``torque_limit`` (N m per actuator), ``dt`` (control step, s) and ``substeps`` (RK4
steps per control step).

Per-link fields accept one number (every link) or one value per link.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from .coupling import CouplingSpec, make_coupling
from .multibody import CouplingElement, MultibodyModel, Wall, path_matrix

__all__ = [
    "BOUNDS",
    "RobotParams",
    "FingerParams",
    "FlipperParams",
    "TestbedParams",
    "check_overrides",
    "params_from",
]


#: The physically plausible range of each field, ``(low, high)`` in the field's unit: a robot of
#: links from 1 mm to 10 m and 1 mg to 1 t, on Earth or any planet (gravity <= 100 m/s^2),
#: springs up to 1e9 N m/rad (stiffer is a rigid joint: write it rigid), a control step of 10 us
#: to 1 s. A value outside is refused at construction, naming the field and its range (a mass of
#: 1e300 kg used to reach the dynamics as numpy overflow messages and an equilibrium error blaming
#: the target). ``link_inertia``'s low bound is its default's with the smallest mass and length.
#: Listed in docs/models.md, "The robots".
BOUNDS: dict[str, tuple[float, float]] = {
    "gravity": (0.0, 100.0),
    "link_length": (1e-3, 10.0),
    "link_mass": (1e-6, 1e3),
    "link_com": (0.0, 10.0),
    "link_inertia": (1e-14, 1e4),
    "joint_stiffness": (0.0, 1e9),
    "joint_rest": (-math.pi, math.pi),
    "coupling_stiffness": (0.0, 1e9),
    "damping": (0.0, 1e6),
    "torque_limit": (1e-6, 1e4),
    "dt": (1e-5, 1.0),
    "substeps": (1, 10_000),
    "ray_angles": (-math.pi, math.pi),
    "rotor_inertia": (0.0, 1.0),
    "wall_angle": (-math.pi, math.pi),
    "contact_radius": (1e-4, 10.0),
    "contact_stiffness": (1e-3, 1e9),
    "contact_damping": (0.0, 1e6),
}


def _range_text(name: str, unit: str) -> str:
    lo, hi = BOUNDS[name]
    return f"from {lo:g} to {hi:g}{' ' + unit if unit else ''}"


def _plausible(name: str, unit: str, joiner: str) -> str:
    """The message's clause on ``BOUNDS[name]`` after ``joiner`` ("" for a field without
    bounds)."""
    if name not in BOUNDS:
        return ""
    return f"{joiner}in the plausible range {_range_text(name, unit)}"


def _fail(owner: str, name: str, value: Any, expected: str) -> None:
    shown = value.tolist() if isinstance(value, np.ndarray) else value  # one line, not numpy's
    raise ValueError(f"{owner}.{name}={shown!r} is invalid: expected {expected}")


def _vector(
    owner: str, name: str, value: Any, n: int, *, lower: float | None, strict: bool, unit: str
) -> tuple[float, ...]:
    """``value`` as ``n`` floats (one number: every link), each inside ``BOUNDS[name]`` (and
    ``> lower`` when ``strict``), or a ValueError naming ``owner.name`` and the range."""
    what = f"a number or a sequence of {n} numbers{' in ' + unit if unit else ''}"
    if lower is not None:
        what += f", each {'>' if strict else '>='} {lower:g}"
    what += _plausible(name, unit, ", each " if lower is None else " and ")
    if _has_text(value) or _has_bool(value):  # np.asarray("0.1"/True, float) would parse it
        _fail(owner, name, value, what)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        _fail(owner, name, value, what)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        _fail(owner, name, value, what + f" (got shape {arr.shape})")
    if not np.all(np.isfinite(arr)):
        _fail(owner, name, value, what + " (finite)")
    if lower is not None and (np.any(arr <= lower) if strict else np.any(arr < lower)):
        _fail(owner, name, value, what)
    if name in BOUNDS and (np.any(arr < BOUNDS[name][0]) or np.any(arr > BOUNDS[name][1])):
        _fail(owner, name, value, what)
    return tuple(float(v) for v in arr)


def _has_text(value: Any) -> bool:
    """True for a str/bytes, or a sequence holding one."""
    if isinstance(value, (str, bytes)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_text(v) for v in value)
    return isinstance(value, np.ndarray) and value.dtype.kind in "SU"


def _has_bool(value: Any) -> bool:
    """True for a bool (a NumPy bool too), or a sequence or array holding one: ``True`` is not
    1 kg or 1 N m."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return isinstance(value, np.ndarray) and value.dtype == np.bool_


def _scalar(
    owner: str, name: str, value: Any, *, lower: float | None, strict: bool, unit: str
) -> float:
    """``value`` as a float inside ``BOUNDS[name]`` (and ``> lower`` when ``strict``), or a
    ValueError naming ``owner.name`` and the range."""
    what = f"a finite number{' in ' + unit if unit else ''}"
    if lower is not None:
        what += f" {'>' if strict else '>='} {lower:g}"
    what += _plausible(name, unit, ", " if lower is None else " and ")
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.floating, np.integer)
    ):
        _fail(owner, name, value, what)
    v = float(value)
    if not math.isfinite(v) or (lower is not None and (v <= lower if strict else v < lower)):
        _fail(owner, name, value, what)
    if name in BOUNDS and not BOUNDS[name][0] <= v <= BOUNDS[name][1]:
        _fail(owner, name, value, what)
    return v


@dataclass(frozen=True)
class RobotParams:
    """Fields and validation shared by every robot; see the module docstring for units."""

    # Subclasses set how many joints, actuators and coupling elements they have.
    n_joints: ClassVar[int]

    gravity: float
    link_length: Any
    link_mass: Any
    joint_stiffness: Any
    coupling_stiffness: Any
    damping: Any
    torque_limit: Any
    dt: float = 0.01
    substeps: int = 10
    link_com: Any = None
    link_inertia: Any = None
    joint_rest: Any = 0.0

    def _n(self) -> int:
        return self.n_joints

    def _n_actuated(self) -> int:
        return len(self.actuated_joints())

    def _n_couplings(self) -> int:
        return len(self.coupling_pairs())

    def __post_init__(self) -> None:
        owner = type(self).__name__
        n = self._n()
        s = object.__setattr__
        s(
            self,
            "gravity",
            _scalar(owner, "gravity", self.gravity, lower=0, strict=False, unit="m/s^2"),
        )
        for name, lower, strict, unit in (
            ("link_length", 0.0, True, "m"),
            ("link_mass", 0.0, True, "kg"),
            ("joint_stiffness", 0.0, False, "N m/rad"),
            ("joint_rest", None, False, "rad"),
        ):
            s(
                self,
                name,
                _vector(owner, name, getattr(self, name), n, lower=lower, strict=strict, unit=unit),
            )
        com = tuple(v / 2 for v in self.link_length) if self.link_com is None else self.link_com
        s(self, "link_com", _vector(owner, "link_com", com, n, lower=0.0, strict=False, unit="m"))
        inertia = (
            tuple(m * l * l / 12 for m, l in zip(self.link_mass, self.link_length))
            if self.link_inertia is None
            else self.link_inertia
        )
        s(
            self,
            "link_inertia",
            _vector(owner, "link_inertia", inertia, n, lower=0.0, strict=True, unit="kg m^2"),
        )
        s(
            self,
            "coupling_stiffness",
            _vector(
                owner,
                "coupling_stiffness",
                self.coupling_stiffness,
                self._n_couplings(),
                lower=0.0,
                strict=False,
                unit="N m/rad",
            ),
        )
        D = np.asarray(self.damping, dtype=np.float64) if _is_numeric(self.damping) else None
        if D is not None and D.ndim == 2:
            if (
                D.shape != (n, n)
                or not np.all(np.isfinite(D))
                or not np.allclose(D, D.T)
                or np.linalg.eigvalsh(D).min() < -1e-12
                or np.linalg.eigvalsh(D).max() > BOUNDS["damping"][1]
            ):
                _fail(
                    owner,
                    "damping",
                    self.damping,
                    f"a symmetric positive semidefinite {n}x{n} matrix in N m s/rad, its "
                    f"eigenvalues <= {BOUNDS['damping'][1]:g}",
                )
            s(self, "damping", tuple(tuple(float(v) for v in row) for row in D))
        else:
            s(
                self,
                "damping",
                _vector(
                    owner, "damping", self.damping, n, lower=0.0, strict=False, unit="N m s/rad"
                ),
            )
        s(
            self,
            "torque_limit",
            _vector(
                owner,
                "torque_limit",
                self.torque_limit,
                self._n_actuated(),
                lower=0.0,
                strict=True,
                unit="N m",
            ),
        )
        s(self, "dt", _scalar(owner, "dt", self.dt, lower=0.0, strict=True, unit="s"))
        if (
            isinstance(self.substeps, bool)
            or not isinstance(self.substeps, (int, np.integer))
            or not BOUNDS["substeps"][0] <= self.substeps <= BOUNDS["substeps"][1]
        ):
            _fail(
                owner,
                "substeps",
                self.substeps,
                f"an integer >= 1 and in the plausible range {_range_text('substeps', '')} (RK4 "
                "steps per control step)",
            )
        s(self, "substeps", int(self.substeps))

    # ------------------------------------------------------------------ structure (per robot)
    def parents(self) -> tuple[int, ...]:
        """Parent joint of every joint (-1: the base)."""
        raise NotImplementedError

    def actuated_joints(self) -> tuple[int, ...]:
        """Joint index of every actuator."""
        raise NotImplementedError

    def coupling_pairs(self) -> tuple[tuple[int, int], ...]:
        """``(i, j)``: the two links each coupling element joins."""
        raise NotImplementedError

    def coupling_vector(self, i: int, j: int, T: np.ndarray) -> np.ndarray:
        """``c`` of the element joining links ``i`` and ``j``, ``delta = c @ q - rest``; by default
        the difference of their absolute angles ``theta_i - theta_j`` (``T`` is the path matrix)."""
        return T[i] - T[j]

    def inertias(self) -> tuple[float, ...]:
        """Rotational inertia of each link about its centre of mass as the model uses it."""
        return self.link_inertia

    # ------------------------------------------------------------------ model
    def damping_matrix(self) -> np.ndarray:
        D = np.asarray(self.damping, dtype=np.float64)
        return D if D.ndim == 2 else np.diag(D)

    def build(
        self,
        coupling: CouplingSpec = "linear",
        *,
        locked: tuple[bool, ...] | None = None,
        walls: tuple[Wall, ...] = (),
    ) -> MultibodyModel:
        """The multibody model of this robot with every coupling element on the law ``coupling``.

        Each element gets ``k = coupling_stiffness / phi''(0)``, so changing the law keeps the
        stiffness near rest. Geometric laws see the lengths of the two coupled links. ``locked``
        marks joints held still (n,), ``walls`` adds rigid stops.
        """
        parent = self.parents()
        T = path_matrix(parent)
        qrest = np.array(self.joint_rest)
        elements = []
        for (i, j), kc in zip(self.coupling_pairs(), self.coupling_stiffness):
            law = make_coupling(coupling, self.link_length[i], self.link_length[j])
            c = self.coupling_vector(i, j, T)
            elements.append(
                CouplingElement(
                    model=law,
                    c=tuple(float(v) for v in c),
                    rest=float(c @ qrest),
                    k=kc / law.ddphi0,
                    label=f"link{i + 1}-link{j + 1}",
                    links=(i, j),
                )
            )
        return MultibodyModel(
            parent=parent,
            length=self.link_length,
            mass=self.link_mass,
            com=self.link_com,
            inertia=self.inertias(),
            gravity=self.gravity,
            joint_stiffness=self.joint_stiffness,
            joint_rest=self.joint_rest,
            damping=self.damping_matrix(),
            actuated=self.actuated_joints(),
            couplings=tuple(elements),
            walls=walls,
            locked=locked,
        )


def _is_numeric(value: Any) -> bool:
    if _has_text(value):
        return False
    try:
        np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True)
class FingerParams(RobotParams):
    """The paper's finger (Fig. 1b, simulated in Fig. 3): one chain of 3 links in the vertical
    plane, joint springs on every joint, one coupling element between joints 2 and 3
    (``delta = q2 - q3``); ``q_a = (q1, q2)``, ``q_u = q3``. Defaults are the paper's."""

    n_joints: ClassVar[int] = 3

    gravity: float = 9.81
    link_length: Any = 1.0
    link_mass: Any = 0.1
    joint_stiffness: Any = 1.5
    coupling_stiffness: Any = 2.0
    damping: Any = 0.5
    torque_limit: Any = 10.0

    def parents(self) -> tuple[int, ...]:
        return (-1, 0, 1)

    def actuated_joints(self) -> tuple[int, ...]:
        return (0, 1)

    def coupling_pairs(self) -> tuple[tuple[int, int], ...]:
        return ((1, 2),)

    def coupling_vector(self, i: int, j: int, T: np.ndarray) -> np.ndarray:
        # The paper couples the joint angles, delta = q2 - q3 ("a coupling between the second and
        # third joint"), not the links' absolute angles.
        c = np.zeros(self._n())
        c[i], c[j] = 1.0, -1.0
        return c


@dataclass(frozen=True)
class FlipperParams(RobotParams):
    """The paper's flipper (Fig. 1c, simulated in Fig. 4): ``n_rays`` rays of ``links_per_ray``
    rigid links fanning from one base in a horizontal plane (``g = 0``), embedded in a soft fin.
    A coupling element joins corresponding links of neighbouring rays (on their absolute
    orientations). One actuator: the leading ray's proximal joint. Joint order: ray by ray,
    proximal to distal. Defaults are this project's choice (the paper gives none)."""

    n_rays: int = 3
    links_per_ray: int = 2
    ray_angles: Any = (0.35, 0.0, -0.35)
    gravity: float = 0.0
    link_length: Any = 0.5
    link_mass: Any = 0.05
    joint_stiffness: Any = 1.0
    coupling_stiffness: Any = 2.0
    damping: Any = 0.2
    torque_limit: Any = 5.0
    joint_rest: Any = None

    def _n(self) -> int:
        return self.n_rays * self.links_per_ray

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in ("n_rays", "links_per_ray"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, np.integer))
                or v < (2 if name == "n_rays" else 1)
            ):
                _fail(owner, name, v, f"an integer >= {2 if name == 'n_rays' else 1}")
        angles = _vector(
            owner, "ray_angles", self.ray_angles, self.n_rays, lower=None, strict=False, unit="rad"
        )
        object.__setattr__(self, "ray_angles", angles)
        if self.joint_rest is None:
            rest = []
            for a in angles:
                rest += [a] + [0.0] * (self.links_per_ray - 1)
            object.__setattr__(self, "joint_rest", tuple(rest))
        super().__post_init__()

    def joint_index(self, ray: int, link: int) -> int:
        """Joint index of link ``link`` (0 = proximal) of ray ``ray`` (0 = leading)."""
        return ray * self.links_per_ray + link

    def parents(self) -> tuple[int, ...]:
        return tuple(-1 if j % self.links_per_ray == 0 else j - 1 for j in range(self._n()))

    def actuated_joints(self) -> tuple[int, ...]:
        return (0,)

    def coupling_pairs(self) -> tuple[tuple[int, int], ...]:
        return tuple(
            (self.joint_index(r, k), self.joint_index(r + 1, k))
            for r in range(self.n_rays - 1)
            for k in range(self.links_per_ray)
        )


@dataclass(frozen=True)
class TestbedParams(RobotParams):
    """The paper's two-link testbed (Fig. 1a, section "Experiments"): two links on one base pivot
    in a horizontal plane; link 1 driven by a Dynamixel XM430-W350-T, link 2 free with an encoder;
    both embedded in silicone (a joint spring from each link to the base and one coupling element,
    ``delta = q1 - q2``). Defaults are documented estimates, to be replaced by calibration.

    Extra fields: ``rotor_inertia`` (kg m^2, the servo's reflected rotor inertia, added to link 1),
    and the force sensor wall of ``TestbedForce``: ``wall_angle`` (rad, it stops link 2 from going
    above it), ``contact_radius`` (m), ``contact_stiffness`` (N/m), ``contact_damping`` (N s/m).
    """

    __test__ = False  # not a pytest test class

    n_joints: ClassVar[int] = 2

    gravity: float = 0.0
    link_length: Any = 0.08
    link_mass: Any = 0.01
    joint_stiffness: Any = 0.05
    coupling_stiffness: Any = 0.25
    damping: Any = (0.02, 0.002)
    torque_limit: Any = 2.0
    rotor_inertia: float = 1.0e-3
    wall_angle: float = 0.3
    contact_radius: float = 0.07
    contact_stiffness: float = 2000.0
    contact_damping: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        s = object.__setattr__
        s(
            self,
            "rotor_inertia",
            _scalar(
                owner, "rotor_inertia", self.rotor_inertia, lower=0, strict=False, unit="kg m^2"
            ),
        )
        s(
            self,
            "wall_angle",
            _scalar(owner, "wall_angle", self.wall_angle, lower=None, strict=False, unit="rad"),
        )
        for name, unit in (("contact_radius", "m"), ("contact_stiffness", "N/m")):
            s(
                self,
                name,
                _scalar(owner, name, getattr(self, name), lower=0, strict=True, unit=unit),
            )
        s(
            self,
            "contact_damping",
            _scalar(
                owner, "contact_damping", self.contact_damping, lower=0, strict=False, unit="N s/m"
            ),
        )
        if self.contact_radius > self.link_length[1]:
            _fail(
                owner,
                "contact_radius",
                self.contact_radius,
                f"a radius on link 2 (<= link_length[1] = {self.link_length[1]} m)",
            )

    def parents(self) -> tuple[int, ...]:
        return (-1, -1)

    def actuated_joints(self) -> tuple[int, ...]:
        return (0,)

    def coupling_pairs(self) -> tuple[tuple[int, int], ...]:
        return ((0, 1),)

    def inertias(self) -> tuple[float, ...]:
        return (self.link_inertia[0] + self.rotor_inertia, self.link_inertia[1])

    def build(
        self,
        coupling: CouplingSpec = "linear",
        *,
        locked: tuple[bool, ...] | None = None,
        walls: tuple[Wall, ...] = (),
        effects: Any = None,
    ) -> MultibodyModel:
        """:meth:`RobotParams.build`, with the twin's ``effects`` (a
        :class:`~softrigid.envs.effects.TestbedEffects`, or what
        :func:`~softrigid.envs.effects.load_effects` takes; None: the ideal plant) that act in the
        model's step: friction at link 1's output, the gear's backlash (the rotor's inertia then
        moves from link 1 to the rotor behind the play) and a Maxwell branch on the coupling."""
        from .effects import ModelEffects, load_effects

        model = super().build(coupling, locked=locked, walls=walls)
        fx = load_effects(effects)
        if fx is None or not fx.in_model:
            return model
        kw: dict[str, Any] = {}
        if fx.viscoelastic is not None:
            v = fx.viscoelastic
            kw.update(
                maxwell_k=tuple(v.ratio * k for k in self.coupling_stiffness),
                maxwell_tau=(v.relaxation_time,) * len(self.coupling_stiffness),
            )
        if fx.friction is not None:
            f = fx.friction
            kw.update(
                friction_joints=(0,), coulomb=(f.coulomb,), stiction=(f.stiction,),
                viscous=(f.viscous,),
            )  # fmt: skip
        inertia = model.inertia
        if fx.backlash is not None:
            b = fx.backlash
            if self.rotor_inertia <= 0:
                _fail(
                    type(self).__name__,
                    "rotor_inertia",
                    self.rotor_inertia,
                    "a rotor inertia > 0 kg m^2 when the backlash effect is on (the rotor moves "
                    "across the play by it)",
                )
            kw.update(
                backlash_joints=(0,), gap=(b.gap,), gear_stiffness=(b.gear_stiffness,),
                gear_damping=(b.gear_damping,), rotor_inertia=(self.rotor_inertia,),
            )  # fmt: skip
            inertia = (self.link_inertia[0],) + tuple(inertia[1:])
        return dataclasses.replace(model, inertia=inertia, effects=ModelEffects(**kw))

    def force_wall(self) -> Wall:
        """The force sensor: a stop on link 2 at ``wall_angle``, felt at ``contact_radius``."""
        return Wall(
            link=1,
            angle=self.wall_angle,
            radius=self.contact_radius,
            stiffness=self.contact_stiffness,
            damping=self.contact_damping,
            side=1.0,
        )


def check_overrides(cls: type[RobotParams], model: dict[str, Any]) -> None:
    """Refuse a ``model={...}`` dict with a key that is not a field of ``cls`` (a ValueError that
    names the unknown keys and the accepted ones)."""
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(model) - names)
    if unknown:
        raise ValueError(
            f"model={{...}} has unknown field(s) {', '.join(map(repr, unknown))} for "
            f"{cls.__name__}; accepted: {', '.join(sorted(names))}"
        )


def params_from(cls: type[RobotParams], model: Any) -> RobotParams:
    """A ``cls`` instance from ``model``: None (defaults), an instance, a dict of overrides, or the
    path of a TOML or JSON file of overrides (what ``softrigid identify`` writes)."""
    if model is None:
        return cls()
    if isinstance(model, cls):
        return model
    if isinstance(model, (str, os.PathLike)):
        model = _read_overrides(pathlib.Path(model))
    if isinstance(model, dict):
        check_overrides(cls, model)
        return cls(**model)
    raise TypeError(
        f"model={model!r} must be None, a {cls.__name__}, a dict of {cls.__name__} fields, or the "
        "path of a TOML/JSON file of them"
    )


def _read_overrides(path: pathlib.Path) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ValueError(
            f"model={str(path)!r}: cannot read the parameter file: {err.strerror or err}"
        ) from err
    try:
        text = raw.decode("utf-8-sig")  # a byte-order mark, as some editors write, is fine
    except UnicodeDecodeError as err:
        raise ValueError(
            f"model={str(path)!r} is not a text file (byte {err.start} is not UTF-8); expected a "
            "TOML or JSON file of parameter fields, such as softrigid identify writes"
        ) from err
    try:
        if path.suffix == ".json":
            data = json.loads(text)
        else:
            try:
                import tomllib
            except ModuleNotFoundError:  # pragma: no cover - Python 3.10
                import tomli as tomllib
            data = tomllib.loads(text)
    except ValueError as err:
        kind = "JSON" if path.suffix == ".json" else "TOML"
        raise ValueError(
            f"model={str(path)!r} is not a valid {kind} file ({err}); expected a .toml or .json "
            "file of parameter fields, such as softrigid identify writes"
        ) from err
    if not isinstance(data, dict):
        raise ValueError(f"model={str(path)!r}: expected a table of parameter fields")
    return data
