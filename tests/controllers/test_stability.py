"""Theorem 2 checked rather than quoted: the proof's gap, the closed loop itself, the bounds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import softrigid.envs as se
from softrigid.controllers.stability import (
    check_stability,
    closed_loop_jacobian,
    kp_bound,
    lyapunov_counterexample,
    paper_lyapunov_rate,
)
from softrigid.envs.equilibrium import unactuated_equilibrium

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("stability")

PAPER_TARGET = np.array([-1.1, 0.7])  # the paper's finger reference, rad
K_P, K_D = 1.0, 0.5  # the paper's finger gains


@pytest.fixture(scope="module")
def finger():
    return se.FingerParams().build()


@pytest.fixture(scope="module")
def finger_report(finger):
    rest = np.zeros(3)
    targets = np.array([[-1.5, -0.5], [0.0, 1.2], PAPER_TARGET])
    return check_stability(
        finger,
        K_P,
        K_D,
        q_low=rest - np.pi,
        q_high=rest + np.pi,
        targets=targets,
        samples=4000,
        basin_samples=16,
    )


def _state(finger, eps: float, e_u: float = 0.5) -> np.ndarray:
    """q' = 0, e_a = (0, eps), e_u = q3 - q_u,eq."""
    q_u_eq = unactuated_equilibrium(finger, PAPER_TARGET)[0]
    q = np.array([PAPER_TARGET[0], PAPER_TARGET[1] + eps, q_u_eq + e_u])
    return np.concatenate([q, np.zeros(3)])[None]


@pytest.mark.parametrize("eps", [0.01, 0.05, 0.1, 0.2])
@pytest.mark.parametrize("gamma_1", [1.0, 19.8, 1e4])
def test_counterexample_vdot_is_positive_with_the_paper_finger_gains(finger, eps, gamma_1):
    # Vdot of the proof's own V along the closed loop (a directional derivative, no algebra)
    rate = paper_lyapunov_rate(finger, K_P, K_D, PAPER_TARGET, _state(finger, eps), gamma_1)[0]
    # at q' = 0: Vdot = -2 e_a^T ((K_P + K_aa) e_a + K_au e_u) / s; K_P + K_aa = diag(2.5, 4.5),
    # K_au = (0, -2)^T: -2 (4.5 eps^2 - eps) / (1 + 2 eps^2), positive for 0 < eps < 1/4.5
    expected = -2 * (4.5 * eps**2 - 2 * 0.5 * eps) / (1 + 2 * eps**2)
    assert rate == pytest.approx(expected, rel=1e-6)
    assert rate > 0


def test_the_proofs_kept_term_alone_is_negative_there(finger):
    # the term the paper keeps, -2 e_a^T (K_P + K_aa) e_a / s, is negative at the same point: the
    # sign of Vdot comes from the omitted -2 e_a^T K_au e_u / s
    eps = 0.1
    kept = -2 * 4.5 * eps**2 / (1 + 2 * eps**2)
    omitted = -2 * eps * (-2.0) * 0.5 / (1 + 2 * eps**2)
    rate = paper_lyapunov_rate(finger, K_P, K_D, PAPER_TARGET, _state(finger, eps), 1.0)[0]
    assert kept < 0 < rate and rate == pytest.approx(kept + omitted, rel=1e-6)


def test_counterexample_search_and_the_decoupled_case(finger):
    ce = lyapunov_counterexample(finger, K_P, K_D, PAPER_TARGET, gamma_1=1.0)
    assert ce is not None and ce.Vdot > 0
    assert ce.Vdot == pytest.approx(ce.Vdot_closed_form, rel=1e-6)
    assert ce.e_a[0] == pytest.approx(0.0, abs=1e-12) and ce.e_a[1] > 0
    assert abs(ce.e_u[0]) == pytest.approx(0.5)
    assert ce.eps_range == pytest.approx(1 / 4.5)
    # without the coupling K_au = 0: the omitted term vanishes, no counterexample
    decoupled = replace(finger, couplings=())
    assert lyapunov_counterexample(decoupled, K_P, K_D, PAPER_TARGET, gamma_1=1.0) is None


