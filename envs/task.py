"""What a robot is asked to do: the task, its reference ``qbar_a(t)`` and the observation's goal.

Three kinds: ``regulate`` (hold ``qbar_a``), ``track`` (follow ``qbar_a(t) = target * sin(2 pi f t)``
or a user's ``reference(t)``) and ``force`` (press the wall with ``F_d``). The goal part of the
observation is ``qbar_a`` (m) for ``regulate``, ``[qbar_a(t) (m), sin(2 pi f t), cos(2 pi f t)]`` for
``track`` and ``[F_d]`` (N) for ``force``. The simulated envs and the hardware env share these.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Task", "TASK_KINDS"]

TASK_KINDS = ("regulate", "track", "force")


@dataclass(frozen=True)
class Task:
    """One task. ``default_target`` and ``target_low/high`` (the range random targets are drawn
    from) are in rad, or N for ``force``; ``frequency`` (Hz) and ``reference`` are for ``track``."""

    kind: str
    default_target: tuple[float, ...]
    target_low: tuple[float, ...]
    target_high: tuple[float, ...]
    frequency: float = 0.5
    reference: Callable[[float], Any] | None = None

    def __post_init__(self) -> None:
        if self.kind not in TASK_KINDS:
            raise ValueError(f"task kind {self.kind!r}: expected one of {', '.join(TASK_KINDS)}")

    def goal_dim(self, m: int) -> int:
        """Entries of the observation's goal for ``m`` actuators."""
        return {"regulate": m, "track": m + 2, "force": 1}[self.kind]

    def target_dim(self, m: int) -> int:
        """Entries of a target: ``qbar_a`` (m) or ``F_d`` (1)."""
        return 1 if self.kind == "force" else m

    def qbar_a(self, target: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """``qbar_a(t)`` (B, m) in rad of targets (B, m) at times ``t`` (B,) in s."""
        if self.kind != "track":
            return target
        return self._reference(target, t, np.sin(self._phase(t)))

    def _phase(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        return (2 * math.pi * self.frequency) * t

    def _reference(
        self, target: NDArray[np.float64], t: NDArray[np.float64], sin: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``qbar_a(t)`` of ``track`` given ``sin = sin(2 pi f t)``: ``target * sin``, or the
        user's ``reference(t)``."""
        if self.reference is None:
            return target * sin[:, None]
        m = target.shape[1]
        return np.array([self._reference_at(float(tb), m) for tb in t]).reshape(len(t), m)

    def _reference_at(self, t: float, m: int) -> NDArray[np.float64]:
        """The user's ``reference(t)`` as ``m`` finite angles within half a turn (rad), or a
        ValueError naming ``reference`` and ``t``."""
        value = self.reference(t)
        try:
            arr = np.asarray(value)
            ok = arr.dtype.kind in "iuf" and arr.size == m and not isinstance(value, bool)
            arr = arr.astype(np.float64).reshape(m) if ok else None
        except (TypeError, ValueError):
            arr = None
        if arr is None or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > math.pi):
            raise ValueError(
                f"reference(t={t:g}) returned {value!r}: expected {m} finite angle(s) in "
                f"[{-math.pi:.4g}, {math.pi:.4g}] rad (qbar_a at time t)"
            )
        return arr

    def goal_and_reference(
        self, target: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The observation's goal (B, g) and the reward's reference (B, m or 1) at times ``t``."""
        if self.kind != "track":
            return target, target
        phase = self._phase(t)
        sin = np.sin(phase)
        ref = self._reference(target, t, sin)
        m = ref.shape[1]
        goal = np.empty((len(t), m + 2))
        goal[:, :m] = ref
        goal[:, m] = sin
        goal[:, m + 1] = np.cos(phase)
        return goal, ref
