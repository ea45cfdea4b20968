"""The step contract: what one control step returns, written once for every env.

Every env (simulated, batched, hardware) scores a step the same way:

    reward = r_error + r_velocity + r_torque
    r_error    = -w_error    |e|^2             e = q_a - qbar_a(t) in rad, or F - F_d in N (force task)
    r_velocity = -w_velocity |q'|^2            rad^2/s^2
    r_torque   = -w_torque   |tau / tau_max|^2 (dimensionless)

and ends it with a status: ``0`` fine, ``1`` non-finite state (the state is put back to the last
finite one), ``2 + e`` coupling element ``e`` left its model's valid range.

:class:`StepLayout` owns the columns of the per-step output buffer (B, width) that the compiled
kernel and its NumPy twin both fill: ``[obs (2n + g), tau (m), energy, reward, reward_error,
reward_velocity, reward_torque, status, force (W), delta (E)]``. :func:`reward_terms` and
:func:`step_status` are the NumPy form of the score and the status; the kernel
(``_kernels.env_step``) is tested against them for every status, robot and coupling.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .validation import check_number

__all__ = [
    "MAX_WEIGHT",
    "REWARD_WEIGHTS",
    "STATUS_OK",
    "STATUS_NON_FINITE",
    "STATUS_RANGE",
    "StepLayout",
    "reward_weights",
    "reward_terms",
    "step_status",
    "termination_reason",
]

#: Default weights of the reward terms (``reward_weights=`` overrides any of them).
REWARD_WEIGHTS: Mapping[str, float] = {"error": 1.0, "velocity": 0.01, "torque": 0.001}

#: The largest reward weight accepted: 1e6 times the error term's default already makes a
#: 1 mrad error cost what a 1 rad one does by default; beyond it the returns near overflow.
MAX_WEIGHT = 1e6

STATUS_OK = 0
STATUS_NON_FINITE = 1
STATUS_RANGE = 2  # + the index of the coupling element that left its valid range


def reward_weights(given: Mapping[str, Any] | None = None) -> dict[str, float]:
    """:data:`REWARD_WEIGHTS` with the overrides ``given``, validated (each a number from 0 to
    :data:`MAX_WEIGHT`)."""
    weights = dict(REWARD_WEIGHTS)
    if given is None:
        return weights
    if not isinstance(given, Mapping):
        raise TypeError(
            f"reward_weights={given!r}: expected a dict with any of {', '.join(REWARD_WEIGHTS)}"
        )
    for key, value in given.items():
        if key not in REWARD_WEIGHTS:
            raise ValueError(
                f"reward_weights has unknown term {key!r}; accepted: {', '.join(REWARD_WEIGHTS)}"
            )
        # bounded: a weight of 1e300 gave returns of -7.8e300, one step from -inf
        weights[key] = check_number(f"reward_weights[{key!r}]", value, low=0, high=MAX_WEIGHT)
    return weights


def reward_terms(
    err: NDArray[np.float64],
    qd: NDArray[np.float64],
    tau: NDArray[np.float64],
    torque_limit: NDArray[np.float64],
    weights: Mapping[str, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(r_error, r_velocity, r_torque)``, each (B,), of errors ``err`` (B, k) (rad, or N for the
    force task), joint rates ``qd`` (B, n) in rad/s and applied torques ``tau`` (B, m) in N m
    limited to ``torque_limit`` (m,). Their sum is the reward (module docstring)."""
    # ndarray methods rather than np.sum: a third less overhead on the hardware env's batch of one
    x = tau / torque_limit
    r_err = -weights["error"] * (err * err).sum(-1)
    r_vel = -weights["velocity"] * (qd * qd).sum(-1)
    r_tau = -weights["torque"] * (x * x).sum(-1)
    return r_err, r_vel, r_tau


