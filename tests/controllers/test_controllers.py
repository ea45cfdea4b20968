"""The paper's controllers: each test reproduces a claim of the paper or guards a contract."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs as se
from softrigid.controllers import (
    CollocatedPD,
    ObservationLayout,
    RandomPolicy,
    SensorlessForcePID,
    ZeroPolicy,
)
from softrigid.controllers.stability import check_stability
from softrigid.experiments.evaluate import episode_metrics, evaluate, rollout
from softrigid.experiments.sweep.spec import EPISODE_METRICS


def _run(env, policy, seed=0, options=None):
    traj = rollout(env, policy, seed, options)
    sim = env.unwrapped._sim
    return traj, episode_metrics(traj, sim.actuated, sim.task.kind, sim.dt)


@pytest.mark.parametrize("compensation", ["feedforward", "feedback"])
def test_finger_paper_result_compensated_pd_reaches_the_target(compensation):
    env = gym.make("softrigid/Finger-v0")  # the paper's parameters and reference (-1.1, 0.7)
    policy = CollocatedPD.for_env(env, K_P=1.0, K_D=0.5, compensation=compensation)
    traj, metrics = _run(env, policy)
    assert metrics["steady_state_error"] < 1e-4
    # Theorem 2: the unactuated joint ends at q_u,eq(qbar_a)
    q_u_eq = se.unactuated_equilibrium(env.unwrapped.model, np.array([-1.1, 0.7]))
    assert abs(traj.q[-1, 2] - q_u_eq[0]) < 1e-4


def test_finger_paper_result_uncompensated_pd_keeps_an_error_on_the_coupled_joint():
    env = gym.make("softrigid/Finger-v0")
    _, ff = _run(env, CollocatedPD.for_env(env, 1.0, 0.5, "feedforward"))
    _, none = _run(env, CollocatedPD.for_env(env, 1.0, 0.5, "none"))
    e1, e2 = none["steady_state_error_per_joint"]
    assert e2 > 0.1  # q_a,2 is coupled to q_u: a clear steady-state error (paper Fig. 3)
    assert e1 < 0.01 * e2  # q_a,1 is not coupled: much smaller
    assert none["steady_state_error"] > 1000 * ff["steady_state_error"]


@pytest.mark.parametrize("coupling", ["linear", "distance", "rejection", "neo_hookean"])
def test_feedforward_regulation_on_every_coupling_model(coupling):
    env = gym.make("softrigid/Finger-v0", coupling=coupling)
    _, metrics = _run(env, CollocatedPD.for_env(env, 1.0, 0.5, "feedforward"))
    assert metrics["steady_state_error"] < 1e-4


def test_testbed_disturbance_feedback_rejects_feedforward_is_pushed_off():
    """The paper's hardware regulation result, in simulation: a push on the unactuated link."""
    pulse = se.Pulse(joint=1, start=3.0, duration=3.0, torque=0.05)
    env = gym.make("softrigid/Testbed-v0", disturbance=[pulse])
    out = {}
    for compensation in ("feedforward", "feedback"):
        traj, _ = _run(env, CollocatedPD.for_env(env, 0.5, 0.02, compensation))
        err = np.abs(traj.q[:, 0] - traj.qbar_a[:, 0])
        t = traj.t
        out[compensation] = (
            err[(t > 5.0) & (t < 6.0)].max(),  # late in the pulse
            err[t > 9.0].max(),  # after it
            np.abs(traj.q[(t > 5.0) & (t < 6.0), 1] - traj.q[t < 3.0, 1][-1]).max(),  # link 2 moved
        )
    ff_during, ff_after, ff_push = out["feedforward"]
    fb_during, fb_after, fb_push = out["feedback"]
    assert ff_push > 0.05 and fb_push > 0.05  # the pulse really displaces link 2
    assert ff_during > 0.02  # feedforward is pushed off the target
    assert fb_during < 1e-3  # feedback holds it during the pulse
    assert fb_after < 1e-3 and ff_after < 5e-3  # both return afterwards


