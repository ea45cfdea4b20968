"""Cross-cutting: the Gymnasium contract of every env id and coupling model, and the promises
every env keeps (the package's own tests; one module's tests go in its test_<module>.py)."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs as se
from fresh_process import run_python
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from tolerances import BATCHED, SAME_FORMULA

IDS = se.ENV_IDS


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_env_checkers(env_id, coupling):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded observations, non-normalized torques: by design
        env = gym.make(env_id, coupling=coupling)
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id, coupling=coupling).unwrapped, warn=False)
        check_env(gym.make(env_id, coupling=coupling, render_mode="rgb_array").unwrapped)


def test_flipper_tracking_passes_the_checkers_too():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(gym.make("softrigid/Flipper-v0", task="track").unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_and_layout(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    model = env.unwrapped.model
    assert obs.dtype == np.float64 and obs.shape == env.observation_space.shape
    assert env.action_space.dtype == np.float64 and env.action_space.shape == (model.m,)
    q, qd = env.unwrapped.state
    np.testing.assert_array_equal(obs[: model.n], q)
    np.testing.assert_array_equal(obs[model.n : 2 * model.n], qd)
    assert {"t", "energy", "q_u_eq"} <= set(info)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert {"energy", "q_u_eq", "tau", "reward_error", "reward_velocity", "reward_torque"} <= set(
        info
    )
    assert reward == pytest.approx(
        info["reward_error"] + info["reward_velocity"] + info["reward_torque"]
    )


def test_episode_lengths():
    steps = {i: gym.spec(i).max_episode_steps for i in IDS}
    assert steps == {
        "softrigid/Finger-v0": 2000,
        "softrigid/Flipper-v0": 1000,
        "softrigid/Testbed-v0": 1000,
        "softrigid/TestbedForce-v0": 1000,
    }
    env = gym.make("softrigid/Testbed-v0")
    env.reset(seed=0)
    for k in range(1000):
        _, _, terminated, truncated, _ = env.step(np.zeros(1))
        assert not terminated
        assert truncated == (k == 999)


def test_goal_in_observation():
    obs, _ = gym.make("softrigid/Finger-v0").reset(seed=0)
    np.testing.assert_array_equal(obs[6:], [-1.1, 0.7])
    env = gym.make("softrigid/Flipper-v0", task="track")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (15,)
    for _ in range(25):  # t = 0.25 s: 0.5 sin(pi / 4), phase pi / 4
        obs, *_ = env.step(np.zeros(1))
    np.testing.assert_allclose(
        obs[12:], [0.5 * np.sin(np.pi / 4), np.sin(np.pi / 4), np.cos(np.pi / 4)], atol=1e-12
    )
    obs, _ = gym.make("softrigid/TestbedForce-v0", target=1.7).reset(seed=0)
    np.testing.assert_array_equal(obs[4:], [1.7])


@pytest.mark.parametrize("env_id", IDS)
def test_seeded_determinism_with_random_start_and_target(env_id):
    def rollout(seed):
        env = gym.make(env_id, random_start=True, random_target=True)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(123)
        for _ in range(30):
            obs, *_ = env.step(rng.uniform(-0.05, 0.05, env.action_space.shape))
            out.append(obs)
        return np.array(out)

    a, b, c = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[0], c[0])


@pytest.mark.parametrize("env_id", IDS)
def test_pickling_keeps_state(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=1)
    env.step(env.action_space.sample() * 0.01)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    action = np.full(env.action_space.shape, 0.01)
    a = env.step(action)
    b = clone.step(action)
    np.testing.assert_array_equal(a[0], b[0])
    assert clone.render().shape == env.render().shape


@pytest.mark.parametrize("env_id", IDS)
def test_batched_equals_single_including_autoreset(env_id):
    N, seed, horizon = 4, 3, 25
    kwargs = dict(random_start=True, random_target=True)
    venv = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", max_episode_steps=10, **kwargs
    )
    singles = [gym.make(env_id, max_episode_steps=10, **kwargs) for _ in range(N)]
    obs_v, _ = venv.reset(seed=seed)
    obs_s = np.array([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_allclose(obs_v, obs_s, rtol=0, atol=BATCHED)
    rng = np.random.default_rng(0)
    done = np.zeros(N, bool)
    for _ in range(horizon):
        actions = rng.uniform(-0.05, 0.05, (N,) + singles[0].action_space.shape)
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # NEXT_STEP autoreset: this step is the reset
                o, _ = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = env.step(actions[i])
                np.testing.assert_allclose(
                    info_v["energy"][i], info["energy"], rtol=0, atol=BATCHED
                )
            np.testing.assert_allclose(obs_v[i], o, rtol=0, atol=BATCHED)
            assert rew_v[i] == pytest.approx(r, abs=BATCHED)
            assert (term_v[i], trunc_v[i]) == (te, tr)
            done[i] = te or tr
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


def test_non_finite_state_terminates_with_a_reason_and_no_nan():
    # A physics step near RK4's limit at rest (accepted at construction: envs/physics_step.py)
    # diverges from a fast start, where the Coriolis terms make the modes faster.
    env = gym.make("softrigid/Finger-v0", model={"dt": 0.2, "substeps": 10})
    env.reset(seed=0, options={"qd": [100.0, -100.0, 100.0]})
    for _ in range(50):
        obs, reward, terminated, truncated, info = env.step(np.array([10.0, -10.0]))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated:
            break
    assert terminated
    assert "non-finite state" in info["termination_reason"]


def test_leaving_the_valid_range_terminates_with_a_reason():
    env = gym.make(
        "softrigid/Testbed-v0",
        coupling="neo_hookean",
        model={"coupling_stiffness": 1e-6, "dt": 0.05, "substeps": 1},
    )
    env.reset(seed=0)
    for _ in range(200):
        obs, _, terminated, _, info = env.step(np.array([2.0]))
        if terminated:
            break
    assert terminated, "the neo-Hookean coupling never left |delta| < pi/2"
    assert "valid range of the neo_hookean model" in info["termination_reason"]
    assert np.all(np.isfinite(obs))


def test_nan_action_is_refused_and_changes_nothing():
    env = gym.make("softrigid/Finger-v0")
    env.reset(seed=0)
    before = env.unwrapped.state
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([np.nan, 0.0]))
    np.testing.assert_array_equal(env.unwrapped.state[0], before[0])
    with pytest.raises(ValueError, match="expected 2 torque"):
        env.step(np.zeros(3))


def test_actions_are_clipped_to_the_torque_limit():
    env = gym.make("softrigid/Testbed-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([50.0]))
    assert info["tau"][0] == 2.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"model": {"link_mass": -1.0}}, r"link_mass=-1.0 is invalid: expected .* kg, each > 0"),
        ({"model": {"link_length": 0.0}}, r"link_length=0.0 is invalid"),
        ({"model": {"link_mass": [0.1, 0.1]}}, r"link_mass=\[0.1, 0.1\] .* sequence of 3"),
        ({"model": {"joint_stiffness": -0.5}}, r"joint_stiffness=-0.5 .* >= 0"),
        ({"model": {"damping": -0.1}}, r"damping=-0.1"),
        ({"model": {"coupling_stiffness": -2.0}}, r"coupling_stiffness=-2.0"),
        ({"model": {"substeps": 0}}, r"substeps=0 .* integer >= 1"),
        ({"model": {"dt": 0.0}}, r"dt=0.0 .* > 0"),
        ({"model": {"torque_limit": [1.0]}}, r"torque_limit=\[1.0\] .* sequence of 2"),
        ({"model": {"link_mas": 0.1}}, r"unknown field\(s\) 'link_mas'"),
        ({"coupling": "linaer"}, r"choose one of: linear, distance, rejection, neo_hookean"),
        ({"target": [1.0]}, r"target=\[1.0\]: expected 2 finite"),
        ({"start_noise": (-1, 0)}, r"start_noise"),
        ({"render_mode": "ascii"}, r"render_mode='ascii' is not supported"),
        ({"reward_weights": {"eror": 1.0}}, r"unknown term 'eror'"),
        ({"disturbance": [{"joint": 7, "start": 0, "duration": 1, "torque": 1}]}, r"joint=7"),
    ],
)
def test_bad_parameters_fail_at_construction(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("softrigid/Finger-v0", **kwargs)


def test_unknown_argument_lists_the_accepted_ones():
    with pytest.raises(TypeError, match=r"unexpected argument\(s\) 'clmap'; accepted: .*clamp"):
        gym.make("softrigid/Testbed-v0", clmap=0.2)
    with pytest.raises(TypeError, match=r"'clamp'; accepted: coupling, model"):
        gym.make("softrigid/Finger-v0", clamp=0.2)


def test_bad_testbed_and_flipper_parameters():
    with pytest.raises(ValueError, match="contact_radius=0.5 .* link_length"):
        gym.make("softrigid/TestbedForce-v0", model={"contact_radius": 0.5})
    with pytest.raises(ValueError, match="clamp='x'"):
        gym.make("softrigid/Testbed-v0", clamp="x")
    with pytest.raises(ValueError, match="task='swim'"):
        gym.make("softrigid/Flipper-v0", task="swim")
    with pytest.raises(ValueError, match="ray_angles=.* sequence of 4"):
        gym.make("softrigid/Flipper-v0", model={"n_rays": 4})
    with pytest.raises(ValueError, match="unknown field"):
        gym.make("softrigid/Flipper-v0", model={"rays": 4})


def test_bad_reset_options():
    env = gym.make("softrigid/Finger-v0")
    with pytest.raises(ValueError, match="'randomize' are not understood"):
        env.reset(options={"randomize": True})
    with pytest.raises(ValueError, match=r"options\['q'\]"):
        env.reset(options={"q": [0.0]})


def test_model_overrides_reach_the_physics():
    env = gym.make("softrigid/Finger-v0", model={"link_mass": 0.2, "coupling_stiffness": 3.0})
    p = env.unwrapped.params
    assert p.link_mass == (0.2, 0.2, 0.2)
    assert env.unwrapped.model.couplings[0].k == 3.0
    from dataclasses import replace

    params = replace(se.FingerParams(), joint_stiffness=(1.0, 2.0, 3.0))
    env = gym.make("softrigid/Finger-v0", model=params)
    assert env.unwrapped.model.joint_stiffness == (1.0, 2.0, 3.0)


def test_reset_options_set_start_and_target():
    env = gym.make("softrigid/Finger-v0")
    obs, info = env.reset(
        seed=0, options={"q": [0.1, 0.2, 0.3], "qd": [0, 0, 1.0], "target": [0.2, 0.1]}
    )
    np.testing.assert_array_equal(obs, [0.1, 0.2, 0.3, 0, 0, 1.0, 0.2, 0.1])
    model = env.unwrapped.model
    np.testing.assert_allclose(
        info["q_u_eq"], se.unactuated_equilibrium(model, np.array([0.2, 0.1]))
    )
    # random_target draws from target_range, with the env's own generator
    env = gym.make(
        "softrigid/Finger-v0", random_target=True, target_range=((-0.2, 0.1), (-0.1, 0.3))
    )
    obs, _ = env.reset(seed=5)
    assert -0.2 <= obs[6] <= -0.1 and 0.1 <= obs[7] <= 0.3


def test_user_coupling_model_on_the_numpy_path_matches_the_compiled_one():
    class MyNeoHookean(se.CouplingModel):
        name = "my_nh"

        def phi(self, d):
            return np.tan(d) ** 2

        def dphi(self, d):
            t = np.tan(d)
            return 2 * t * (1 + t * t)

        def ddphi(self, d):
            t2 = np.tan(d) ** 2
            return 2 * (1 + t2) ** 2 + 4 * t2 * (1 + t2)

        @property
        def valid_range(self):
            return (-np.pi / 2, np.pi / 2)

    for env_id in ("softrigid/Finger-v0", "softrigid/TestbedForce-v0"):
        a = gym.make(env_id, coupling="neo_hookean")
        b = gym.make(env_id, coupling=MyNeoHookean())
        assert a.unwrapped.model.compiled and not b.unwrapped.model.compiled
        oa, _ = a.reset(seed=2, options={"random_start": True})
        ob, _ = b.reset(seed=2, options={"random_start": True})
        for _ in range(100):
            action = np.full(a.action_space.shape, 0.1)
            ra, rb = a.step(action), b.step(action)
            np.testing.assert_allclose(ra[0], rb[0], rtol=SAME_FORMULA, atol=SAME_FORMULA)
            assert ra[1] == pytest.approx(rb[1], rel=SAME_FORMULA, abs=SAME_FORMULA)
            np.testing.assert_allclose(ra[4]["energy"], rb[4]["energy"], atol=SAME_FORMULA)


def test_ids_resolve_without_an_import_and_the_hardware_id_is_nondeterministic():
    code = (
        "import gymnasium as gym; env = gym.make('softrigid.envs:softrigid/Finger-v0'); "
        "print(env.spec.id, gym.spec('softrigid/TestbedHardware-v0').nondeterministic)"
    )
    assert run_python(code).split() == ["softrigid/Finger-v0", "True"]


def test_typed_package_markers_ship():
    import importlib.resources

    for pkg in (
        "softrigid.envs",
        "softrigid.controllers",
        "softrigid.hardware",
        "softrigid.experiments",
    ):
        assert importlib.resources.files(pkg).joinpath("py.typed").is_file()


def test_importing_the_envs_makes_openmp_threads_wait_passively_unless_told_otherwise():
    """numba's threaded kernels run on OpenMP, whose spinning threads made the threaded step many
    times slower than the serial one on a busy machine (docs/models.md); a user's own setting
    wins."""
    import os

    code = "import os, softrigid.envs; print(os.environ['OMP_WAIT_POLICY'])"
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    assert run_python(code, env=env).strip() == "PASSIVE"
    env["OMP_WAIT_POLICY"] = "ACTIVE"
    assert run_python(code, env=env).strip() == "ACTIVE"
