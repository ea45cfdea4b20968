"""Compiled hot path: forward dynamics, RK4, diagnostics, the fused env step and the equilibrium
Newton of a planar tree (numba, cached on disk).

The equations are those of :mod:`softrigid.envs.multibody` (which documents them and is the readable
NumPy form used by controllers and tests); this module evaluates the same model one state at a time
and loops over a leading batch axis, so the single and the batched envs share one compiled path.
Nothing here chooses between compiled and NumPy code: :mod:`softrigid.envs.dispatch` does, once.

Everything a kernel needs about a robot is one :class:`KernelModel` (a NamedTuple of arrays, named
after the model's symbols). It crosses from Python packed in two flat arrays, floats ``fp`` and
integers ``ip`` (:func:`pack`; two arguments instead of twenty-three keep the call cheap), and
:func:`unpack` turns them back into a ``KernelModel`` inside the kernels. A third argument,
``tag`` (:func:`size_tag`), carries the joint count in its type, so that each tree size runs its
own machine code with the loops over joints unrolled.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange


class KernelModel(NamedTuple):
    """A :class:`~softrigid.envs.multibody.MultibodyModel` as arrays (``n`` joints, ``E``
    coupling elements, ``W`` walls, ``P`` link pairs with ``h_ij != 0``)."""

    parent: np.ndarray  # (n,) int, -1 for the base
    h: np.ndarray  # (n, n) constant inertia coefficients: H_ij = h_ij cos(theta_i - theta_j)
    pair_i: np.ndarray  # (P,) int, i < j with h_ij != 0
    pair_j: np.ndarray  # (P,) int
    pair_h: np.ndarray  # (P,) h_ij of the pair
    beta: np.ndarray  # (n,) gravity coefficients: U_G = sum beta_i sin(theta_i)
    kd: np.ndarray  # (n,) joint stiffness, N m/rad
    qrest: np.ndarray  # (n,) joint rest angles, rad
    D: np.ndarray  # (n, n) damping, N m s/rad
    free: np.ndarray  # (n,) bool, False for a locked joint
    cc: np.ndarray  # (E, n) coupling vectors: delta = cc @ q - crest
    crest: np.ndarray  # (E,) rad
    ck: np.ndarray  # (E,) the models' own stiffness k
    ckind: np.ndarray  # (E,) int, coupling kernel id (coupling.KERNEL_*)
    cpar: np.ndarray  # (E,) the model's shape constant
    clo: np.ndarray  # (E,) valid range of delta, low (rad)
    chi: np.ndarray  # (E,) valid range of delta, high (rad)
    wlink: np.ndarray  # (W,) int, the link each wall stops
    wangle: np.ndarray  # (W,) rad
    wradius: np.ndarray  # (W,) m
    wk: np.ndarray  # (W,) N/m
    wd: np.ndarray  # (W,) N s/m
    wside: np.ndarray  # (W,) +1 or -1


_INT_FIELDS = ("parent", "pair_i", "pair_j", "free", "ckind", "wlink")


def pack(km: KernelModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flatten ``km`` into ``(fp, ip, tag)`` for the kernels: ``unpack(fp, ip)`` gives it back,
    and ``tag`` is :func:`size_tag` of its joint count."""
    header = [len(km.parent), len(km.pair_i), km.cc.shape[0], len(km.wlink)]
    ints = [np.ravel(getattr(km, f)).astype(np.int64) for f in _INT_FIELDS]
    floats = [
        np.ravel(getattr(km, f)).astype(np.float64)
        for f in KernelModel._fields
        if f not in _INT_FIELDS
    ]
    ip = np.concatenate([np.asarray(header, dtype=np.int64)] + ints)
    fp = np.concatenate(floats)
    return fp, ip, size_tag(len(km.parent))


@njit(cache=True, error_model="numpy")
def unpack(fp, ip):
    """The :class:`KernelModel` of ``(fp, ip)``, as views (inverse of :func:`pack`)."""
    n, npair, E, nw = ip[0], ip[1], ip[2], ip[3]
    o = 4
    parent = ip[o : o + n]
    o += n
    pair_i = ip[o : o + npair]
    o += npair
    pair_j = ip[o : o + npair]
    o += npair
    free = ip[o : o + n] != 0
    o += n
    ckind = ip[o : o + E]
    o += E
    wlink = ip[o : o + nw]
    f = 0
    h = fp[f : f + n * n].reshape((n, n))
    f += n * n
    pair_h = fp[f : f + npair]
    f += npair
    beta = fp[f : f + n]
    f += n
    kd = fp[f : f + n]
    f += n
    qrest = fp[f : f + n]
    f += n
    D = fp[f : f + n * n].reshape((n, n))
    f += n * n
    cc = fp[f : f + E * n].reshape((E, n))
    f += E * n
    crest = fp[f : f + E]
    f += E
    ck = fp[f : f + E]
    f += E
    cpar = fp[f : f + E]
    f += E
    clo = fp[f : f + E]
    f += E
    chi = fp[f : f + E]
    f += E
    wangle = fp[f : f + nw]
    f += nw
    wradius = fp[f : f + nw]
    f += nw
    wk = fp[f : f + nw]
    f += nw
    wd = fp[f : f + nw]
    f += nw
    wside = fp[f : f + nw]
    return KernelModel(
        parent=parent,
        h=h,
        pair_i=pair_i,
        pair_j=pair_j,
        pair_h=pair_h,
        beta=beta,
        kd=kd,
        qrest=qrest,
        D=D,
        free=free,
        cc=cc,
        crest=crest,
        ck=ck,
        ckind=ckind,
        cpar=cpar,
        clo=clo,
        chi=chi,
        wlink=wlink,
        wangle=wangle,
        wradius=wradius,
        wk=wk,
        wd=wd,
        wside=wside,
    )


@njit(cache=True, inline="always", error_model="numpy")
def _phi(kind: int, par: float, d: float) -> float:
    """``phi(delta)`` of the built-in coupling models (coupling.py; ``par`` the shape constant)."""
    if kind == 0:  # linear
        return 0.5 * d * d
    if kind == 1:  # distance: par = 2 L1 L2 / 3
        return par * (1.0 - math.cos(d))
    if kind == 2:  # rejection: par = (L1^2 + L2^2) / 3
        s = math.sin(d)
        return par * s * s
    t = math.tan(d)  # neo-Hookean: phi = tan^2
    return t * t