def test_closed_loop_eigenvalues_in_the_left_half_plane_for_the_paper_finger_gains(finger):
    J = closed_loop_jacobian(finger, K_P, K_D, PAPER_TARGET)
    eig = np.linalg.eigvals(J)
    assert eig.shape == (6,) and np.all(eig.real < 0)
    # the slowest mode: about 0.48 1/s, why the paper's gains need ~20 s to settle
    assert -1.0 < eig.real.max() < -0.2


def test_closed_loop_jacobian_of_the_linear_decoupled_testbed_is_the_textbook_one():
    model = se.TestbedParams().build()
    kp, kd = 0.5, 0.02
    J = closed_loop_jacobian(model, kp, kd, [0.3])
    M = model.mass_matrix(np.zeros(2))
    Khat = model.stiffness_hessian(np.zeros(2)) + np.diag([kp, 0.0])
    Dhat = model.damping + np.diag([kd, 0.0])
    Minv = np.linalg.inv(M)
    expected = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ Khat, -Minv @ Dhat]])
    np.testing.assert_allclose(J, expected, rtol=1e-6, atol=1e-6)


def test_report_numerical_check_and_wording(finger_report):
    r = finger_report
    assert not r.satisfied and not r.proof_covers_coupling
    assert r.numerical is not None and r.numerical.locally_stable
    assert all(v < 0 for v in r.numerical.max_real_eig)
    assert r.numerical.basin_converged == r.numerical.basin_samples == 16
    assert r.counterexample is not None and r.counterexample.Vdot > 0
    text = r.summary()
    assert "the paper's sufficient condition" in text
    assert "proven" not in text.lower()
    assert "does not prove convergence" in text
    assert "locally asymptotically stable" in text


def test_rederived_bound_is_below_both_printed_ones(finger_report):
    r = finger_report
    assert r.kp_lower_bound_rederived <= r.kp_lower_bound_printed_Q12 <= r.kp_lower_bound
    # closed form at the best gamma_1: (2 a / lam) (a c / lam + sigma)
    lam, sigma = r.lambda_min_Dhat, r.sigma_max_Dhat_a
    c = r.gamma_C / np.sqrt(2) + 4 * r.lambda_max_M
    for a, bound in [
        (2 * r.alpha_GK, r.kp_lower_bound),
        (r.alpha_GK, r.kp_lower_bound_printed_Q12),
        (r.alpha_GK / 2, r.kp_lower_bound_rederived),
    ]:
        assert bound == pytest.approx(2 * a / lam * (a * c / lam + sigma), rel=1e-9)
    assert r.kp_lower_bound_rederived > r.lambda_min_KP_Kaa  # still far from the paper's 2.5


def test_kp_bound_gamma_is_the_minimiser():
    a, sigma, c, lam = 3.0, 0.7, 2.0, 0.5
    gamma, bound = kp_bound(a, sigma, c, lam)
    grid = np.linspace(c / lam * 1.0001, 50 * c / lam, 200001)
    values = (a * grid + sigma) ** 2 / (2 * (grid * lam - c))
    assert bound == pytest.approx(values.min(), rel=1e-6)
    assert gamma == pytest.approx(grid[values.argmin()], rel=1e-3)


def test_report_round_trips_to_json(finger_report):
    import json

    d = json.loads(json.dumps(finger_report.to_dict()))
    assert d["counterexample"]["Vdot"] > 0
    assert d["numerical"]["locally_stable"] is True
    assert {"kp_lower_bound", "kp_lower_bound_printed_Q12", "kp_lower_bound_rederived"} <= set(d)


