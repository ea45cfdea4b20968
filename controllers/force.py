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
- ``calibration=(gain, offset)``: the paper's calibration of the linear model against a force
  sensor, ``F_k,cal(q) = gain F_k(q) + offset`` (N) replaces ``F_k`` in ``e_f``; the holding pose is
  the one where ``F_k,cal = F_d``, i.e. ``F_k = (F_d - offset) / gain``, and ``tau_ff`` is taken
  with the coupling's torque scaled by ``gain`` (the gain read as the coupling's stiffness the
  model missed; the actuated joint's own spring is the model's): ``tau_ff = k_d,a (q_a* - r_a) +
  gain (dU_K/dq_a - k_d,a (q_a* - r_a))``. See docs/force_control.md.

For robots with one actuated and one unactuated joint, the latter touching the contact (the testbed).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from softrigid.envs.equilibrium import holding_angle, static_contact_force
from softrigid.envs.multibody import MultibodyModel
from softrigid.envs.robot_params import BOUNDS
from softrigid.envs.validation import check_bool, check_number

from .gains import ForceGains, gain_view
from .model import controller_model
from .policy import ObservationLayout, Policy

__all__ = ["SensorlessForcePID"]


class SensorlessForcePID(Policy):
    """PID on the coupling-estimated contact force (module docstring).

    Args:
        model: the controller's robot model (its coupling law is the "sensor").
        layout: the env's observation layout; its goal is ``F_d`` in N.
        contact_radius: m, where on the unactuated link the contact is (1e-4..10 m, the robot
            parameters' bound).
        K_P: N m/N. K_I: N m/(N s). K_D: N m s/rad. integral_limit: N m.
        calibration: ``(gain, offset)``, ``gain > 0`` and ``offset`` in N, the linear calibration
            ``F_k,cal = gain F_k + offset`` fitted against a force sensor (module docstring); None:
            the model's ``F_k`` as it is.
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
        calibration: Sequence[float] | None = None,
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
        # the robot parameters' own bound (TestbedParams refuses a contact_radius outside it)
        lo, hi = BOUNDS["contact_radius"]
        self.r_c = check_number("contact_radius", contact_radius, low=lo, high=hi)
        self.gains = ForceGains(K_P, K_I, K_D, integral_limit)
        #: ``(gain, offset N)`` of ``F_k,cal = gain F_k + offset``, or None (uncalibrated)
        self.calibration = _calibration(calibration)
        self.clip = check_bool("clip", clip)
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
        calibration: Sequence[float] | None = None,
    ) -> SensorlessForcePID:
        """The controller for a softrigid force env; ``model``/``coupling`` as in
        ``CollocatedPD.for_env`` (a linear-coupling controller on a neo-Hookean plant is the
        paper's hardware situation), ``calibration=(gain, offset)`` as in the constructor (the
        paper's procedure: ``softrigid reproduce``'s force part, docs/reproduce.md)."""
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
            calibration=calibration,
        )

    K_P = gain_view("K_P", "proportional gain on the force error, N m/N.")
    K_I = gain_view("K_I", "integral gain on the force error, N m/(N s).")
    K_D = gain_view("K_D", "derivative gain on the actuated link's velocity, N m s/rad.")
    integral_limit = gain_view("integral_limit", "bound on ``|K_I int e_f|``, N m.")

    def force_estimate(self, q: ArrayLike) -> NDArray:
        """``F_k(q)`` (...) in N from the controller's model; calibrated, ``gain F_k(q) +
        offset``."""
        F_k = static_contact_force(self.model, q, self._u, self.r_c)
        if self.calibration is None:
            return F_k
        gain, offset = self.calibration
        return gain * F_k + offset

    def holding_torque(self, F_d: NDArray, q: NDArray) -> NDArray:
        """``tau_ff`` (B,) in N m: the elastic torque on the actuated link at the pose that holds
        ``F_d`` (B,) with the unactuated link where it is (``q`` (B, n)); the balance is
        ``softrigid.envs.equilibrium.holding_angle``. Calibrated, the pose where ``gain F_k +
        offset = F_d`` and the coupling's share of the torque times ``gain`` (module docstring)."""
        if self.calibration is None:
            q_a, _ = holding_angle(self.model, q, F_d, self.r_c)
        else:
            gain, offset = self.calibration
            q_a, _ = holding_angle(self.model, q, (F_d - offset) / gain, self.r_c)
        pose = np.array(q, dtype=np.float64).reshape(-1, self.model.n).copy()
        pose[:, self._a] = q_a
        tau = self.model.elastic_force(pose)[:, self._a]
        if self.calibration is None:
            return tau
        a = self._a
        spring = self.model.joint_stiffness[a] * (q_a - self.model.joint_rest[a])
        return spring + self.calibration[0] * (tau - spring)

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


#: The accepted range of the calibration gain (dimensionless) and bound of |offset| in N.
CALIBRATION_GAIN_RANGE = (1e-3, 1e3)
CALIBRATION_OFFSET_LIMIT = 100.0


def _calibration(value: Any) -> tuple[float, float] | None:
    """``calibration`` checked: None, or ``(gain > 0, offset)`` as two floats."""
    if value is None:
        return None
    if not isinstance(value, (tuple, list, np.ndarray)) or np.ndim(value) != 1 or len(value) != 2:
        raise ValueError(
            f"calibration={value!r} is not a (gain, offset) pair; expected two finite numbers, "
            "gain > 0 and offset in N (F_k,cal = gain F_k + offset), or None"
        )
    # Bounds of plausibility: a gain or an offset outside them is a unit or typing slip (a 1e300
    # gain turns every estimate into a clipped bang-bang command).
    gain = check_number(
        "calibration gain", value[0], low=CALIBRATION_GAIN_RANGE[0], high=CALIBRATION_GAIN_RANGE[1]
    )
    offset = check_number(
        "calibration offset", value[1], low=-CALIBRATION_OFFSET_LIMIT, high=CALIBRATION_OFFSET_LIMIT
    )
    return gain, offset
