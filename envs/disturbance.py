"""External disturbance torques on the joints, as a schedule over episode time.

A schedule is either a sequence of :class:`Pulse` (rectangular torque pulses; the paper disturbs the
unactuated joint of its testbed this way) or a callable ``f(t) -> (n,)`` torque in N m for time
``t`` in s since reset. The torque is sampled at the start of each control step and held over it.
Given at construction it applies to every episode; given as ``reset(options={"disturbance": ...})``
it replaces that schedule from then on.

A pulse's torque, and every torque a callable returns, is bounded by :data:`TORQUE_FACTOR` times
the robot's largest actuator torque limit: a push far beyond what the actuators can answer is
not a disturbance a controller could reject, and at about 100 times it the fixed-step
integration diverges on the first step (docs/models.md, "Units and signs").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MAX_PULSE_TIME",
    "Pulse",
    "Schedule",
    "TORQUE_FACTOR",
    "as_schedule",
    "disturbance_torque",
]

#: A disturbance torque may be at most this many times the largest actuator torque limit (N m):
#: 100 N m on Finger-v0 (10 N m actuators), 50 on Flipper-v0, 20 on Testbed-v0. Torques of 200
#: to 300 times it diverged (Flipper-v0 on the first step at 3000 N m; Finger-v0 at 0.36 s).
TORQUE_FACTOR = 10.0

#: A pulse's start and duration are at most this many seconds: the longest episode any softrigid
#: run takes (1,000,000 steps, evaluate's bound, at the longest control step the envs accept,
#: 1 s). A start of 1e300 s was accepted: a pulse that never comes within any episode.
MAX_PULSE_TIME = 1e6


@dataclass(frozen=True)
class Pulse:
    """A torque of ``torque`` N m on joint ``joint`` (0-based) for ``start <= t < start + duration``."""

    joint: int
    start: float
    duration: float
    torque: float


Schedule = tuple[Pulse, ...] | Callable[[float], Any] | None


def _torque_bound(torque_limit: Any) -> float | None:
    """The largest disturbance torque (N m) for actuators limited to ``torque_limit`` (N m, a
    number or one per actuator), or None without a limit."""
    if torque_limit is None:
        return None
    return TORQUE_FACTOR * float(np.max(np.abs(np.asarray(torque_limit, dtype=np.float64))))


def _too_large(what: str, torque: float, bound: float) -> ValueError:
    return ValueError(
        f"{what} torque={torque!r} N m is more than {TORQUE_FACTOR:g} times the actuators' torque "
        f"limit ({bound / TORQUE_FACTOR:g} N m): expected |torque| <= {bound:g} N m (a push "
        "no actuator could answer; far larger ones make the integration diverge)"
    )


def as_schedule(value: Any, n: int, torque_limit: Any = None) -> Schedule:
    """Validate a disturbance given as None, a Pulse, dicts or Pulses, or a callable ``f(t)``,
    for ``n`` joints. With ``torque_limit`` (N m: a number or the (m,) actuator limits) each
    pulse's ``|torque|`` must be at most :data:`TORQUE_FACTOR` times the largest limit (a
    callable's torques are checked by :func:`disturbance_torque` as they come)."""
    if value is None or callable(value):
        return value
    items = [value] if isinstance(value, (Pulse, dict)) else value
    if not isinstance(items, Sequence) or isinstance(items, str):
        raise TypeError(
            f"disturbance={value!r}: expected None, a callable f(t) -> ({n},) torque, or a list of "
            "Pulse(joint, start, duration, torque) (or dicts with those keys)"
        )
    pulses = []
    for item in items:
        if isinstance(item, dict):
            try:
                item = Pulse(**item)
            except TypeError as err:
                raise ValueError(
                    f"disturbance pulse {item!r}: expected the keys joint, start, duration, torque"
                ) from err
        if not isinstance(item, Pulse):
            raise TypeError(f"disturbance item {item!r} is not a Pulse or a dict")
        # bool is an int subclass, but joint=True indexed the torques as a mask over joints.
        if isinstance(item.joint, (bool, np.bool_)):
            raise ValueError(
                f"disturbance pulse joint={item.joint!r} is not an integer joint index; "
                f"expected 0 <= joint < {n}"
            )
        if not (isinstance(item.joint, (int, np.integer)) and 0 <= item.joint < n):
            raise ValueError(f"disturbance pulse joint={item.joint!r}: expected 0 <= joint < {n}")
        for name in ("start", "duration", "torque"):
            v = getattr(item, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"disturbance pulse {name}={v!r}: expected a finite number")
        if item.duration < 0:
            raise ValueError(f"disturbance pulse duration={item.duration!r}: expected >= 0 s")
        for name in ("start", "duration"):
            v = getattr(item, name)
            if abs(v) > MAX_PULSE_TIME:
                raise ValueError(
                    f"disturbance pulse {name}={v!r} s is out of range: expected |{name}| <= "
                    f"{MAX_PULSE_TIME:g} s (the longest episode a softrigid run takes: "
                    "1,000,000 steps at the longest control step, 1 s); a later pulse never comes"
                )
        bound = _torque_bound(torque_limit)
        if bound is not None and abs(item.torque) > bound:
            raise _too_large("disturbance pulse", item.torque, bound)
        pulses.append(item)
    return tuple(pulses)


def disturbance_torque(
    schedule: Schedule, t: NDArray[np.float64], n: int, torque_limit: Any = None
) -> NDArray[np.float64]:
    """Torques (B, n) in N m of ``schedule`` at times ``t`` (B,) in s; a callable's torques
    bounded as :func:`as_schedule` bounds a pulse's (``torque_limit`` N m, None: unbounded)."""
    out = np.zeros((t.shape[0], n))
    if schedule is None:
        return out
    if callable(schedule):
        for b, tb in enumerate(t):
            value = np.asarray(schedule(float(tb)), dtype=np.float64)
            if value.shape != (n,) or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"disturbance callable returned {value!r} at t={tb}; expected {n} finite "
                    "torques in N m"
                )
            bound = _torque_bound(torque_limit)
            if bound is not None and np.max(np.abs(value)) > bound:
                big = float(value[np.argmax(np.abs(value))])
                raise _too_large(f"disturbance callable at t={tb}: its", big, bound)
            out[b] = value
        return out
    for p in schedule:
        active = (t >= p.start) & (t < p.start + p.duration)
        out[active, p.joint] += p.torque
    return out