def test_basin_counts_only_starts_within_the_project_tolerance(finger, monkeypatch):
    """Issue 20: loosening the basin's convergence threshold (1e-3 -> 1e-1) passed every test.
    At a 10 s horizon the finger's starts are within 1e-1 of the equilibrium but not all within
    1e-3 (the slowest mode decays as exp(-0.45 t)): the default must count fewer than 1e-1 does."""
    import softrigid.controllers.stability as st
    from softrigid.controllers.stability import BASIN_TOLERANCE, numerical_check

    assert BASIN_TOLERANCE == 1e-3
    monkeypatch.setattr(st, "BASIN_HORIZON_LIMITS", (10.0, 10.0))
    kw = dict(q_low=-np.ones(3), q_high=np.ones(3), basin_samples=16, seed=0)
    strict = numerical_check(finger, K_P, K_D, PAPER_TARGET, **kw)
    loose = numerical_check(finger, K_P, K_D, PAPER_TARGET, **kw, tolerance=1e-1)
    assert strict.horizon_s == pytest.approx(10.0) and strict.tolerance == 1e-3
    assert loose.basin_converged == 16 and loose.worst_final_error < 1e-1
    assert strict.basin_converged < loose.basin_converged
    assert strict.worst_final_error > 1e-3


def test_a_stiff_coupling_is_answered_without_an_unbounded_simulation(finger):
    """Issue 20: certify on a coupling of 1e9 N m/rad took hours (the RK4 sub-step shrinks with
    sqrt(stiffness)); the basin simulation is now skipped over BASIN_SUBSTEP_LIMIT, with the
    reason, and the eigenvalues still checked."""
    from softrigid.controllers.stability import BASIN_SUBSTEP_LIMIT, certify

    # at the default 10 substeps the env itself refuses the physics step, naming the remedy
    # (envs/physics_step.py), before any simulation
    with pytest.raises(ValueError, match=r"too long for this robot: .* give substeps >= \d+"):
        certify("softrigid/Finger-v0", K_P, K_D, env_kwargs={"model": {"coupling_stiffness": 1e9}})
    report = certify(
        "softrigid/Finger-v0",
        K_P,
        K_D,
        env_kwargs={"model": {"coupling_stiffness": 1e9, "substeps": 10_000}},
        samples=500,
    )
    num = report.numerical
    assert num.basin_skipped is not None and f"{BASIN_SUBSTEP_LIMIT:,}" in num.basin_skipped
    assert num.basin_samples == 0 and np.isnan(num.basin_fraction)
    assert "NOT RUN" in report.summary() and num.locally_stable in (True, False)
    # the paper's finger is simulated as before
    paper = certify("softrigid/Finger-v0", K_P, K_D, samples=500, basin_samples=8)
    assert paper.numerical.basin_skipped is None and paper.numerical.basin_converged == 8


CERTIFY_REFUSALS = [
    ({"samples": 0}, ValueError, r"samples=0 is out of range; expected an integer >= 1"),
    (
        {"samples": 10**12},
        ValueError,
        r"samples=1000000000000 is out of range",
    ),  # 21 TiB of samples
    ({"samples": 2.5}, ValueError, r"samples=2.5 is not an integer"),
    ({"basin_samples": 0}, ValueError, r"basin_samples=0 is out of range"),
    ({"seed": -1}, ValueError, r"seed=-1 is out of range"),
    ({"q_range": -1.0}, ValueError, r"q_range=-1.0 is out of range; expected a finite number > 0"),
    ({"q_range": 1e6}, ValueError, r"q_range=1000000.0 is out of range.*<= 6.28"),
    (
        {"K_P": 1e300},
        ValueError,
        r"K_P=1e\+300 is out of range \(largest eigenvalue 1e\+300\).*at most 1e\+09",
    ),
    ({"env": None}, TypeError, r"env=None: expected a softrigid env id"),
]


