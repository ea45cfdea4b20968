"""The testbed twin's unmodeled effects: the XM430's current-to-torque curve, friction and stiction
at the output, gear backlash, the silicone's viscoelasticity, and the sensors' quantization, noise
and latency, each on by name with its parameters in ``envs/data/testbed_effects.toml``.

:class:`TestbedEffects` is the frozen parameter object (one optional part per effect);
:func:`load_effects` builds it from ``effects="testbed"``, a mapping of effect name to parameters,
or None (the ideal plant). The physics lives where both the env and the device emulator reach it:
the motor curve is a pure function of the parameters (:func:`commanded_current`,
:func:`motor_torque`); friction, backlash and the viscoelastic state are in
:class:`~softrigid.envs.multibody.MultibodyModel`'s step (its state extended, :class:`ModelEffects`,
built by ``TestbedParams.build(..., effects=...)``); the sensing is the env's
(:func:`sense`). Equations, values and sources: docs/models.md, "The testbed twin's effects".
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .validation import check_number

__all__ = [
    "EFFECT_NAMES",
    "DATA_FILE",
    "MotorCurve",
    "Friction",
    "Backlash",
    "Viscoelastic",
    "Encoder",
    "Noise",
    "Latency",
    "TestbedEffects",
    "ModelEffects",
    "load_effects",
    "commanded_current",
    "motor_torque",
    "delivered_torque",
    "quantize",
    "sense",
    "kernel_senses",
    "sensing_params",
]

Array = NDArray[np.float64]

#: The data file of the effects' default parameters and presets (shipped as package data).
DATA_FILE = pathlib.Path(__file__).with_name("data") / "testbed_effects.toml"


def _check_fields(obj: Any, rules: Mapping[str, dict[str, Any]]) -> None:
    """Validate and normalize ``obj``'s fields by ``rules`` (name -> check_number keywords)."""
    owner = type(obj).__name__
    for name, kw in rules.items():
        value = check_number(f"{owner}.{name}", getattr(obj, name), **kw)
        object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class MotorCurve:
    """The XM430-W350's current path (e-Manual / datasheet): a commanded torque ``tau`` becomes
    the current ``I = tau / torque_constant`` (the hardware env's nominal conversion), quantized to
    ``current_unit`` A and clipped at ``current_limit_units``; the output torque follows the
    e-Manual's torque-current graph, linear with an offset, ``|I| = curve_slope |tau| +
    curve_offset``, up to ``curve_end_current`` and saturating smoothly towards ``stall_torque``
    beyond (:func:`motor_torque`)."""

    torque_constant: float = 1.78  # N m/A
    current_unit: float = 2.69e-3  # A
    current_limit_units: int = 1193
    curve_slope: float = 0.56  # A/(N m)
    curve_offset: float = 0.13  # A
    curve_end_current: float = 1.8  # A
    stall_torque: float = 4.1  # N m

    def __post_init__(self) -> None:
        _check_fields(
            self,
            {
                "torque_constant": {"low": 0, "low_open": True},
                "current_unit": {"low": 0, "low_open": True},
                "current_limit_units": {"low": 1, "integer": True},
                "curve_slope": {"low": 0, "low_open": True},
                "curve_offset": {"low": 0},
                "curve_end_current": {"low": 0, "low_open": True},
                "stall_torque": {"low": 0, "low_open": True},
            },
        )
        if self.curve_end_current <= self.curve_offset:
            raise ValueError(
                f"MotorCurve.curve_end_current={self.curve_end_current!r} is out of range; "
                f"expected a current above curve_offset={self.curve_offset!r} A"
            )
        if self.stall_torque <= self.knee_torque:
            raise ValueError(
                f"MotorCurve.stall_torque={self.stall_torque!r} is out of range; expected a torque "
                f"above the graph's end, {self.knee_torque:.3f} N m"
            )

    @property
    def knee_torque(self) -> float:
        """N m at ``curve_end_current``: where the linear reading of the graph ends."""
        return (self.curve_end_current - self.curve_offset) / self.curve_slope

    @property
    def max_current(self) -> float:
        """The Current Limit in A."""
        return self.current_limit_units * self.current_unit

    def kernel_params(self) -> Array:
        """``[torque_constant, current_unit, limit_units, slope, offset, knee, stall]`` for the
        compiled env step (``_kernels.motor_torque_of_command``)."""
        return np.array(
            [
                self.torque_constant,
                self.current_unit,
                float(self.current_limit_units),
                self.curve_slope,
                self.curve_offset,
                self.knee_torque,
                self.stall_torque,
            ]
        )


