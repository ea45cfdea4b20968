"""External disturbance torques on the joints, as a schedule over episode time.

A schedule is either a sequence of :class:`Pulse` (rectangular torque pulses; the paper disturbs the
unactuated joint of its testbed this way) or a callable ``f(t) -> (n,)`` torque in N m for time
``t`` in s since reset. The torque is sampled at the start of each control step and held over it.
Given at construction it applies to every episode; given as ``reset(options={"disturbance": ...})``
it replaces that schedule from then on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Pulse", "Schedule", "as_schedule", "disturbance_torque"]


@dataclass(frozen=True)
class Pulse:
    """A torque of ``torque`` N m on joint ``joint`` (0-based) for ``start <= t < start + duration``."""

    joint: int
    start: float
    duration: float
    torque: float


Schedule = tuple[Pulse, ...] | Callable[[float], Any] | None


def as_schedule(value: Any, n: int) -> Schedule:
    """Validate a disturbance given as None, a Pulse, dicts or Pulses, or a callable ``f(t)``."""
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
        pulses.append(item)
    return tuple(pulses)


def disturbance_torque(schedule: Schedule, t: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Torques (B, n) in N m of ``schedule`` at times ``t`` (B,) in s."""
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
            out[b] = value
        return out
    for p in schedule:
        active = (t >= p.start) & (t < p.start + p.duration)
        out[active, p.joint] += p.torque
    return out
