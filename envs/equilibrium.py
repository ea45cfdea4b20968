"""Static equilibrium of the unactuated joints, ``q_u,eq(qbar_a)`` (paper Theorem 1).

With the actuated joints held at ``qbar_a``, the unactuated ones settle where
``G_u(q) + dU_K/dq_u(q) = 0``, ``q = (qbar_a, q_u)``: a minimum of the potential ``U_G + U_K`` over
``q_u``. It is found by Newton's method on that potential (gradient ``G_u + F_K,u``, Hessian
``dG/dq + K`` restricted to ``q_u``), with a backtracking line search that keeps every coupling inside
its model's valid range, and a gradient step where the Hessian is not positive definite.
Works for any coupling model and gravity, batched over leading axes of ``qbar_a``. A model with a
compiled form runs the same Newton compiled (``dispatch.equilibrium_newton``); rows it does not
settle are solved again here in NumPy, which names the target that has no equilibrium.

The other static balance, the actuated angle that makes the unactuated link press with a given
force (:func:`holding_angle`, used by the force task and the force controller), is solved here too.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import dispatch
from .multibody import MultibodyModel

__all__ = [
    "EquilibriumError",
    "unactuated_equilibrium",
    "potential",
    "static_contact_force",
    "wall_holding_pose",
    "holding_angle",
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
    converged = dispatch.equilibrium_newton(model, q, tol * max(1.0, model.force_scale), max_iter)
    if converged is not None:
        if converged.all():
            return q[:, u_idx].reshape(batch + (len(u_idx),))
        # Rows the compiled Newton did not settle: again in NumPy, from the same start.
        rest_rows = ~converged
        q_u_np = unactuated_equilibrium_numpy(
            model,
            q_a[rest_rows],
            q_u[rest_rows],
            tol=tol,
            max_iter=max_iter,
            start_given=q_u0 is not None,
        )
        q_u = q[:, u_idx]
        q_u[rest_rows] = q_u_np
        return q_u.reshape(batch + (len(u_idx),))
    return unactuated_equilibrium_numpy(
        model, q_a, q_u, tol=tol, max_iter=max_iter, start_given=q_u0 is not None
    ).reshape(batch + (len(u_idx),))


def unactuated_equilibrium_numpy(
    model: MultibodyModel,
    q_a: NDArray[np.float64],
    q_u: NDArray[np.float64],
    *,
    tol: float = 1e-12,
    max_iter: int = 100,
    start_given: bool = True,
) -> NDArray[np.float64]:
    """The NumPy Newton of :func:`unactuated_equilibrium` on rows ``q_a`` (B, m) from starts
    ``q_u`` (B, n - m); returns ``q_u,eq`` (B, n - m) or raises :class:`EquilibriumError`.
    ``start_given``: ``q_u`` is the caller's ``q_u0`` (False: the rest angles, so a start outside
    the valid range is the target's fault, and the message names the target and the range)."""
    u_idx = list(model.unactuated)
    q_u = np.array(q_u, dtype=np.float64)
    B = q_a.shape[0]
    q = _assemble(model, q_a, q_u)
    U = potential(model, q)
    if not np.all(np.isfinite(U)):
        i = int(np.flatnonzero(~np.isfinite(U))[0])
        if start_given:
            raise EquilibriumError(
                f"target qbar_a={q_a[i].tolist()}: the start q_u={q_u[i].tolist()} is outside the "
                "coupling model's valid range; give q_u0 inside it"
            )
        # the start is the rest pose, which the caller never chose: name the target and the range
        lo, hi = (np.asarray(v, dtype=np.float64) for v in model.valid_range)
        delta = np.asarray(model.coupling_deltas(q[i : i + 1]))[0]
        raise EquilibriumError(
            f"target qbar_a={q_a[i].tolist()} puts the coupling deltas at {np.round(delta, 4).tolist()} "
            f"rad from the rest pose (unactuated joints at {q_u[i].tolist()} rad), outside the "
            f"coupling model's valid range ({np.round(lo, 4).tolist()}, "
            f"{np.round(hi, 4).tolist()}) rad; choose a target nearer the rest pose"
        )
    done = np.zeros(B, dtype=bool)
    grad = np.zeros_like(q_u)
    trial_u = q_u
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
    return q_u