@njit(cache=True, inline="always", error_model="numpy")
def _dphi(kind: int, par: float, d: float) -> float:
    if kind == 0:
        return d
    if kind == 1:
        return par * math.sin(d)
    if kind == 2:
        return par * math.sin(2.0 * d)
    t = math.tan(d)
    return 2.0 * t * (1.0 + t * t)


@njit(cache=True, inline="always", error_model="numpy")
def _ddphi(kind: int, par: float, d: float) -> float:
    if kind == 0:
        return 1.0
    if kind == 1:
        return par * math.cos(d)
    if kind == 2:
        return 2.0 * par * math.cos(2.0 * d)
    t = math.tan(d)
    sec2 = 1.0 + t * t
    return 2.0 * sec2 * sec2 + 4.0 * t * t * sec2


@njit(cache=True, inline="always", error_model="numpy")
def _to_joint_space(P, W, r):
    """``W <- T^T W T`` (n, n) and ``r <- T^T r`` (n,) in place: from absolute link angles to
    joint coordinates, by subtree sums (parents come before their children)."""
    n = r.shape[0]
    parent = P.parent
    for k in range(n - 1, -1, -1):
        p = parent[k]
        if p >= 0:
            r[p] += r[k]
            for i in range(n):
                W[i, p] += W[i, k]
    for k in range(n - 1, -1, -1):
        p = parent[k]
        if p >= 0:
            for j in range(n):
                W[p, j] += W[k, j]


@njit(cache=True, inline="always", error_model="numpy")
def _absolute(P, q, qd, theta, omega, n):
    """Absolute link angles and rates ``theta = T q``, ``omega = T q'`` of the first ``n``
    joints."""
    parent = P.parent
    for i in range(n):
        p = parent[i]
        if p >= 0:
            theta[i] = q[i] + theta[p]
            omega[i] = qd[i] + omega[p]
        else:
            theta[i] = q[i]
            omega[i] = qd[i]


@njit(cache=True, inline="always", error_model="numpy")
def _ldl_solve(W, r, out, n):
    """Solve ``W out = r`` for a symmetric positive definite ``W`` (n, n) by ``W = L diag(d) L^T``,
    factored in place (no square roots; the reciprocals ``1/d`` are kept on the diagonal, so the
    solve divides only ``n`` times). Returns False (and leaves ``out`` undefined) when ``W`` is not
    positive definite."""
    for j in range(n):
        d = W[j, j]
        for k in range(j):
            d -= W[j, k] * W[k, j]
        if not d > 0.0:
            return False
        inv = 1.0 / d
        W[j, j] = inv
        for i in range(j + 1, n):
            s = W[i, j]
            for k in range(j):
                s -= W[i, k] * W[k, j]
            W[j, i] = s  # the upper triangle keeps L_ij d_j
            W[i, j] = s * inv  # the lower triangle L_ij
    for i in range(n):
        s = r[i]
        for k in range(i):
            s -= W[i, k] * out[k]
        out[i] = s
    for i in range(n - 1, -1, -1):
        s = out[i] * W[i, i]
        for k in range(i + 1, n):
            s -= W[k, i] * out[k]
        out[i] = s
    return True


@njit(cache=True, inline="always", error_model="numpy")
def accel(q, qd, u, P, qdd, theta, omega, W, r, n=-1):
    """Joint accelerations ``qdd`` (n,) from ``M qdd = u - C qd - G - F_K - D qd + J_c^T f_c``.

    ``theta``, ``omega`` (n,), ``W`` (n, n) and ``r`` (n,) are scratch arrays. Locked joints
    (``P.free[i] == False``) get ``qdd = 0``. ``n``: the joint count when the caller knows it
    at compile time (see :func:`size_tag`), else -1 (``q.shape[0]``). Inlined into its callers,
    so that a constant ``n`` unrolls its loops.
    """
    if n < 0:
        n = q.shape[0]
    h = P.h
    beta = P.beta
    _absolute(P, q, qd, theta, omega, n)
    # In absolute angles: H_ij = h_ij cos(theta_i - theta_j); the velocity product and gravity
    # terms are b_i = sum_j h_ij sin(theta_i - theta_j) omega_j^2 + beta_i cos(theta_i).
    # Only the pairs (i < j) with h_ij != 0 are visited.
    for i in range(n):
        for j in range(n):
            W[i, j] = 0.0
        W[i, i] = h[i, i]
        r[i] = -beta[i] * math.cos(theta[i]) if beta[i] != 0.0 else 0.0
    pair_i, pair_j, pair_h = P.pair_i, P.pair_j, P.pair_h
    for e in range(pair_i.shape[0]):
        i = pair_i[e]
        j = pair_j[e]
        dth = theta[i] - theta[j]
        hc = pair_h[e] * math.cos(dth)
        hs = pair_h[e] * math.sin(dth)
        W[i, j] = hc
        W[j, i] = hc
        r[i] -= hs * omega[j] * omega[j]
        r[j] += hs * omega[i] * omega[i]
    # Walls: a one-sided spring-damper on a link's absolute angle (force at radius r).
    wlink, wside, wradius = P.wlink, P.wside, P.wradius
    for w in range(wlink.shape[0]):
        j = wlink[w]
        pen = wside[w] * (theta[j] - P.wangle[w]) * wradius[w]
        if pen > 0.0:
            f = P.wk[w] * pen + P.wd[w] * wside[w] * omega[j] * wradius[w]
            if f > 0.0:
                r[j] -= wside[w] * wradius[w] * f
    # To joint coordinates, theta = T q: M = T^T H T and r_q = T^T r_theta (subtree sums; as
    # _to_joint_space, written out here because the call cost the hot loop a factor of two).
    parent = P.parent
    for k in range(n - 1, -1, -1):
        p = parent[k]
        if p >= 0:
            r[p] += r[k]
            for i in range(n):
                W[i, p] += W[i, k]
    for k in range(n - 1, -1, -1):
        p = parent[k]
        if p >= 0:
            for j in range(n):
                W[p, j] += W[k, j]
    # Joint springs, viscous damping, input.
    kd, qrest, D = P.kd, P.qrest, P.D
    for i in range(n):
        acc = r[i] + u[i] - kd[i] * (q[i] - qrest[i])
        for j in range(n):
            acc -= D[i, j] * qd[j]
        r[i] = acc
    # Coupling elements: F = k phi'(delta) c.
    cc, crest, ck = P.cc, P.crest, P.ck
    for e in range(cc.shape[0]):
        d = -crest[e]
        for i in range(n):
            d += cc[e, i] * q[i]
        f = ck[e] * _dphi(P.ckind[e], P.cpar[e], d)
        for i in range(n):
            r[i] -= f * cc[e, i]
    # Locked joints: drop their rows and columns (qdd = 0 there).
    free = P.free
    for i in range(n):
        if not free[i]:
            r[i] = 0.0
            for j in range(n):
                W[i, j] = 0.0
                W[j, i] = 0.0
            W[i, i] = 1.0
    if not _ldl_solve(W, r, qdd, n):
        for i in range(n):
            qdd[i] = math.nan  # a mass matrix that is not positive definite: a diverged state


