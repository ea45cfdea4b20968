"""envs/multibody.py: the model against the properties the paper's proofs rely on (docs/models.md,
"Dynamics")."""

from __future__ import annotations

import numpy as np
import pytest
import softrigid.envs as se
from accel_check import assert_accel_equals_forward_dynamics
from scipy.integrate import solve_ivp
from tolerances import ACCURACY, ENERGY_DRIFT, FINITE_DIFFERENCE, SAME_FORMULA


def _random_states(model, count=8, seed=0):
    rng = np.random.default_rng(seed)
    q = np.array(model.joint_rest) + rng.uniform(-0.3, 0.3, (count, model.n))
    qd = rng.normal(size=(count, model.n))
    return q, qd


def test_mass_matrix_symmetric_positive_definite(robot_params):
    model = robot_params.build()
    q, _ = _random_states(model)
    M = model.mass_matrix(q)
    np.testing.assert_allclose(M, np.swapaxes(M, -1, -2), atol=1e-15)
    assert np.linalg.eigvalsh(M).min() > 0


def test_passivity_property(robot_params, coupling):
    """q'^T (dM/dt - 2C) q' = 0, and dM/dt - 2C is skew, with dM/dt by finite differences."""
    model = robot_params.build(coupling)
    q, qd = _random_states(model, seed=1)
    h = 1e-6
    Mdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
    N = Mdot - 2 * model.coriolis_matrix(q, qd)
    scale = np.abs(Mdot).max()
    np.testing.assert_allclose(
        np.einsum("bi,bij,bj->b", qd, N, qd), 0, atol=FINITE_DIFFERENCE * scale
    )
    np.testing.assert_allclose(N, -np.swapaxes(N, -1, -2), atol=FINITE_DIFFERENCE * scale)


def test_coriolis_matches_christoffel_symbols(robot_params):
    """C q' equals the Lagrangian's velocity terms: dM/dt q' - 1/2 d(q'^T M q')/dq."""
    model = robot_params.build()
    q, qd = _random_states(model, seed=2)
    h = 1e-6
    Mdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
    grad = np.empty_like(q)
    for i in range(model.n):
        e = np.zeros(model.n)
        e[i] = h
        grad[:, i] = (model.kinetic_energy(q + e, qd) - model.kinetic_energy(q - e, qd)) / (2 * h)
    expected = np.einsum("bij,bj->bi", Mdot, qd) - grad
    Cqd = np.einsum("bij,bj->bi", model.coriolis_matrix(q, qd), qd)
    np.testing.assert_allclose(Cqd, expected, atol=FINITE_DIFFERENCE)


def test_forces_are_gradients_and_hessians_match(robot_params, coupling):
    model = robot_params.build(coupling)
    q, _ = _random_states(model, seed=3)
    h = 1e-6
    for i in range(model.n):
        e = np.zeros(model.n)
        e[i] = h
        dU = (model.elastic_energy(q + e) - model.elastic_energy(q - e)) / (2 * h)
        np.testing.assert_allclose(model.elastic_force(q)[:, i], dU, atol=FINITE_DIFFERENCE)
        dG = (model.gravity_energy(q + e) - model.gravity_energy(q - e)) / (2 * h)
        np.testing.assert_allclose(model.gravity_force(q)[:, i], dG, atol=FINITE_DIFFERENCE)
        dF = (model.elastic_force(q + e) - model.elastic_force(q - e)) / (2 * h)
        np.testing.assert_allclose(
            model.stiffness_hessian(q)[:, :, i], dF, rtol=FINITE_DIFFERENCE, atol=FINITE_DIFFERENCE
        )
        dGq = (model.gravity_force(q + e) - model.gravity_force(q - e)) / (2 * h)
        np.testing.assert_allclose(model.gravity_hessian(q)[:, :, i], dGq, atol=FINITE_DIFFERENCE)


def test_single_state_and_batch_agree(robot_params):
    model = robot_params.build("neo_hookean")
    q, qd = _random_states(model, count=5, seed=4)
    batch = model.mass_matrix(q.reshape(5, 1, -1))
    assert batch.shape == (5, 1, model.n, model.n)
    for b in range(5):
        np.testing.assert_array_equal(model.mass_matrix(q[b]), batch[b, 0])
        np.testing.assert_array_equal(
            model.coriolis_matrix(q[b], qd[b]), model.coriolis_matrix(q, qd)[b]
        )


def test_compiled_kernel_equals_numpy_dynamics(robot_params, coupling):
    model = robot_params.build(coupling, walls=())
    q, qd = _random_states(model, seed=5)
    u = np.random.default_rng(5).normal(size=q.shape)
    assert_accel_equals_forward_dynamics(model, q, qd, u)


def test_compiled_integrator_equals_numpy_integrator_with_walls_and_locks():
    params = se.TestbedParams()
    for locked in (None, (False, True)):
        model = params.build("neo_hookean", walls=(params.force_wall(),), locked=locked)
        X = np.array([[0.5, 0.31, 1.0, 0.0], [0.2, 0.1, -0.5, 0.0]])
        U = np.array([[0.1, 0.0], [-0.05, 0.02]])
        compiled = X.copy()
        model.step(compiled, U, 0.05, 50)
        numpy_path = X.copy()
        model.step(numpy_path, U, 0.05, 50, compiled=False)
        np.testing.assert_allclose(compiled, numpy_path, rtol=SAME_FORMULA, atol=SAME_FORMULA)
        if locked:
            assert np.all(compiled[:, 1] == X[:, 1]) and np.all(compiled[:, 3] == 0)