def test_flipper_regulation_reaches_the_target():
    env = gym.make("softrigid/Flipper-v0")
    _, metrics = _run(env, CollocatedPD.for_env(env, 2.0, 0.3, "feedforward"))
    assert metrics["steady_state_error"] < 1e-4
    _, none = _run(env, CollocatedPD.for_env(env, 2.0, 0.3, "none"))
    assert none["steady_state_error"] > 0.03


def test_flipper_tracking_compensated_beats_uncompensated():
    env = gym.make("softrigid/Flipper-v0", task="track")
    rms = {
        c: _run(env, CollocatedPD.for_env(env, 2.0, 0.3, c))[1]["rms_tracking_error"]
        for c in ("feedforward", "feedback", "none")
    }
    assert rms["feedback"] < 0.6 * rms["none"]  # measured: 0.088 vs 0.205
    assert rms["feedforward"] < 0.95 * rms["none"]  # measured: 0.177 vs 0.205


def test_tracking_with_a_callable_reference_equals_the_observed_reference():
    env = gym.make("softrigid/Flipper-v0", task="track")
    from_obs = CollocatedPD.for_env(env, 2.0, 0.3, "feedforward")
    from_fn = CollocatedPD.for_env(
        env, 2.0, 0.3, "feedforward", reference=lambda t: [0.5 * np.sin(np.pi * t)]
    )
    a, _ = _run(env, from_obs)
    b, _ = _run(env, from_fn)
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)


def test_force_control_with_the_plants_model_is_exact():
    env = gym.make("softrigid/TestbedForce-v0", coupling="neo_hookean", target=1.5)
    policy = SensorlessForcePID.for_env(env)
    traj, metrics = _run(env, policy)
    assert metrics["force_error_rel"] < 0.01
    assert metrics["force_estimate_error_rel"] < 0.01
    # and the observation never carried the force: it is [q, q', F_d], whatever the force
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        obs, _, _, _, info = env.step(policy(obs))
    q, qd = env.unwrapped.state
    np.testing.assert_array_equal(obs, np.concatenate([q, qd, [1.5]]))
    assert info["contact_force"] > 0.5  # pressing, and none of it in the observation


def test_force_control_under_model_mismatch_stays_bounded():
    """Plant neo-Hookean, controller linear (the paper's hardware situation; paper: < 15 %)."""
    env = gym.make("softrigid/TestbedForce-v0", coupling="neo_hookean")
    policy = SensorlessForcePID.for_env(env, coupling="linear")
    assert isinstance(policy.model.couplings[0].model, se.Linear)
    traj, metrics = _run(env, policy)
    # measured here: 0.21 at F_d = 1 N; the estimate is off by the same amount
    assert metrics["force_error_rel"] == pytest.approx(0.21, abs=0.05)
    assert np.all(np.isfinite(traj.tau)) and np.abs(traj.qd[-100:]).max() < 1e-3  # settled


def test_force_integrator_anti_windup():
    env = gym.make("softrigid/TestbedForce-v0", target=1.0, model={"torque_limit": 0.05})
    policy = SensorlessForcePID.for_env(env, K_I=5.0, integral_limit=0.5)
    _run(env, policy)
    # saturated towards the wall the whole time: conditional integration kept the integral at
    # zero (the clamp alone would have let it grow to integral_limit / K_I = 0.1)
    assert abs(policy.K_I * policy._integral[0]) <= 0.5 + 1e-12
    assert policy._integral[0] == 0.0
    # and unsaturated it does integrate (so the zero above is the anti-windup's doing)
    free = gym.make("softrigid/TestbedForce-v0", target=1.0)
    policy = SensorlessForcePID.for_env(free, K_I=5.0, integral_limit=0.5)
    obs, _ = free.reset(seed=0)
    for _ in range(20):
        obs, *_ = free.step(policy(obs))
    assert abs(policy._integral[0]) > 1e-3


def _observations(env_id, coupling, count=5):
    obs = []
    for i in range(count):
        env = gym.make(env_id, coupling=coupling, random_start=True, random_target=True)
        o, _ = env.reset(seed=i)
        for _ in range(3):
            o, *_ = env.step(np.full(env.action_space.shape, 0.01))
        obs.append(o)
    return env, np.array(obs)


