"""The paper's collocated PD regulator with gravity and coupling compensation, and its tracking form.

Paper eq. (controller), written for any coupling model,
``tau = G_a(q) + dU_K/dq_a(qbar_a, qbar_u) + K_P (qbar_a - q_a) - K_D q_a'`` (for the linear law
``dU_K/dq_a = K_aa qbar_a + K_au qbar_u``, the paper's law exactly), with ``compensation`` choosing
``qbar_u``: ``"feedforward"`` (``q_u,eq(qbar_a)``, Theorem 1), ``"feedback"`` (the measured ``q_u``),
``"none"`` (the coupling removed from the controller's model: the paper's uncompensated PD) or
``"no_kau"`` (only the ``K_au qbar_u`` term dropped). Tracking: the same law with ``qbar_a(t)`` and
``qbar_u(t) = q_u,eq(qbar_a(t))``. The symbols, the per-target cache and examples:
docs/collocated_pd.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from softrigid.envs.equilibrium import unactuated_equilibrium
from softrigid.envs.multibody import MultibodyModel
from softrigid.envs.validation import check_bool

from .gains import PDGains, gain_view
from .model import controller_model
from .policy import ObservationLayout, Policy

__all__ = ["CollocatedPD", "COMPENSATIONS"]

COMPENSATIONS = ("feedforward", "feedback", "none", "no_kau")


class CollocatedPD(Policy):
    """Collocated PD regulator (paper eq. (controller)) for regulation and tracking.

    Args:
        model: the controller's own robot model (may differ from the plant's).
        layout: the env's observation layout (``ObservationLayout.from_env``).
        K_P, K_D: gains in N m/rad and N m s/rad: a number, a diagonal (m,) or an (m, m) matrix,
            positive definite.
        compensation: ``"feedforward"``, ``"feedback"`` or ``"none"`` (module docstring).
        reference: optional ``qbar_a(t)`` (t in s since reset, from the policy's own clock of
            ``layout.dt`` per call); by default ``qbar_a`` is read from the observation's goal.
        clip: clip torques to the env's ``torque_limit``.
    """

    def __init__(
        self,
        model: MultibodyModel,
        layout: ObservationLayout,
        K_P: ArrayLike = 1.0,
        K_D: ArrayLike = 0.5,
        compensation: str = "feedforward",
        reference: Callable[[float], ArrayLike] | None = None,
        clip: bool = True,
    ) -> None:
        if compensation not in COMPENSATIONS:
            raise ValueError(
                f"compensation={compensation!r} is not one of {', '.join(COMPENSATIONS)}"
            )
        if layout.task not in ("regulate", "track"):
            raise ValueError(
                f"CollocatedPD regulates joint angles; this env's task is {layout.task!r} "
                "(use SensorlessForcePID for the force task)"
            )
        if tuple(model.actuated) != layout.actuated or model.n != layout.n:
            raise ValueError(
                f"the controller's model has joints n={model.n}, actuated={model.actuated}; the env "
                f"has n={layout.n}, actuated={layout.actuated}"
            )
        if reference is not None and not callable(reference):
            raise TypeError(f"reference={reference!r}: expected None or a callable t -> qbar_a")
        self.model = model
        self.layout = layout
        self.gains = PDGains.of(layout.m, K_P, K_D)
        self.compensation = compensation
        self.reference = reference
        self.clip = check_bool("clip", clip)
        self.obs_dim = layout.dim
        # The "none" law is the same law on a model without the coupling elements.
        self.compensation_model = replace(model, couplings=()) if compensation == "none" else model
        self._a = list(layout.actuated)
        self._u = list(layout.unactuated)
        self._limit = np.array(layout.torque_limit)
        self._t: NDArray | None = None
        # Per target (a cache keyed by qbar_a, row by row): q_u,eq and, but for "feedback", the
        # elastic force at the target (module docstring).
        self._eq_target: NDArray | None = None
        self._eq_value: NDArray | None = None
        self._target_tau: NDArray | None = None
        self._bounds: tuple[NDArray, NDArray] | None = None

    @classmethod
    def for_env(
        cls,
        env: Any,
        K_P: ArrayLike = 1.0,
        K_D: ArrayLike = 0.5,
        compensation: str = "feedforward",
        *,
        model: Any = None,
        coupling: Any = None,
        reference: Callable[[float], ArrayLike] | None = None,
        clip: bool = True,
    ) -> CollocatedPD:
        """The regulator for a softrigid env. By default its model is a copy of the plant's;
        ``coupling=`` (another coupling law) and ``model=`` (a ``MultibodyModel``, a parameter
        object, or a dict of parameter overrides) make it differ, to study model mismatch."""
        return cls(
            controller_model(env, model=model, coupling=coupling),
            ObservationLayout.from_env(env),
            K_P,
            K_D,
            compensation,
            reference=reference,
            clip=clip,
        )

    K_P = gain_view("K_P", "(m, m) proportional gain, N m/rad.")
    K_D = gain_view("K_D", "(m, m) derivative gain, N m s/rad.")

    # ------------------------------------------------------------------ the law
    def target(self, obs: NDArray) -> NDArray:
        """``qbar_a`` (B, m) for a batch of observations."""
        if self.reference is not None:
            # The policy's own clock: the k-th call after reset sees the state at t = k dt.
            B = obs.shape[0]
            if self._t is None or self._t.shape[0] != B:
                self._t = np.zeros(B)
            qbar = np.array(
                [np.asarray(self.reference(float(t)), float).reshape(-1) for t in self._t]
            )
            self._t = self._t + self.layout.dt
            return qbar.reshape(B, self.layout.m)
        return obs[:, 2 * self.layout.n : 2 * self.layout.n + self.layout.m]

    def q_u_bar(self, qbar_a: NDArray, q: NDArray) -> NDArray:
        """``qbar_u`` (B, n - m) for the chosen compensation."""
        if self.compensation not in ("feedforward", "no_kau"):
            return q[:, self._u]
        self._update_targets(qbar_a)
        return self._eq_value

    def _update_targets(self, qbar_a: NDArray) -> None:
        """Bring the per-target cache up to ``qbar_a`` (B, m): only the rows whose target changed
        are solved (Theorem 1's ``q_u,eq``, warm-started from the row's last one, from the rest
        pose when that fails or for a new batch size), so a regulation episode solves it once."""
        cached = self._eq_target is not None and self._eq_target.shape == qbar_a.shape
        if cached:
            changed = qbar_a != self._eq_target
            if not changed.any():
                return
            rows: Any = np.flatnonzero(changed.any(axis=1))
            target = qbar_a[rows]
        else:
            rows, target = slice(None), qbar_a.copy()
        qbar = np.empty((target.shape[0], self.layout.n))
        qbar[:, self._a] = target
        if self.compensation in ("feedforward", "no_kau"):
            guess = self._eq_value[rows] if cached else None
            try:
                qbar[:, self._u] = unactuated_equilibrium(self.model, target, guess)
            except ValueError:
                qbar[:, self._u] = unactuated_equilibrium(self.model, target)
        else:  # "none": the coupling-free model's force on q_a does not depend on q_u
            qbar[:, self._u] = np.array(self.model.joint_rest, dtype=np.float64)[self._u]
        target_tau = self.compensation_model.elastic_force(qbar)[:, self._a]
        if self.compensation == "no_kau":
            K_au = self.model.stiffness_hessian(qbar)[:, self._a][:, :, self._u]
            target_tau -= np.einsum("bij,bj->bi", K_au, qbar[:, self._u])
        # Only now, every target solved, the cache changes (an error leaves it as it was).
        if cached:
            self._eq_target[rows] = target
            self._eq_value[rows] = qbar[:, self._u]
            self._target_tau[rows] = target_tau
        else:
            self._eq_target, self._eq_value = target, qbar[:, self._u]
            self._target_tau = target_tau

    def _act(self, obs: NDArray) -> NDArray:
        q, qd, _ = self.layout.split(obs)
        qbar_a = self.target(obs)
        if self.compensation != "feedback":  # feedback's elastic term is per step (below)
            self._update_targets(qbar_a)
        # a new C-contiguous (B, m) array (what the env's kernel takes without a copy)
        tau = (qbar_a - q[:, self._a]) @ self.K_P.T
        tau -= qd[:, self._a] @ self.K_D.T
        tau += self.model.gravity_force(q)[:, self._a]
        if self.compensation == "feedback":
            qbar = q.copy()
            qbar[:, self._a] = qbar_a
            tau += self.compensation_model.elastic_force(qbar)[:, self._a]
        else:
            tau += self._target_tau
        if self.clip:
            low, high = self._clip_bounds(tau.shape)
            np.minimum(tau, high, out=tau)
            np.maximum(tau, low, out=tau)
        return tau

    def _clip_bounds(self, shape: tuple[int, ...]) -> tuple[NDArray, NDArray]:
        """``(-limit, limit)`` as arrays of ``shape`` (B, m): same-shape operands keep the
        clipping one flat loop instead of B loops of m."""
        if self._bounds is None or self._bounds[1].shape != shape:
            high = np.broadcast_to(self._limit, shape).copy()
            self._bounds = (-high, high)
        return self._bounds

    def _reset_rows(self, rows: NDArray | None, batch_size: int) -> None:
        if rows is None or self._t is None:
            self._t = None
        else:
            self._t[rows] = 0.0

    def __repr__(self) -> str:
        return (
            f"CollocatedPD(compensation={self.compensation!r}, K_P={self.K_P.tolist()}, "
            f"K_D={self.K_D.tolist()})"
        )