def _undamped_finger_energy(q0):
    model = se.FingerParams(damping=0.0).build()
    X = np.concatenate([q0, np.zeros(3)])[None].copy()
    energies, kinetic = [model.energy(X[0, :3], X[0, 3:])], [0.0]
    for _ in range(1000):  # 10 s of 10 ms control steps, 10 RK4 sub-steps each
        model.step(X, np.zeros((1, 3)), 0.01, 10)
        energies.append(model.energy(X[0, :3], X[0, 3:]))
        kinetic.append(model.kinetic_energy(X[0, :3], X[0, 3:]))
    return np.array(energies), np.array(kinetic)


def test_energy_drift_undamped_finger():
    """Relative drift below 1e-6 over 10 s at the default step (scale: the energy exchanged)."""
    energy, kinetic = _undamped_finger_energy(np.array([0.4, -0.3, 0.5]))
    drift = np.abs(energy - energy[0]).max() / kinetic.max()
    assert drift < ENERGY_DRIFT, drift


def test_energy_drift_of_finger_env_from_its_default_start():
    env = se.FingerEnv(model={"damping": 0.0})
    env.reset(seed=0)
    energies, kinetic = [], []
    for _ in range(1000):
        _, _, _, _, info = env.step(np.zeros(2))
        energies.append(info["energy"])
        q, qd = env.state
        kinetic.append(env.model.kinetic_energy(q, qd))
    # The start (q = 0, at rest) has energy 0; relative to the energy exchanged.
    assert np.abs(energies).max() / max(kinetic) < ENERGY_DRIFT


def test_energy_balance_instantaneous(robot_params, coupling):
    """dE/dt = -q'^T D q' + q'^T A tau + q'^T tau_ext along the dynamics."""
    walls = (robot_params.force_wall(),) if isinstance(robot_params, se.TestbedParams) else ()
    model = robot_params.build(coupling, walls=walls)
    q, qd = _random_states(model, seed=6)
    u = np.random.default_rng(6).normal(size=q.shape)
    qdd = model.forward_dynamics(q, qd, u)
    h = 1e-6
    dE = (model.energy(q + h * qd, qd + h * qdd) - model.energy(q - h * qd, qd - h * qdd)) / (2 * h)
    pen, rate = model.wall_penetration(q, qd)
    wall_dissipation = np.zeros(q.shape[0])
    for w, wall in enumerate(model.walls):
        f_spring = wall.stiffness * np.maximum(pen[:, w], 0.0)
        f = model.contact_force(q, qd)[:, w]
        wall_dissipation += (f - f_spring) * rate[:, w] * (pen[:, w] > 0)
    power = -np.einsum("bi,ij,bj->b", qd, model.damping, qd) + np.einsum("bi,bi->b", qd, u)
    np.testing.assert_allclose(dE, power - wall_dissipation, rtol=1e-6, atol=1e-6)


def test_energy_balance_integrated_over_a_damped_trajectory():
    """E(T) - E(0) equals the integral of -q'^T D q' + q'^T tau (Simpson's rule on 1 ms samples)."""
    from scipy.integrate import simpson

    model = se.FingerParams().build("neo_hookean")
    X = np.array([[0.3, -0.2, 0.4, 0.0, 0.5, -0.3]])
    tau = np.array([[0.4, -0.2, 0.0]])
    E0 = model.energy(X[0, :3], X[0, 3:])
    h = 1e-3
    power = []
    for k in range(2001):
        qd = X[0, 3:]
        power.append(-qd @ model.damping @ qd + qd @ tau[0])
        if k < 2000:
            model.step(X, tau, h, 1)
    E1 = model.energy(X[0, :3], X[0, 3:])
    # RK4 at 1 ms itself errs by about 1e-7 relative here.
    assert E1 - E0 == pytest.approx(simpson(power, dx=h), rel=1e-6)


def test_accuracy_against_dop853():
    """Largest deviation from solve_ivp (DOP853, rtol 1e-10) over 10 s of the finger."""
    env = se.FingerEnv()
    env.reset(seed=0)
    model = env.model
    tau = np.array([0.3, -0.2])
    u = np.zeros(3)
    u[:2] = tau
    traj = []
    for _ in range(1000):
        env.step(tau)
        traj.append(env.state[0])
    sol = solve_ivp(
        lambda t, x: np.concatenate([x[3:], model.forward_dynamics(x[:3], x[3:], u)]),
        (0.0, 10.0),
        np.zeros(6),
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        t_eval=np.arange(1, 1001) * 0.01,
    )
    assert np.abs(np.array(traj) - sol.y[:3].T).max() < ACCURACY


def test_forward_kinematics_tip_of_finger():
    model = se.FingerParams().build()
    pts = model.forward_kinematics(np.array([np.pi / 2, -np.pi / 2, 0.0]))
    np.testing.assert_allclose(pts[2, 1], [2.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(pts[1, 0], [0.0, 1.0], atol=1e-12)
