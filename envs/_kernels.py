"""Compiled hot path: forward dynamics and fixed-step RK4 of a planar tree (numba, cached on disk).

The equations are those of :mod:`softrigid.envs.multibody` (which documents them and is the readable
NumPy form used by controllers and tests); this module evaluates the same model on one state at a
time, and loops over a leading batch axis, so the single and the batched envs share one compiled
path. Everything a kernel needs about a robot comes packed in two flat arrays, floats ``fp`` and integers
``ip``, built by :func:`pack` (two arguments instead of twenty keep the call from Python cheap);
inside, :func:`unpack` turns them back into the tuple

``P = (parent, h, pi, pj, ph, beta, kd, qrest, D, free, cc, crest, ck, ckind, cpar,
       wlink, wangle, wradius, wk, wd, wside)``
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


def pack(parent, h, pi, pj, ph, beta, kd, qrest, D, free, cc, crest, ck, ckind, cpar,
         wlink, wangle, wradius, wk, wd, wside):  # fmt: skip
    """Flatten the model arrays into ``(fp, ip)`` for the kernels (see :func:`unpack`)."""
    n = len(parent)
    header = [n, len(pi), cc.shape[0], len(wlink)]
    ints = [parent, pi, pj, free.astype(np.int64), ckind, wlink]
    floats = [h, ph, beta, kd, qrest, D, cc, crest, ck, cpar, wangle, wradius, wk, wd, wside]
    ip = np.concatenate(
        [np.asarray(header, dtype=np.int64)] + [np.ravel(a).astype(np.int64) for a in ints]
    )
    fp = np.concatenate([np.ravel(a).astype(np.float64) for a in floats])
    return fp, ip


@njit(cache=True, error_model="numpy")
def unpack(fp, ip):
    """The parameter tuple ``P`` as views into ``fp`` and ``ip`` (inverse of :func:`pack`)."""
    n, npair, E, nw = ip[0], ip[1], ip[2], ip[3]
    o = 4
    parent = ip[o : o + n]
    o += n
    pi = ip[o : o + npair]
    o += npair
    pj = ip[o : o + npair]
    o += npair
    free = ip[o : o + n] != 0
    o += n
    ckind = ip[o : o + E]
    o += E
    wlink = ip[o : o + nw]
    f = 0
    h = fp[f : f + n * n].reshape((n, n))
    f += n * n
    ph = fp[f : f + npair]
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
    wangle = fp[f : f + nw]
    f += nw
    wradius = fp[f : f + nw]
    f += nw
    wk = fp[f : f + nw]
    f += nw
    wd = fp[f : f + nw]
    f += nw
    wside = fp[f : f + nw]
    return (parent, h, pi, pj, ph, beta, kd, qrest, D, free, cc, crest, ck, ckind, cpar,
            wlink, wangle, wradius, wk, wd, wside)  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _dphi(kind: int, par: float, d: float) -> float:
    if kind == 0:  # linear
        return d
    if kind == 1:  # distance: par = 2 L1 L2 / 3
        return par * math.sin(d)
    if kind == 2:  # rejection: par = (L1^2 + L2^2) / 3
        return par * math.sin(2.0 * d)
    t = math.tan(d)  # neo-Hookean: phi = tan^2
    return 2.0 * t * (1.0 + t * t)


@njit(cache=True, inline="always", error_model="numpy")
def _phi(kind: int, par: float, d: float) -> float:
    if kind == 0:
        return 0.5 * d * d
    if kind == 1:
        return par * (1.0 - math.cos(d))
    if kind == 2:
        s = math.sin(d)
        return par * s * s
    t = math.tan(d)
    return t * t


@njit(cache=True, error_model="numpy")
def accel(q, qd, u, P, qdd, theta, omega, W, r):
    """Joint accelerations ``qdd`` (n,) from ``M qdd = u - C qd - G - F_K - D qd + J_c^T f_c``.

    ``theta``, ``omega`` (n,), ``W`` (n, n) and ``r`` (n,) are scratch arrays. Locked joints
    (``free[i] == False``) get ``qdd = 0``.
    """
    (parent, h, pi, pj, ph, beta, kd, qrest, D, free, cc, crest, ck, ckind, cpar,
     wlink, wangle, wradius, wk, wd, wside) = P  # fmt: skip
    n = q.shape[0]
    # Absolute link angles and rates: theta_i = q_i + theta_parent(i) (parents come first).
    for i in range(n):
        p = parent[i]
        if p >= 0:
            theta[i] = q[i] + theta[p]
            omega[i] = qd[i] + omega[p]
        else:
            theta[i] = q[i]
            omega[i] = qd[i]
    # In absolute angles: H_ij = h_ij cos(theta_i - theta_j); the velocity product and gravity
    # terms are b_i = sum_j h_ij sin(theta_i - theta_j) omega_j^2 + beta_i cos(theta_i).
    # Only the pairs (i < j) with h_ij != 0 are visited: (pi, pj, ph).
    for i in range(n):
        for j in range(n):
            W[i, j] = 0.0
        W[i, i] = h[i, i]
        r[i] = -beta[i] * math.cos(theta[i]) if beta[i] != 0.0 else 0.0
    for e in range(pi.shape[0]):
        i = pi[e]
        j = pj[e]
        dth = theta[i] - theta[j]
        hc = ph[e] * math.cos(dth)
        hs = ph[e] * math.sin(dth)
        W[i, j] = hc
        W[j, i] = hc
        r[i] -= hs * omega[j] * omega[j]
        r[j] += hs * omega[i] * omega[i]
    # Walls: a one-sided spring-damper on a link's absolute angle (force at radius r).
    for w in range(wlink.shape[0]):
        j = wlink[w]
        pen = wside[w] * (theta[j] - wangle[w]) * wradius[w]
        if pen > 0.0:
            f = wk[w] * pen + wd[w] * wside[w] * omega[j] * wradius[w]
            if f > 0.0:
                r[j] -= wside[w] * wradius[w] * f
    # To joint coordinates, theta = T q: M = T^T H T and r_q = T^T r_theta (subtree sums).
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
    for i in range(n):
        acc = r[i] + u[i] - kd[i] * (q[i] - qrest[i])
        for j in range(n):
            acc -= D[i, j] * qd[j]
        r[i] = acc
    # Coupling elements: F = k phi'(delta) c.
    for e in range(cc.shape[0]):
        d = -crest[e]
        for i in range(n):
            d += cc[e, i] * q[i]
        f = ck[e] * _dphi(ckind[e], cpar[e], d)
        for i in range(n):
            r[i] -= f * cc[e, i]
    # Locked joints: drop their rows and columns (qdd = 0 there).
    for i in range(n):
        if not free[i]:
            r[i] = 0.0
            for j in range(n):
                W[i, j] = 0.0
                W[j, i] = 0.0
            W[i, i] = 1.0
    # Cholesky solve of the (symmetric positive definite) mass matrix, in place in W.
    for j in range(n):
        s = W[j, j]
        for k in range(j):
            s -= W[j, k] * W[j, k]
        ljj = math.sqrt(s)
        W[j, j] = ljj
        for i in range(j + 1, n):
            s = W[i, j]
            for k in range(j):
                s -= W[i, k] * W[j, k]
            W[i, j] = s / ljj
    for i in range(n):
        s = r[i]
        for k in range(i):
            s -= W[i, k] * qdd[k]
        qdd[i] = s / W[i, i]
    for i in range(n - 1, -1, -1):
        s = qdd[i]
        for k in range(i + 1, n):
            s -= W[k, i] * qdd[k]
        qdd[i] = s / W[i, i]


@njit(cache=True, error_model="numpy")
def _rk4_one(x, u, dt, nsub, P, S):
    """``nsub`` RK4 steps of ``dt`` on one state ``x`` (2n,); ``S`` (13, n, n) is scratch."""
    n = u.shape[0]
    q = S[0, 0]
    theta = S[0, 2]
    omega = S[1, 0]
    r = S[1, 1]
    W = S[2]
    a1 = S[3, 0]
    a2 = S[3, 1]
    a3 = S[3, 2]
    a4 = S[4, 0]
    v1 = S[4, 1]
    v2 = S[4, 2]
    v3 = S[5, 0]
    v4 = S[5, 1]
    for _ in range(nsub):
        for i in range(n):
            q[i] = x[i]
            v1[i] = x[n + i]
        accel(q, v1, u, P, a1, theta, omega, W, r)
        for i in range(n):
            q[i] = x[i] + 0.5 * dt * v1[i]
            v2[i] = x[n + i] + 0.5 * dt * a1[i]
        accel(q, v2, u, P, a2, theta, omega, W, r)
        for i in range(n):
            q[i] = x[i] + 0.5 * dt * v2[i]
            v3[i] = x[n + i] + 0.5 * dt * a2[i]
        accel(q, v3, u, P, a3, theta, omega, W, r)
        for i in range(n):
            q[i] = x[i] + dt * v3[i]
            v4[i] = x[n + i] + dt * a3[i]
        accel(q, v4, u, P, a4, theta, omega, W, r)
        for i in range(n):
            x[i] += dt / 6.0 * (v1[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
            x[n + i] += dt / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])


@njit(cache=True, error_model="numpy")
def _integrate_rows(X, U, start, stop, dt, nsub, P):
    n = U.shape[1]
    S = np.empty((6, max(n, 3), n))
    for b in range(start, stop):
        _rk4_one(X[b], U[b], dt, nsub, P, S)


@njit(cache=True, error_model="numpy")
def rk4_serial(X, U, dt, nsub, fp, ip):
    """Advance every row of ``X`` (B, 2n) = (q, qd) by ``nsub`` RK4 steps of ``dt`` s, in place,
    with the generalized input ``U`` (B, n) held constant."""
    _integrate_rows(X, U, 0, X.shape[0], dt, nsub, unpack(fp, ip))


@njit(cache=True, inline="always", error_model="numpy")
def _chunk(c, nchunks, B):
    """Rows ``[start, stop)`` of chunk ``c`` when ``B`` rows are split in ``nchunks``."""
    size = (B + nchunks - 1) // nchunks
    start = c * size
    return start, min(B, start + size)


@njit(cache=True, parallel=True, error_model="numpy")
def rk4_parallel(X, U, dt, nsub, fp, ip, nchunks):
    """:func:`rk4_serial` with the batch split in ``nchunks`` chunks over threads (rows are
    independent, so the result does not depend on the split)."""
    P = unpack(fp, ip)
    for c in prange(nchunks):
        start, stop = _chunk(c, nchunks, X.shape[0])
        if start < stop:
            _integrate_rows(X, U, start, stop, dt, nsub, P)


@njit(cache=True, error_model="numpy")
def _diag_row(x, P, theta, omega, delta, force):
    """Energy (J) of one state ``x`` (2n,); writes its coupling ``delta`` (E,) and wall
    ``force`` (W,)."""
    (parent, h, pi, pj, ph, beta, kd, qrest, D, free, cc, crest, ck, ckind, cpar,
     wlink, wangle, wradius, wk, wd, wside) = P  # fmt: skip
    n = parent.shape[0]
    for i in range(n):
        p = parent[i]
        theta[i] = x[i] + (theta[p] if p >= 0 else 0.0)
        omega[i] = x[n + i] + (omega[p] if p >= 0 else 0.0)
    e = 0.0
    for i in range(n):
        e += beta[i] * math.sin(theta[i])
        e += 0.5 * kd[i] * (x[i] - qrest[i]) ** 2
        for j in range(n):
            e += 0.5 * h[i, j] * math.cos(theta[i] - theta[j]) * omega[i] * omega[j]
    for c in range(cc.shape[0]):
        d = -crest[c]
        for i in range(n):
            d += cc[c, i] * x[i]
        delta[c] = d
        e += ck[c] * _phi(ckind[c], cpar[c], d)
    for w in range(wlink.shape[0]):
        j = wlink[w]
        pen = wside[w] * (theta[j] - wangle[w]) * wradius[w]
        f = 0.0
        if pen > 0.0:
            f = wk[w] * pen + wd[w] * wside[w] * omega[j] * wradius[w]
            if f < 0.0:
                f = 0.0
            e += 0.5 * wk[w] * pen * pen
        force[w] = f
    return e


@njit(cache=True, error_model="numpy")
def diagnostics(X, fp, ip, energy, delta, force):
    """Per row of ``X`` (B, 2n): total mechanical ``energy`` (B,) in J (contact potential
    included), coupling ``delta`` (B, E) in rad, and wall normal ``force`` (B, W) in N."""
    P = unpack(fp, ip)
    n = X.shape[1] // 2
    theta = np.empty(n)
    omega = np.empty(n)
    for b in range(X.shape[0]):
        energy[b] = _diag_row(X[b], P, theta, omega, delta[b], force[b])


# ---------------------------------------------------------------------------------------------
# One env control step, fused: clip the action, integrate, check, measure, score. Rows of
# ``out`` (B, K) hold [obs (2n + g), tau (m), energy, reward, r_error, r_velocity, r_torque,
# status, force (W), delta (E)]; status 0 = fine, 1 = non-finite state (the state is put back to
# the last finite one), 2 + e = coupling e left its model's valid range.
# ``sp`` = [physics step h (s), nsub, force_task, w_error, w_velocity, w_torque, m, E,
#           torque_limit (m), actuated (m), valid_lo (E), valid_hi (E)].


@njit(cache=True, error_model="numpy")
def _env_rows(X, act, ext, goal, ref, out, P, sp, start, stop):
    n = X.shape[1] // 2
    dt = sp[0]
    nsub = int(sp[1])
    force_task = sp[2] != 0.0
    w_err, w_vel, w_tau = sp[3], sp[4], sp[5]
    m = int(sp[6])
    E = int(sp[7])
    lim = sp[8 : 8 + m]
    aidx = sp[8 + m : 8 + 2 * m]
    vlo = sp[8 + 2 * m : 8 + 2 * m + E]
    vhi = sp[8 + 2 * m + E : 8 + 2 * m + 2 * E]
    g = goal.shape[1]
    d = 2 * n + g
    W = out.shape[1] - d - m - 6 - E
    S = np.empty((6, max(n, 3), n))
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
            row[d + k] = t
            u[int(aidx[k])] += t
            r_tau += (t / lim[k]) ** 2
        for i in range(2 * n):
            prev[i] = x[i]
        _rk4_one(x, u, dt, nsub, P, S)
        force = row[d + m + 6 : d + m + 6 + W]
        delta = row[d + m + 6 + W :]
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
        row[d + m] = energy
        row[d + m + 2] = -w_err * r_err
        row[d + m + 3] = -w_vel * r_vel
        row[d + m + 4] = -w_tau * r_tau
        row[d + m + 1] = row[d + m + 2] + row[d + m + 3] + row[d + m + 4]
        row[d + m + 5] = status


@njit(cache=True, error_model="numpy")
def _actions_finite(act):
    for b in range(act.shape[0]):
        for k in range(act.shape[1]):
            if not math.isfinite(act[b, k]):
                return False
    return True


@njit(cache=True, error_model="numpy")
def env_step_serial(X, act, ext, goal, ref, out, fp, ip, sp):
    """One control step of every row (see the layout above). Returns False, touching nothing,
    when an action is not finite."""
    if not _actions_finite(act):
        return False
    _env_rows(X, act, ext, goal, ref, out, unpack(fp, ip), sp, 0, X.shape[0])
    return True


@njit(cache=True, parallel=True, error_model="numpy")
def env_step_parallel(X, act, ext, goal, ref, out, fp, ip, sp, nchunks):
    """:func:`env_step_serial` with the rows split in ``nchunks`` chunks over threads."""
    if not _actions_finite(act):
        return False
    P = unpack(fp, ip)
    for c in prange(nchunks):
        start, stop = _chunk(c, nchunks, X.shape[0])
        if start < stop:
            _env_rows(X, act, ext, goal, ref, out, P, sp, start, stop)
    return True
