"""The native SB3 ``VecEnv`` adapter (``softrigid.experiments.sb3_vec_env``): what SB3's own
VecEnv tests check (spaces, dtypes, auto-reset, ``terminal_observation``, truncation and
termination flags, seeding, the per-env calls), step-by-step equality with SB3's ``DummyVecEnv``
of single envs under the same seeds, and ``VecNormalize``, PPO and SAC on top."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import softrigid.envs as se  # noqa: E402
import torch  # noqa: E402
from fresh_process import run_python  # noqa: E402
from softrigid.experiments.sb3_vec_env import NativeVecEnv, make_native_vec_env  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecEnv,
    VecMonitor,
    VecNormalize,
)

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("sb3-vec-env")

FINGER = "softrigid/Finger-v0"
RANDOM = {"random_start": True, "random_target": True}
# A pulse on the unactuated joint that drives the neo-Hookean coupling out of its valid range
# (or the state to non-finite values) a few steps into most episodes.
BREAKING = {
    "coupling": "neo_hookean",
    "random_start": True,
    "start_noise": (0.5, 2.0),
    # 300 N m: within the pulse bound of 10 times the torque limit, raised to 30 N m for it (the
    # actions of these tests stay far below either limit)
    "model": {"torque_limit": 30.0},
    "disturbance": [se.Pulse(2, 0.06, 0.03, 300.0)],
}


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """SB3's small MLPs train fastest on one thread (more only compete with the kernel's)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


class _Offset(gym.vector.VectorActionWrapper):
    """A stand-in for a residual-action wrapper: adds a fixed torque to every action."""

    def __init__(self, env, offset):
        super().__init__(env)
        self.offset = np.asarray(offset, dtype=np.float64)

    def actions(self, actions):
        return actions + self.offset


def _dummy(env_id: str, n: int, seed: int | None, max_steps: int, rescale: bool = True, **kw):
    """SB3's DummyVecEnv of single envs, seeded as ``make_vec_env`` seeds it."""

    def make():
        env = gym.make(env_id, max_episode_steps=max_steps, **kw)
        return gym.wrappers.RescaleAction(env, -1, 1) if rescale else env

    venv = DummyVecEnv([make for _ in range(n)])
    venv.seed(seed)
    return venv


def _native(env_id: str, n: int, seed: int | None, max_steps: int, rescale: bool = True, **kw):
    return make_native_vec_env(
        env_id,
        n,
        seed=seed,
        env_kwargs={"max_episode_steps": max_steps, **kw},
        rescale_action=rescale,
    )


def _assert_infos_equal(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key in a:
        if isinstance(a[key], str):
            assert a[key] == b[key], key
        else:
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-12, err_msg=key)


def _compare(native: VecEnv, dummy: VecEnv, actions: np.ndarray) -> dict[str, int]:
    """Step both with the same actions and assert every output equal; count the episode ends."""
    np.testing.assert_allclose(native.reset(), dummy.reset(), rtol=0, atol=1e-12)
    for a, b in zip(native.reset_infos, dummy.reset_infos):
        _assert_infos_equal(a, b)
    counts = {"truncated": 0, "terminated": 0}
    for action in actions:
        obs_n, rew_n, done_n, info_n = native.step(action)
        obs_d, rew_d, done_d, info_d = dummy.step(action)
        assert obs_n.dtype == obs_d.dtype and rew_n.dtype == rew_d.dtype
        np.testing.assert_allclose(obs_n, obs_d, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(rew_n, rew_d)
        np.testing.assert_array_equal(done_n, done_d)
        for a, b in zip(info_n, info_d):
            _assert_infos_equal(a, b)
        for i in np.flatnonzero(done_n):
            _assert_infos_equal(native.reset_infos[i], dummy.reset_infos[i])
            if info_n[i]["TimeLimit.truncated"]:
                counts["truncated"] += 1
            else:
                counts["terminated"] += 1
                assert info_n[i]["termination_reason"]
    return counts


# ------------------------------------------------------------------------------ SB3's checks
def test_spaces_dtypes_and_reset():
    venv = _native(FINGER, 3, 0, 50)
    assert isinstance(venv, VecEnv) and venv.num_envs == 3
    assert venv.observation_space == gym.spaces.Box(-np.inf, np.inf, (8,), np.float64)
    assert venv.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float64)
    obs = venv.reset()
    assert obs.shape == (3, 8) and obs.dtype == venv.observation_space.dtype
    assert all(venv.observation_space.contains(o) for o in obs)
    assert [sorted(d) for d in venv.reset_infos] == [["energy", "q_u_eq", "t"]] * 3
    obs, rew, done, infos = venv.step(np.zeros((3, 2), np.float32))
    assert obs.shape == (3, 8) and obs.dtype == np.float64
    assert rew.shape == (3,) and rew.dtype == np.float32
    assert done.shape == (3,) and done.dtype == np.bool_
    assert isinstance(infos, list) and len(infos) == 3
    assert {"reward_error", "reward_velocity", "reward_torque", "t", "tau"} <= set(infos[0])
    assert infos[0]["TimeLimit.truncated"] is False and isinstance(infos[0]["t"], float)
    unscaled = _native(FINGER, 2, 0, 50, rescale=False)
    assert unscaled.action_space == gym.spaces.Box(-10.0, 10.0, (2,), np.float64)
    venv.close()