MAX_UNROLLED = 8  # the largest tree with its own specialization (see size_tag)


def size_tag(n: int) -> np.ndarray:
    """The ``tag`` argument of the integrating kernels for a model of ``n`` joints: an empty array
    whose number of dimensions is ``n`` (for ``n <= MAX_UNROLLED``; else 0). Numba compiles one
    specialization per argument type, and an array's ``ndim`` is part of its type: so each tree
    size gets its own machine code with ``n`` a constant, its loops unrolled (twice as fast for
    the finger as the same code with ``n`` read at run time). Sizes above ``MAX_UNROLLED`` share
    one specialization that reads ``n`` from the state."""
    return np.empty((0,) * n if 0 < n <= MAX_UNROLLED else ())


@njit(cache=True, inline="always", error_model="numpy")
def _size(tag, x):
    """``n`` of a kernel call: the tag's (a compile-time constant) or, untagged, ``x.shape[0]``."""
    return tag.ndim if tag.ndim > 0 else x.shape[0]


@njit(cache=True, error_model="numpy")
def _rk4_one(x, u, dt, nsub, P, S, tag):
    """``nsub`` RK4 steps of ``dt`` on one state ``x`` (2n,); ``S`` (4, max(n, 3), n) is scratch;
    ``tag`` from :func:`size_tag`. The four stages run in one loop, so that :func:`accel` is
    inlined once (compile time), with weights 1, 2, 2, 1 and the next stage at dt/2, dt/2, dt."""
    n = _size(tag, u)
    q, v, a = S[0, 0], S[0, 1], S[0, 2]
    theta, omega, r = S[1, 0], S[1, 1], S[1, 2]
    W = S[2]
    sq, sv = S[3, 0], S[3, 1]  # the weighted sums of the stages' rates
    for _ in range(nsub):
        for i in range(n):
            q[i] = x[i]
            v[i] = x[n + i]
            sq[i] = 0.0
            sv[i] = 0.0
        for stage in range(4):
            accel(q, v, u, P, a, theta, omega, W, r, n)
            w = 2.0 if stage == 1 or stage == 2 else 1.0
            c = dt if stage == 2 else 0.5 * dt
            for i in range(n):
                sq[i] += w * v[i]
                sv[i] += w * a[i]
                q[i] = x[i] + c * v[i]
                v[i] = x[n + i] + c * a[i]
        for i in range(n):
            x[i] += dt / 6.0 * sq[i]
            x[n + i] += dt / 6.0 * sv[i]


@njit(cache=True, error_model="numpy")
def _integrate_rows(X, U, start, stop, dt, nsub, P, tag):
    n = U.shape[1]
    S = np.empty((4, max(n, 3), n))
    for b in range(start, stop):
        _rk4_one(X[b], U[b], dt, nsub, P, S, tag)


@njit(cache=True, error_model="numpy")
def rk4_serial(X, U, dt, nsub, fp, ip, tag):
    """Advance every row of ``X`` (B, 2n) = (q, qd) by ``nsub`` RK4 steps of ``dt`` s, in place,
    with the generalized input ``U`` (B, n) held constant; ``tag``: ``size_tag(n)``."""
    _integrate_rows(X, U, 0, X.shape[0], dt, nsub, unpack(fp, ip), tag)


@njit(cache=True, inline="always", error_model="numpy")
def _chunk(c, nchunks, B):
    """Rows ``[start, stop)`` of chunk ``c`` when ``B`` rows are split in ``nchunks``."""
    size = (B + nchunks - 1) // nchunks
    start = c * size
    return start, min(B, start + size)


@njit(cache=True, error_model="numpy")
def _rk4_chunk(X, U, dt, nsub, fp, ip, tag, c, nchunks):
    start, stop = _chunk(c, nchunks, X.shape[0])
    if start < stop:
        _integrate_rows(X, U, start, stop, dt, nsub, unpack(fp, ip), tag)


@njit(cache=True, parallel=True, error_model="numpy")
def rk4_parallel(X, U, dt, nsub, fp, ip, tag, nchunks):
    """:func:`rk4_serial` with the batch split in ``nchunks`` chunks over threads (rows are
    independent, so the result does not depend on the split). Each chunk unpacks the model
    itself: a NamedTuple does not cross into a parallel loop's body."""
    for c in prange(nchunks):
        _rk4_chunk(X, U, dt, nsub, fp, ip, tag, c, nchunks)


@njit(cache=True, error_model="numpy")
def _diag_row(x, P, theta, omega, delta, force):
    """Energy (J) of one state ``x`` (2n,); writes its coupling ``delta`` (E,) and wall
    ``force`` (W,)."""
    n = P.parent.shape[0]
    _absolute(P, x[:n], x[n:], theta, omega, n)
    h, beta, kd, qrest = P.h, P.beta, P.kd, P.qrest
    e = 0.0
    for i in range(n):
        e += beta[i] * math.sin(theta[i])
        e += 0.5 * kd[i] * (x[i] - qrest[i]) ** 2
        for j in range(n):
            e += 0.5 * h[i, j] * math.cos(theta[i] - theta[j]) * omega[i] * omega[j]
    cc, crest = P.cc, P.crest
    for c in range(cc.shape[0]):
        d = -crest[c]
        for i in range(n):
            d += cc[c, i] * x[i]
        delta[c] = d
        e += P.ck[c] * _phi(P.ckind[c], P.cpar[c], d)
    wlink, wside, wradius = P.wlink, P.wside, P.wradius
    for w in range(wlink.shape[0]):
        j = wlink[w]
        pen = wside[w] * (theta[j] - P.wangle[w]) * wradius[w]
        f = 0.0
        if pen > 0.0:
            f = P.wk[w] * pen + P.wd[w] * wside[w] * omega[j] * wradius[w]
            if f < 0.0:
                f = 0.0
            e += 0.5 * P.wk[w] * pen * pen
        force[w] = f
    return e