@dataclass(frozen=True)
class Friction:
    """Friction at the output of each actuated joint: Coulomb ``coulomb`` (N m) while it slides,
    held still until the other torques on it exceed the break-away torque ``stiction`` (N m), and
    viscous ``viscous`` (N m s/rad)."""

    coulomb: float = 0.01
    stiction: float = 0.015
    viscous: float = 0.001

    def __post_init__(self) -> None:
        _check_fields(self, {"coulomb": {"low": 0}, "stiction": {"low": 0}, "viscous": {"low": 0}})
        if self.stiction < self.coulomb:
            raise ValueError(
                f"Friction.stiction={self.stiction!r} is out of range; expected a break-away "
                f"torque >= coulomb={self.coulomb!r} N m"
            )


@dataclass(frozen=True)
class Backlash:
    """A dead zone of total width ``gap`` (rad) in each actuated joint's gear train: the motor
    side (the rotor, its reflected inertia ``TestbedParams.rotor_inertia``) drives the link only
    through the engaged gear, a spring-damper ``gear_stiffness`` (N m/rad), ``gear_damping``
    (N m s/rad) on the twist beyond the play."""

    gap: float = 0.007
    gear_stiffness: float = 15.0
    gear_damping: float = 0.01

    def __post_init__(self) -> None:
        _check_fields(
            self,
            {
                "gap": {"low": 0},
                "gear_stiffness": {"low": 0, "low_open": True},
                "gear_damping": {"low": 0},
            },
        )


@dataclass(frozen=True)
class Viscoelastic:
    """A standard linear solid per coupling element: a Maxwell branch (a spring of stiffness
    ``ratio * coupling_stiffness`` in series with a dashpot, relaxation time
    ``relaxation_time`` s) in parallel with the element's elastic law."""

    ratio: float = 0.25
    relaxation_time: float = 0.5

    def __post_init__(self) -> None:
        _check_fields(self, {"ratio": {"low": 0}, "relaxation_time": {"low": 0, "low_open": True}})


@dataclass(frozen=True)
class Encoder:
    """Quantized sensing: link 1's angle on the XM430's ``motor_ticks_per_rev`` grid, link 2's on
    its encoder board's ``link_ticks_per_rev``, velocities on the ``velocity_unit`` (rad/s) grid
    of Present Velocity."""

    motor_ticks_per_rev: int = 4096
    link_ticks_per_rev: int = 4096
    velocity_unit: float = 0.229 * 2.0 * math.pi / 60.0

    def __post_init__(self) -> None:
        _check_fields(
            self,
            {
                "motor_ticks_per_rev": {"low": 1, "integer": True},
                "link_ticks_per_rev": {"low": 1, "integer": True},
                "velocity_unit": {"low": 0},
            },
        )

    def angle_resolution(self) -> Array:
        """(2,) rad per tick of link 1 and link 2."""
        return 2.0 * np.pi / np.array([self.motor_ticks_per_rev, self.link_ticks_per_rev], float)


@dataclass(frozen=True)
class Noise:
    """Gaussian sensor noise added to each reading (before quantization), drawn from the env's
    generator: ``angle_std`` (rad), ``velocity_std`` (rad/s)."""

    angle_std: float = 0.0015
    velocity_std: float = 0.02

    def __post_init__(self) -> None:
        _check_fields(self, {"angle_std": {"low": 0}, "velocity_std": {"low": 0}})


@dataclass(frozen=True)
class Latency:
    """The observation is the state of ``steps`` control periods ago (1: the start of the step)."""

    steps: int = 1

    def __post_init__(self) -> None:
        _check_fields(self, {"steps": {"low": 1, "integer": True}})