@pytest.mark.parametrize("coupling", ["linear", "distance", "rejection", "neo_hookean"])
def test_batched_and_single_actions_agree(coupling):
    for env_id, makers in {
        "softrigid/Finger-v0": [
            lambda e, c=c: CollocatedPD.for_env(e, 1.0, 0.5, c)
            for c in ("feedforward", "feedback", "none")
        ],
        "softrigid/Flipper-v0": [lambda e: CollocatedPD.for_env(e, 2.0, 0.3, "feedforward")],
        "softrigid/TestbedForce-v0": [lambda e: SensorlessForcePID.for_env(e)],
    }.items():
        env, obs = _observations(env_id, coupling)
        for make in makers:
            batch = make(env)(obs)
            single = np.array([make(env)(o) for o in obs])
            assert batch.shape == (len(obs), env.action_space.shape[0])
            np.testing.assert_allclose(batch, single, rtol=1e-12, atol=1e-12)
            action, state = make(env).predict(obs, episode_start=np.ones(len(obs), bool))
            np.testing.assert_allclose(action, single, rtol=1e-12, atol=1e-12)
            assert state is None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K_P": -1.0}, r"K_P=-1.0 is invalid: expected .* positive definite"),
        ({"K_P": [1.0, 2.0, 3.0]}, r"K_P=\[1.0, 2.0, 3.0\] has 3 entries"),
        ({"K_D": [[1.0, 2.0], [0.0, 1.0]]}, r"K_D=.* symmetric"),
        ({"K_D": "high"}, r"K_D='high' is not numeric"),
        # issue 20: a number written as a string, or a bool, is not a gain
        ({"K_P": "1.0"}, r"K_P='1.0' is not numeric \(dtype <U3\)"),
        ({"K_P": ["1", "2"]}, r"K_P=\['1', '2'\] is not numeric"),
        ({"K_D": True}, r"K_D=True is not numeric \(dtype bool\)"),
        (
            {"compensation": "full"},
            r"compensation='full' is not one of feedforward, feedback, none, no_kau",
        ),
    ],
)
def test_bad_gains_fail_with_a_clear_message(kwargs, message):
    env = gym.make("softrigid/Finger-v0")
    args = {"K_P": 1.0, "K_D": 0.5} | kwargs
    with pytest.raises(ValueError, match=message):
        CollocatedPD.for_env(env, **args)


def test_bad_force_gains_and_wrong_env():
    env = gym.make("softrigid/TestbedForce-v0")
    with pytest.raises(ValueError, match="K_I=-0.1 is out of range; expected a finite number >= 0"):
        SensorlessForcePID.for_env(env, K_I=-0.1)
    with pytest.raises(ValueError, match="task is 'force'"):
        CollocatedPD.for_env(env)
    with pytest.raises(ValueError, match="needs a force task"):
        SensorlessForcePID.for_env(gym.make("softrigid/Testbed-v0"))


def test_wrong_observation_shape_is_refused():
    env = gym.make("softrigid/Finger-v0")
    policy = CollocatedPD.for_env(env)
    with pytest.raises(ValueError, match=r"expected \(8,\) or \(B, 8\)"):
        policy(np.zeros(5))


def test_controller_model_mismatch_is_first_class():
    env = gym.make("softrigid/Finger-v0", coupling="neo_hookean")
    same = CollocatedPD.for_env(env)
    other = CollocatedPD.for_env(env, coupling="linear")
    stiffer = CollocatedPD.for_env(env, model={"coupling_stiffness": 3.0})
    assert isinstance(same.model.couplings[0].model, se.NeoHookean)
    assert isinstance(other.model.couplings[0].model, se.Linear)
    assert isinstance(stiffer.model.couplings[0].model, se.NeoHookean)
    assert stiffer.model.couplings[0].k * stiffer.model.couplings[0].model.ddphi0 == pytest.approx(
        3.0
    )
    # a mismatched model regulates to its own idea of the equilibrium: a small, nonzero error
    _, m_other = _run(env, other)
    _, m_same = _run(env, same)
    assert m_same["steady_state_error"] < 1e-4 < m_other["steady_state_error"] < 0.2


