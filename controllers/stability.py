"""The paper's sufficient gain conditions for the collocated PD regulator, checked rather than quoted.

:func:`check_stability` computes the bounds of Theorem 2's proof over sampled configurations of a
range (``lambda_max(M)``, ``gamma_C``, ``alpha_G``, ``alpha_dG``, ``alpha_GK``, ``Dhat``), the lower bounds
of eqs. (gamma) and (kp) on ``gamma_1`` and ``lambda_min(K_P + K_aa)`` under three readings of the
proof's cross term, the verdict, and the elastic-dominance test; :func:`lyapunov_counterexample` shows
where the proof's ``Vdot`` is positive when ``K_au != 0`` (the condition is sufficient, not necessary,
and there it does not prove convergence); :func:`numerical_check` checks the closed loop itself
(eigenvalues, a sampled basin); :func:`certify` runs all of it on a softrigid env as ``softrigid
certify`` does. The derivations and the gap: docs/stability.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from softrigid.envs.equilibrium import unactuated_equilibrium
from softrigid.envs.multibody import MultibodyModel
from softrigid.envs.validation import check_number

from .pd import CollocatedPD
from .policy import ObservationLayout, as_gain_matrix

__all__ = [
    "StabilityReport",
    "NumericalCheck",
    "LyapunovCounterexample",
    "certify",
    "check_stability",
    "kp_bound",
    "closed_loop_derivative",
    "closed_loop_jacobian",
    "paper_lyapunov",
    "paper_lyapunov_rate",
    "lyapunov_counterexample",
    "numerical_check",
]

#: basin estimate: a start has converged when every |q - q*| (rad) and |q'| (rad/s) is below this
BASIN_TOLERANCE = 1e-3
#: basin estimate: the horizon is this many time constants of the slowest mode, within the limits
BASIN_TIME_CONSTANTS = 12.0
BASIN_HORIZON_LIMITS = (2.0, 60.0)  # s
#: basin estimate: at most this many batched RK4 sub-steps (control steps x sub-steps). The explicit
#: integrator's sub-step shrinks with the fastest closed-loop mode (~ sqrt(stiffness)), so a very
#: stiff robot (a coupling of 1e6 N m/rad) would take minutes to hours; over the limit the basin
#: simulation is skipped with the reason in the report, the eigenvalues are still checked. At the
#: limit the simulation takes about 30 s on this project's 2-core machine.
BASIN_SUBSTEP_LIMIT = 200_000
#: the check's argument bounds: configurations sampled (the arrays are samples x n x n floats),
#: the range's half-width (rad; starts drawn in rest +- q_range); a gain's largest eigenvalue is
#: at most the controllers' own MAX_GAIN (``controllers.policy``)
MAX_SAMPLES = 1_000_000
MAX_Q_RANGE = 2 * math.pi


@dataclass(frozen=True)
class LyapunovCounterexample:
    """A state with ``q' = 0`` where the proof's ``Vdot`` is positive.

    ``q`` (n,) rad; ``e_a = q_a - qbar_a`` (m,) and ``e_u = q_u - q_u,eq`` (n - m,) rad; ``Vdot`` in
    J/s (the paper's ``V`` scaled as printed; at ``q' = 0`` it does not depend on ``gamma_1``),
    ``Vdot_closed_form`` the same from ``-2 e_a^T (K_P e_a + F_K,a(q) - F_K,a(qbar)) / s``, and
    ``eps_range``: every ``e_a = eps d`` with ``0 < eps < eps_range`` (this ``e_u``) has ``Vdot > 0``
    for the linear law.
    """

    qbar_a: list[float]
    q: list[float]
    e_a: list[float]
    e_u: list[float]
    Vdot: float
    Vdot_closed_form: float
    eps_range: float


@dataclass(frozen=True)
class NumericalCheck:
    """The closed loop itself, independent of the proof (feedforward compensation, no torque limit).

    ``targets`` (T, m) rad; ``max_real_eig`` per target (1/s), ``eigenvalues`` at the first target as
    ``[re, im]`` pairs; ``locally_stable``: every eigenvalue at every target in the open left half
    plane. Basin: ``basin_samples`` starts at rest, uniform in ``basin_q_low..basin_q_high`` (rad),
    targets uniform in the targets' bounding box, simulated for ``horizon_s`` (RK4 step
    ``physics_dt`` s); ``basin_converged`` of them end within ``tolerance`` of ``(qbar_a, q_u,eq)``.
    """

    compensation: str
    targets: list[list[float]]
    max_real_eig: list[float]
    eigenvalues: list[list[float]]
    locally_stable: bool
    basin_samples: int
    basin_converged: int
    basin_fraction: float
    basin_q_low: list[float]
    basin_q_high: list[float]
    horizon_s: float
    physics_dt: float
    tolerance: float
    worst_final_error: float
    #: why the basin was not simulated (None: it was)
    basin_skipped: str | None = None
    #: starts whose simulation blew up (a non-finite state): a numerical failure, not a basin
    #: result, so ``basin_fraction`` is ``basin_converged / (basin_samples - basin_non_finite)``
    basin_non_finite: int = 0
    #: starts that left a coupling's valid range (not converged: the model does not hold there)
    basin_left_range: int = 0

    def summary(self) -> str:
        worst = max(self.max_real_eig)
        local = (
            "all in the open left half plane: locally asymptotically stable"
            if self.locally_stable
            else "NOT all in the open left half plane: not shown locally stable"
        )
        return "\n".join(
            [
                f"numerical check ({self.compensation} law, independent of the proof):",
                f"  closed-loop Jacobian at (qbar_a, q_u,eq) of {len(self.targets)} targets: "
                f"max Re(eig) = {worst:.4g} 1/s, {local}",
                f"  basin estimate: NOT RUN: {self.basin_skipped}"
                if self.basin_skipped
                else self._basin_line(),
            ]
        )

    def _basin_line(self) -> str:
        simulated = self.basin_samples - self.basin_non_finite
        line = (
            f"  basin estimate: {self.basin_converged}/{simulated} starts at rest in the "
            f"configuration range converged to within {self.tolerance:g} of the target equilibrium "
            f"in {self.horizon_s:.3g} s (targets drawn over the target range; worst final error "
            f"{self.worst_final_error:.3g}"
        )
        if self.basin_left_range:
            line += (
                f"; {self.basin_left_range} of them left a coupling's valid range, where the "
                "model does not hold: not converged"
            )
        line += ")"
        if self.basin_non_finite:
            line += (
                f"; {self.basin_non_finite} more of {self.basin_samples} starts not counted: "
                "their simulation blew up (a non-finite state: a numerical failure of the RK4 "
                "step, not a basin result)"
            )
        return line


@dataclass(frozen=True)
class StabilityReport:
    """The bounds the proof needs, the gain bounds they give, the verdicts, and the checks of the
    proof (the counterexample) and of the closed loop (the numerical check)."""

    samples: int
    lambda_min_M: float
    lambda_max_M: float
    gamma_C: float
    alpha_G: float
    alpha_dG: float
    K_au_norm: float
    qbar_u_norm: float
    alpha_GK: float
    lambda_min_Dhat: float
    sigma_max_Dhat_a: float
    gamma_1_lower_bound: float  # eq. (gamma)
    gamma_1: float  # the choice that minimizes the K_P bound of eq. (kp) as printed
    kp_lower_bound: float  # eq. (kp) as printed: lambda_min(K_P + K_aa) must exceed this
    lambda_min_KP_Kaa: float  # the given gains, worst case over the range
    satisfied: bool  # the paper's sufficient condition, eq. (kp) as printed
    elastic_dominance_min_eig: float
    elastic_dominance: bool
    # the cross term |Q_12| read three ways (module docstring), each with its best gamma_1
    gamma_1_printed_Q12: float = math.nan
    kp_lower_bound_printed_Q12: float = math.nan
    gamma_1_rederived: float = math.nan
    kp_lower_bound_rederived: float = math.nan
    satisfied_rederived: bool = False
    #: the proof covers the case: K_au = 0 (no elastic coupling between q_a and q_u)
    proof_covers_coupling: bool = True
    counterexample: LyapunovCounterexample | None = None
    numerical: NumericalCheck | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        rows = [
            ("lambda_min(M)", self.lambda_min_M, "kg m^2"),
            ("lambda_max(M)", self.lambda_max_M, "kg m^2"),
            ("gamma_C", self.gamma_C, "kg m^2"),
            ("alpha_G", self.alpha_G, "N m"),
            ("alpha_dG", self.alpha_dG, "N m/rad"),
            ("||K_au||", self.K_au_norm, "N m/rad"),
            ("||qbar_u||", self.qbar_u_norm, "rad"),
            ("alpha_GK", self.alpha_GK, "N m"),
            ("lambda_min(Dhat)", self.lambda_min_Dhat, "N m s/rad"),
            ("sigma_max(Dhat_a)", self.sigma_max_Dhat_a, "N m s/rad"),
            ("gamma_1 > (eq. gamma)", self.gamma_1_lower_bound, ""),
            ("gamma_1 chosen", self.gamma_1, ""),
            ("lambda_min(K_P+K_aa) > (eq. kp)", self.kp_lower_bound, "N m/rad"),
            ("lambda_min(K_P+K_aa) given", self.lambda_min_KP_Kaa, "N m/rad"),
            ("min eig K + d2U_G/dq2", self.elastic_dominance_min_eig, "N m/rad"),
        ]
        lines = [f"  {name:34s} {value:12.5g} {unit}" for name, value, unit in rows]
        bounds = [
            "lower bounds on lambda_min(K_P+K_aa) by the reading of the cross term |Q_12| "
            "(each at its best gamma_1):",
            f"  {'2 g1 alpha_GK + sigma (cond2, kp)':34s} {self.kp_lower_bound:12.5g} N m/rad"
            f"  (gamma_1 = {self.gamma_1:.5g})",
            f"  {'g1 alpha_GK + sigma (Q_12 printed)':34s} "
            f"{self.kp_lower_bound_printed_Q12:12.5g} N m/rad"
            f"  (gamma_1 = {self.gamma_1_printed_Q12:.5g})",
            f"  {'g1 alpha_GK / 2 + sigma (re-derived)':34s} "
            f"{self.kp_lower_bound_rederived:12.5g} N m/rad"
            f"  (gamma_1 = {self.gamma_1_rederived:.5g})",
        ]
        verdict = (
            "SATISFIED: these gains meet the paper's sufficient condition (eqs. cond1, cond2)"
            if self.satisfied
            else "NOT SATISFIED: these gains do not meet the paper's sufficient condition "
            "(eqs. cond1, cond2); they may still work: the condition is sufficient, not necessary"
        )
        if self.proof_covers_coupling:
            gap = "K_au = 0: the proof's omitted term -2 e_a^T K_au e_u / s vanishes here"
        else:
            gap = (
                "K_au != 0: the proof omits the term -2 e_a^T K_au e_u / s of Vdot, so the paper's "
                "sufficient condition alone does not prove convergence here"
            )
            ce = self.counterexample
            if ce is not None:
                gap += (
                    f"; e.g. Vdot = {ce.Vdot:+.4g} > 0 at q' = 0, e_a = {_vec(ce.e_a)}, e_u = "
                    f"{_vec(ce.e_u)} rad (any gamma_1, any K_P: positive for 0 < eps < "
                    f"{ce.eps_range:.3g} along that e_a)"
                )
        dominance = (
            "elastic dominance holds (K + d2U_G/dq2 > 0 on the samples)"
            if self.elastic_dominance
            else "elastic dominance does not hold on the samples"
        )
        out = [
            f"bounds over {self.samples} sampled configurations:",
            *lines,
            *bounds,
            verdict,
            gap,
            dominance,
        ]
        if self.numerical is not None:
            out.append(self.numerical.summary())
        return "\n".join(out)


def _vec(values: list[float]) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in values) + ")"


def kp_bound(a: float, sigma: float, c: float, lambda_min_Dhat: float) -> tuple[float, float]:
    """``(gamma_1*, bound)``: the smallest lower bound on ``lambda_min(K_P + K_aa)`` (N m/rad) for a
    cross term ``|Q_12| = a gamma_1 + sigma`` and ``Q_11 = gamma_1 lambda_min(Dhat) - c``, and the
    ``gamma_1`` that attains it (module docstring). ``a`` in N m, ``sigma`` and ``lambda_min_Dhat``
    in N m s/rad, ``c`` in kg m^2 (per s, as the paper's bounds mix them). With ``a = 0`` the
    infimum 0 is approached as ``gamma_1`` grows; a large ``gamma_1`` is taken instead."""
    if lambda_min_Dhat <= 0:
        return math.inf, math.inf
    gamma_lb = c / lambda_min_Dhat
    gamma = 2 * c / lambda_min_Dhat + (sigma / a if a > 0 else 1e6 * gamma_lb)
    return gamma, (a * gamma + sigma) ** 2 / (2 * (gamma * lambda_min_Dhat - c))


# ---------------------------------------------------------------------------------- the closed loop
def _regulator(
    model: MultibodyModel, K_P: ArrayLike, K_D: ArrayLike, compensation: str = "feedforward"
) -> CollocatedPD:
    """The paper's law on ``model`` as the proof has it: no torque limit."""
    layout = ObservationLayout(
        n=model.n,
        actuated=tuple(model.actuated),
        unactuated=tuple(model.unactuated),
        goal_dim=model.m,
        task="regulate",
        dt=0.01,
        torque_limit=(math.inf,) * model.m,
    )
    return CollocatedPD(model, layout, K_P, K_D, compensation, clip=False)


def _plain(model: MultibodyModel) -> MultibodyModel:
    """The robot without walls or a clamp: the system of Theorem 2."""
    return replace(model, walls=(), locked=None)


def closed_loop_derivative(
    model: MultibodyModel,
    K_P: ArrayLike,
    K_D: ArrayLike,
    qbar_a: ArrayLike,
    x: ArrayLike,
    *,
    compensation: str = "feedforward",
) -> NDArray[np.float64]:
    """``x' = (q', q'')`` (B, 2n) of the closed loop of paper eq. (dynamics) with the regulator of eq.
    (controller) (``compensation`` as in ``CollocatedPD``, no torque limit), at states ``x`` (B, 2n)
    = (q rad, q' rad/s) and targets ``qbar_a`` (m,) or (B, m) rad."""
    model = _plain(model)
    X = np.atleast_2d(np.asarray(x, dtype=np.float64))
    n = model.n
    goal = np.broadcast_to(np.asarray(qbar_a, dtype=np.float64), (len(X), model.m))
    tau = _regulator(model, K_P, K_D, compensation)(np.hstack([X, goal]))
    qdd = model.forward_dynamics(X[:, :n], X[:, n:], tau @ model.A.T)
    return np.hstack([X[:, n:], qdd])


def _equilibrium(model: MultibodyModel, qbar_a: NDArray) -> NDArray:
    """``q* = (qbar_a, q_u,eq(qbar_a))`` (..., n)."""
    q = np.zeros(qbar_a.shape[:-1] + (model.n,))
    q[..., list(model.actuated)] = qbar_a
    if model.unactuated:
        q[..., list(model.unactuated)] = unactuated_equilibrium(model, qbar_a)
    return q


def closed_loop_jacobian(
    model: MultibodyModel,
    K_P: ArrayLike,
    K_D: ArrayLike,
    qbar_a: ArrayLike,
    *,
    compensation: str = "feedforward",
    h: float = 1e-6,
) -> NDArray[np.float64]:
    """The Jacobian (2n, 2n) in 1/s of :func:`closed_loop_derivative` at the equilibrium ``(qbar_a,
    q_u,eq, q' = 0)`` of the target ``qbar_a`` (m,) rad, by central differences of step ``h``."""
    model = _plain(model)
    qbar = np.asarray(qbar_a, dtype=np.float64).reshape(model.m)
    x0 = np.concatenate([_equilibrium(model, qbar), np.zeros(model.n)])
    k = 2 * model.n
    X = np.vstack([x0 + h * np.eye(k), x0 - h * np.eye(k)])
    f = closed_loop_derivative(model, K_P, K_D, qbar, X, compensation=compensation)
    return ((f[:k] - f[k:]) / (2 * h)).T


# -------------------------------------------------------------------------- the proof's Lyapunov V
def paper_lyapunov(
    model: MultibodyModel,
    K_P: ArrayLike,
    qbar_a: ArrayLike,
    x: ArrayLike,
    gamma_1: float,
) -> NDArray[np.float64]:
    """The proof's ``V`` (B,) in J at states ``x`` (B, 2n), as printed (Theorem 2, feedforward
    ``qbar_u = q_u,eq``)::

        V = gamma_1 (1/2 q'^T M q' + 1/2 qt^T Khat qt - e_a^T G_a / s - e_a^T K_au qbar_u / s + U_G)
            + 2 e_a^T (M_aa q_a' + M_au q_u') / s,      s = 1 + 2 e_a^T e_a,  qt = q - qbar

    ``Khat = K + diag(K_P, 0)`` with ``K`` the stiffness Hessian at ``qbar`` (the paper's linear
    elasticity; exact for the linear law)."""
    model = _plain(model)
    X = np.atleast_2d(np.asarray(x, dtype=np.float64))
    n, m = model.n, model.m
    a, u = list(model.actuated), list(model.unactuated)
    qbar_a = np.asarray(qbar_a, dtype=np.float64).reshape(m)
    qbar = _equilibrium(model, qbar_a)
    K_P = as_gain_matrix("K_P", K_P, m)
    K = model.stiffness_hessian(qbar)
    Khat = K.copy()
    Khat[np.ix_(a, a)] += K_P
    q, qd = X[:, :n], X[:, n:]
    qt = q - qbar
    e_a = qt[:, a]
    s = 1 + 2 * np.sum(e_a * e_a, axis=1)
    M = model.mass_matrix(q)
    kinetic = 0.5 * np.einsum("bi,bij,bj->b", qd, M, qd)
    elastic = 0.5 * np.einsum("bi,ij,bj->b", qt, Khat, qt)
    G_a = model.gravity_force(q)[:, a]
    coupling_ff = K[np.ix_(a, u)] @ qbar[u] if u else np.zeros(m)
    inner = (
        kinetic
        + elastic
        - np.sum(e_a * G_a, axis=1) / s
        - (e_a @ coupling_ff) / s
        + model.gravity_energy(q)
    )
    cross = 2 * np.einsum("bi,bij,bj->b", e_a, M[:, a, :], qd) / s
    return gamma_1 * inner + cross


def paper_lyapunov_rate(
    model: MultibodyModel,
    K_P: ArrayLike,
    K_D: ArrayLike,
    qbar_a: ArrayLike,
    x: ArrayLike,
    gamma_1: float,
    *,
    h: float = 1e-4,
) -> NDArray[np.float64]:
    """``Vdot`` (B,) in J/s of :func:`paper_lyapunov` along the closed loop (feedforward law): the
    directional derivative ``(V(x + h f) - V(x - h f)) / 2h``, ``f`` = :func:`closed_loop_derivative`
    (``h`` in s: a larger ``gamma_1`` makes ``V`` larger and the rounding of the difference with it).
    Nothing of the proof's algebra is used."""
    X = np.atleast_2d(np.asarray(x, dtype=np.float64))
    f = closed_loop_derivative(model, K_P, K_D, qbar_a, X)
    V = lambda z: paper_lyapunov(model, K_P, qbar_a, z, gamma_1)  # noqa: E731
    return (V(X + h * f) - V(X - h * f)) / (2 * h)


def lyapunov_counterexample(
    model: MultibodyModel,
    K_P: ArrayLike,
    K_D: ArrayLike,
    qbar_a: ArrayLike,
    gamma_1: float,
    *,
    e_u_norm: float = 0.5,
) -> LyapunovCounterexample | None:
    """A state with ``q' = 0`` where the proof's ``Vdot`` is positive, or None when ``K_au = 0``.

    ``e_u`` (rad) has norm ``e_u_norm`` along the top right singular vector of ``K_au`` (at the
    equilibrium of ``qbar_a``); ``e_a = eps d`` with ``d = -K_au e_u / ||K_au e_u||`` and ``eps =
    ||K_au e_u|| / (2 d^T (K_P + K_aa) d)``, the middle of the range where the linear law's
    ``Vdot = (2 eps / s) (||K_au e_u|| - eps d^T (K_P + K_aa) d)`` is positive."""
    model = _plain(model)
    a, u = list(model.actuated), list(model.unactuated)
    if not u:
        return None
    m = model.m
    qbar_a = np.asarray(qbar_a, dtype=np.float64).reshape(m)
    qbar = _equilibrium(model, qbar_a)
    K = model.stiffness_hessian(qbar)
    K_au = K[np.ix_(a, u)]
    if np.linalg.norm(K_au) == 0:
        return None
    _, _, vt = np.linalg.svd(K_au)
    e_u = e_u_norm * vt[0]
    push = K_au @ e_u
    b = float(np.linalg.norm(push))
    d = -push / b
    stiff = float(d @ (as_gain_matrix("K_P", K_P, m) + K[np.ix_(a, a)]) @ d)
    eps_range = b / stiff
    e_a = 0.5 * eps_range * d + 0.0  # + 0.0: no negative zeros in the report
    q = qbar.copy()
    q[a] += e_a
    q[u] += e_u
    x = np.concatenate([q, np.zeros(model.n)])[None]
    rate = float(paper_lyapunov_rate(model, K_P, K_D, qbar_a, x, gamma_1)[0])
    s = 1 + 2 * float(e_a @ e_a)
    K_P_m = as_gain_matrix("K_P", K_P, m)
    F_a = model.elastic_force(q)[a] - model.elastic_force(qbar)[a]
    closed = float(-2 * e_a @ (K_P_m @ e_a + F_a) / s)
    return LyapunovCounterexample(
        qbar_a=qbar_a.tolist(),
        q=q.tolist(),
        e_a=e_a.tolist(),
        e_u=e_u.tolist(),
        Vdot=rate,
        Vdot_closed_form=closed,
        eps_range=eps_range,
    )


# ------------------------------------------------------------------------------ numerical check
def numerical_check(
    model: MultibodyModel,
    K_P: ArrayLike,
    K_D: ArrayLike,
    targets: ArrayLike,
    *,
    q_low: ArrayLike,
    q_high: ArrayLike,
    basin_samples: int = 64,
    seed: int = 0,
    compensation: str = "feedforward",
    tolerance: float = BASIN_TOLERANCE,
    dt: float = 0.01,
    progress: bool = False,
) -> NumericalCheck:
    """The closed loop checked directly (:class:`NumericalCheck`), for ``targets`` (T, m) rad.

    The Jacobian's eigenvalues at every target's equilibrium; then ``basin_samples`` starts at rest
    drawn uniformly in ``[q_low, q_high]`` (n,) rad (inside the couplings' valid ranges), each with
    a target drawn uniformly in the targets' bounding box, simulated with RK4 (control step ``dt``
    s, a physics step short against the fastest closed-loop mode) for ``BASIN_TIME_CONSTANTS`` time
    constants of the slowest mode (within ``BASIN_HORIZON_LIMITS``)."""
    model = _plain(model)
    n, m = model.n, model.m
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, m)
    eigs = [
        np.linalg.eigvals(closed_loop_jacobian(model, K_P, K_D, t, compensation=compensation))
        for t in targets
    ]
    max_re = [float(e.real.max()) for e in eigs]
    slowest = max(max_re)
    fastest = max(float(np.abs(e).max()) for e in eigs)
    lo_h, hi_h = BASIN_HORIZON_LIMITS
    horizon = hi_h if slowest >= 0 else min(hi_h, max(lo_h, BASIN_TIME_CONSTANTS / -slowest))
    steps = int(math.ceil(horizon / dt))
    substeps = max(1, int(math.ceil(dt * fastest / 0.5)))
    rng = np.random.default_rng(seed)
    lo = np.broadcast_to(np.asarray(q_low, dtype=np.float64), (n,))
    hi = np.broadcast_to(np.asarray(q_high, dtype=np.float64), (n,))
    starts = np.empty((0, n))
    for _ in range(100):  # rejection sampling into the couplings' valid ranges
        draw = rng.uniform(lo, hi, (4 * basin_samples, n))
        starts = np.vstack([starts, draw[model.in_valid_range(draw)]])
        if len(starts) >= basin_samples:
            break
    starts = starts[:basin_samples]
    goal = rng.uniform(targets.min(axis=0), targets.max(axis=0), (len(starts), m))
    X = np.hstack([starts, np.zeros_like(starts)])
    skipped = None
    if steps * substeps > BASIN_SUBSTEP_LIMIT:
        skipped = (
            f"the fastest closed-loop mode ({fastest:.3g} 1/s) needs {substeps} RK4 sub-steps per "
            f"{dt:g} s control step over {horizon:.3g} s, {steps * substeps:,} in all, more than "
            f"BASIN_SUBSTEP_LIMIT = {BASIN_SUBSTEP_LIMIT:,} (the explicit integrator's cost grows "
            "with the square root of the stiffness); the eigenvalues above still hold"
        )
        starts, goal, X = starts[:0], goal[:0], X[:0]
    policy = _regulator(model, K_P, K_D, compensation)
    # Rows that diverge (non-finite) or leave a coupling's valid range stop there: they have not
    # converged, and neither the policy nor the kernel is handed their state again.
    alive = np.ones(len(X), dtype=bool)
    bar = None
    if progress and len(X):
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc="basin estimate", unit="step", delay=2.0, leave=False)
    try:
        for _ in range(steps):
            rows = np.flatnonzero(alive)
            if not len(rows):
                break
            Xa = X[rows]
            tau = policy(np.hstack([Xa, goal[rows]]))
            model.step(Xa, tau @ model.A.T, dt, substeps)
            X[rows] = Xa
            alive[rows] = np.isfinite(Xa).all(axis=1) & model.in_valid_range(Xa[:, :n])
            if bar is not None:
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    x_star = np.hstack([_equilibrium(model, goal), np.zeros((len(goal), n))])
    err = np.abs(X - x_star).max(axis=1)
    finite = np.isfinite(X).all(axis=1)
    inside = finite & model.in_valid_range(np.where(finite[:, None], X[:, :n], 0.0))
    ok = alive & inside & np.isfinite(err) & (err < tolerance)
    # A simulation that blew up (a non-finite state: the explicit step failed, e.g. where a
    # coupling's stiffness grows without bound near its range's edge) is no basin result: it is
    # left out of the fraction and said. A start that left a coupling's valid range is one (the
    # model does not hold there), said too.
    non_finite = int((~finite).sum())
    left_range = int((finite & ~inside).sum())
    counted = len(starts) - non_finite
    e0 = eigs[0]
    return NumericalCheck(
        compensation=compensation,
        targets=targets.tolist(),
        max_real_eig=max_re,
        eigenvalues=[[float(z.real), float(z.imag)] for z in e0[np.argsort(-e0.real)]],
        locally_stable=bool(slowest < 0),
        basin_samples=int(len(starts)),
        basin_converged=int(ok.sum()),
        basin_fraction=float(ok.sum() / counted) if counted else math.nan,
        basin_q_low=lo.tolist(),
        basin_q_high=hi.tolist(),
        horizon_s=steps * dt,
        physics_dt=dt / substeps,
        tolerance=float(tolerance),
        worst_final_error=float(err[inside].max()) if inside.any() else math.nan,
        basin_skipped=skipped,
        basin_non_finite=non_finite,
        basin_left_range=left_range,
    )