def step_status(
    finite: NDArray[np.bool_],
    delta: NDArray[np.float64],
    valid_lo: NDArray[np.float64],
    valid_hi: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Status (B,) of a step: :data:`STATUS_NON_FINITE` where the state was not ``finite`` (B,),
    else ``STATUS_RANGE + e`` for the first coupling element ``e`` whose ``delta`` (B, E) is not
    inside its open valid range ``(valid_lo, valid_hi)`` (E,), else :data:`STATUS_OK`."""
    outside = ~((delta > valid_lo) & (delta < valid_hi))
    first = np.argmax(outside, axis=1) if delta.shape[1] else np.zeros(len(finite), dtype=int)
    status = np.where(outside.any(axis=1), float(STATUS_RANGE) + first, float(STATUS_OK))
    return np.where(finite, status, float(STATUS_NON_FINITE))


def termination_reason(
    status: float, t: float, delta: Sequence[float], couplings: Sequence[Any]
) -> str:
    """Why a step with ``status`` ended the episode at time ``t`` s ('' for :data:`STATUS_OK`);
    ``delta`` (E,) and ``couplings`` (the model's coupling elements) name a range violation."""
    status = int(status)
    if status == STATUS_OK:
        return ""
    if status == STATUS_NON_FINITE:
        return (
            f"non-finite state at t={t:.3f} s (the integration diverged; reduce dt or raise "
            "substeps); the observation is the last finite state"
        )
    e = status - STATUS_RANGE
    el = couplings[e]
    lo, hi = el.model.valid_range
    return (
        f"coupling {el.label} left the valid range of the {el.model.name} model: "
        f"delta={delta[e]:.4f} rad outside ({lo:.4f}, {hi:.4f})"
    )


@dataclass(frozen=True)
class StepLayout:
    """Columns of the per-step output buffer for ``n`` joints, ``m`` actuators, a goal of
    ``goal_dim`` entries, ``n_walls`` walls and ``n_couplings`` coupling elements."""

    n: int
    m: int
    goal_dim: int
    n_walls: int
    n_couplings: int
    offsets: NDArray[np.int64] = field(init=False, repr=False, compare=False)
    tau: slice = field(init=False, repr=False, compare=False)  # applied torques (m), N m
    force: slice = field(init=False, repr=False, compare=False)  # wall normal forces (W), N
    delta: slice = field(init=False, repr=False, compare=False)  # coupling deltas (E), rad

    # Scalar columns, in order after the observation and the torques.
    SCALARS = ("energy", "reward", "reward_error", "reward_velocity", "reward_torque", "status")

    def __post_init__(self) -> None:
        d = self.obs_dim
        start = d + self.m
        # offsets = [obs_dim, tau, energy, reward, r_error, r_velocity, r_torque, status, force,
        # delta, width]: what the compiled kernel reads instead of a layout of its own.
        offsets = [d, d] + [start + i for i in range(len(self.SCALARS))]
        force = start + len(self.SCALARS)
        offsets += [force, force + self.n_walls, force + self.n_walls + self.n_couplings]
        arr = np.array(offsets, dtype=np.int64)
        arr.setflags(write=False)
        object.__setattr__(self, "offsets", arr)
        o = [int(v) for v in offsets]
        object.__setattr__(self, "tau", slice(o[1], o[1] + self.m))
        object.__setattr__(self, "force", slice(o[8], o[9]))
        object.__setattr__(self, "delta", slice(o[9], o[10]))

    @property
    def obs_dim(self) -> int:
        """Observation size ``2n + g``."""
        return 2 * self.n + self.goal_dim

    @property
    def width(self) -> int:
        """Columns of the buffer."""
        return int(self.offsets[-1])

    def column(self, name: str) -> int:
        """Index of a scalar column (one of :attr:`SCALARS`)."""
        return int(self.offsets[2 + self.SCALARS.index(name)])

    def buffer(self, batch: int) -> NDArray[np.float64]:
        """A zeroed buffer (batch, width)."""
        return np.zeros((batch, self.width))

    def pack(
        self,
        out: NDArray[np.float64],
        X: NDArray[np.float64],
        goal: NDArray[np.float64],
        tau: NDArray[np.float64],
        energy: NDArray[np.float64],
        terms: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
        status: NDArray[np.float64],
        force: NDArray[np.float64],
        delta: NDArray[np.float64],
    ) -> None:
        """Write one step's outcome of every row into ``out`` (B, width), as the kernel does."""
        out[:, : 2 * self.n] = X
        out[:, 2 * self.n : self.obs_dim] = goal
        out[:, self.tau] = tau
        out[:, self.column("energy")] = energy
        r_err, r_vel, r_tau = terms
        out[:, self.column("reward_error")] = r_err
        out[:, self.column("reward_velocity")] = r_vel
        out[:, self.column("reward_torque")] = r_tau
        out[:, self.column("reward")] = r_err + r_vel + r_tau
        out[:, self.column("status")] = status
        out[:, self.force] = force
        out[:, self.delta] = delta