def test_zero_and_random_policies():
    env = gym.make("softrigid/Testbed-v0")
    layout = ObservationLayout.from_env(env)
    obs, _ = env.reset(seed=0)
    assert np.all(ZeroPolicy(layout)(obs) == 0)
    a = RandomPolicy(layout, seed=3)(np.tile(obs, (4, 1)))
    b = RandomPolicy(layout, seed=3)(np.tile(obs, (4, 1)))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (4, 1) and np.all(np.abs(a) <= 2.0)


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


def test_stability_check_finger_paper_gains_are_not_covered_but_converge():
    model = se.FingerParams().build()
    report = check_stability(model, 1.0, 0.5, q_low=-np.pi, q_high=np.pi, samples=4000)
    assert not report.satisfied and not report.elastic_dominance
    assert report.lambda_min_KP_Kaa == pytest.approx(2.5)


def test_evaluate_uses_the_same_seeds_and_writes_metrics(tmp_path):
    results, trajs = evaluate(
        "softrigid/Testbed-v0",
        ["pd:feedforward", "zero"],
        episodes=2,
        seed=4,
        env_kwargs={"random_start": True, "random_target": True, "max_episode_steps": 50},
        out=tmp_path,
        progress=False,
    )
    # every episode metric a sweep can name, but the timing and the force and per-joint ones
    regulation = set(EPISODE_METRICS[: EPISODE_METRICS.index("return") + 1])
    assert len(regulation) == 7
    for spec in ("pd:feedforward", "zero"):
        assert regulation <= set(results[spec])
    # same seeds: both policies start from the same states and targets
    for i in range(2):
        np.testing.assert_array_equal(trajs["pd:feedforward"][i].q[0], trajs["zero"][i].q[0])
        np.testing.assert_array_equal(
            trajs["pd:feedforward"][i].qbar_a[0], trajs["zero"][i].qbar_a[0]
        )
    assert not np.array_equal(trajs["zero"][0].q[0], trajs["zero"][1].q[0])
    import json

    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(data) == {"pd:feedforward", "zero"}
    assert (tmp_path / "trajectories.png").stat().st_size > 10_000
    assert (tmp_path / "torques.png").stat().st_size > 10_000


def test_gains_are_typed_frozen_dataclasses():
    import dataclasses

    from softrigid.controllers import ForceGains, PDGains

    g = PDGains.of(2, 1.0, [0.5, 0.7])
    np.testing.assert_array_equal(g.K_D, np.diag([0.5, 0.7]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.K_P = np.eye(2)
    with pytest.raises(ValueError, match="K_P=-1 is invalid"):
        PDGains.of(2, -1, 1)
    assert ForceGains(K_I=0.5).K_I == 0.5
    with pytest.raises(ValueError, match="integral_limit=-1 is out of range"):
        ForceGains(integral_limit=-1)
    env = gym.make("softrigid/Finger-v0")
    assert isinstance(CollocatedPD.for_env(env).gains, PDGains)


def test_observation_layout_is_typed_and_the_same_for_single_and_vector_envs():
    """The env-controller seam: one typed ObservationLayout from envs, not a dict read by getattr."""
    import gymnasium as gym
    from softrigid.envs import ObservationLayout as EnvLayout

    single = gym.make("softrigid/Finger-v0")
    vector = gym.make_vec("softrigid/Finger-v0", num_envs=3)
    layout = single.unwrapped.observation_layout
    assert isinstance(layout, EnvLayout) and ObservationLayout is EnvLayout
    assert vector.unwrapped.observation_layout == layout == ObservationLayout.from_env(single)
    assert layout.dim == single.observation_space.shape[0]

    class NotSoftrigid:
        observation_layout = {"n": 3}  # the old dict form is refused, not read by getattr

    with pytest.raises(TypeError, match="not a softrigid env"):
        ObservationLayout.from_env(NotSoftrigid())
    single.close()
    vector.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K_P": "0.1"}, r"K_P='0.1' is not a number"),
        ({"K_D": True}, r"K_D=True is not a number"),
        ({"K_I": float("nan")}, r"K_I=nan is not finite"),
        ({"integral_limit": -1}, r"integral_limit=-1 is out of range"),
        (
            {"contact_radius": 0.0},
            r"contact_radius=0.0 is out of range; expected a finite number > 0",
        ),
        ({"contact_radius": np.bool_(True)}, r"contact_radius=.*True.* is not a number"),
    ],
)
def test_force_pid_refuses_bad_gains_by_name(kwargs, message):
    """Issue 20: the force PID's gains and radius checked like every other number (by name)."""
    env = gym.make("softrigid/TestbedForce-v0")
    with pytest.raises(ValueError, match=message):
        SensorlessForcePID.for_env(env, **kwargs)