@njit(cache=True, error_model="numpy")
def diagnostics(X, fp, ip, tag, energy, delta, force):
    """Per row of ``X`` (B, 2n): total mechanical ``energy`` (B,) in J (contact potential
    included), coupling ``delta`` (B, E) in rad, and wall normal ``force`` (B, W) in N."""
    P = unpack(fp, ip)
    n = X.shape[1] // 2
    theta = np.empty(n)
    omega = np.empty(n)
    for b in range(X.shape[0]):
        energy[b] = _diag_row(X[b], P, theta, omega, delta[b], force[b])


# ---------------------------------------------------------------------------------------------
# One env control step, fused: clip the action, integrate, check, measure, score, into the
# columns of ``out`` (B, width) that ``cols`` names (``step_contract.StepLayout.offsets``:
# [obs_dim, tau, energy, reward, r_error, r_velocity, r_torque, status, force, delta, width]).
# ``sp`` = [physics step h (s), nsub, force_task, w_error, w_velocity, w_torque,
#           torque_limit (m), actuated (m)] (:func:`pack_step`).


def pack_step(
    h: float,
    substeps: int,
    force_task: bool,
    weights: dict,
    torque_limit: np.ndarray,
    actuated: tuple,
) -> np.ndarray:
    """The env step's parameters ``sp`` (see the comment above)."""
    return np.concatenate(
        [
            [h, substeps, float(force_task), weights["error"], weights["velocity"]],
            [weights["torque"]],
            np.asarray(torque_limit, dtype=np.float64),
            np.asarray(actuated, dtype=np.float64),
        ]
    )


@njit(cache=True, error_model="numpy")
def _env_rows(X, act, ext, goal, ref, out, P, sp, cols, tag, start, stop):
    n = tag.ndim if tag.ndim > 0 else X.shape[1] // 2
    m = act.shape[1]
    E = P.cc.shape[0]
    dt = sp[0]
    nsub = int(sp[1])
    force_task = sp[2] != 0.0
    w_err, w_vel, w_tau = sp[3], sp[4], sp[5]
    lim = sp[6 : 6 + m]
    aidx = sp[6 + m : 6 + 2 * m]
    c_tau, c_energy, c_reward = cols[1], cols[2], cols[3]
    c_rerr, c_rvel, c_rtau, c_status = cols[4], cols[5], cols[6], cols[7]
    c_force, c_delta, c_end = cols[8], cols[9], cols[10]
    vlo, vhi = P.clo, P.chi
    g = goal.shape[1]
    S = np.empty((4, max(n, 3), n))
    u = np.empty(n)
    prev = np.empty(2 * n)
    theta = np.empty(n)
    omega = np.empty(n)
    for b in range(start, stop):
        x = X[b]
        row = out[b]
        for i in range(n):
            u[i] = ext[b, i]
        r_tau = 0.0
        for k in range(m):
            t = min(max(act[b, k], -lim[k]), lim[k])
            row[c_tau + k] = t
            u[int(aidx[k])] += t
            r_tau += (t / lim[k]) ** 2
        for i in range(2 * n):
            prev[i] = x[i]
        _rk4_one(x, u, dt, nsub, P, S, tag)
        force = row[c_force:c_delta]
        delta = row[c_delta:c_end]
        status = 0.0
        finite = True
        for i in range(2 * n):
            if not math.isfinite(x[i]):
                finite = False
        energy = _diag_row(x, P, theta, omega, delta, force) if finite else math.nan
        if not math.isfinite(energy):
            status = 1.0
            for i in range(2 * n):
                x[i] = prev[i]
            energy = _diag_row(x, P, theta, omega, delta, force)
        else:
            for e in range(E):
                if not (delta[e] > vlo[e] and delta[e] < vhi[e]):
                    status = 2.0 + e
                    break
        for i in range(2 * n):
            row[i] = x[i]
        for i in range(g):
            row[2 * n + i] = goal[b, i]
        r_err = 0.0
        if force_task:
            r_err = (force[0] - ref[b, 0]) ** 2
        else:
            for k in range(m):
                r_err += (x[int(aidx[k])] - ref[b, k]) ** 2
        r_vel = 0.0
        for i in range(n):
            r_vel += x[n + i] * x[n + i]
        row[c_energy] = energy
        row[c_rerr] = -w_err * r_err
        row[c_rvel] = -w_vel * r_vel
        row[c_rtau] = -w_tau * r_tau
        row[c_reward] = row[c_rerr] + row[c_rvel] + row[c_rtau]
        row[c_status] = status


@njit(cache=True, error_model="numpy")
def _actions_finite(act):
    for b in range(act.shape[0]):
        for k in range(act.shape[1]):
            if not math.isfinite(act[b, k]):
                return False
    return True


@njit(cache=True, error_model="numpy")
def env_step_serial(X, act, ext, goal, ref, out, fp, ip, tag, sp, cols):
    """One control step of every row (see the layout above). Returns False, touching nothing,
    when an action is not finite."""
    if not _actions_finite(act):
        return False
    _env_rows(X, act, ext, goal, ref, out, unpack(fp, ip), sp, cols, tag, 0, X.shape[0])
    return True


@njit(cache=True, error_model="numpy")
def _env_chunk(X, act, ext, goal, ref, out, fp, ip, tag, sp, cols, c, nchunks):
    start, stop = _chunk(c, nchunks, X.shape[0])
    if start < stop:
        _env_rows(X, act, ext, goal, ref, out, unpack(fp, ip), sp, cols, tag, start, stop)


@njit(cache=True, parallel=True, error_model="numpy")
def env_step_parallel(X, act, ext, goal, ref, out, fp, ip, tag, sp, cols, nchunks):
    """:func:`env_step_serial` with the rows split in ``nchunks`` chunks over threads (each chunk
    unpacks the model itself, as in :func:`rk4_parallel`)."""
    if not _actions_finite(act):
        return False
    for c in prange(nchunks):
        _env_chunk(X, act, ext, goal, ref, out, fp, ip, tag, sp, cols, c, nchunks)
    return True


# ---------------------------------------------------------------------------------------------
# Static equilibrium of the unactuated joints (equilibrium.py documents the method, Newton on the
# potential U_G + U_K with an Armijo line search inside the valid range; this is its compiled form).


@njit(cache=True, error_model="numpy")
def _potential(q, P, theta):
    """``U_G + U_K`` (J) at ``q`` (n,), ``+inf`` outside a coupling model's valid range."""
    n = q.shape[0]
    parent = P.parent
    u = 0.0
    for i in range(n):
        p = parent[i]
        theta[i] = q[i] + (theta[p] if p >= 0 else 0.0)
        u += P.beta[i] * math.sin(theta[i]) + 0.5 * P.kd[i] * (q[i] - P.qrest[i]) ** 2
    cc = P.cc
    for e in range(cc.shape[0]):
        d = -P.crest[e]
        for i in range(n):
            d += cc[e, i] * q[i]
        if not (d > P.clo[e] and d < P.chi[e]):
            return math.inf
        u += P.ck[e] * _phi(P.ckind[e], P.cpar[e], d)
    return u if math.isfinite(u) else math.inf


