"""The batched simulation behind every env: state, tasks, reward, termination, autoreset.

One :class:`Simulation` holds ``B`` independent copies of one robot (``B = 1`` for a single env,
``num_envs`` for the native vector env), so both run the very same code and physics. Each copy has
its own random generator, so copy ``i`` of a vector env reset with seed ``s`` follows exactly the
single env reset with seed ``s + i``.

Observation of one copy (float64): ``[q (n), q' (n), goal (g)]``; the goal depends on the task:
``regulate``: ``qbar_a`` (m); ``track``: ``[qbar_a(t) (m), sin(2 pi f t), cos(2 pi f t)]``;
``force``: ``[F_d]`` (N).

Reward (per control step): ``-(w_error |e|^2 + w_velocity |q'|^2 + w_torque |tau / tau_max|^2)`` with
``e = q_a - qbar_a(t)`` in rad (``F - F_d`` in N for the force task); each term is in ``info``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _kernels
from .coupling import CouplingSpec
from .disturbance import Schedule, as_schedule, disturbance_torque
from .equilibrium import EquilibriumError, unactuated_equilibrium, wall_holding_pose
from .multibody import MultibodyModel
from .robots import RobotParams

__all__ = ["Simulation", "Task", "REWARD_WEIGHTS"]

REWARD_WEIGHTS = {"error": 1.0, "velocity": 0.01, "torque": 0.001}
_RESET_OPTIONS = ("q", "qd", "target", "random_start", "random_target", "disturbance")


@dataclass(frozen=True)
class Task:
    """What the robot is asked to do.

    ``kind``: ``"regulate"`` (hold ``qbar_a``), ``"track"`` (follow ``qbar_a(t) = target *
    sin(2 pi frequency t)`` or ``reference(t)``) or ``"force"`` (push the wall with ``F_d``).
    ``default_target`` and ``target_low/high`` (the range of random targets) are in rad, or N.
    """

    kind: str
    default_target: tuple[float, ...]
    target_low: tuple[float, ...]
    target_high: tuple[float, ...]
    frequency: float = 0.5
    reference: Callable[[float], Any] | None = None

    def goal_dim(self, m: int) -> int:
        return {"regulate": m, "track": m + 2, "force": 1}[self.kind]

    def target_dim(self, m: int) -> int:
        return 1 if self.kind == "force" else m


def _validated_target(value: Any, dim: int, what: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1) if value is not None else None
    if arr is None or arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}={value!r}: expected {dim} finite number(s)")
    return arr


class Simulation:
    """``B`` copies of one robot under one task; see the module docstring for the layout."""

    def __init__(
        self,
        params: RobotParams,
        coupling: CouplingSpec,
        task: Task,
        num_envs: int = 1,
        *,
        clamp: float | None = None,
        clamp_joint: int | None = None,
        walls: tuple = (),
        disturbance: Any = None,
        random_start: bool = False,
        random_target: bool = False,
        start_noise: tuple[float, float] = (0.1, 0.1),
        start: Any = None,
        target: Any = None,
        target_range: Any = None,
        reward_weights: Mapping[str, float] | None = None,
        parallel: bool = False,
    ) -> None:
        self.params = params
        self.coupling = coupling  # as given: a name, a CouplingModel or a factory
        self.task = task
        self.B = int(num_envs)
        locked = None
        n = len(params.parents())
        if clamp is not None:
            if (
                isinstance(clamp, bool)
                or not isinstance(clamp, (int, float))
                or not math.isfinite(clamp)
            ):
                raise ValueError(
                    f"clamp={clamp!r}: expected None or the angle (rad) to hold link 2 at"
                )
            locked = tuple(i == clamp_joint for i in range(n))
        self.clamp = None if clamp is None else float(clamp)
        self.clamp_joint = clamp_joint
        self.model: MultibodyModel = params.build(coupling, locked=locked, walls=walls)
        model = self.model
        self.n, self.m = model.n, model.m
        self.actuated = list(model.actuated)
        self.unactuated = list(model.unactuated)
        self.torque_limit = np.array(params.torque_limit)
        self.dt, self.substeps = params.dt, params.substeps
        self.schedule: Schedule = as_schedule(disturbance, n)
        self.episode_schedule: Schedule = self.schedule
        self.random_start = bool(random_start)
        self.random_target = bool(random_target)
        noise = np.asarray(start_noise, dtype=np.float64)
        if noise.shape != (2,) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(
                f"start_noise={start_noise!r}: expected (angle in rad, rate in rad/s), both >= 0"
            )
        self.start_noise = noise
        q0 = np.array(params.joint_rest if start is None else start, dtype=np.float64)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"start={start!r}: expected {n} finite joint angles in rad")
        self.q_start = q0
        tdim = task.target_dim(self.m)
        self.default_target = _validated_target(
            task.default_target if target is None else target, tdim, "target"
        )
        if target_range is None:
            lo, hi = np.array(task.target_low), np.array(task.target_high)
        else:
            try:
                lo, hi = (np.asarray(v, dtype=np.float64).reshape(-1) for v in target_range)
            except (TypeError, ValueError) as err:
                raise ValueError(
                    f"target_range={target_range!r}: expected (low, high) with {tdim} value(s) each"
                ) from err
            lo, hi = np.broadcast_to(lo, (tdim,)), np.broadcast_to(hi, (tdim,))
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
                raise ValueError(f"target_range={target_range!r}: expected finite low <= high")
        self.target_low, self.target_high = lo, hi
        weights = dict(REWARD_WEIGHTS)
        for key, value in (reward_weights or {}).items():
            if key not in REWARD_WEIGHTS:
                raise ValueError(
                    f"reward_weights has unknown term {key!r}; accepted: {', '.join(REWARD_WEIGHTS)}"
                )
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"reward_weights[{key!r}]={value!r}: expected a number >= 0")
            weights[key] = float(value)
        self.weights = weights
        self.valid_lo = np.array([e.model.valid_range[0] for e in model.couplings])
        self.valid_hi = np.array([e.model.valid_range[1] for e in model.couplings])
        self.check_range = bool(
            np.isfinite(self.valid_lo).any() or np.isfinite(self.valid_hi).any()
        )
        B = self.B
        self.X = np.zeros((B, 2 * n))
        self.t = np.zeros(B)
        self.target = np.tile(self.default_target, (B, 1))
        self.q_u_eq = np.zeros((B, len(self.unactuated)))
        self.q_a_eq = np.zeros((B, self.m))  # force task: the actuated angle that holds F_d
        import numba

        self.nchunks = max(1, min(B, 4 * numba.get_num_threads()))
        self.act_shape = (B, self.m)
        self.parallel = bool(parallel and B > 1)
        if model.compiled:
            self.packed = model.kernel_params
            self.kernel = _kernels.env_step_parallel if self.parallel else _kernels.env_step_serial
        else:
            self.packed, self.kernel = None, None
        self._layout()
        # The default target's equilibrium is solved here, so an impossible one fails now.
        self.update_equilibrium(warm=False)

    # ------------------------------------------------------------------ task pieces
    def reference(self, target: NDArray, t: NDArray) -> NDArray:
        """``qbar_a(t)`` (B, m) for the regulation and tracking tasks."""
        if self.task.kind == "track":
            if self.task.reference is not None:
                return np.array(
                    [np.asarray(self.task.reference(float(tb)), float).reshape(self.m) for tb in t]
                )
            return target * np.sin(2 * math.pi * self.task.frequency * t)[:, None]
        return target

    def observation(self) -> NDArray:
        return np.concatenate([self.X, self._goal_and_ref(self.t)[0]], axis=1)

    def _equilibrium(self, qbar_a: NDArray, guess: NDArray | None = None) -> NDArray:
        """``q_u,eq(qbar_a)`` (B, n - m), warm-started from ``guess`` when given."""
        if guess is not None:
            try:
                return unactuated_equilibrium(self.model, qbar_a, guess)
            except EquilibriumError:
                pass
        return unactuated_equilibrium(self.model, qbar_a)

    def update_equilibrium(self, rows: NDArray | None = None, *, warm: bool = True) -> None:
        """Refresh ``q_u_eq`` (and, for the force task, ``q_a_eq``) of the current goals."""
        idx = slice(None) if rows is None else rows
        if self.task.kind == "force":
            try:
                self.q_a_eq[idx], self.q_u_eq[idx] = wall_holding_pose(
                    self.model, self.target[idx, 0]
                )
            except EquilibriumError:
                if not warm and rows is None:
                    raise  # the default target, at construction: an invalid parameter
                # A random or optional target beyond what the coupling can press with (the
                # rejection model's torque is bounded): no holding pose, said by NaN in info.
                for r in np.arange(self.B)[idx]:
                    try:
                        self.q_a_eq[r], self.q_u_eq[r] = (
                            v[0] for v in wall_holding_pose(self.model, self.target[r : r + 1, 0])
                        )
                    except EquilibriumError:
                        self.q_a_eq[r] = self.q_u_eq[r] = np.nan
            return
        qbar = self.reference(self.target[idx], self.t[idx])
        self.q_u_eq[idx] = self._equilibrium(qbar, self.q_u_eq[idx] if warm else None)

    # ------------------------------------------------------------------ reset
    def reset_rows(
        self, rows: NDArray, rngs: list[np.random.Generator], options: Mapping | None
    ) -> None:
        """Reset the copies ``rows`` with their generators ``rngs`` (one per row)."""
        options = dict(options or {})
        unknown = sorted(set(options) - set(_RESET_OPTIONS))
        if unknown:
            raise ValueError(
                f"reset options {', '.join(map(repr, unknown))} are not understood; accepted: "
                f"{', '.join(_RESET_OPTIONS)}"
            )
        n = self.n
        if "disturbance" in options:
            self.episode_schedule = as_schedule(options["disturbance"], n)
        random_start = bool(options.get("random_start", self.random_start))
        random_target = bool(options.get("random_target", self.random_target))
        q = np.tile(self.q_start, (len(rows), 1))
        qd = np.zeros((len(rows), n))
        target = np.tile(self.default_target, (len(rows), 1))
        for k, rng in enumerate(rngs):
            if random_start:
                q[k] += rng.uniform(-self.start_noise[0], self.start_noise[0], n)
                qd[k] += rng.uniform(-self.start_noise[1], self.start_noise[1], n)
            if random_target:
                target[k] = rng.uniform(self.target_low, self.target_high)
        if "q" in options:
            q[:] = _validated_target(options["q"], n, "options['q']")
        if "qd" in options:
            qd[:] = _validated_target(options["qd"], n, "options['qd']")
        if "target" in options:
            target[:] = _validated_target(
                options["target"], self.task.target_dim(self.m), "options['target']"
            )
        if self.clamp is not None:
            q[:, self.clamp_joint] = self.clamp
            qd[:, self.clamp_joint] = 0.0
        if self.check_range:
            delta = self.model.coupling_deltas(q)
            if np.any(delta <= self.valid_lo) or np.any(delta >= self.valid_hi):
                raise ValueError(
                    f"start q={q[0].tolist()} puts a coupling outside its model's valid range "
                    f"({self.valid_lo.tolist()}, {self.valid_hi.tolist()}) rad"
                )
        self.X[rows, :n] = q
        self.X[rows, n:] = qd
        self.t[rows] = 0.0
        self.target[rows] = target
        self.update_equilibrium(rows, warm=False)

    # ------------------------------------------------------------------ step
    # ------------------------------------------------------------------ step
    def _layout(self) -> None:
        """Column layout of the per-step output buffer (see ``_kernels``) and the packed task."""
        n, m = self.n, self.m
        E, W = len(self.model.couplings), len(self.model.walls)
        self.obs_dim = 2 * n + self.task.goal_dim(m)
        d = self.obs_dim
        self.col = {
            "tau": slice(d, d + m),
            "energy": d + m,
            "reward": d + m + 1,
            "reward_error": d + m + 2,
            "reward_velocity": d + m + 3,
            "reward_torque": d + m + 4,
            "status": d + m + 5,
            "force": slice(d + m + 6, d + m + 6 + W),
            "delta": slice(d + m + 6 + W, d + m + 6 + W + E),
        }
        self.out = np.zeros((self.B, d + m + 6 + W + E))
        w = self.weights
        self.sp = np.concatenate(
            [
                [self.dt / self.substeps, self.substeps, float(self.task.kind == "force")],
                [w["error"], w["velocity"], w["torque"], m, E],
                self.torque_limit,
                np.array(self.actuated, dtype=np.float64),
                self.valid_lo,
                self.valid_hi,
            ]
        )
        self.ext = np.zeros((self.B, n))

    def _goal_and_ref(self, t: NDArray) -> tuple[NDArray, NDArray]:
        """The observation's goal (B, g) and the reward's reference (B, m or 1) at times ``t``."""
        if self.task.kind == "track":
            ref = self.reference(self.target, t)
            phase = 2 * math.pi * self.task.frequency * t
            return np.concatenate([ref, np.sin(phase)[:, None], np.cos(phase)[:, None]], 1), ref
        return self.target, self.target

    def advance(self, action: Any) -> None:
        """Advance every copy by one control step with ``action`` (B, m) in N m; the outcome is
        in ``out`` (see ``_layout``), read through :meth:`step`, :meth:`info` or
        :meth:`info_row`."""
        a = action
        if type(a) is not np.ndarray or a.dtype != np.float64 or a.shape != self.act_shape:
            a = np.asarray(action, dtype=np.float64)
            if a.size != self.B * self.m:
                raise ValueError(
                    f"action has shape {np.shape(action)}; expected {self.m} torque(s) in N m "
                    "per env"
                )
            a = a.reshape(self.act_shape)
        if self.episode_schedule is not None:
            ext = disturbance_torque(self.episode_schedule, self.t, self.n)
        else:
            ext = self.ext
        t_next = self.t + self.dt
        if self.task.kind == "track":
            goal, ref = self._goal_and_ref(t_next)
        else:
            goal = ref = self.target
        if self.kernel is None:
            ok = self._step_numpy(a, ext, goal, ref)
        elif self.parallel:
            ok = self.kernel(
                self.X, a, ext, goal, ref, self.out, *self.packed, self.sp, self.nchunks
            )
        else:
            ok = self.kernel(self.X, a, ext, goal, ref, self.out, *self.packed, self.sp)
        if not ok:
            raise ValueError(
                f"action {np.asarray(action).tolist()} is not finite; expected torques in N m "
                f"within +-{self.torque_limit.tolist()}"
            )
        self.t = t_next
        if self.task.kind == "track":
            self.update_equilibrium()

    def step(self, action: Any) -> tuple[NDArray, NDArray, NDArray]:
        """:meth:`advance`, then ``(obs (B, d), reward (B,), terminated (B,))``."""
        self.advance(action)
        out = self.out
        return (
            out[:, : self.obs_dim].copy(),
            out[:, self.col["reward"]].copy(),
            out[:, self.col["status"]] != 0,
        )

    def _step_numpy(self, a: NDArray, ext: NDArray, goal: NDArray, ref: NDArray) -> bool:
        """The NumPy twin of ``_kernels.env_step_serial`` for models without a compiled form."""
        if not np.isfinite(a).all():
            return False
        n, col, out, X = self.n, self.col, self.out, self.X
        tau = np.clip(a, -self.torque_limit, self.torque_limit)
        u = ext.copy()
        u[:, self.actuated] += tau
        prev = X.copy()
        self.model.step(X, u, self.dt, self.substeps)
        energy, delta, force = self.model.diagnostics(X)
        bad = ~(np.isfinite(X).all(axis=1) & np.isfinite(energy))
        status = np.zeros(self.B)
        if bad.any():
            X[bad] = prev[bad]
            energy, delta, force = self.model.diagnostics(X)
            status[bad] = 1.0
        outside = ~((delta > self.valid_lo) & (delta < self.valid_hi))
        first = np.argmax(outside, axis=1) if delta.shape[1] else np.zeros(self.B, int)
        status = np.where((status == 0) & outside.any(axis=1), 2.0 + first, status)
        err = force[:, :1] - ref if self.task.kind == "force" else X[:, self.actuated] - ref
        w = self.weights
        out[:, : 2 * n] = X
        out[:, 2 * n : self.obs_dim] = goal
        out[:, col["tau"]] = tau
        out[:, col["energy"]] = energy
        out[:, col["reward_error"]] = -w["error"] * np.sum(err * err, axis=1)
        out[:, col["reward_velocity"]] = -w["velocity"] * np.sum(X[:, n:] ** 2, axis=1)
        out[:, col["reward_torque"]] = -w["torque"] * np.sum((tau / self.torque_limit) ** 2, axis=1)
        out[:, col["reward"]] = (
            out[:, col["reward_error"]]
            + out[:, col["reward_velocity"]]
            + out[:, col["reward_torque"]]
        )
        out[:, col["status"]] = status
        out[:, col["force"]] = force
        out[:, col["delta"]] = delta
        return True

    def termination_reason(self, b: int) -> str:
        """Why copy ``b`` terminated on the last step ('' if it did not)."""
        status = int(self.out[b, self.col["status"]])
        if status == 0:
            return ""
        if status == 1:
            return (
                f"non-finite state at t={self.t[b]:.3f} s (the integration diverged; reduce dt "
                "or raise substeps); the observation is the last finite state"
            )
        e = status - 2
        el = self.model.couplings[e]
        delta = self.out[b, self.col["delta"]][e]
        return (
            f"coupling {el.label} left the valid range of the {el.model.name} model: "
            f"delta={delta:.4f} rad outside ({self.valid_lo[e]:.4f}, {self.valid_hi[e]:.4f})"
        )

    def info(self) -> dict[str, Any]:
        """The last step's info, arrays with a leading batch axis (copies)."""
        out, col = self.out, self.col
        info = {
            "t": self.t.copy(),
            "energy": out[:, col["energy"]].copy(),
            "q_u_eq": self.q_u_eq.copy(),
            "tau": out[:, col["tau"]].copy(),
            "reward_error": out[:, col["reward_error"]].copy(),
            "reward_velocity": out[:, col["reward_velocity"]].copy(),
            "reward_torque": out[:, col["reward_torque"]].copy(),
        }
        if self.task.kind == "force":
            info["contact_force"] = out[:, col["force"]][:, 0].copy()
            info["q_a_eq"] = self.q_a_eq.copy()
        status = out[:, col["status"]]
        if status.any():
            info["termination_reason"] = np.array(
                [self.termination_reason(b) for b in range(self.B)], dtype=object
            )
        return info

    def info_row(self, b: int) -> dict[str, Any]:
        """The last step's info of copy ``b`` as plain floats and small arrays (single env)."""
        row, col = self.out[b], self.col
        info = {
            "t": float(self.t[b]),
            "energy": float(row[col["energy"]]),
            "q_u_eq": self.q_u_eq[b].copy(),
            "tau": row[col["tau"]].copy(),
            "reward_error": float(row[col["reward_error"]]),
            "reward_velocity": float(row[col["reward_velocity"]]),
            "reward_torque": float(row[col["reward_torque"]]),
        }
        if self.task.kind == "force":
            info["contact_force"] = float(row[col["force"]][0])
            info["q_a_eq"] = self.q_a_eq[b].copy()
        if row[col["status"]] != 0:
            info["termination_reason"] = self.termination_reason(b)
        return info

    def reset_info(self, rows: NDArray) -> dict[str, Any]:
        energy, _, force = self.model.diagnostics(self.X[rows])
        info = {"t": self.t[rows].copy(), "energy": energy, "q_u_eq": self.q_u_eq[rows].copy()}
        if self.task.kind == "force":
            info["contact_force"] = force[:, 0]
            info["q_a_eq"] = self.q_a_eq[rows].copy()
        return info
