"""The four coupling models against the paper's definitions (docs/models.md, "Coupling models")."""

from __future__ import annotations

import math

import numpy as np
import pytest
import softrigid.envs as se
from scipy.integrate import quad
from softrigid.envs.coupling import CouplingModel, make_coupling
from tolerances import FINITE_DIFFERENCE, QUADRATURE

L1, L2 = 0.7, 1.3
DELTAS = np.array([-1.2, -0.5, -0.1, 0.0, 0.2, 0.9, 1.4])


def _points(s: float, delta: float) -> tuple[np.ndarray, np.ndarray]:
    # Two segments sharing one pivot, theta_1 - theta_2 = delta (theta_2 arbitrary: 0.3).
    t2 = 0.3
    t1 = t2 + delta
    return s * L1 * np.array([math.cos(t1), math.sin(t1)]), s * L2 * np.array(
        [math.cos(t2), math.sin(t2)]
    )


def _distance_integral(delta: float) -> float:
    def f(s: float) -> float:
        p1, p2 = _points(s, delta)
        return float(np.sum((p1 - p2) ** 2))

    return quad(f, 0.0, 1.0, epsabs=1e-14, epsrel=1e-13)[0]


def _rejection_integral(delta: float) -> float:
    def f(s: float) -> float:
        p1, p2 = _points(s, delta)
        r1 = p1 - (p1 @ p2) / (p2 @ p2) * p2
        r2 = p2 - (p2 @ p1) / (p1 @ p1) * p1
        return float(r1 @ r1 + r2 @ r2)

    return quad(f, 0.0, 1.0, epsabs=1e-14, epsrel=1e-13)[0]


@pytest.mark.parametrize("delta", DELTAS)
def test_distance_closed_form_equals_the_papers_integral(delta):
    model = se.Distance(L1, L2)
    expected = _distance_integral(delta) - (L1 - L2) ** 2 / 3.0
    assert model.phi(delta) == pytest.approx(expected, abs=QUADRATURE)


@pytest.mark.parametrize("delta", DELTAS)
def test_rejection_closed_form_equals_the_papers_integral(delta):
    model = se.Rejection(L1, L2)
    assert model.phi(delta) == pytest.approx(_rejection_integral(delta), abs=QUADRATURE)


def test_rejection_is_periodic_in_pi():
    model = se.Rejection(L1, L2)
    assert model.phi(0.4) == pytest.approx(model.phi(0.4 + math.pi), abs=1e-12)
    assert model.phi(math.pi) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("delta", DELTAS)
def test_neo_hookean_identity_and_paper_force(delta):
    lam = se.NeoHookean.stretch(delta)
    gamma = math.tan(delta)
    # lambda is the principal stretch of simple shear gamma: lambda - 1/lambda = gamma.
    assert lam - 1.0 / lam == pytest.approx(gamma, abs=1e-12)
    assert lam**2 + lam**-2 - 2.0 == pytest.approx(gamma**2, rel=1e-12, abs=1e-12)
    model = se.NeoHookean()
    assert model.phi(delta) == pytest.approx(lam**2 + lam**-2 - 2.0, rel=1e-12, abs=1e-12)
    # The paper's force k (lambda - lambda^-3) is dU/dlambda / 2 (k = 1); by the chain rule
    # dphi/ddelta = dU/dlambda * dlambda/ddelta.
    h = 1e-6
    dlam = (se.NeoHookean.stretch(delta + h) - se.NeoHookean.stretch(delta - h)) / (2 * h)
    assert model.dphi(delta) == pytest.approx(2.0 * (lam - lam**-3) * dlam, rel=FINITE_DIFFERENCE)


@pytest.mark.parametrize("name", ["linear", "distance", "rejection", "neo_hookean"])
def test_derivatives_match_finite_differences(name):
    model = make_coupling(name, L1, L2)
    d = DELTAS
    h = 1e-6
    fd1 = (model.phi(d + h) - model.phi(d - h)) / (2 * h)
    fd2 = (model.dphi(d + h) - model.dphi(d - h)) / (2 * h)
    np.testing.assert_allclose(model.dphi(d), fd1, rtol=FINITE_DIFFERENCE, atol=FINITE_DIFFERENCE)
    np.testing.assert_allclose(model.ddphi(d), fd2, rtol=FINITE_DIFFERENCE, atol=FINITE_DIFFERENCE)
    assert model.phi(0.0) == 0.0 and model.dphi(0.0) == 0.0
    assert model.ddphi0 > 0


def test_models_are_vectorized_over_leading_axes():
    d = np.linspace(-1, 1, 12).reshape(3, 4)
    for name in se.coupling_names():
        model = make_coupling(name, L1, L2)
        for f in (model.phi, model.dphi, model.ddphi):
            out = f(d)
            assert out.shape == (3, 4)
            np.testing.assert_array_equal(out[1, 2], f(d[1, 2]))


def test_same_small_angle_stiffness_for_every_model(coupling):
    params = se.TestbedParams()
    model = params.build(coupling)
    e = model.couplings[0]
    assert e.k * e.model.ddphi0 == pytest.approx(params.coupling_stiffness[0], rel=1e-12)


def test_unknown_model_name_says_what_exists():
    with pytest.raises(ValueError, match="linaer.*linear, distance, rejection, neo_hookean"):
        make_coupling("linaer", 1.0, 1.0)
    with pytest.raises(ValueError, match="coupling='linaer' is not a coupling model"):
        se.FingerEnv(coupling="linaer")


def test_bad_segment_length():
    with pytest.raises(ValueError, match="L1=-1.*length > 0"):
        se.Distance(-1.0, 1.0)


class Cubic(CouplingModel):
    """A user model: U = k (delta^2/2 + delta^4/4)."""

    name = "cubic"

    def phi(self, delta):
        d = np.asarray(delta, float)
        return d**2 / 2 + d**4 / 4

    def dphi(self, delta):
        d = np.asarray(delta, float)
        return d + d**3

    def ddphi(self, delta):
        d = np.asarray(delta, float)
        return 1 + 3 * d**2


def test_user_model_by_object_and_by_registered_name():
    env = se.TestbedEnv(coupling=Cubic())
    assert isinstance(env.model.couplings[0].model, Cubic)
    se.register_coupling("cubic_test", lambda L1, L2: Cubic(), overwrite=True)
    assert "cubic_test" in se.coupling_names()
    env = se.TestbedEnv(coupling="cubic_test")
    assert not env.model.compiled  # runs on the NumPy path
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.05]))
    assert np.all(np.isfinite(obs))
    with pytest.raises(ValueError, match="already registered"):
        se.register_coupling("linear", lambda L1, L2: Cubic())


def test_factory_must_return_a_model():
    with pytest.raises(TypeError, match="not a CouplingModel"):
        make_coupling(lambda L1, L2: 3.0, 1.0, 1.0)
