"""Static equilibrium of the unactuated joints, ``q_u,eq(qbar_a)`` (paper Theorem 1).

With the actuated joints held at ``qbar_a``, the unactuated ones settle where
``G_u(q) + dU_K/dq_u(q) = 0``, ``q = (qbar_a, q_u)``: a minimum of the potential ``U_G + U_K`` over
``q_u``. It is found by Newton's method on that potential (gradient ``G_u + F_K,u``, Hessian
``dG/dq + K`` restricted to ``q_u``), with a backtracking line search that keeps every coupling inside
its model's valid range, and a gradient step where the Hessian is not positive definite.
Works for any coupling model and gravity, batched over leading axes of ``qbar_a``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .multibody import MultibodyModel

__all__ = [
    "EquilibriumError",
    "unactuated_equilibrium",
    "potential",
    "static_contact_force",
    "wall_holding_pose",
]


class EquilibriumError(ValueError):
    """No equilibrium ``q_u,eq`` was found for a target."""


def _assemble(model: MultibodyModel, q_a: NDArray, q_u: NDArray) -> NDArray:
    q = np.empty(q_a.shape[:-1] + (model.n,))
    q[..., list(model.actuated)] = q_a
    q[..., list(model.unactuated)] = q_u
    return q


def potential(model: MultibodyModel, q: ArrayLike) -> NDArray[np.float64]:
    """``U_G + U_K`` (...) in J, ``+inf`` where a coupling leaves its valid range."""
    q = np.asarray(q, dtype=np.float64)
    u = model.gravity_energy(q) + model.elastic_energy(q)
    return np.where(model.in_valid_range(q) & np.isfinite(u), u, np.inf)


def unactuated_equilibrium(
    model: MultibodyModel,
    qbar_a: ArrayLike,
    q_u0: ArrayLike | None = None,
    *,
    tol: float = 1e-12,
    max_iter: int = 100,
) -> NDArray[np.float64]:
    """``q_u,eq`` (..., n - m) in rad for actuated targets ``qbar_a`` (..., m).

    ``q_u0`` is the starting guess (default: the unactuated joints' rest angles). Raises
    :class:`EquilibriumError` when a target has no equilibrium inside the coupling models' valid
    range or Newton does not converge, naming the target.
    """
    qbar_a = np.asarray(qbar_a, dtype=np.float64)
    m, u_idx = model.m, list(model.unactuated)
    if qbar_a.shape[-1:] != (m,):
        raise ValueError(f"qbar_a has shape {qbar_a.shape}; expected (..., {m}) for this robot")
    if not np.all(np.isfinite(qbar_a)):
        raise EquilibriumError(f"qbar_a={qbar_a.tolist()} is not finite")
    batch = qbar_a.shape[:-1]
    q_a = qbar_a.reshape(-1, m)
    B = q_a.shape[0]
    rest = np.array(model.joint_rest)[u_idx]
    q_u = np.broadcast_to(rest if q_u0 is None else np.asarray(q_u0, float), (B, len(u_idx)))
    q_u = q_u.reshape(B, len(u_idx)).copy()
    if not u_idx:
        return q_u.reshape(batch + (0,))

    q = _assemble(model, q_a, q_u)
    U = potential(model, q)
    if not np.all(np.isfinite(U)):
        bad = q_a[~np.isfinite(U)][0]
        raise EquilibriumError(
            f"target qbar_a={bad.tolist()}: the start q_u={q_u[~np.isfinite(U)][0].tolist()} is "
            "outside the coupling model's valid range; give q_u0 inside it"
        )
    done = np.zeros(B, dtype=bool)
    grad = np.zeros_like(q_u)
    for _ in range(max_iter):
        grad, done = _residual(model, q, q_u, u_idx, tol)
        if done.all():
            break
        Hfull = model.gravity_hessian(q) + model.stiffness_hessian(q)
        H = Hfull[:, u_idx][:, :, u_idx]
        step = _newton_or_gradient(H, grad)
        # Backtracking (Armijo) on the potential; rows already converged take no step.
        alpha = np.where(done, 0.0, 1.0)
        slope = np.einsum("bi,bi->b", grad, step)
        for _ in range(60):
            trial_u = q_u + alpha[:, None] * step
            trial = _assemble(model, q_a, trial_u)
            U_trial = potential(model, trial)
            # Armijo, with room for rounding once the decrease is below what float64 resolves.
            ok = done | (U_trial <= U + 1e-4 * alpha * slope + 1e-14 * (1.0 + np.abs(U)))
            if ok.all():
                break
            alpha = np.where(ok, alpha, alpha * 0.5)
        q_u = np.where(done[:, None], q_u, trial_u)
        q = _assemble(model, q_a, q_u)
        U = potential(model, q)
    else:
        grad, done = _residual(model, q, q_u, u_idx, tol)
    if not done.all():
        i = int(np.flatnonzero(~done)[0])
        raise EquilibriumError(
            f"no equilibrium q_u,eq found for target qbar_a={q_a[i].tolist()} after {max_iter} "
            f"Newton steps (residual |G_u + dU_K/dq_u| = {np.linalg.norm(grad[i]):.3g} N m at "
            f"q_u={q_u[i].tolist()}); the target may lie outside the coupling model's valid range"
        )
    return q_u.reshape(batch + (len(u_idx),))


def _residual(
    model: MultibodyModel, q: NDArray, q_u: NDArray, u_idx: list[int], tol: float
) -> tuple[NDArray, NDArray]:
    """``G_u + dU_K/dq_u`` (B, n - m) at ``q`` and which rows meet the (relative) tolerance."""
    grad = (model.gravity_force(q) + model.elastic_force(q))[:, u_idx]
    scale = 1.0 + np.abs(q_u).max(axis=-1)
    return grad, np.linalg.norm(grad, axis=-1) <= tol * scale * max(1.0, _force_scale(model))


def _force_scale(model: MultibodyModel) -> float:
    """A typical generalized force of the model (N m), to make the tolerance relative."""
    return float(
        np.abs(model._cache["beta"]).sum()
        + np.abs(model._cache["kd"]).sum()
        + sum(abs(e.k * e.model.ddphi0) for e in model.couplings)
    )


def _newton_or_gradient(H: NDArray, grad: NDArray) -> NDArray:
    """Newton direction ``-H^-1 grad`` where ``H`` is positive definite, else ``-grad`` scaled by
    the largest curvature (a safe descent direction)."""
    step = np.empty_like(grad)
    eig = np.linalg.eigvalsh(H)
    pd = eig[:, 0] > 1e-12 * np.maximum(1.0, np.abs(eig[:, -1]))
    if pd.any():
        step[pd] = -np.linalg.solve(H[pd], grad[pd][..., None])[..., 0]
    if (~pd).any():
        curv = np.maximum(np.abs(eig[~pd]).max(axis=-1), 1e-9)
        step[~pd] = -grad[~pd] / curv[:, None]
    return step


def static_contact_force(
    model: MultibodyModel, q: ArrayLike, joint: int, radius: float
) -> NDArray[np.float64]:
    """The contact force (...) in N that holds joint ``joint`` at rest in ``q`` (..., n): its
    gravity and elastic torques balanced by a push at ``radius`` (m),
    ``F = -(G + dU_K/dq)[joint] / radius``. The coupling read as a force sensor."""
    q = np.asarray(q, dtype=np.float64)
    gen = model.gravity_force(q) + model.elastic_force(q)
    return -gen[..., joint] / radius


def wall_holding_pose(model: MultibodyModel, F_d: ArrayLike) -> tuple[NDArray, NDArray]:
    """The static pose that presses the model's first wall with normal force ``F_d`` (...) in N.

    For a robot with one actuated and one unactuated joint whose link, on the base, touches the
    wall (the testbed): the unactuated link sits at the penetration that gives ``F_d``,
    ``q_u* = angle + side * F_d / (stiffness * radius)``, and ``q_a*`` balances it through the
    coupling, ``G_u + dU_K/dq_u = -side * radius * F_d``. Returns ``(q_a*, q_u*)``, each (..., 1).
    """
    from scipy.optimize import brentq

    if model.m != 1 or len(model.unactuated) != 1 or not model.walls:
        raise ValueError("wall_holding_pose needs one actuated joint, one unactuated joint, a wall")
    wall = model.walls[0]
    j = model.unactuated[0]
    if wall.link != j or model.parent[j] != -1:
        raise ValueError(
            "wall_holding_pose needs the wall on the unactuated link, mounted on the base"
        )
    F = np.asarray(F_d, dtype=np.float64)
    flat = F.reshape(-1)
    q_u = wall.angle + wall.side * flat / (wall.stiffness * wall.radius)
    q_a = np.empty_like(q_u)
    a = model.actuated[0]
    for b, (f, qu) in enumerate(zip(flat, q_u)):

        def residual(qa: float, f: float = f, qu: float = qu) -> float:
            q = np.zeros(model.n)
            q[a], q[j] = qa, qu
            gen = model.gravity_force(q) + model.elastic_force(q)
            return float(gen[j] + wall.side * wall.radius * f)

        lo_ok = hi_ok = None
        for width in (0.05 * 2**k for k in range(8)):
            lo, hi = qu - width, qu + width
            q_lo = np.zeros(model.n)
            q_lo[a], q_lo[j] = lo, qu
            q_hi = q_lo.copy()
            q_hi[a] = hi
            if not (model.in_valid_range(q_lo) and model.in_valid_range(q_hi)):
                break
            r_lo, r_hi = residual(lo), residual(hi)
            if r_lo * r_hi <= 0:
                lo_ok, hi_ok = lo, hi
                break
        if lo_ok is None:
            raise EquilibriumError(
                f"no pose presses the wall with F_d={f:g} N inside the coupling model's valid range"
            )
        q_a[b] = brentq(residual, lo_ok, hi_ok, xtol=1e-14, rtol=1e-14)
    return q_a.reshape(F.shape + (1,)), q_u.reshape(F.shape + (1,))