_PARTS: dict[str, type] = {
    "motor": MotorCurve,
    "friction": Friction,
    "backlash": Backlash,
    "viscoelastic": Viscoelastic,
    "encoder": Encoder,
    "noise": Noise,
    "latency": Latency,
}
#: The effects by name, in the order the docs describe them.
EFFECT_NAMES: tuple[str, ...] = tuple(_PARTS)


@dataclass(frozen=True)
class TestbedEffects:
    """Which effects are on (a part each, None when off) and their parameters."""

    __test__ = False  # not a pytest test class

    motor: MotorCurve | None = None
    friction: Friction | None = None
    backlash: Backlash | None = None
    viscoelastic: Viscoelastic | None = None
    encoder: Encoder | None = None
    noise: Noise | None = None
    latency: Latency | None = None

    def __post_init__(self) -> None:
        for name, cls in _PARTS.items():
            value = getattr(self, name)
            if value is not None and not isinstance(value, cls):
                raise TypeError(
                    f"TestbedEffects.{name}={value!r}: expected None or a {cls.__name__}"
                )

    @property
    def names(self) -> tuple[str, ...]:
        """The effects that are on."""
        return tuple(n for n in EFFECT_NAMES if getattr(self, n) is not None)

    @property
    def in_model(self) -> bool:
        """Whether any effect changes the model's step (friction, backlash, viscoelastic)."""
        return any(getattr(self, n) is not None for n in ("friction", "backlash", "viscoelastic"))


def _data() -> dict[str, Any]:
    import tomllib

    with open(DATA_FILE, "rb") as f:
        return tomllib.load(f)


def _part(name: str, overrides: Any, defaults: Mapping[str, Any]) -> Any:
    cls = _PARTS[name]
    names = [f.name for f in fields(cls)]
    if overrides is True or overrides is None:
        overrides = {}
    if isinstance(overrides, cls):
        return overrides
    if not isinstance(overrides, Mapping):
        raise TypeError(
            f"effects[{name!r}]={overrides!r}: expected a dict of its parameters ({', '.join(names)}),"
            f" True or None (the data file's values), or a {cls.__name__}"
        )
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ValueError(
            f"effects[{name!r}] has unknown parameter(s) {', '.join(map(repr, unknown))}; "
            f"accepted: {', '.join(names)}"
        )
    values = {k: v for k, v in defaults.items() if k in names}
    values.update(overrides)
    return cls(**values)


def load_effects(spec: Any) -> TestbedEffects | None:
    """The effects of ``spec``: None (the ideal plant), ``"testbed"`` (the preset of the data
    file: motor, friction, backlash, viscoelastic, encoder, latency), a mapping of effect name
    (:data:`EFFECT_NAMES`) to its parameter overrides (a dict, or True/None for the data file's
    values; only the named effects are on), or a :class:`TestbedEffects`."""
    if spec is None or isinstance(spec, TestbedEffects):
        return spec
    data = _data()
    presets = data.get("presets", {})
    if isinstance(spec, str):
        if spec not in presets:
            raise ValueError(
                f"effects={spec!r} is not a preset; choose one of: {', '.join(presets)}, a dict "
                f"of effect name to parameters (names: {', '.join(EFFECT_NAMES)}), or None"
            )
        spec = {name: None for name in presets[spec]}
    if not isinstance(spec, Mapping):
        raise TypeError(
            f"effects={spec!r}: expected None, a preset name ({', '.join(presets)}), a dict of "
            f"effect name to parameters (names: {', '.join(EFFECT_NAMES)}) or a TestbedEffects"
        )
    unknown = [k for k in spec if k not in _PARTS]
    if unknown:
        raise ValueError(
            f"effects has unknown effect(s) {', '.join(map(repr, unknown))}; choose from: "
            f"{', '.join(EFFECT_NAMES)}"
        )
    return TestbedEffects(**{k: _part(k, v, data.get(k, {})) for k, v in spec.items()})


