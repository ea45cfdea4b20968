"""The paper's sufficient gain conditions for the collocated PD regulator, as a check on any robot.

From the proof of Theorem 2 (paper eqs. (cond1), (cond2), (gamma), (kp)): with

- ``lambda_max(M)``: the largest eigenvalue of the inertia matrix over the configuration range,
- ``gamma_C``: ``||C(q, q')|| <= gamma_C ||q'||`` over the range,
- ``alpha_G >= ||G_a(q)||``, ``alpha_dG >= ||dG_a/dq||`` (the bounds of Pustina et al. 2022),
- ``alpha_GK = 2 alpha_G + alpha_dG + 2 ||K_au|| ||qbar_u||`` (``||qbar_u||`` over the targets),
- ``Dhat = D + diag(K_D, 0)``, ``Dhat_a`` its actuated rows,

the regulator converges if ``gamma_1 > (gamma_C + 4 sqrt(2) lambda_max(M)) / (sqrt(2) lambda_min(Dhat))``
(gamma) and ``lambda_min(K_P + K_aa) > (2 gamma_1 alpha_GK + sigma_max(Dhat_a))^2 /
(2 (gamma_1 lambda_min(Dhat) - gamma_C / sqrt(2) - 4 lambda_max(M)))`` (kp). ``gamma_1`` is free; the
check picks the one that makes the bound on ``K_P`` smallest, ``gamma_1* = 2 c / lambda_min(Dhat) +
sigma_max(Dhat_a) / (2 alpha_GK)`` with ``c = gamma_C / sqrt(2) + 4 lambda_max(M)``.

**The condition is sufficient, not necessary**: gains that fail it may well work (the paper's own
finger gains do, see the tests); gains that pass it are covered by the proof. The bounds are taken
over sampled configurations of the given range (dense random samples plus the rest pose), so they are
estimates of the suprema, not certified global bounds. The elastic-dominance test reports the smallest
eigenvalue of ``K(q) + d^2 U_G / dq^2`` over the same samples (paper, end of section "Controllers").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike
from softrigid.envs.equilibrium import unactuated_equilibrium
from softrigid.envs.multibody import MultibodyModel

from .policy import as_gain_matrix

__all__ = ["StabilityReport", "check_stability"]


@dataclass(frozen=True)
class StabilityReport:
    """The bounds the proof needs, the gain bounds they give, and the verdicts."""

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
    gamma_1: float  # the choice that minimizes the K_P bound
    kp_lower_bound: float  # eq. (kp): lambda_min(K_P + K_aa) must exceed this
    lambda_min_KP_Kaa: float  # the given gains, worst case over the range
    satisfied: bool
    elastic_dominance_min_eig: float
    elastic_dominance: bool

    def to_dict(self) -> dict:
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
        verdict = (
            "SATISFIED: these gains meet the paper's sufficient condition (eqs. cond1, cond2)"
            if self.satisfied
            else "NOT SATISFIED: the sufficient condition does not cover these gains (they may "
            "still work: the condition is sufficient, not necessary)"
        )
        dominance = (
            "elastic dominance holds (K + d2U_G/dq2 > 0 on the samples)"
            if self.elastic_dominance
            else "elastic dominance does not hold on the samples"
        )
        return "\n".join(
            [f"bounds over {self.samples} sampled configurations:", *lines, verdict, dominance]
        )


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
) -> StabilityReport:
    """Evaluate the paper's sufficient gain condition for ``model`` with gains ``K_P``, ``K_D``.

    Args:
        q_low, q_high: (n,) the configuration range in rad.
        targets: (T, m) targets ``qbar_a`` whose ``q_u,eq`` bound ``||qbar_u||``; default: the
            corners and centre of the actuated range.
        samples: random configurations drawn in the range (plus the rest pose).
        valid_fraction: samples are kept where every coupling is within this fraction of its
            model's valid range (a stiffness that blows up at the edge has no finite bound).
    """
    n, m = model.n, model.m
    a, u = list(model.actuated), list(model.unactuated)
    K_P = as_gain_matrix("K_P", K_P, m)
    K_D = as_gain_matrix("K_D", K_D, m, allow_zero=True)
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
    if lam_D <= 0:
        gamma_lb = gamma_1 = kp_bound = math.inf
    else:
        gamma_lb = c / lam_D
        gamma_1 = 2 * c / lam_D + (sigma_Da / (2 * alpha_GK) if alpha_GK > 0 else 1e6 * gamma_lb)
        kp_bound = (2 * gamma_1 * alpha_GK + sigma_Da) ** 2 / (2 * (gamma_1 * lam_D - c))
    lam_KP_Kaa = float(np.linalg.eigvalsh(K_P + K[:, a][:, :, a]).min())
    dominance = float(np.linalg.eigvalsh(K + model.gravity_hessian(q)).min())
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
        kp_lower_bound=kp_bound,
        lambda_min_KP_Kaa=lam_KP_Kaa,
        satisfied=bool(lam_KP_Kaa > kp_bound),
        elastic_dominance_min_eig=dominance,
        elastic_dominance=bool(dominance > 0),
    )