def test_force_pid_takes_numpy_scalar_gains():
    """Issue 20: np.float64 gains (what a sweep or a YAML-through-NumPy pipeline hands over)."""
    env = gym.make("softrigid/TestbedForce-v0")
    numpy_gains = SensorlessForcePID.for_env(
        env, K_P=np.float64(0.02), K_I=np.float32(0.2), K_D=np.int64(0)
    )
    plain = SensorlessForcePID.for_env(env, K_P=0.02, K_I=float(np.float32(0.2)), K_D=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(numpy_gains(obs), plain(obs))
    assert isinstance(numpy_gains.K_P, float)


@pytest.mark.parametrize("policy_kind", ["force", "pd"])
def test_a_non_finite_observation_is_refused_and_leaves_the_state_alone(policy_kind):
    """Issue 20: a NaN observation used to poison the force PID's integral until reset."""
    env_id = "softrigid/TestbedForce-v0" if policy_kind == "force" else "softrigid/Finger-v0"
    env = gym.make(env_id)
    make = SensorlessForcePID.for_env if policy_kind == "force" else CollocatedPD.for_env
    policy, fresh = make(env), make(env)
    obs, _ = env.reset(seed=0)
    policy(obs)
    fresh(obs)
    bad = obs.copy()
    bad[1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite observation \(nan at row 0, element 1\)"):
        policy(bad)
    with pytest.raises(ValueError, match="non-finite observation"):
        policy.predict(np.vstack([obs, bad * np.inf]))
    np.testing.assert_array_equal(policy(obs), fresh(obs))  # the refused calls changed nothing


def test_force_pid_says_so_when_the_batch_size_changes_mid_episode():
    """Issue 20: the integrals restart on a new batch size: with a warning, not silently."""
    env = gym.make("softrigid/TestbedForce-v0")
    policy = SensorlessForcePID.for_env(env)
    obs, _ = env.reset(seed=0)
    policy(np.vstack([obs, obs]))
    with pytest.warns(RuntimeWarning, match="a batch of 3 observations after 2"):
        policy(np.vstack([obs, obs, obs]))
    policy.reset()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy(obs)  # after reset(): a new batch size is a new start, no warning


@pytest.mark.parametrize("env_id", ["softrigid/Testbed-v0", "softrigid/TestbedForce-v0"])
def test_the_twins_effects_are_the_plants_not_the_controllers(env_id):
    """A controller of the twin (effects="testbed") holds the nominal model: the effects are what
    the plant has and the model lacks, so its law equals the ideal env's law."""
    twin, ideal = gym.make(env_id, effects="testbed"), gym.make(env_id)
    assert twin.unwrapped.model.effects is not None
    make = SensorlessForcePID.for_env if "Force" in env_id else CollocatedPD.for_env
    on_twin, on_ideal = make(twin), make(ideal)
    assert on_twin.model.effects is None
    np.testing.assert_array_equal(
        on_twin.model.mass_matrix(np.zeros(2)), on_ideal.model.mass_matrix(np.zeros(2))
    )
    obs, _ = ideal.reset(seed=0)
    np.testing.assert_array_equal(on_twin(obs), on_ideal(obs))


def test_controller_refusals_name_what_is_wrong():
    """Issue 20's probe: a force PID on a regulation env read a contact radius it has not (an
    AttributeError); an unknown model field was a raw TypeError from the parameter class."""
    with pytest.raises(ValueError, match="needs a force task; this env's task is 'regulate'"):
        SensorlessForcePID.for_env(gym.make("softrigid/Finger-v0"))
    with pytest.raises(ValueError, match=r"unknown field\(s\) 'nope' for FingerParams; accepted: "):
        CollocatedPD.for_env(gym.make("softrigid/Finger-v0"), model={"nope": 1})