@njit(cache=True, error_model="numpy")
def _potential_derivatives(q, P, theta, grad, H):
    """Gradient ``G + F_K`` (n,) and Hessian ``dG/dq + K`` (n, n) of the potential at ``q``."""
    n = q.shape[0]
    parent = P.parent
    for i in range(n):
        p = parent[i]
        theta[i] = q[i] + (theta[p] if p >= 0 else 0.0)
    for i in range(n):
        for j in range(n):
            H[i, j] = 0.0
        grad[i] = P.beta[i] * math.cos(theta[i])
        H[i, i] = -P.beta[i] * math.sin(theta[i])
    _to_joint_space(P, H, grad)
    cc = P.cc
    for i in range(n):
        grad[i] += P.kd[i] * (q[i] - P.qrest[i])
        H[i, i] += P.kd[i]
    for e in range(cc.shape[0]):
        d = -P.crest[e]
        for i in range(n):
            d += cc[e, i] * q[i]
        f = P.ck[e] * _dphi(P.ckind[e], P.cpar[e], d)
        k = P.ck[e] * _ddphi(P.ckind[e], P.cpar[e], d)
        for i in range(n):
            grad[i] += f * cc[e, i]
            for j in range(n):
                H[i, j] += k * cc[e, i] * cc[e, j]


@njit(cache=True, error_model="numpy")
def _newton_row(q, uidx, P, tol, max_iter, theta, grad, H, Hu, gu, step, qu0):
    """Newton on the unactuated entries ``uidx`` (k,) of one ``q`` (n,), in place; True when
    ``|G_u + dU_K/dq_u| <= tol (1 + max |q_u|)`` was met. The other arguments are scratch."""
    k = uidx.shape[0]
    U = _potential(q, P, theta)
    if not math.isfinite(U):
        return False
    for _ in range(max_iter + 1):
        _potential_derivatives(q, P, theta, grad, H)
        norm = 0.0
        scale = 0.0
        for a in range(k):
            gu[a] = grad[uidx[a]]
            norm += gu[a] * gu[a]
            scale = max(scale, abs(q[uidx[a]]))
        if math.sqrt(norm) <= tol * (1.0 + scale):
            return True
        curv = 0.0
        for a in range(k):
            row = 0.0
            for c in range(k):
                Hu[a, c] = H[uidx[a], uidx[c]]
                row += abs(Hu[a, c])
            curv = max(curv, row)
        if not _ldl_solve(Hu, gu, step, k):
            # not positive definite: a gradient step scaled by the largest curvature bound
            for a in range(k):
                step[a] = gu[a] / max(curv, 1e-9)
        slope = 0.0
        for a in range(k):
            step[a] = -step[a]
            slope += grad[uidx[a]] * step[a]
            qu0[a] = q[uidx[a]]
        alpha = 1.0
        for _ in range(60):
            for a in range(k):
                q[uidx[a]] = qu0[a] + alpha * step[a]
            U_trial = _potential(q, P, theta)
            if U_trial <= U + 1e-4 * alpha * slope + 1e-14 * (1.0 + abs(U)):
                break
            alpha *= 0.5
        U = _potential(q, P, theta)
    return False


@njit(cache=True, error_model="numpy")
def _newton_rows(Q, uidx, P, tol, max_iter, converged):
    n = Q.shape[1]
    k = uidx.shape[0]
    theta = np.empty(n)
    grad = np.empty(n)
    H = np.empty((n, n))
    Hu = np.empty((k, k))
    gu = np.empty(k)
    step = np.empty(k)
    qu0 = np.empty(k)
    for b in range(Q.shape[0]):
        converged[b] = _newton_row(Q[b], uidx, P, tol, max_iter, theta, grad, H, Hu, gu, step, qu0)


@njit(cache=True, error_model="numpy")
def equilibrium(Q, uidx, fp, ip, tag, tol, max_iter, converged):
    """Newton for ``q_u,eq`` on every row of ``Q`` (B, n), whose actuated entries hold
    ``qbar_a`` and unactuated entries ``uidx`` (k,) the start; solved in place. ``converged``
    (B,) says which rows met ``|G_u + dU_K/dq_u| <= tol (1 + max |q_u|)``."""
    _newton_rows(Q, uidx, unpack(fp, ip), tol, max_iter, converged)


@njit(cache=True, error_model="numpy")
def refine_equilibrium(Q, qbar, q_u_eq, aidx, uidx, fp, ip, tag, tol, max_iter):
    """A tracking step's warm start: row ``b`` of ``Q`` (B, n, scratch) gets ``qbar[b]`` (m,) at
    ``aidx`` and ``q_u_eq[b]`` (k,) at ``uidx``, then :func:`equilibrium`'s Newton. When every
    row converges, ``q_u_eq`` (B, k) takes the solutions and True is returned; else it is left
    as it was and False is returned (the caller then runs the full solver)."""
    B = Q.shape[0]
    for b in range(B):
        for a in range(aidx.shape[0]):
            Q[b, aidx[a]] = qbar[b, a]
        for a in range(uidx.shape[0]):
            Q[b, uidx[a]] = q_u_eq[b, a]
    converged = np.empty(B, dtype=np.bool_)
    _newton_rows(Q, uidx, unpack(fp, ip), tol, max_iter, converged)
    for b in range(B):
        if not converged[b]:
            return False
    for b in range(B):
        for a in range(uidx.shape[0]):
            q_u_eq[b, a] = Q[b, uidx[a]]
    return True


# ---------------------------------------------------------------------------------------------
# The testbed twin's effects (effects.py documents them; multibody.py has their NumPy form): the
# state is extended to [q (n), qd (n), z (nz), phi (nb), phid (nb), dissipated energy (1)] and
# the effects' parameters cross packed in one float array ``ep`` (``ModelEffects.pack``). These
# kernels are separate from the ideal ones above, which stay exactly as they were.