# ------------------------------------------------------------------------------ the whole check
def check_stability(
    model: MultibodyModel,
    K_P: ArrayLike,
    K_D: ArrayLike,
    *,
    q_low: ArrayLike,
    q_high: ArrayLike,
    targets: ArrayLike | None = None,
    samples: int = 20000,
    valid_fraction: float = 0.9,
    seed: int = 0,
    numerical: bool = True,
    basin_samples: int = 64,
    progress: bool = False,
) -> StabilityReport:
    """Evaluate the paper's sufficient gain condition for ``model`` with gains ``K_P``, ``K_D``
    (N m/rad, N m s/rad), and check the proof and the closed loop (module docstring).

    Args:
        q_low, q_high: (n,) the configuration range in rad.
        targets: (T, m) targets ``qbar_a`` (rad) whose ``q_u,eq`` bound ``||qbar_u||``; default: the
            corners and centre of the actuated range. The counterexample is sought at the last
            one, the Jacobian taken at each, the basin's targets drawn over their bounding box.
        samples: random configurations drawn in the range (plus the rest pose).
        valid_fraction: samples are kept where every coupling is within this fraction of its
            model's valid range (a stiffness that blows up at the edge has no finite bound).
        numerical: run :func:`numerical_check` (``basin_samples`` starts, ``seed``).
        progress: a progress bar on stderr for a basin simulation that lasts over 2 s.
    """
    model = _plain(model)
    n, m = model.n, model.m
    a, u = list(model.actuated), list(model.unactuated)
    # as_gain_matrix bounds a gain's eigenvalues by MAX_GAIN: beyond it this check overflows
    K_P = as_gain_matrix("K_P", K_P, m)
    K_D = as_gain_matrix("K_D", K_D, m, allow_zero=True)
    check_number("samples", samples, low=1, high=MAX_SAMPLES, integer=True)
    check_number("basin_samples", basin_samples, low=1, high=MAX_SAMPLES, integer=True)
    check_number("seed", seed, low=0, integer=True)
    check_number("valid_fraction", valid_fraction, low=0, low_open=True, high=1)
    lo = np.broadcast_to(np.asarray(q_low, dtype=np.float64), (n,))
    hi = np.broadcast_to(np.asarray(q_high, dtype=np.float64), (n,))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise ValueError(f"configuration range ({lo.tolist()}, {hi.tolist()}) is not a finite box")
    rng = np.random.default_rng(seed)
    q = np.vstack([np.clip(np.array(model.joint_rest), lo, hi), rng.uniform(lo, hi, (samples, n))])
    deltas = model.coupling_deltas(q)
    keep = np.ones(len(q), dtype=bool)
    for i, e in enumerate(model.couplings):
        vlo, vhi = e.model.valid_range
        if math.isfinite(vlo):
            keep &= deltas[:, i] > valid_fraction * vlo
        if math.isfinite(vhi):
            keep &= deltas[:, i] < valid_fraction * vhi
    q = q[keep]
    if len(q) == 0:
        raise ValueError("no sampled configuration lies inside the coupling models' valid range")

    eig_M = np.linalg.eigvalsh(model.mass_matrix(q))
    # ||C(q, q')|| <= sum_k |q'_k| ||C(q, e_k)|| <= ||q'|| sqrt(sum_k ||C(q, e_k)||^2)
    c_norms = np.stack(
        [
            np.linalg.norm(model.coriolis_matrix(q, np.eye(n)[k]), ord=2, axis=(-2, -1))
            for k in range(n)
        ],
        axis=-1,
    )
    gamma_C = float(np.sqrt((c_norms**2).sum(axis=-1)).max())
    G_a = model.gravity_force(q)[:, a]
    alpha_G = float(np.linalg.norm(G_a, axis=-1).max())
    alpha_dG = float(np.linalg.norm(model.gravity_hessian(q)[:, a, :], ord=2, axis=(-2, -1)).max())
    K = model.stiffness_hessian(q)
    K_au_norm = float(np.linalg.norm(K[:, a][:, :, u], ord=2, axis=(-2, -1)).max()) if u else 0.0
    if targets is None:
        ta_lo, ta_hi = lo[a], hi[a]
        corners = np.array(np.meshgrid(*[[l, h] for l, h in zip(ta_lo, ta_hi)])).reshape(m, -1).T
        targets = np.vstack([corners, (ta_lo + ta_hi) / 2])
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, m)
    qbar_u_norm = (
        float(np.linalg.norm(unactuated_equilibrium(model, targets), axis=-1).max()) if u else 0.0
    )
    alpha_GK = 2 * alpha_G + alpha_dG + 2 * K_au_norm * qbar_u_norm

    Dhat = np.array(model.damping, dtype=np.float64)
    Dhat[np.ix_(a, a)] += K_D
    lam_D = float(np.linalg.eigvalsh(Dhat).min())
    sigma_Da = float(np.linalg.norm(Dhat[a, :], ord=2))
    lam_max_M = float(eig_M[:, -1].max())
    c = gamma_C / math.sqrt(2) + 4 * lam_max_M
    gamma_lb = c / lam_D if lam_D > 0 else math.inf
    gamma_1, kp_printed = kp_bound(2 * alpha_GK, sigma_Da, c, lam_D)  # (cond2), (kp)
    gamma_q12, kp_q12 = kp_bound(alpha_GK, sigma_Da, c, lam_D)  # Q_12 as printed
    gamma_re, kp_re = kp_bound(alpha_GK / 2, sigma_Da, c, lam_D)  # re-derived
    lam_KP_Kaa = float(np.linalg.eigvalsh(K_P + K[:, a][:, :, a]).min())
    dominance = float(np.linalg.eigvalsh(K + model.gravity_hessian(q)).min())
    coupled = K_au_norm > 0
    counterexample = (
        lyapunov_counterexample(
            model, K_P, K_D, targets[-1], gamma_1 if math.isfinite(gamma_1) else 1.0
        )
        if coupled
        else None
    )
    check = (
        numerical_check(
            model,
            K_P,
            K_D,
            targets,
            q_low=lo,
            q_high=hi,
            basin_samples=basin_samples,
            seed=seed,
            progress=progress,
        )
        if numerical
        else None
    )
    return StabilityReport(
        samples=int(len(q)),
        lambda_min_M=float(eig_M[:, 0].min()),
        lambda_max_M=lam_max_M,
        gamma_C=gamma_C,
        alpha_G=alpha_G,
        alpha_dG=alpha_dG,
        K_au_norm=K_au_norm,
        qbar_u_norm=qbar_u_norm,
        alpha_GK=alpha_GK,
        lambda_min_Dhat=lam_D,
        sigma_max_Dhat_a=sigma_Da,
        gamma_1_lower_bound=gamma_lb,
        gamma_1=gamma_1,
        kp_lower_bound=kp_printed,
        lambda_min_KP_Kaa=lam_KP_Kaa,
        satisfied=bool(lam_KP_Kaa > kp_printed),
        elastic_dominance_min_eig=dominance,
        elastic_dominance=bool(dominance > 0),
        gamma_1_printed_Q12=gamma_q12,
        kp_lower_bound_printed_Q12=kp_q12,
        gamma_1_rederived=gamma_re,
        kp_lower_bound_rederived=kp_re,
        satisfied_rederived=bool(lam_KP_Kaa > kp_re),
        proof_covers_coupling=not coupled,
        counterexample=counterexample,
        numerical=check,
    )