def test_truncation_autoresets_in_the_same_step():
    k = 7
    venv = _native(FINGER, 2, 5, k, **RANDOM)
    first = venv.reset()
    zero = np.zeros((2, 2))
    for step in range(1, 3 * k + 1):
        obs, _, done, infos = venv.step(zero)
        assert done.tolist() == [step % k == 0] * 2
        for i in range(2):
            assert infos[i]["TimeLimit.truncated"] is bool(step % k == 0)
            assert "termination_reason" not in infos[i]
        if step % k == 0:
            for i in range(2):
                last = infos[i]["terminal_observation"]
                assert infos[i]["t"] == pytest.approx(k * 0.01)  # the finished step's info
                assert not np.array_equal(last, obs[i])
                assert venv.reset_infos[i]["t"] == 0.0
                assert obs[i, 3:6].tolist() != first[i, 3:6].tolist()  # a new random start
        elif step % k == 1 and step > 1:
            # The copy reset by the adapter is not reset again by the vector env's NEXT_STEP
            # autoreset: this is the new episode's first step.
            assert [d["t"] for d in infos] == pytest.approx([0.01, 0.01])


def test_terminal_observation_is_the_last_observation():
    """Against the raw vector env: its NEXT_STEP step returns the finished episode's last
    observation; the adapter's ``terminal_observation`` must be that array."""
    k = 5
    venv = _native(FINGER, 3, 1, k, **RANDOM)
    raw = gym.make_vec(
        FINGER, 3, vectorization_mode="vector_entry_point", max_episode_steps=k, **RANDOM
    )
    venv.reset()
    raw.reset(seed=1)
    actions = np.random.default_rng(0).uniform(-1, 1, (k, 3, 2))
    for a in actions:
        raw_obs, *_ = raw.step(a * 10.0)
        obs, _, done, infos = venv.step(a)
    assert done.all()
    for i in range(3):
        # (10 a against the rescaling's (a - 0) / 0.1: equal to rounding)
        np.testing.assert_allclose(infos[i]["terminal_observation"], raw_obs[i], rtol=0, atol=1e-12)
    raw_obs, *_ = raw.step(np.zeros((3, 2)))  # the raw env's NEXT_STEP reset
    np.testing.assert_array_equal(obs, raw_obs)


OVERFLOW = pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")


@OVERFLOW  # a diverging step's reward does not fit float32 (DummyVecEnv's reward dtype) either
def test_termination_with_a_reason():
    venv = _native(FINGER, 4, 3, 12, **BREAKING)
    venv.reset()
    seen = 0
    for _ in range(30):
        obs, _, done, infos = venv.step(np.zeros((4, 2)))
        for i in range(4):
            if done[i] and not infos[i]["TimeLimit.truncated"]:
                seen += 1
                assert (
                    "valid range" in infos[i]["termination_reason"]
                    or "non-finite" in (infos[i]["termination_reason"])
                )
                assert np.isfinite(infos[i]["terminal_observation"]).all()
                assert venv.reset_infos[i]["t"] == 0.0
            else:
                assert "termination_reason" not in infos[i]
    assert seen >= 4


