"""q_u,eq(qbar_a) of paper Theorem 1, for every robot and coupling model."""

from __future__ import annotations

import numpy as np
import pytest
import softrigid.envs as se
from tolerances import EQUILIBRIUM

TARGETS = {
    "finger": np.array([[-1.1, 0.7], [0.3, -0.4], [-0.5, 1.0]]),
    "flipper": np.array([[0.6], [0.0], [0.8]]),
    "testbed": np.array([[0.5], [-1.0], [1.2]]),
}


@pytest.mark.parametrize("robot", list(TARGETS))
def test_equilibrium_residual_is_zero(robot, coupling):
    from robots_under_test import ROBOTS

    model = ROBOTS[robot]().build(coupling)
    qbar = TARGETS[robot]
    q_u = se.unactuated_equilibrium(model, qbar)
    q = np.empty((len(qbar), model.n))
    q[:, list(model.actuated)] = qbar
    q[:, list(model.unactuated)] = q_u
    residual = (model.gravity_force(q) + model.elastic_force(q))[:, list(model.unactuated)]
    assert np.abs(residual).max() < EQUILIBRIUM
    # A minimum of the potential, as the Lyapunov argument of Theorem 1 needs.
    H = (model.gravity_hessian(q) + model.stiffness_hessian(q))[:, model.unactuated][
        :, :, model.unactuated
    ]
    assert np.linalg.eigvalsh(H).min() > 0
    # Batched equals one by one.
    for b in range(len(qbar)):
        np.testing.assert_allclose(se.unactuated_equilibrium(model, qbar[b]), q_u[b], atol=1e-12)


@pytest.mark.parametrize("robot", ["finger", "flipper", "testbed"])
def test_theorem_1_zero_dynamics_converge_to_the_equilibrium(robot, coupling):
    """With q_a held at qbar_a, the unactuated state converges to q_u,eq."""
    from robots_under_test import ROBOTS

    params = ROBOTS[robot]()
    model = params.build(coupling)
    locked = tuple(i in model.actuated for i in range(model.n))
    held = params.build(coupling, locked=locked)
    qbar = TARGETS[robot][0]
    q_u_eq = se.unactuated_equilibrium(model, qbar)
    X = np.zeros((1, 2 * model.n))
    X[0, list(model.actuated)] = qbar
    X[0, list(model.unactuated)] = np.array(params.joint_rest)[list(model.unactuated)] + 0.2
    held.step(X, np.zeros((1, model.n)), 60.0, 60000)
    np.testing.assert_allclose(X[0, list(model.unactuated)], q_u_eq, atol=1e-6)
    np.testing.assert_allclose(X[0, model.n :], 0.0, atol=1e-6)


def test_linear_finger_equilibrium_closed_form_without_gravity():
    """Linear coupling, no gravity: K_ua qbar_a + K_uu q_u = 0 exactly."""
    p = se.FingerParams(gravity=0.0)
    model = p.build("linear")
    qbar = np.array([-1.1, 0.7])
    kd, kc = p.joint_stiffness[2], p.coupling_stiffness[0]
    # U = kd q3^2/2 + kc (q2 - q3)^2/2 -> q3 = kc q2 / (kd + kc)
    assert se.unactuated_equilibrium(model, qbar)[0] == pytest.approx(
        kc * 0.7 / (kd + kc), abs=1e-12
    )


def test_no_equilibrium_inside_the_valid_range_is_a_clear_error():
    model = se.TestbedParams().build("neo_hookean")
    with pytest.raises(se.EquilibriumError, match=r"qbar_a=\[3.0\].*valid range"):
        se.unactuated_equilibrium(model, np.array([3.0]))
    with pytest.raises(ValueError, match=r"expected \(\.\.\., 1\)"):
        se.unactuated_equilibrium(model, np.array([0.1, 0.2]))


def test_an_impossible_target_fails_at_construction():
    with pytest.raises(se.EquilibriumError, match="qbar_a=\\[3.0\\]"):
        se.TestbedEnv(coupling="neo_hookean", target=3.0)


def test_wall_holding_pose_presses_with_the_desired_force(coupling):
    """Holding the pose's q_a with a stiff PD, the simulated sensor reads F_d."""
    env = se.TestbedForceEnv(coupling=coupling, target=1.5)
    env.reset(seed=0)
    model = env.model
    q_a_star, q_u_star = se.wall_holding_pose(model, 1.5)
    tau_ff = (model.elastic_force(np.array([q_a_star[0], q_u_star[0]])))[0]
    info = {}
    for _ in range(600):
        q, qd = env.state
        tau = tau_ff + 5.0 * (q_a_star[0] - q[0]) - 0.2 * qd[0]
        _, _, _, _, info = env.step(np.array([tau]))
    assert info["contact_force"] == pytest.approx(1.5, rel=1e-4)
    np.testing.assert_allclose(info["q_u_eq"], q_u_star, atol=1e-12)
