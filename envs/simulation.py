"""The batched simulation behind every simulated env: state, goals and their equilibria, one
control step, and the step's ``info``.

One :class:`Simulation` holds ``B`` independent copies of one robot (``B = 1`` for a single env,
``num_envs`` for the native vector env), so both run the very same code and physics. What a step
returns is the step contract (:mod:`~softrigid.envs.step_contract`: output columns, reward,
status); which code runs it, compiled or NumPy, :mod:`~softrigid.envs.dispatch` decides; how an
episode starts, :mod:`~softrigid.envs.episode`; the task's reference and goal,
:mod:`~softrigid.envs.task`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import dispatch
from .coupling import CouplingSpec
from .dispatch import make_env_step
from .disturbance import Schedule, as_schedule, disturbance_torque
from .effects import kernel_senses, load_effects, sense, sensing_params
from .episode import ANGLE_LIMIT, EpisodeStarts, check_holding_force, check_reset_options
from .equilibrium import EquilibriumError, unactuated_equilibrium, wall_holding_pose
from .multibody import MultibodyModel
from .physics_step import check_physics_step
from .robot_params import RobotParams
from .step_contract import STATUS_OK, StepLayout, termination_reason
from .step_contract import reward_weights as contract_weights
from .task import Task
from .validation import number_problem, real_array

__all__ = ["Simulation"]


@dataclass(frozen=True)
class _HoldingStarts(EpisodeStarts):
    """The force task's starts: a reset's ``options['target']`` is refused, before the reset
    changes anything, when no pose presses the wall with it (as a construction ``target=`` is);
    it was accepted, with NaN equilibria in info and returns of -2e18."""

    model: Any = None

    @classmethod
    def of(cls, starts: EpisodeStarts, model: MultibodyModel) -> _HoldingStarts:
        return cls(**{f.name: getattr(starts, f.name) for f in fields(starts)}, model=model)

    def check_options(self, options: Mapping[str, Any], n: int) -> None:
        super().check_options(options, n)
        if "target" in options:
            target = np.asarray(options["target"], dtype=np.float64).reshape(-1)
            check_holding_force(self.model, target[0], f"options['target']={target.tolist()}")


class Simulation:
    """``B`` copies of one robot under one task.

    ``params`` and ``coupling`` build the plant (``clamp``/``clamp_joint`` hold one joint still,
    ``walls`` add rigid stops); ``disturbance`` is a schedule of external torques; the start and
    target options are those of :class:`~softrigid.envs.episode.EpisodeStarts`; ``parallel``
    spreads the copies over threads; ``effects`` (the testbed's: ``"testbed"``, a mapping of
    effect name to parameters, or None for the ideal plant; :mod:`~softrigid.envs.effects`) adds
    the twin's unmodeled effects: those in the model's step extend the state ``X`` (B,
    ``model.state_dim``, ``(q, q')`` first), the sensing ones change the observation. After
    :meth:`advance`, ``out`` (B, width) holds the step's outcome in the columns of ``layout``.
    """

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
        reward_weights: Mapping[str, float] | None = None,
        parallel: bool = False,
        compiled: bool | None = None,
        effects: Any = None,
        **start_options: Any,
    ) -> None:
        self.params = params
        self.coupling = coupling  # as given: a name, a CouplingModel or a factory
        self.task = task
        self.B = B = int(num_envs)
        n = len(params.parents())
        locked = None
        if clamp is not None:
            # the angle rule of starts and targets (+-pi holds every pose of a revolute joint):
            # a clamp of 1e9 rad held link 2 there, and the episode scored it
            problem = number_problem(clamp, -ANGLE_LIMIT, ANGLE_LIMIT)
            if problem is not None:
                raise ValueError(
                    f"clamp={clamp!r} is {problem}; expected None or the angle (rad) to hold "
                    f"link 2 at, in [{-ANGLE_LIMIT:.4g}, {ANGLE_LIMIT:.4g}]"
                )
            locked = tuple(i == clamp_joint for i in range(n))
        self.clamp = None if clamp is None else float(clamp)
        self.clamp_joint = clamp_joint
        self.effects = load_effects(effects)
        if self.effects is None:
            self.model: MultibodyModel = params.build(coupling, locked=locked, walls=walls)
        else:
            self.model = params.build(coupling, locked=locked, walls=walls, effects=self.effects)
        fx = self.effects
        self.motor = None if fx is None else fx.motor
        self.sensing = fx is not None and any(
            p is not None for p in (fx.encoder, fx.noise, fx.latency)
        )
        self.latency = 0 if fx is None or fx.latency is None else fx.latency.steps
        # The env step senses itself unless noise (the copies' generators) or a longer latency
        # needs Python: then it observes the true state and _sensed_state does the rest.
        self._step_senses = self.sensing and kernel_senses(fx)
        model = self.model
        self.n, self.m = model.n, model.m
        self.actuated = list(model.actuated)
        self.unactuated = list(model.unactuated)
        self.torque_limit = np.array(params.torque_limit)
        self.dt, self.substeps = params.dt, params.substeps
        check_physics_step(model, self.dt, self.substeps, type(params).__name__)
        self.schedule: Schedule = as_schedule(disturbance, n, self.torque_limit)
        self.episode_schedule: Schedule = self.schedule
        self.starts = EpisodeStarts.from_options(
            task, n, self.m, params.joint_rest, **start_options
        )
        if task.kind == "force":
            self.starts = _HoldingStarts.of(self.starts, model)
            if start_options.get("target_range") is not None:
                # the holding force grows with the actuated angle: the high end is the test
                high = self.starts.target_high
                check_holding_force(
                    model,
                    high[0],
                    f"target_range={start_options['target_range']!r}: its high end "
                    f"F_d={high[0]:g} N",
                    expected="a range the coupling can press with",
                )
        self.weights = contract_weights(reward_weights)
        self.valid_lo, self.valid_hi = model.valid_range
        self.check_range = bool(
            np.isfinite(self.valid_lo).any() or np.isfinite(self.valid_hi).any()
        )
        self.layout = StepLayout(
            n=n,
            m=self.m,
            goal_dim=task.goal_dim(self.m),
            n_walls=len(model.walls),
            n_couplings=len(model.couplings),
        )
        self.obs_dim = self.layout.obs_dim
        self.out = self.layout.buffer(B)
        self.X = np.zeros((B, model.state_dim))
        # The true (q, q') of the last ``latency`` steps, oldest first (the sensed observation is
        # the oldest), and the generators of the sensor noise (the copies' own, set at reset).
        self._history = np.zeros((self.latency, B, 2 * n))
        self._rngs: list[np.random.Generator] | None = None
        self.t = np.zeros(B)
        self.target = np.tile(self.starts.default_target, (B, 1))
        self.q_u_eq = np.zeros((B, len(self.unactuated)))
        self.q_a_eq = np.zeros((B, self.m))  # force task: the actuated angle that holds F_d
        self.act_shape = (B, self.m)
        self._single_shape = (self.m,) if B == 1 else None
        self._ext = np.zeros((B, n))
        self._step = make_env_step(
            model,
            self.layout,
            dt=self.dt,
            substeps=self.substeps,
            force_task=task.kind == "force",
            weights=self.weights,
            torque_limit=self.torque_limit,
            batch=B,
            parallel=parallel,
            compiled=compiled,
            motor=self.motor,
            sensing=sensing_params(fx, n) if self._step_senses else None,
        )
        lay = self.layout
        self._c_reward, self._c_status = lay.column("reward"), lay.column("status")
        self._c_energy = lay.column("energy")
        self._c_terms = (
            lay.column("reward_error"),
            lay.column("reward_velocity"),
            lay.column("reward_torque"),
        )
        self._eq_q = np.zeros((B, n))
        self._eq_idx = (
            np.array(self.actuated, dtype=np.int64),
            np.array(self.unactuated, dtype=np.int64),
        )
        self._eq_tol = 1e-12 * max(1.0, model.force_scale)  # as unactuated_equilibrium's
        # The default target's equilibrium is solved here, so an impossible one fails now.
        self.update_equilibrium(warm=False)

    # ------------------------------------------------------------------ start options, by name
    @property
    def default_target(self) -> NDArray[np.float64]:
        return self.starts.default_target

    @property
    def target_low(self) -> NDArray[np.float64]:
        return self.starts.target_low

    @property
    def target_high(self) -> NDArray[np.float64]:
        return self.starts.target_high

    # ------------------------------------------------------------------ goals and equilibria
    def qbar_a(self, rows: Any = slice(None)) -> NDArray[np.float64]:
        """``qbar_a(t)`` (R, m) of the copies ``rows`` now (regulation and tracking)."""
        return self.task.qbar_a(self.target[rows], self.t[rows])

    def observation(self) -> NDArray[np.float64]:
        """The observations (B, obs_dim) of the current state (as sensed, with sensing
        effects)."""
        goal = self.task.goal_and_reference(self.target, self.t)[0]
        if self.sensing:
            return np.concatenate([self._sensed_state(), goal], 1)
        return np.concatenate([self.X[:, : 2 * self.n], goal], 1)

    def _sensed_state(self) -> NDArray[np.float64]:
        """``(q, q')`` (B, 2n) as the sensors report them: the state ``latency`` steps ago (the
        current one without latency), with noise and quantization."""
        x = self._history[0] if self.latency else self.X
        return sense(x, self.n, self.effects, self._rngs)

    def update_equilibrium(
        self,
        rows: NDArray | None = None,
        *,
        warm: bool = True,
        qbar: NDArray[np.float64] | None = None,
    ) -> None:
        """Refresh ``q_u_eq`` (and, for the force task, ``q_a_eq``) of the current goals;
        ``warm`` starts Newton from the last equilibrium (a tracking step moves it a little);
        ``qbar``: ``qbar_a`` of the copies ``rows`` now, when the caller has it already."""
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
        if qbar is None:
            qbar = self.qbar_a(idx)
        if warm and rows is None and self._refine_equilibrium(qbar):
            return
        if warm:
            try:
                self.q_u_eq[idx] = unactuated_equilibrium(self.model, qbar, self.q_u_eq[idx])
                return
            except EquilibriumError:
                pass  # from the rest pose instead
        self.q_u_eq[idx] = unactuated_equilibrium(self.model, qbar)

    def _refine_equilibrium(self, qbar: NDArray[np.float64]) -> bool:
        """The tracking step's warm start, with no Python around the compiled Newton: True when
        every copy's ``q_u_eq`` settled from the last one (else the full solver runs)."""
        return dispatch.refine_equilibrium(
            self.model, self._eq_q, qbar, self.q_u_eq, *self._eq_idx, self._eq_tol, 100
        )

    # ------------------------------------------------------------------ reset
    def reset_rows(
        self, rows: NDArray, rngs: list[np.random.Generator], options: Mapping | None
    ) -> None:
        """Reset the copies ``rows`` with their generators ``rngs`` (one per row)."""
        options = check_reset_options(options)
        if "disturbance" in options:
            self.episode_schedule = as_schedule(options["disturbance"], self.n, self.torque_limit)
        q, qd, target = self.starts.draw(rngs, options)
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
        n = self.n
        self.X[rows, :n] = q
        self.X[rows, n : 2 * n] = qd
        self.model.relax_effects(self.X, rows)
        if self._rngs is None:
            self._rngs = [None] * self.B
        for r, rng in zip(np.arange(self.B)[rows], rngs):
            self._rngs[r] = rng
        self._history[:, rows] = self.X[rows, : 2 * n]
        self.t[rows] = 0.0
        self.target[rows] = target
        self.update_equilibrium(rows, warm=False)

    # ------------------------------------------------------------------ step
    def advance(self, action: Any) -> None:
        """Advance every copy by one control step with ``action`` (B, m) in N m; the outcome is
        in ``out`` (columns of ``layout``), read through :meth:`step` or :meth:`info`."""
        a = action
        if type(a) is not np.ndarray or a.dtype != np.float64 or a.shape != self.act_shape:
            if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == self._single_shape:
                a = a.reshape(self.act_shape)  # the single env's (m,) action
            else:
                a = self.check_action(action)
        ext = self._ext
        if self.episode_schedule is not None:
            ext = disturbance_torque(self.episode_schedule, self.t, self.n, self.torque_limit)
        t_next = self.t + self.dt
        if self.task.kind == "track":
            goal, ref = self.task.goal_and_reference(self.target, t_next)
        else:
            goal = ref = self.target
        py_sensing = self.sensing and not self._step_senses
        if py_sensing and self.latency:
            start = self.X[:, : 2 * self.n].copy()
        if not self._step(self.X, a, ext, goal, ref, self.out):
            raise ValueError(
                f"action {np.asarray(action).tolist()} is not finite; expected torques in N m "
                f"within +-{self.torque_limit.tolist()}"
            )
        if py_sensing:
            if self.latency:
                self._history = np.concatenate([self._history[1:], start[None]], 0)
            self.out[:, : 2 * self.n] = self._sensed_state()
        self.t = t_next
        if self.task.kind == "track":
            self.update_equilibrium(qbar=ref)

    def check_action(self, action: Any) -> NDArray[np.float64]:
        """``action`` as a float64 (B, m) array; a ValueError for any other shape or a complex
        or non-numeric action."""
        expected = f"{self.m} torque(s) in N m per env, shape {self.act_shape}"
        if self.B == 1:
            expected += f" or ({self.m},)"
        arr = real_array(
            action,
            lambda: (
                f"action {action!r:.60} is not an array of numbers (its rows differ in "
                f"length); expected {expected}"
            ),
            lambda dtype: f"action {action!r} has dtype {dtype}; expected real {expected}",
        )
        if arr.shape != self.act_shape and not (self.B == 1 and arr.shape == (self.m,)):
            raise ValueError(f"action has shape {arr.shape}; expected {expected}")
        return np.ascontiguousarray(arr, dtype=np.float64).reshape(self.act_shape)

    def step(self, action: Any) -> tuple[NDArray, NDArray, NDArray]:
        """:meth:`advance`, then ``(obs (B, d), reward (B,), terminated (B,))``."""
        self.advance(action)
        out = self.out
        return (
            out[:, : self.obs_dim].copy(),
            out[:, self._c_reward].copy(),
            out[:, self._c_status] != STATUS_OK,
        )

    def termination_reason(self, b: int) -> str:
        """Why copy ``b`` terminated on the last step ('' if it did not)."""
        row = self.out[b]
        return termination_reason(
            row[self._c_status], self.t[b], row[self.layout.delta], self.model.couplings
        )

    # ------------------------------------------------------------------ info
    def info(self, b: int | None = None) -> dict[str, Any]:
        """The last step's info: of every copy (arrays with a leading batch axis) when ``b`` is
        None, else of copy ``b`` (floats and small arrays, for the single env).

        Keys: ``t`` (s), ``energy`` (J), ``q_u_eq`` (rad), ``tau`` (N m), ``reward_error``,
        ``reward_velocity``, ``reward_torque``; the force task adds ``contact_force`` (N) and
        ``q_a_eq`` (rad); a terminated step adds ``termination_reason``. With effects in the
        model, ``energy`` includes what they store and ``dissipated_energy`` (J) is what they have
        dissipated since the reset; with the motor effect, ``motor_torque`` (N m) is the torque
        the servo delivered for the commanded ``tau``.
        """
        lay, out = self.layout, self.out
        c_energy = self._c_energy
        c_err, c_vel, c_tau = self._c_terms
        if b is not None:
            row = out[b]
            info: dict[str, Any] = {
                "t": float(self.t[b]),
                "energy": float(row[c_energy]),
                "q_u_eq": self.q_u_eq[b].copy(),
                "tau": row[lay.tau].copy(),
                "reward_error": float(row[c_err]),
                "reward_velocity": float(row[c_vel]),
                "reward_torque": float(row[c_tau]),
            }
            if self.task.kind == "force":
                info["contact_force"] = float(row[lay.force][0])
                info["q_a_eq"] = self.q_a_eq[b].copy()
            if self.effects is not None:
                self._effects_info(info, slice(b, b + 1), single=True)
            if row[self._c_status] != STATUS_OK:
                info["termination_reason"] = self.termination_reason(b)
            return info
        info = {
            "t": self.t.copy(),
            "energy": out[:, c_energy].copy(),
            "q_u_eq": self.q_u_eq.copy(),
            "tau": out[:, lay.tau].copy(),
            "reward_error": out[:, c_err].copy(),
            "reward_velocity": out[:, c_vel].copy(),
            "reward_torque": out[:, c_tau].copy(),
        }
        if self.task.kind == "force":
            info["contact_force"] = out[:, lay.force][:, 0].copy()
            info["q_a_eq"] = self.q_a_eq.copy()
        if self.effects is not None:
            self._effects_info(info, slice(None), single=False)
        ended = out[:, self._c_status] != STATUS_OK
        if ended.any():
            reasons = np.full(self.B, "", dtype=object)
            for r in np.flatnonzero(ended):  # only these: a reason costs microseconds a copy
                reasons[r] = self.termination_reason(r)
            info["termination_reason"] = reasons
        return info

    def _effects_info(self, info: dict[str, Any], rows: slice, single: bool) -> None:
        if self.model.effects is not None:
            d = self.model.dissipated_energy(self.X[rows])
            info["dissipated_energy"] = float(d[0]) if single else d
        if self.motor is not None:
            t = self._step.delivered[rows]
            info["motor_torque"] = t[0].copy() if single else t.copy()

    def reset_info(self, rows: NDArray) -> dict[str, Any]:
        """The info of copies ``rows`` right after a reset (arrays with a leading axis)."""
        energy, _, force = self.model.diagnostics(self.X[rows])
        info = {"t": self.t[rows].copy(), "energy": energy, "q_u_eq": self.q_u_eq[rows].copy()}
        if self.task.kind == "force":
            info["contact_force"] = force[:, 0]
            info["q_a_eq"] = self.q_a_eq[rows].copy()
        return info