# ------------------------------------------------------------------------------ = DummyVecEnv
@pytest.mark.parametrize(
    ("rescale", "steps"), [(True, 300), (False, 120)], ids=["rescaled", "torques"]
)
def test_trajectories_equal_dummy_vec_env(rescale, steps):
    n, k = 4, 40
    scale = 1.0 if rescale else 10.0
    actions = np.random.default_rng(1).uniform(-1.2, 1.2, (steps, n, 2)) * scale
    native = _native(FINGER, n, 11, k, rescale, **RANDOM)
    dummy = _dummy(FINGER, n, 11, k, rescale, **RANDOM)
    counts = _compare(native, dummy, actions.astype(np.float32))
    assert counts["truncated"] == n * (steps // k)
    # The seeds applied once: a second reset() continues each copy's generator, as DummyVecEnv.
    counts = _compare(native, dummy, actions[:50])
    assert counts["truncated"] == n


@OVERFLOW
def test_termination_trajectories_equal_dummy_vec_env():
    actions = np.random.default_rng(2).uniform(-1, 1, (120, 4, 2))
    counts = _compare(
        _native(FINGER, 4, 3, 12, **BREAKING), _dummy(FINGER, 4, 3, 12, **BREAKING), actions
    )
    assert counts["terminated"] >= 10 and counts["truncated"] >= 1


def test_seed_and_options_equal_dummy_vec_env():
    native = _native(FINGER, 3, None, 20)
    dummy = _dummy(FINGER, 3, None, 20)
    assert native.seed(7) == dummy.seed(7) == [7, 8, 9]
    # Options for the next reset only: one for all copies, then one per copy.
    native.set_options({"random_start": True, "target": [-1.0, 0.5]})
    dummy.set_options({"random_start": True, "target": [-1.0, 0.5]})
    actions = np.random.default_rng(3).uniform(-1, 1, (45, 3, 2))
    _compare(native, dummy, actions)
    per_copy = [{"random_start": True}, {}, {"target": [-0.5, 0.2]}]
    native.seed(9)
    dummy.seed(9)
    native.set_options(per_copy)
    dummy.set_options(per_copy)
    obs = native.reset()
    np.testing.assert_array_equal(obs[2, 6:], [-0.5, 0.2])
    dummy.reset()
    native.seed(9)
    dummy.seed(9)
    native.set_options(per_copy)
    dummy.set_options(per_copy)
    _compare(native, dummy, actions)


def test_gymnasium_sync_vector_env_equal_dummy_vec_env():
    """Any NEXT_STEP Gymnasium vector env honouring reset_mask works (here float32 Pendulum)."""
    sync = gym.make_vec("Pendulum-v1", 3, vectorization_mode="sync", max_episode_steps=25)
    native = NativeVecEnv(sync, seed=4)
    assert native.observation_space.dtype == np.float32
    counts = _compare(
        native, _dummy("Pendulum-v1", 3, 4, 25), np.random.default_rng(4).uniform(-1, 1, (80, 3, 1))
    )
    assert counts["truncated"] == 9


# ------------------------------------------------------------------------------ per-env calls
def test_get_set_attr_env_method_and_wrappers():
    offset = np.array([0.5, -0.25])
    venv = make_native_vec_env(
        FINGER, 3, seed=0, wrappers=[lambda v: _Offset(v, offset)], rescale_action=False
    )
    venv.reset()
    assert venv.env_is_wrapped(_Offset) == [True] * 3
    _, _, _, infos = venv.step(np.zeros((3, 2)))
    np.testing.assert_array_equal(infos[1]["tau"], offset)
    assert venv.get_attr("offset", 2)[0] is venv.vector_env.offset
    assert venv.env_is_wrapped(Monitor, indices=[1]) == [False]
    assert venv.get_attr("action_space", 0) == [venv.action_space]
    assert venv.get_attr("dt") == [0.01] * 3
    sim = venv.get_attr("simulation")[0]
    assert sim.B == 3
    q, qd = venv.get_attr("state", indices=[2])[0]
    np.testing.assert_array_equal(np.concatenate([q, qd]), sim.X[2])
    rngs = venv.get_attr("np_random")
    assert len({id(r) for r in rngs}) == 3
    assert venv.has_attr("observation_layout") and not venv.has_attr("no_such_thing")
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_thing")
    venv.set_attr("custom_flag", 5)
    assert venv.get_attr("custom_flag", [0, 2]) == [5, 5]
    with pytest.raises(ValueError, match="share one vector env"):
        venv.set_attr("custom_flag", 6, indices=[1])
    calls = []
    venv.set_attr("double", lambda x: calls.append(x) or 2 * x)
    assert venv.env_method("double", 4, indices=[0, 2]) == [8, 8]
    assert calls == [4]  # called once on the shared vector env
    obs, info = venv.env_method("reset", indices=[1], options={"target": [-0.3, 0.3]})[0]
    np.testing.assert_array_equal(obs[6:], [-0.3, 0.3])
    assert info["t"] == 0.0
    assert venv.seed(3) == [3, 4, 5]
    with pytest.raises(ValueError, match="autoreset_mode"):
        NativeVecEnv(
            gym.make_vec(
                "Pendulum-v1",
                2,
                vectorization_mode="sync",
                vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
            )
        )


@OVERFLOW
def test_gymnasium_episode_statistics_wrapper():
    """A stateful vector wrapper that honours reset_mask sees the adapter's masked resets: the
    episode lengths and returns it reports match the steps, with copies ending apart."""
    venv = make_native_vec_env(
        FINGER,
        4,
        seed=3,
        env_kwargs={"max_episode_steps": 12, **BREAKING},
        wrappers=[gym.wrappers.vector.RecordEpisodeStatistics],
    )
    venv.reset()
    length, ret, ends = np.zeros(4, int), np.zeros(4), set()
    for _ in range(40):
        _, reward, done, infos = venv.step(np.zeros((4, 2)))
        length += 1
        ret += reward
        for i in np.flatnonzero(done):
            assert infos[i]["episode"]["l"] == length[i]
            if np.isfinite(ret[i]):
                assert infos[i]["episode"]["r"] == pytest.approx(ret[i], rel=1e-5)
            ends.add(int(length[i]))
            length[i], ret[i] = 0, 0.0
        for i in np.flatnonzero(~done):
            assert "episode" not in infos[i]
    assert len(ends) > 1


def test_render_and_get_images():
    venv = make_native_vec_env(FINGER, 2, seed=0, env_kwargs={"render_mode": "rgb_array"})
    assert venv.render_mode == "rgb_array" and "rgb_array" in venv.metadata["render_modes"]
    assert venv.metadata["render_fps"] == 100
    venv.reset()
    frames = venv.get_images()
    assert len(frames) == 2 and frames[0].ndim == 3 and frames[0].dtype == np.uint8
    big = venv.render()
    assert (
        big.ndim == 3 and big.shape[0] * big.shape[1] >= 2 * frames[0].shape[0] * frames[0].shape[1]
    )
    assert venv.env_method("render", indices=1)[0].shape == frames[1].shape
    venv.close()
    no_mode = make_native_vec_env(FINGER, 2)
    with pytest.warns(UserWarning):
        assert no_mode.get_images() == [None, None]


def test_info_split_per_copy():
    """The vector info as per-copy dicts: masks honoured (nested dicts too), arrays as rows,
    numbers as Python numbers, any string as a key, a subset of copies, an extra key."""
    from softrigid.experiments.sb3_vec_env import _split_info

    some = np.array([True, False, True, False])
    odd = 'it\'s {a} "key"\n'
    info = {
        "x": np.arange(4.0),
        "_x": np.ones(4, bool),
        odd: np.arange(8).reshape(4, 2),
        "_" + odd: np.ones(4, bool),
        "reason": np.array(["a", "", "c", ""], dtype=object),
        "_reason": some,
        "episode": {"r": np.arange(4.0) + 0.5, "_r": some},
        "_episode": some,
        "shared": 7,
    }
    out = _split_info(info, 4, extra=("flag", [True, False, False, True]))
    assert [sorted(d) for d in out] == [
        sorted(["x", odd, "reason", "episode", "shared", "flag"]),
        sorted(["x", odd, "shared", "flag"]),
    ] * 2
    assert out[2]["x"] == 2.0 and type(out[2]["x"]) is float and out[3]["flag"] is True
    np.testing.assert_array_equal(out[1][odd], [2, 3])
    assert out[2]["reason"] == "c" and out[2]["episode"] == {"r": 2.5}
    assert out[0]["shared"] == 7
    rows = np.array([2, 1])
    part = _split_info(info, 4, rows)
    assert [d["x"] for d in part] == [2.0, 1.0]
    assert "reason" in part[0] and "reason" not in part[1]
    assert part[0]["episode"] == {"r": 2.5}


# ------------------------------------------------------------------------------ SB3 on top
def test_vec_normalize_and_monitor_on_top(tmp_path):
    venv = VecNormalize(VecMonitor(_native(FINGER, 4, 0, 20, **RANDOM)), gamma=0.9)
    venv.reset()
    rng = np.random.default_rng(5)
    for _ in range(50):
        _, _, done, infos = venv.step(rng.uniform(-1, 1, (4, 2)))
        if done.any():
            i = int(np.flatnonzero(done)[0])
            assert infos[i]["episode"]["l"] == 20
    path = tmp_path / "vecnormalize.pkl"
    venv.save(path)
    loaded = VecNormalize.load(path, _native(FINGER, 4, 0, 20, **RANDOM))
    np.testing.assert_array_equal(loaded.obs_rms.mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(loaded.obs_rms.var, venv.obs_rms.var)
    np.testing.assert_array_equal(loaded.ret_rms.var, venv.ret_rms.var)
    raw = venv.get_original_obs()
    np.testing.assert_array_equal(loaded.normalize_obs(raw), venv.normalize_obs(raw))


def test_ppo_trains():
    venv = _native(FINGER, 4, 0, 50, **RANDOM)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 2) and np.all(np.abs(action) <= 1.0)


def test_sac_trains():
    venv = _native(FINGER, 2, 0, 50, **RANDOM)
    model = SAC(
        "MlpPolicy", venv, learning_starts=20, batch_size=32, buffer_size=1000, seed=0, device="cpu"
    )
    model.learn(total_timesteps=200)
    assert model.num_timesteps == 200 and model.replay_buffer.size() == 100


def test_torch_threads_survive_the_kernel_threads():
    """numba's OpenMP layer resets torch's thread count when it starts (building the first
    vector env starts it); the adapter restores the caller's. A fresh process: it starts once."""
    code = (
        "import numpy as np, torch\n"
        "torch.set_num_threads(1)\n"
        "a = torch.randn(256, 256); (a @ a).sum()\n"  # torch's OpenMP runtime in use
        "from softrigid.experiments.sb3_vec_env import make_native_vec_env\n"
        "v = make_native_vec_env('softrigid/Finger-v0', 4, seed=0)\n"
        "v.reset(); v.step(np.zeros((4, 2)))\n"
        "print(torch.get_num_threads())\n"
    )
    assert run_python(code, timeout=120).split()[-1] == "1"


def test_get_attr_state_is_q_and_qd_on_the_twin_too():
    """With the twin's effects the simulation's state has internal columns after q, q' (the
    coupling's Maxwell branch, the gear, the dissipated energy): `state` is still (q, q')."""
    from softrigid.experiments.sb3_vec_env import make_native_vec_env

    venv = make_native_vec_env(
        "softrigid/Testbed-v0", n_envs=2, seed=0, env_kwargs={"effects": "testbed"}
    )
    venv.reset()
    sim = venv.get_attr("simulation")[0]
    assert sim.X.shape[1] > 2 * sim.n
    q, qd = venv.get_attr("state", indices=[1])[0]
    assert q.shape == qd.shape == (sim.n,)
    np.testing.assert_array_equal(np.concatenate([q, qd]), sim.X[1, : 2 * sim.n])