def certify(
    env: Any,
    K_P: ArrayLike,
    K_D: ArrayLike,
    *,
    env_kwargs: dict[str, Any] | None = None,
    q_range: float = math.pi,
    samples: int = 20000,
    seed: int = 0,
    basin_samples: int = 64,
    numerical: bool = True,
    progress: bool = False,
) -> StabilityReport:
    """:func:`check_stability` of a softrigid env's model as ``softrigid certify`` runs it: the
    configuration range ``rest +- q_range`` (rad), the targets the corners of the env's target range
    and its default target (last: the counterexample is sought there).

    ``env``: an env id (made with ``env_kwargs`` and closed after) or a softrigid env (a
    ``gymnasium.make`` result or an unwrapped env; ``env_kwargs`` must then be None). The one home of
    "certify an env" for the command, the sweeps and ``softrigid reproduce``."""
    import gymnasium as gym

    check_number("q_range", q_range, low=0, low_open=True, high=MAX_Q_RANGE)
    own = isinstance(env, str)
    if not own and getattr(getattr(env, "unwrapped", env), "simulation", None) is None:
        raise TypeError(f"env={env!r}: expected a softrigid env id or a simulated softrigid env")
    if not own and env_kwargs:
        raise ValueError("env_kwargs is for an env id; this env is made already")
    made = gym.make(env, **(env_kwargs or {})) if own else env
    try:
        sim = made.unwrapped.simulation
        rest = np.array(sim.params.joint_rest, dtype=np.float64)
        targets = np.vstack([sim.target_low, sim.target_high, sim.default_target])
        return check_stability(
            sim.model,
            K_P,
            K_D,
            q_low=rest - q_range,
            q_high=rest + q_range,
            targets=targets,
            samples=samples,
            seed=seed,
            basin_samples=basin_samples,
            numerical=numerical,
            progress=progress,
        )
    finally:
        if own:
            made.close()