@pytest.mark.parametrize(("kwargs", "error", "message"), CERTIFY_REFUSALS)
def test_certify_refuses_arguments_it_cannot_answer_for(kwargs, error, message):
    """Issue 20's probe: samples=0 gave bounds from the rest pose alone, 1e12 samples a traceback,
    K_P = 1e300 'SATISFIED' with an overflowing numerical check, q_range=1e6 a basin that blew up."""
    from softrigid.controllers.stability import certify

    args = {"env": "softrigid/Finger-v0", "K_P": K_P, "K_D": K_D} | kwargs
    with pytest.raises(error, match=message):
        certify(args.pop("env"), args.pop("K_P"), args.pop("K_D"), **args)


def test_stability_check_finger_paper_gains_are_not_covered_but_converge():
    model = se.FingerParams().build()
    report = check_stability(model, 1.0, 0.5, q_low=-np.pi, q_high=np.pi, samples=4000)
    assert not report.satisfied and not report.elastic_dominance
    assert report.lambda_min_KP_Kaa == pytest.approx(2.5)


def test_stability_check_bounds_and_verdict():
    model = se.TestbedParams().build("linear")
    report = check_stability(model, 0.5, 0.02, q_low=-1.0, q_high=1.0)
    # planar links on the base, no gravity: no Coriolis and no gravity terms
    assert report.gamma_C == pytest.approx(0.0, abs=1e-12)
    assert report.alpha_G == 0.0 and report.alpha_dG == 0.0
    assert report.lambda_max_M == pytest.approx(model.mass_matrix(np.zeros(2))[0, 0])
    assert report.lambda_min_Dhat == pytest.approx(0.002)  # D = diag(0.02 + K_D, 0.002)
    assert report.K_au_norm == pytest.approx(0.25)
    c = 4 * report.lambda_max_M
    assert report.gamma_1_lower_bound == pytest.approx(c / 0.002)
    expected_kp = (2 * report.gamma_1 * report.alpha_GK + report.sigma_max_Dhat_a) ** 2 / (
        2 * (report.gamma_1 * 0.002 - c)
    )
    assert report.kp_lower_bound == pytest.approx(expected_kp)
    assert not report.satisfied  # sufficient, not necessary: these gains work in simulation
    K_aa = 0.05 + 0.25
    enough = check_stability(model, report.kp_lower_bound * 1.01, 0.02, q_low=-1.0, q_high=1.0)
    assert enough.satisfied and enough.lambda_min_KP_Kaa == pytest.approx(
        report.kp_lower_bound * 1.01 + K_aa
    )
    assert report.elastic_dominance and report.elastic_dominance_min_eig == pytest.approx(
        0.05, rel=1e-6
    )


def test_a_basin_start_whose_simulation_blew_up_is_no_basin_result():
    """Issue 20 (fresh probe S10): on the neo-Hookean finger 4 of 64 starts blew up (a non-finite
    state near the range's edge, where the stiffness grows without bound) and were reported as
    "60/64 converged, worst final error inf"; they are said and left out of the fraction."""
    from softrigid.controllers.stability import certify

    num = certify(
        "softrigid/Finger-v0", K_P, K_D, env_kwargs={"coupling": "neo_hookean"}, samples=200
    ).numerical
    assert num.basin_non_finite > 0
    counted = num.basin_samples - num.basin_non_finite
    assert num.basin_fraction == num.basin_converged / counted
    assert np.isfinite(num.worst_final_error)
    line = num.summary().splitlines()[-1]
    assert f"{num.basin_converged}/{counted} starts at rest" in line
    assert (
        f"{num.basin_non_finite} more of {num.basin_samples} starts not counted: their "
        "simulation blew up (a non-finite state" in line
    )
    left = replace(num, basin_left_range=3).summary()
    assert "3 of them left a coupling's valid range, where the model does not hold" in left
    # a basin without failures says none
    paper = certify("softrigid/Finger-v0", K_P, K_D, samples=200, basin_samples=8).numerical
    assert paper.basin_non_finite == paper.basin_left_range == 0
    assert "blew up" not in paper.summary() and "valid range" not in paper.summary()