class EffectsKernel(NamedTuple):
    """:class:`~softrigid.envs.effects.ModelEffects` as arrays."""

    km: np.ndarray  # (nz,) Maxwell branch stiffness, N m/rad
    mtau: np.ndarray  # (nz,) relaxation time, s
    bj: np.ndarray  # (nb,) int, backlash joint
    hgap: np.ndarray  # (nb,) half the play, rad
    kg: np.ndarray  # (nb,) gear stiffness, N m/rad
    cg: np.ndarray  # (nb,) gear damping, N m s/rad
    jr: np.ndarray  # (nb,) rotor inertia, kg m^2
    fj: np.ndarray  # (nf,) int, friction joint
    fc: np.ndarray  # (nf,) Coulomb, N m
    fs: np.ndarray  # (nf,) break-away, N m
    fv: np.ndarray  # (nf,) viscous, N m s/rad


@njit(cache=True, error_model="numpy")
def unpack_effects(ep):
    """The :class:`EffectsKernel` of ``ep`` (``ModelEffects.pack``)."""
    nz, nb, nf = int(ep[0]), int(ep[1]), int(ep[2])
    o = 3
    km = ep[o : o + nz]
    o += nz
    mtau = ep[o : o + nz]
    o += nz
    bj = ep[o : o + nb].astype(np.int64)
    o += nb
    hgap = ep[o : o + nb]
    o += nb
    kg = ep[o : o + nb]
    o += nb
    cg = ep[o : o + nb]
    o += nb
    jr = ep[o : o + nb]
    o += nb
    fj = ep[o : o + nf].astype(np.int64)
    o += nf
    fc = ep[o : o + nf]
    o += nf
    fs = ep[o : o + nf]
    o += nf
    fv = ep[o : o + nf]
    return EffectsKernel(km, mtau, bj, hgap, kg, cg, jr, fj, fc, fs, fv)


@njit(cache=True, inline="always", error_model="numpy")
def _gear(F, k, tw, twd):
    """``(tau_g, engaged, dead-zone twist)`` of gear train ``k`` at twist ``tw`` and rate
    ``twd``."""
    hb = F.hgap[k]
    if tw > hb:
        dz = tw - hb
    elif tw < -hb:
        dz = tw + hb
    else:
        return 0.0, False, 0.0
    return F.kg[k] * dz + F.cg[k] * twd, True, dz


@njit(cache=True, inline="always", error_model="numpy")
def _fx_rates(q, v, xs, u, P, F, fsign, a, ue, tg, rs, theta, omega, W, r, n):
    """Rates ``rs`` (ns,) of the effects' states ``xs`` (ns,) and the joint accelerations ``a``
    (n,) at ``(q, v)`` under the input ``u`` (n,), each friction joint's Coulomb force against
    the direction ``fsign`` (nf,; 0: none; 2: held); ``ue`` (n,), ``tg`` (nb,) are scratch.
    The caller finishes the rates: a held joint's ``a`` is 0, and a rotor's twist rate
    ``rs[nz + nb + k]`` is the rotor's acceleration less its link's ``a``."""
    nz = F.km.shape[0]
    nb = F.bj.shape[0]
    for i in range(n):
        ue[i] = u[i]
    wdot = 0.0
    cc, crest = P.cc, P.crest
    for e in range(nz):
        d = -crest[e]
        for i in range(n):
            d += cc[e, i] * q[i]
        s = d - xs[e]
        f = F.km[e] * s
        for i in range(n):
            ue[i] -= f * cc[e, i]
        rs[e] = s / F.mtau[e]
        wdot += f * s / F.mtau[e]
    for k in range(nb):
        j = F.bj[k]
        twd = xs[nz + nb + k]
        t, engaged, _ = _gear(F, k, xs[nz + k], twd)
        tg[k] = t
        ue[j] += t - u[j]
        if engaged:
            wdot += F.cg[k] * twd * twd
    for k in range(F.fj.shape[0]):
        j = F.fj[k]
        sk = fsign[k] if fsign[k] != 2.0 else 0.0
        ue[j] -= F.fv[k] * v[j] + sk * F.fc[k]
        wdot += F.fv[k] * v[j] * v[j] + sk * F.fc[k] * v[j]
    for k in range(nb):
        j = F.bj[k]
        rs[nz + k] = xs[nz + nb + k]
        rs[nz + nb + k] = (u[j] - tg[k]) / F.jr[k]  # the rotor's; the caller subtracts q_j''
    rs[nz + 2 * nb] = wdot
    # Nothing reads ``a`` here after this: a read of it at a run-time index made the whole RK4
    # loop three times slower (the caller reads it at the unrolled joint index instead).
    accel(q, v, ue, P, a, theta, omega, W, r, n)


@njit(cache=True, inline="always", error_model="numpy")
def _mass_diag(P, q, j, theta, n):
    """``M_jj`` at ``q``: the sum of ``h_ab cos(theta_a - theta_b)`` over the links ``a, b`` that
    joint ``j`` moves (its subtree)."""
    parent = P.parent
    for i in range(n):
        p = parent[i]
        theta[i] = q[i] + (theta[p] if p >= 0 else 0.0)
    m = 0.0
    for a in range(n):
        k = a
        while k >= 0 and k != j:
            k = parent[k]
        if k != j:
            continue
        for b in range(n):
            k = b
            while k >= 0 and k != j:
                k = parent[k]
            if k == j:
                m += P.h[a, b] * math.cos(theta[a] - theta[b])
    return m


@njit(cache=True, error_model="numpy")
def _holding_torque(x, u, P, F, fsign, held, k, S, Z, n):
    """``M_jj q_j''`` of friction joint ``k`` at rest in state ``x`` with no Coulomb force on it:
    the torque its friction must hold (``M_jj`` the diagonal entry; exact when joint ``j``'s row
    of ``M`` has no other entry, as on the testbed). Not inlined: it runs only from rest."""
    q, v, a = S[0, 0], S[0, 1], S[0, 2]
    theta, omega, r = S[1, 0], S[1, 1], S[1, 2]
    W = S[2]
    xs, rs, ue, tg = Z[0], Z[1], Z[3], Z[4]
    ns = x.shape[0] - 2 * n
    for i in range(n):
        q[i] = x[i]
        v[i] = x[n + i]
    for i in range(ns):
        xs[i] = x[2 * n + i]
    _fx_rates(q, v, xs, u, P, F, fsign, a, ue, tg, rs, theta, omega, W, r, n)
    j = F.fj[k]
    for i in range(n):
        if held[i] != 0.0:
            a[i] = 0.0  # (a joint decided before this one: held)
    return _mass_diag(P, q, j, theta, n) * a[j]


