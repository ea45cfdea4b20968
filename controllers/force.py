"""Sensorless force control: the coupling as a force sensor (paper section "Coupled Force Control").

    tau = K_P e_f + K_I int e_f dt - K_D q_a' + tau_ff(F_d, q_u) + G_a(q),   e_f = F_d - F_k(q)

Sign convention (this project's; the paper writes ``e_f = F_k - F_d`` with the gains' signs left
implicit): ``e_f > 0`` means "press harder", and a positive torque on the actuated link presses
harder, so all three gains are >= 0.

- ``F_k(q)`` (N) is the contact force estimated from the controller's model alone: at rest, the
  unactuated link's elastic and gravity torques are balanced by the contact at ``contact_radius``,
  ``F_k = -(G_u + dU_K/dq_u)(q) / r_c``. It is exact at rest when the model is right; no force
  sensor is read.
- ``tau_ff`` (the paper's ``F_k(qbar)`` term) is the elastic torque on the actuated link at the pose
  that would hold ``F_d``: the actuated angle ``q_a*`` solving ``(G_u + dU_K/dq_u)(q_a*, q_u) =
  -r_c F_d`` at the measured ``q_u``, and ``tau_ff = dU_K/dq_a(q_a*, q_u)``.
- Anti-windup: the integral stops growing while the torque saturates in the direction it would
  push, and ``K_I int e_f`` is clamped to ``+-integral_limit`` N m.

For robots with one actuated and one unactuated joint, the latter touching the contact (the testbed).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from softrigid.envs.equilibrium import holding_angle, static_contact_force
from softrigid.envs.multibody import MultibodyModel
from softrigid.envs.validation import check_number

from .gains import ForceGains, gain_view
from .model import controller_model
from .policy import ObservationLayout, Policy

__all__ = ["SensorlessForcePID"]


class SensorlessForcePID(Policy):
    """PID on the coupling-estimated contact force (module docstring).

    Args:
        model: the controller's robot model (its coupling law is the "sensor").
        layout: the env's observation layout; its goal is ``F_d`` in N.
        contact_radius: m, where on the unactuated link the contact is.
        K_P: N m/N. K_I: N m/(N s). K_D: N m s/rad. integral_limit: N m.
    """

    def __init__(
        self,
        model: MultibodyModel,
        layout: ObservationLayout,
        contact_radius: float,
        K_P: float = 0.02,
        K_I: float = 0.2,
        K_D: float = 0.01,
        integral_limit: float = 1.0,
        clip: bool = True,
    ) -> None:
        if layout.task != "force":
            raise ValueError(
                f"SensorlessForcePID needs a force task; this env's task is {layout.task!r}"
            )
        if layout.m != 1 or len(layout.unactuated) != 1:
            raise ValueError(
                "SensorlessForcePID is for one actuated and one unactuated joint (the testbed)"
            )
        self.model = model
        self.layout = layout
        #: m, the contact's radius on the unactuated link
        self.r_c = check_number("contact_radius", contact_radius, low=0, low_open=True)
        self.gains = ForceGains(K_P, K_I, K_D, integral_limit)
        self.clip = clip
        self.obs_dim = layout.dim
        self._a, self._u = layout.actuated[0], layout.unactuated[0]
        self._limit = float(layout.torque_limit[0])
        self._integral: NDArray | None = None
        #: The last force estimate F_k(q) (B,) in N, for evaluation.
        self.last_force_estimate: NDArray | None = None

    @classmethod
    def for_env(
        cls,
        env: Any,
        K_P: float = 0.02,
        K_I: float = 0.2,
        K_D: float = 0.01,
        *,
        integral_limit: float = 1.0,
        model: Any = None,
        coupling: Any = None,
        contact_radius: float | None = None,
        clip: bool = True,
    ) -> SensorlessForcePID:
        """The controller for a softrigid force env; ``model``/``coupling`` as in
        ``CollocatedPD.for_env`` (a linear-coupling controller on a neo-Hookean plant is the
        paper's hardware situation)."""
        base = getattr(env, "unwrapped", env)
        layout = ObservationLayout.from_env(env)
        if layout.task != "force":  # before reading a contact radius the env may not have
            raise ValueError(
                f"SensorlessForcePID needs a force task; this env's task is {layout.task!r} "
                "(softrigid/TestbedForce-v0, or TestbedHardware-v0 with task='force')"
            )
        r_c = contact_radius if contact_radius is not None else base.params.contact_radius
        return cls(
            controller_model(env, model=model, coupling=coupling),
            layout,
            r_c,
            K_P,
            K_I,
            K_D,
            integral_limit=integral_limit,
            clip=clip,
        )

    K_P = gain_view("K_P", "proportional gain on the force error, N m/N.")
    K_I = gain_view("K_I", "integral gain on the force error, N m/(N s).")
    K_D = gain_view("K_D", "derivative gain on the actuated link's velocity, N m s/rad.")
    integral_limit = gain_view("integral_limit", "bound on ``|K_I int e_f|``, N m.")

    def force_estimate(self, q: ArrayLike) -> NDArray:
        """``F_k(q)`` (...) in N from the controller's model."""
        return static_contact_force(self.model, q, self._u, self.r_c)

    def holding_torque(self, F_d: NDArray, q: NDArray) -> NDArray:
        """``tau_ff`` (B,) in N m: the elastic torque on the actuated link at the pose that holds
        ``F_d`` (B,) with the unactuated link where it is (``q`` (B, n)); the balance is
        ``softrigid.envs.equilibrium.holding_angle``."""
        q_a, _ = holding_angle(self.model, q, F_d, self.r_c)
        pose = np.array(q, dtype=np.float64).reshape(-1, self.model.n).copy()
        pose[:, self._a] = q_a
        return self.model.elastic_force(pose)[:, self._a]

    def _act(self, obs: NDArray) -> NDArray:
        q, qd, goal = self.layout.split(obs)
        B = obs.shape[0]
        if self._integral is None or self._integral.shape[0] != B:
            if self._integral is not None:  # mid-episode: say it, the integrals start afresh
                warnings.warn(
                    f"SensorlessForcePID: a batch of {B} observations after "
                    f"{self._integral.shape[0]}; every integral restarts from 0 (call reset() "
                    "when the batch changes)",
                    RuntimeWarning,
                    stacklevel=3,
                )
            self._integral = np.zeros(B)
        F_d = goal[:, 0]
        F_est = self.force_estimate(q)
        self.last_force_estimate = F_est
        e_f = F_d - F_est
        base = (
            self.K_P * e_f
            - self.K_D * qd[:, self._a]
            + self.holding_torque(F_d, q)
            + self.model.gravity_force(q)[:, self._a]
        )
        # Conditional integration: do not wind up while saturated in the direction of e_f.
        trial = base + self.K_I * (self._integral + e_f * self.layout.dt)
        saturated = (np.abs(trial) >= self._limit) & (np.sign(trial) == np.sign(e_f))
        self._integral = np.where(saturated, self._integral, self._integral + e_f * self.layout.dt)
        if self.K_I > 0:
            bound = self.integral_limit / self.K_I
            self._integral = np.clip(self._integral, -bound, bound)
        tau = base + self.K_I * self._integral
        if self.clip:
            tau = np.clip(tau, -self._limit, self._limit)
        return tau[:, None]

    def _reset_rows(self, rows: NDArray | None, batch_size: int) -> None:
        if rows is None or self._integral is None or self._integral.shape[0] != batch_size:
            self._integral = None  # all rows, or a new batch size: every episode starts afresh
        else:
            self._integral[rows] = 0.0