# ------------------------------------------------------------------------------------ the motor
def commanded_current(tau: ArrayLike, motor: MotorCurve) -> Array:
    """The current (A) the servo is asked for when the torque ``tau`` (N m, any shape) is
    commanded through the nominal constant: ``tau / torque_constant`` rounded to the Goal Current
    unit (half away from zero rounds up, ``floor(x + 1/2)``) and clipped at the Current Limit."""
    units = np.floor(
        np.asarray(tau, dtype=np.float64) / motor.torque_constant / motor.current_unit + 0.5
    )
    lim = float(motor.current_limit_units)
    return np.clip(units, -lim, lim) * motor.current_unit


def motor_torque(current: ArrayLike, motor: MotorCurve) -> Array:
    """Output torque (N m) of the servo carrying ``current`` (A, any shape), by the e-Manual's
    torque-current graph: ``tau_lin = (|I| - curve_offset) / curve_slope`` (0 below the offset,
    the current the gear train spends before any torque appears), linear up to the graph's end
    ``tau_k`` (at ``curve_end_current``), beyond it ``tau_k + (stall - tau_k) tanh((tau_lin -
    tau_k) / (stall - tau_k))`` (continuous slope, never above the stall torque); odd in ``I``."""
    current = np.asarray(current, dtype=np.float64)
    lin = np.maximum(np.abs(current) - motor.curve_offset, 0.0) / motor.curve_slope
    knee, span = motor.knee_torque, motor.stall_torque - motor.knee_torque
    sat = np.where(lin > knee, knee + span * np.tanh((lin - knee) / span), lin)
    return np.sign(current) * sat


def delivered_torque(tau: ArrayLike, motor: MotorCurve) -> Array:
    """``motor_torque(commanded_current(tau))``: N m at the output for a commanded ``tau``."""
    return motor_torque(commanded_current(tau, motor), motor)


# ------------------------------------------------------------------------------------ sensing
def quantize(value: ArrayLike, resolution: ArrayLike) -> Array:
    """``value`` on the grid of ``resolution`` (broadcast; 0 leaves a value as it is):
    ``resolution * floor(value / resolution + 1/2)``."""
    value = np.asarray(value, dtype=np.float64)
    res = np.asarray(resolution, dtype=np.float64)
    safe = np.where(res > 0, res, 1.0)
    return np.where(res > 0, safe * np.floor(value / safe + 0.5), value)