@njit(cache=True, error_model="numpy")
def _rk4_fx_one(x, u, dt, nsub, P, F, S, Z, tag):
    """:func:`_rk4_one` on the extended state ``x`` (2n + ns,) with friction's stick-slip
    (docs/models.md, "Friction"), each sub-step: a friction joint at rest whose holding torque
    ``M_jj q_j''`` (the other forces, from rest) is within the break-away torque is locked for the
    sub-step; else Coulomb friction opposes its motion (or, from rest, the torque that starts
    it), and a sub-step that reverses its velocity ends it at rest. ``S`` (4, max(n, 3), n) and
    ``Z`` (8, 2n + ns) are scratch."""
    n = _size(tag, u)
    ns = x.shape[0] - 2 * n
    nz = F.km.shape[0]
    nb = F.bj.shape[0]
    nf = F.fj.shape[0]
    cw = 2 * n + nz + 2 * nb
    q, v, a = S[0, 0], S[0, 1], S[0, 2]
    theta, omega, r = S[1, 0], S[1, 1], S[1, 2]
    W = S[2]
    sq, sv = S[3, 0], S[3, 1]
    xs, rs, ss, ue = Z[0], Z[1], Z[2], Z[3]
    tg = Z[4]
    fsign = Z[5]
    held = Z[6]  # (n,) 1.0 for a joint stiction holds this sub-step
    rslot = Z[7]  # (n,) the rate slot of the rotor behind joint i, or -1
    for i in range(n):
        rslot[i] = -1.0
    for k in range(nb):
        rslot[F.bj[k]] = nz + nb + k
    for _ in range(nsub):
        for i in range(n):
            q[i] = x[i]
            v[i] = x[n + i]
            sq[i] = 0.0
            sv[i] = 0.0
        for i in range(ns):
            xs[i] = x[2 * n + i]
            ss[i] = 0.0
        for k in range(nf):
            v0 = x[n + F.fj[k]]
            fsign[k] = 1.0 if v0 > 0.0 else (-1.0 if v0 < 0.0 else 0.0)
        for i in range(n):
            held[i] = 0.0
        for k in range(nf):
            if fsign[k] == 0.0:
                hold = _holding_torque(x, u, P, F, fsign, held, k, S, Z, n)
                if abs(hold) <= F.fs[k]:
                    fsign[k] = 2.0  # stuck for this sub-step
                    held[F.fj[k]] = 1.0
                else:
                    fsign[k] = 1.0 if hold > 0.0 else -1.0
        for stage in range(4):
            _fx_rates(q, v, xs, u, P, F, fsign, a, ue, tg, rs, theta, omega, W, r, n)
            w = 2.0 if stage == 1 or stage == 2 else 1.0
            c = dt if stage == 2 else 0.5 * dt
            for i in range(n):
                ai = 0.0 if held[i] != 0.0 else a[i]
                slot = int(rslot[i])
                if slot >= 0:
                    rs[slot] -= ai
                sq[i] += w * v[i]
                sv[i] += w * ai
                q[i] = x[i] + c * v[i]
                v[i] = x[n + i] + c * ai
            for i in range(ns):
                ss[i] += w * rs[i]
                xs[i] = x[2 * n + i] + c * rs[i]
        for i in range(n):
            x[i] += dt / 6.0 * sq[i]
            x[n + i] += dt / 6.0 * sv[i]
        for i in range(ns):
            x[2 * n + i] += dt / 6.0 * ss[i]
        for k in range(nf):
            j = F.fj[k]
            if fsign[k] != 2.0 and fsign[k] * x[n + j] < 0.0:  # reversed by friction: at rest
                vj = x[n + j]
                x[cw] += 0.5 * _mass_diag(P, x, j, theta, n) * vj * vj
                for b in range(nb):
                    if F.bj[b] == j:  # the rotor keeps its own motion
                        x[2 * n + nz + nb + b] += vj
                x[n + j] = 0.0


@njit(cache=True, error_model="numpy")
def _fx_scratch(n, ns):
    return np.empty((4, max(n, 3), n)), np.empty((8, 2 * n + ns))


@njit(cache=True, error_model="numpy")
def _integrate_fx_rows(X, U, start, stop, dt, nsub, P, F, tag):
    n = U.shape[1]
    S, Z = _fx_scratch(n, X.shape[1] - 2 * n)
    for b in range(start, stop):
        _rk4_fx_one(X[b], U[b], dt, nsub, P, F, S, Z, tag)


@njit(cache=True, error_model="numpy")
def rk4_fx_serial(X, U, dt, nsub, fp, ip, tag, ep):
    """:func:`rk4_serial` with the effects ``ep`` on extended states ``X`` (B, 2n + ns)."""
    _integrate_fx_rows(X, U, 0, X.shape[0], dt, nsub, unpack(fp, ip), unpack_effects(ep), tag)


@njit(cache=True, error_model="numpy")
def _rk4_fx_chunk(X, U, dt, nsub, fp, ip, tag, ep, c, nchunks):
    start, stop = _chunk(c, nchunks, X.shape[0])
    if start < stop:
        P, F = unpack(fp, ip), unpack_effects(ep)
        _integrate_fx_rows(X, U, start, stop, dt, nsub, P, F, tag)


@njit(cache=True, parallel=True, error_model="numpy")
def rk4_fx_parallel(X, U, dt, nsub, fp, ip, tag, ep, nchunks):
    """:func:`rk4_fx_serial` split in ``nchunks`` chunks over threads."""
    for c in prange(nchunks):
        _rk4_fx_chunk(X, U, dt, nsub, fp, ip, tag, ep, c, nchunks)


@njit(cache=True, error_model="numpy")
def _diag_fx_row(x, P, F, theta, omega, delta, force):
    """:func:`_diag_row` plus the energy the effects store (the Maxwell springs, the gear
    springs, the rotors' kinetic energy)."""
    n = P.parent.shape[0]
    e = _diag_row(x, P, theta, omega, delta, force)
    nz = F.km.shape[0]
    nb = F.bj.shape[0]
    for c in range(nz):
        s = delta[c] - x[2 * n + c]
        e += 0.5 * F.km[c] * s * s
    for k in range(nb):
        j = F.bj[k]
        twd = x[2 * n + nz + nb + k]
        _, _, dz = _gear(F, k, x[2 * n + nz + k], twd)
        w = x[n + j] + twd
        e += 0.5 * F.kg[k] * dz * dz + 0.5 * F.jr[k] * w * w
    return e


@njit(cache=True, error_model="numpy")
def diagnostics_fx(X, fp, ip, tag, ep, energy, delta, force):
    """:func:`diagnostics` of extended states, the effects' stored energy included."""
    P = unpack(fp, ip)
    F = unpack_effects(ep)
    n = P.parent.shape[0]
    theta = np.empty(n)
    omega = np.empty(n)
    for b in range(X.shape[0]):
        energy[b] = _diag_fx_row(X[b], P, F, theta, omega, delta[b], force[b])