def _residual(
    model: MultibodyModel, q: NDArray, q_u: NDArray, u_idx: list[int], tol: float
) -> tuple[NDArray, NDArray]:
    """``G_u + dU_K/dq_u`` (B, n - m) at ``q`` and which rows meet the (relative) tolerance."""
    grad = (model.gravity_force(q) + model.elastic_force(q))[:, u_idx]
    scale = 1.0 + np.abs(q_u).max(axis=-1)
    return grad, np.linalg.norm(grad, axis=-1) <= tol * scale * max(1.0, model.force_scale)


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


def holding_angle(
    model: MultibodyModel,
    q: ArrayLike,
    F: ArrayLike,
    radius: float,
    side: float = 1.0,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The actuated angle that makes the unactuated joint push a stop with force ``F`` (B,) in N.

    For a robot with one actuated joint ``a`` and one unactuated joint ``u`` (the testbed): with
    ``q_u`` as in ``q`` (B, n), solve ``G_u + dU_K/dq_u (q_a, q_u) = -side * radius * F`` for
    ``q_a`` (the static balance of the unactuated link against the stop at ``radius`` m). Newton
    on ``q_a`` from ``q_a = q_u`` (where the coupling is at rest), each step at most 0.2 rad and
    halved until the coupling stays inside its model's valid range. Returns ``(q_a (B,),
    converged (B,))``; a force beyond what the coupling can press with (the bounded torque of the
    ``rejection`` law) does not converge.
    """
    if model.m != 1 or len(model.unactuated) != 1:
        raise ValueError("holding_angle needs one actuated and one unactuated joint")
    a, u = model.actuated[0], model.unactuated[0]
    pose = np.array(q, dtype=np.float64).reshape(-1, model.n).copy()
    target = -side * radius * np.asarray(F, dtype=np.float64).reshape(-1)
    pose[:, a] = pose[:, u]
    scale = tol * max(1.0, model.force_scale)
    converged = np.zeros(pose.shape[0], dtype=bool)
    for _ in range(max_iter):
        residual = (model.gravity_force(pose) + model.elastic_force(pose))[:, u] - target
        converged = np.abs(residual) <= scale * (1.0 + np.abs(target))
        if converged.all():
            break
        slope = (model.gravity_hessian(pose) + model.stiffness_hessian(pose))[:, u, a]
        ok = np.abs(slope) > 1e-12
        step = np.where(ok & ~converged, -residual / np.where(ok, slope, 1.0), 0.0)
        step = np.clip(step, -0.2, 0.2)
        for _ in range(30):
            trial = pose.copy()
            trial[:, a] += step
            inside = model.in_valid_range(trial)
            if inside.all():
                break
            step = np.where(inside, step, 0.5 * step)
        pose = trial
    return pose[:, a], converged


def wall_holding_pose(model: MultibodyModel, F_d: ArrayLike) -> tuple[NDArray, NDArray]:
    """The static pose that presses the model's first wall with normal force ``F_d`` (...) in N.

    For a robot with one actuated and one unactuated joint whose link, on the base, touches the
    wall (the testbed): the unactuated link sits at the penetration that gives ``F_d``,
    ``q_u* = angle + side * F_d / (stiffness * radius)``, and ``q_a*`` balances it through the
    coupling (:func:`holding_angle`). Returns ``(q_a*, q_u*)``, each (..., 1); raises
    :class:`EquilibriumError` for a force no pose inside the valid range presses with.
    """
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
    q = np.zeros((flat.shape[0], model.n))
    q[:, j] = wall.angle + wall.side * flat / (wall.stiffness * wall.radius)
    q_a, converged = holding_angle(model, q, flat, wall.radius, wall.side)
    if not converged.all():
        f = flat[~converged][0]
        raise EquilibriumError(
            f"no pose presses the wall with F_d={f:g} N inside the coupling model's valid range"
        )
    return q_a.reshape(F.shape + (1,)), q[:, j].reshape(F.shape + (1,))
