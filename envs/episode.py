"""How an episode starts: the env's start and target options, validated once, and the draw of
each copy's start state and target at reset.

Construction options (every simulated env): ``start`` (rad, default the rest pose), ``random_start``,
``start_noise = (angle rad, rate rad/s)``, ``target`` (the task's default target), ``random_target``,
``target_range = (low, high)``. Reset options (:data:`RESET_OPTIONS`) may give ``q``, ``qd``,
``target``, ``random_start``, ``random_target`` and ``disturbance`` for that episode on.
Every random number comes from the copy's own generator, so copy ``i`` of a vector env reset with
seed ``s`` draws exactly what the single env reset with seed ``s + i`` draws.

Angles (a start ``q``, a regulation or tracking target, a target range) lie within half a turn
of zero, ``|angle| <= pi`` (:data:`ANGLE_LIMIT`): every pose of a revolute joint is there, and a
target of 1e9 rad only winds the link up; rates within :data:`RATE_LIMIT`. A force target is
``F_d >= 0`` N (the sensor only pushes back).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .task import Task

__all__ = [
    "ANGLE_LIMIT",
    "RATE_LIMIT",
    "EpisodeStarts",
    "RESET_OPTIONS",
    "finite_vector",
    "flag",
    "check_reset_options",
    "check_reset",
    "check_holding_force",
]

#: |angle| of a start or target, rad: half a turn, where every pose of a revolute joint is
ANGLE_LIMIT = math.pi
#: |rate| of a start, rad/s: 16 turns a second, 0.1 rad per RK4 sub-step at the default 1 ms
RATE_LIMIT = 100.0

RESET_OPTIONS = ("q", "qd", "target", "random_start", "random_target", "disturbance")


def finite_vector(value: Any, dim: int, what: str) -> NDArray[np.float64]:
    """``value`` as ``dim`` finite floats, or a ValueError naming ``what`` (a bool is not a number
    here: ``True`` is not 1 rad)."""
    try:
        arr = None if value is None or _holds_bool(value) else np.asarray(value)
        if arr is not None and arr.dtype.kind not in "iuf":  # bools, strings, objects
            arr = None
        arr = None if arr is None else arr.astype(np.float64).reshape(-1)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}={value!r}: expected {dim} finite number(s)")
    return arr


def _holds_bool(value: Any) -> bool:
    """True for a bool, or a list or tuple holding one (``[True, 0]`` is an int array to numpy)."""
    if isinstance(value, (bool, np.bool_)):
        return True
    return isinstance(value, (list, tuple)) and any(_holds_bool(v) for v in value)


def finite_vector_any(value: Any, what: str) -> NDArray[np.float64]:
    """``value`` as a 1-D float array of any length (numbers only: no bools), else ValueError."""
    arr = np.asarray(value)
    if _holds_bool(value) or arr.dtype.kind not in "iuf":
        raise ValueError(f"{what}: {value!r} is not a number or a sequence of numbers")
    return arr.astype(np.float64).reshape(-1)


def flag(value: Any, what: str) -> bool:
    """``value`` as a bool; only True/False (or numpy's) are accepted, so ``"no"`` is an error."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{what}={value!r}: expected True or False")


def check_reset_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    """The reset ``options`` as a dict, refusing names that are not :data:`RESET_OPTIONS`."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options={options!r}: expected None or a dict")
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(
            f"reset options {', '.join(map(repr, unknown))} are not understood; accepted: "
            f"{', '.join(RESET_OPTIONS)}"
        )
    return dict(options)


def check_holding_force(
    model: Any, F_d: float, what: str, expected: str = "a force the coupling can press with"
) -> None:
    """Refuse (``ValueError``) a force target ``F_d`` (N) no static pose of ``model`` (a
    :class:`~softrigid.envs.multibody.MultibodyModel` with its force wall) presses the wall with:
    ``"{what}: <why>; expected {expected}"``. The one check of the simulated force env (its
    ``target_range``, a reset's ``target``) and the hardware env's ``task="force"`` target: a
    force of 1e9 N ran with ``q_u_eq`` NaN and returns of -2e18."""
    from .equilibrium import EquilibriumError, wall_holding_pose

    try:
        wall_holding_pose(model, np.array([float(F_d)]))
    except EquilibriumError as err:
        raise ValueError(f"{what}: {err}; expected {expected}") from None


def check_reset(
    starts: EpisodeStarts, options: Mapping[str, Any] | None, n: int, torque_limit: Any = None
) -> None:
    """Refuse bad reset ``options`` of an env with ``n`` joints (actuators limited to
    ``torque_limit`` N m) before the reset changes anything (its disturbance, its generator, its
    state): what :func:`check_reset_options`, :meth:`EpisodeStarts.check_options` and the
    disturbance's own check refuse."""
    from .disturbance import as_schedule

    checked = check_reset_options(options)
    starts.check_options(checked, n)
    if "disturbance" in checked:
        as_schedule(checked["disturbance"], n, torque_limit)


@dataclass(frozen=True)
class EpisodeStarts:
    """The validated start and target options of an env with ``n`` joints under ``task``."""

    q_start: NDArray[np.float64]  # (n,) rad
    start_noise: NDArray[np.float64]  # (2,) rad, rad/s
    random_start: bool
    random_target: bool
    default_target: NDArray[np.float64]  # (target_dim,) rad or N
    target_low: NDArray[np.float64]
    target_high: NDArray[np.float64]
    target_dim: int
    push_only: bool = False  # the force task: a target F_d must be >= 0 N

    @classmethod
    def from_options(
        cls,
        task: Task,
        n: int,
        m: int,
        joint_rest: Any,
        *,
        start: Any = None,
        start_noise: Any = (0.1, 0.1),
        random_start: Any = False,
        random_target: Any = False,
        target: Any = None,
        target_range: Any = None,
    ) -> EpisodeStarts:
        """Validate the construction options (module docstring); raise ValueError naming the
        option, its value and what is accepted."""
        try:
            noise = finite_vector_any(start_noise, "start_noise")
        except (TypeError, ValueError):
            noise = np.full(1, np.nan)  # refused below, with what is accepted
        if noise.shape != (2,) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(
                f"start_noise={start_noise!r}: expected (angle in rad, rate in rad/s), both >= 0"
            )
        if noise[0] > ANGLE_LIMIT or noise[1] > RATE_LIMIT:
            raise ValueError(
                f"start_noise={start_noise!r}: expected an angle <= {ANGLE_LIMIT:.4g} rad and a "
                f"rate <= {RATE_LIMIT:g} rad/s"
            )
        q0 = finite_vector(joint_rest if start is None else start, n, "start")
        if start is not None:
            _angles(q0, "start")
        tdim = task.target_dim(m)
        default = _push_only(
            task,
            finite_vector(task.default_target if target is None else target, tdim, "target"),
            "target",
        )
        if target_range is None:
            lo, hi = np.array(task.target_low), np.array(task.target_high)
        else:
            try:
                lo, hi = (finite_vector_any(v, "target_range") for v in target_range)
                lo, hi = np.broadcast_to(lo, (tdim,)), np.broadcast_to(hi, (tdim,))
            except (TypeError, ValueError) as err:
                raise ValueError(
                    f"target_range={target_range!r}: expected (low, high) with {tdim} value(s) each"
                ) from err
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
                raise ValueError(f"target_range={target_range!r}: expected finite low <= high")
            _push_only(task, lo, "target_range low")
            if task.kind != "force":
                _angles(hi, "target_range high")
        return cls(
            q_start=q0,
            start_noise=noise,
            random_start=flag(random_start, "random_start"),
            random_target=flag(random_target, "random_target"),
            default_target=default,
            target_low=np.array(lo, dtype=np.float64),
            target_high=np.array(hi, dtype=np.float64),
            target_dim=tdim,
            push_only=task.kind == "force",
        )

    def check_options(self, options: Mapping[str, Any], n: int) -> None:
        """Refuse what :meth:`draw` would refuse in the reset ``options`` (already checked by
        :func:`check_reset_options`) of an env with ``n`` joints, before anything is drawn or
        changed: a refused reset leaves the env as it was."""
        for name in ("random_start", "random_target"):
            if name in options:
                flag(options[name], name)
        if "q" in options:
            _angles(finite_vector(options["q"], n, "options['q']"), "options['q']")
        if "qd" in options:
            _rates(finite_vector(options["qd"], n, "options['qd']"), "options['qd']")
        if "target" in options:
            target = finite_vector(options["target"], self.target_dim, "options['target']")
            if self.push_only:
                _push_only_values(target, "options['target']")
            else:
                _angles(target, "options['target']")

    def draw(
        self, rngs: list[np.random.Generator], options: Mapping[str, Any]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(q (R, n), q' (R, n), target (R, target_dim))`` for one copy per generator, under
        the reset ``options`` (already checked by :func:`check_reset_options`)."""
        n, R = self.q_start.shape[0], len(rngs)
        random_start = flag(options.get("random_start", self.random_start), "random_start")
        random_target = flag(options.get("random_target", self.random_target), "random_target")
        q = np.tile(self.q_start, (R, 1))
        qd = np.zeros((R, n))
        target = np.tile(self.default_target, (R, 1))
        for k, rng in enumerate(rngs):
            if random_start:
                q[k] += rng.uniform(-self.start_noise[0], self.start_noise[0], n)
                qd[k] += rng.uniform(-self.start_noise[1], self.start_noise[1], n)
            if random_target:
                target[k] = rng.uniform(self.target_low, self.target_high)
        if "q" in options:
            q[:] = _angles(finite_vector(options["q"], n, "options['q']"), "options['q']")
        if "qd" in options:
            qd[:] = _rates(finite_vector(options["qd"], n, "options['qd']"), "options['qd']")
        if "target" in options:
            target[:] = finite_vector(options["target"], self.target_dim, "options['target']")
            if self.push_only:
                _push_only_values(target[0], "options['target']")
            else:
                _angles(target[0], "options['target']")
        return q, qd, target


def _push_only_values(values: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    if np.any(values < 0):
        raise ValueError(
            f"{name}={values.tolist()}: a desired force F_d < 0 N; the force sensor only pushes "
            "back (contact is push-only), so F_d must be >= 0 N"
        )
    return values


def _within(
    values: NDArray[np.float64], name: str, limit: float, unit: str, what: str
) -> NDArray[np.float64]:
    """``values`` if every one is within ``+-limit``; else a ValueError naming ``name``."""
    if np.any(np.abs(values) > limit):
        raise ValueError(
            f"{name}={values.tolist()}: expected {what} in [{-limit:.4g}, {limit:.4g}] {unit}"
            + (
                " (half a turn either way of 0 holds every pose of a revolute joint)"
                if unit == "rad"
                else ""
            )
        )
    return values


def _angles(values: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    return _within(values, name, ANGLE_LIMIT, "rad", "angles")


def _rates(values: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    return _within(values, name, RATE_LIMIT, "rad/s", "joint rates")


def _push_only(task: Any, values: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    """``values`` if the task can ask for them: the force task's ``F_d`` is >= 0 N, the others'
    targets are angles (``qbar_a``, or a tracking amplitude) within :data:`ANGLE_LIMIT`."""
    return _push_only_values(values, name) if task.kind == "force" else _angles(values, name)