@njit(cache=True, inline="always", error_model="numpy")
def delivered_torque(t, mp):
    """``effects.delivered_torque`` of one commanded torque ``t`` (N m) with the motor curve
    ``mp`` (``MotorCurve.kernel_params``): to the current unit, clipped, then the e-Manual curve."""
    units = math.floor(t / mp[0] / mp[1] + 0.5)
    units = min(max(units, -mp[2]), mp[2])
    current = units * mp[1]
    lin = max(abs(current) - mp[4], 0.0) / mp[3]
    knee = mp[5]
    span = mp[6] - knee
    if lin > knee:
        lin = knee + span * math.tanh((lin - knee) / span)
    if current > 0.0:
        return lin
    if current < 0.0:
        return -lin
    return 0.0


@njit(cache=True, error_model="numpy")
def _env_fx_rows(X, act, ext, goal, ref, out, dlv, P, F, mp, sn, sp, cols, tag, start, stop):
    """:func:`_env_rows` with the effects: the motor curve ``mp`` (empty: none) between the
    clipped action and the joint (the delivered torque into ``dlv`` (B, m)), the extended state,
    the effects' energy, and the sensing ``sn`` = [latency (1: observe the state at the step's
    start), quantize (1: on the grids), velocity grid (rad/s), angle grid of each joint (n, rad)]
    (``effects.sensing_params``; empty: the true state)."""
    n = tag.ndim if tag.ndim > 0 else P.parent.shape[0]
    m = act.shape[1]
    E = P.cc.shape[0]
    width = X.shape[1]
    ns = width - 2 * n
    dt = sp[0]
    nsub = int(sp[1])
    force_task = sp[2] != 0.0
    w_err, w_vel, w_tau = sp[3], sp[4], sp[5]
    lim = sp[6 : 6 + m]
    aidx = sp[6 + m : 6 + 2 * m]
    motor = mp.shape[0] > 0
    late = sn.shape[0] > 0 and sn[0] != 0.0
    grid = sn.shape[0] > 0 and sn[1] != 0.0
    c_tau, c_energy, c_reward = cols[1], cols[2], cols[3]
    c_rerr, c_rvel, c_rtau, c_status = cols[4], cols[5], cols[6], cols[7]
    c_force, c_delta, c_end = cols[8], cols[9], cols[10]
    vlo, vhi = P.clo, P.chi
    g = goal.shape[1]
    S, Z = _fx_scratch(n, ns)
    u = np.empty(n)
    prev = np.empty(width)
    theta = np.empty(n)
    omega = np.empty(n)
    for b in range(start, stop):
        x = X[b]
        row = out[b]
        for i in range(n):
            u[i] = ext[b, i]
        r_tau = 0.0
        for k in range(m):
            t = min(max(act[b, k], -lim[k]), lim[k])
            row[c_tau + k] = t
            d = delivered_torque(t, mp) if motor else t
            dlv[b, k] = d
            u[int(aidx[k])] += d
            r_tau += (t / lim[k]) ** 2
        for i in range(width):
            prev[i] = x[i]
        _rk4_fx_one(x, u, dt, nsub, P, F, S, Z, tag)
        force = row[c_force:c_delta]
        delta = row[c_delta:c_end]
        status = 0.0
        finite = True
        for i in range(width):
            if not math.isfinite(x[i]):
                finite = False
        energy = _diag_fx_row(x, P, F, theta, omega, delta, force) if finite else math.nan
        if not math.isfinite(energy):
            status = 1.0
            for i in range(width):
                x[i] = prev[i]
            energy = _diag_fx_row(x, P, F, theta, omega, delta, force)
        else:
            for e in range(E):
                if not (delta[e] > vlo[e] and delta[e] < vhi[e]):
                    status = 2.0 + e
                    break
        src = prev if late else x
        for i in range(2 * n):
            row[i] = src[i]
        if grid:
            for i in range(2 * n):
                res = sn[3 + i] if i < n else sn[2]
                if res > 0.0:
                    row[i] = res * math.floor(row[i] / res + 0.5)
        for i in range(g):
            row[2 * n + i] = goal[b, i]
        r_err = 0.0
        if force_task:
            r_err = (force[0] - ref[b, 0]) ** 2
        else:
            for k in range(m):
                r_err += (x[int(aidx[k])] - ref[b, k]) ** 2
        r_vel = 0.0
        for i in range(n):
            r_vel += x[n + i] * x[n + i]
        row[c_energy] = energy
        row[c_rerr] = -w_err * r_err
        row[c_rvel] = -w_vel * r_vel
        row[c_rtau] = -w_tau * r_tau
        row[c_reward] = row[c_rerr] + row[c_rvel] + row[c_rtau]
        row[c_status] = status


@njit(cache=True, error_model="numpy")
def env_step_fx_serial(X, act, ext, goal, ref, out, dlv, fp, ip, tag, sp, cols, ep, mp, sn):
    """:func:`env_step_serial` with the effects ``ep``, the motor curve ``mp`` and the sensing
    ``sn`` (each empty: none; see :func:`_env_fx_rows`) on extended states ``X`` (B, 2n + ns);
    the delivered torques go to ``dlv`` (B, m). The reward scores the true state."""
    if not _actions_finite(act):
        return False
    P, F = unpack(fp, ip), unpack_effects(ep)
    _env_fx_rows(X, act, ext, goal, ref, out, dlv, P, F, mp, sn, sp, cols, tag, 0, X.shape[0])
    return True


@njit(cache=True, error_model="numpy")
def _env_fx_chunk(X, act, ext, goal, ref, out, dlv, fp, ip, tag, sp, cols, ep, mp, sn, c, nc):
    start, stop = _chunk(c, nc, X.shape[0])
    if start < stop:
        P, F = unpack(fp, ip), unpack_effects(ep)
        _env_fx_rows(X, act, ext, goal, ref, out, dlv, P, F, mp, sn, sp, cols, tag, start, stop)


@njit(cache=True, parallel=True, error_model="numpy")
def env_step_fx_parallel(X, act, ext, goal, ref, out, dlv, fp, ip, tag, sp, cols, ep, mp, sn, nc):
    """:func:`env_step_fx_serial` split in ``nc`` chunks over threads."""
    if not _actions_finite(act):
        return False
    for c in prange(nc):
        _env_fx_chunk(X, act, ext, goal, ref, out, dlv, fp, ip, tag, sp, cols, ep, mp, sn, c, nc)
    return True