# ------------------------------------------------------------------------------------ the model
@dataclass(frozen=True)
class ModelEffects:
    """The effects a :class:`~softrigid.envs.multibody.MultibodyModel` integrates (its state
    extended), per element; built by ``TestbedParams.build(..., effects=...)``.

    - ``maxwell_k`` (E,) N m/rad and ``maxwell_tau`` (E,) s: each coupling element's Maxwell
      branch (empty: none). Its internal state ``z`` (rad) obeys ``z' = (delta - z) / tau`` and the
      branch adds the generalized force ``maxwell_k (delta - z) c``.
    - ``friction_joints`` and ``coulomb``, ``stiction``, ``viscous`` (N m, N m, N m s/rad) each.
    - ``backlash_joints`` and ``gap`` (rad, total), ``gear_stiffness``, ``gear_damping``,
      ``rotor_inertia`` (kg m^2) each: the joint's input drives the rotor, whose twist
      ``phi = theta_rotor - q_j`` and rate are state.
    """

    maxwell_k: tuple[float, ...] = ()
    maxwell_tau: tuple[float, ...] = ()
    friction_joints: tuple[int, ...] = ()
    coulomb: tuple[float, ...] = ()
    stiction: tuple[float, ...] = ()
    viscous: tuple[float, ...] = ()
    backlash_joints: tuple[int, ...] = ()
    gap: tuple[float, ...] = ()
    gear_stiffness: tuple[float, ...] = ()
    gear_damping: tuple[float, ...] = ()
    rotor_inertia: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        groups = (
            ("maxwell_k", "maxwell_tau"),
            ("friction_joints", "coulomb", "stiction", "viscous"),
            ("backlash_joints", "gap", "gear_stiffness", "gear_damping", "rotor_inertia"),
        )
        for group in groups:
            sizes = {len(getattr(self, g)) for g in group}
            if len(sizes) > 1:
                raise ValueError(f"ModelEffects: {', '.join(group)} must have equal lengths")
        if any(t <= 0 for t in self.maxwell_tau):
            raise ValueError("ModelEffects.maxwell_tau: every relaxation time must be > 0 s")
        if any(j <= 0 for j in self.rotor_inertia):
            raise ValueError("ModelEffects.rotor_inertia: every rotor inertia must be > 0 kg m^2")

    @property
    def n_maxwell(self) -> int:
        return len(self.maxwell_k)

    @property
    def n_backlash(self) -> int:
        return len(self.backlash_joints)

    def extra_states(self) -> int:
        """Columns after ``(q, q')``: ``z`` (E), ``(phi, phi')`` per backlash joint, and the energy
        dissipated by the effects (J)."""
        return self.n_maxwell + 2 * self.n_backlash + 1

    def pack(self) -> Array:
        """The flat float array the compiled kernels read (``_kernels.unpack_effects``)."""
        nz, nb, nf = self.n_maxwell, self.n_backlash, len(self.friction_joints)
        return np.concatenate(
            [
                [nz, nb, nf],
                self.maxwell_k,
                self.maxwell_tau,
                np.asarray(self.backlash_joints, dtype=float),
                0.5 * np.asarray(self.gap, dtype=float),
                self.gear_stiffness,
                self.gear_damping,
                self.rotor_inertia,
                np.asarray(self.friction_joints, dtype=float),
                self.coulomb,
                self.stiction,
                self.viscous,
            ]
        ).astype(np.float64)


def sense(
    x: Array, n: int, effects: TestbedEffects, rngs: list[np.random.Generator] | None = None
) -> Array:
    """The sensed ``(q, q')`` (B, 2n) of true ones ``x`` (B, 2n): noise first (the analog
    reading; ``rngs[b]`` draws row ``b``'s, one ``normal`` call of 2n values a row), then each
    sensor's quantization. Latency is the env's (it chooses which ``x`` to sense)."""
    out = np.array(x[:, : 2 * n], dtype=np.float64, copy=True)
    noise, enc = effects.noise, effects.encoder
    if noise is not None and (noise.angle_std > 0 or noise.velocity_std > 0):
        if rngs is None or len(rngs) != out.shape[0]:
            raise ValueError("sense: sensor noise needs one generator per row (rngs)")
        scale = np.repeat([noise.angle_std, noise.velocity_std], n)
        for b, rng in enumerate(rngs):
            out[b] += rng.normal(size=2 * n) * scale
    if enc is not None:
        res = enc.angle_resolution()
        out[:, :n] = quantize(out[:, :n], res[:n] if n <= 2 else np.resize(res, n))
        out[:, n:] = quantize(out[:, n:], enc.velocity_unit)
    return out


def kernel_senses(effects: TestbedEffects | None) -> bool:
    """Whether the compiled env step can do the sensing of ``effects`` itself (no noise, at
    most one period of latency): then no Python runs per step for it."""
    if effects is None:
        return False
    noisy = effects.noise is not None and (
        effects.noise.angle_std > 0 or effects.noise.velocity_std > 0
    )
    return not noisy and (effects.latency is None or effects.latency.steps == 1)


def sensing_params(effects: TestbedEffects | None, n: int) -> Array:
    """The compiled env step's sensing ``[latency (0/1), quantize (0/1), velocity grid, angle
    grid (n)]`` for :func:`kernel_senses` effects (empty: it observes the true state)."""
    if not kernel_senses(effects) or (effects.encoder is None and effects.latency is None):
        return np.zeros(0)
    enc = effects.encoder
    res = np.zeros(n) if enc is None else np.resize(enc.angle_resolution(), n)
    return np.concatenate(
        [
            [float(effects.latency is not None), float(enc is not None)],
            [0.0 if enc is None else enc.velocity_unit],
            res,
        ]
    )
