"""RL pieces: the training wrappers, the zoo-format hyperparameter files, the SB3 agent as a policy,
and `softrigid train` run for a few hundred steps (a subprocess, as a user runs it)."""

from __future__ import annotations

import subprocess

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
import yaml
from softrigid.controllers import CollocatedPD, SB3Agent
from softrigid.experiments.checks import UsageError
from softrigid.experiments.rl_wrappers import (
    DomainRandomization,
    ResidualAction,
    VectorResidualAction,
    parse_randomize,
)
from softrigid.experiments.train import (
    CONFIG_DIR,
    TrainError,
    load_hyperparams,
    parse_set,
    resolve_hyperparams,
)

SHIPPED = sorted(p for p in CONFIG_DIR.glob("*.yml") if p.name != "gains.yml")


# ----------------------------------------------------------------------------- wrappers
def test_residual_with_a_zero_agent_is_the_base_controller():
    env = ResidualAction(gym.make("softrigid/Finger-v0"), base="pd:none")
    plain = gym.make("softrigid/Finger-v0")
    base = CollocatedPD.for_env(plain, K_P=1.0, K_D=0.5, compensation="none")
    obs, _ = env.reset(seed=3)
    obs2, _ = plain.reset(seed=3)
    for _ in range(50):
        obs, _, _, _, info = env.step(np.zeros(2))
        obs2, *_ = plain.step(base(obs2))
    np.testing.assert_array_equal(obs, obs2)
    assert np.abs(info["base_tau"]).max() > 0  # the base did act
    with pytest.raises(ValueError, match="a residual base is a controller spec"):
        ResidualAction(gym.make("softrigid/Finger-v0"), base="sb3:x.zip")


def test_vector_residual_equals_single_residual():
    n = 3
    venv = VectorResidualAction(
        gym.make_vec("softrigid/Finger-v0", num_envs=n, vectorization_mode="vector_entry_point"),
        base="pd:none",
    )
    singles = [ResidualAction(gym.make("softrigid/Finger-v0"), base="pd:none") for _ in range(n)]
    obs, _ = venv.reset(seed=5, options=None)
    obs_s = np.array([e.reset(seed=5 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(obs, obs_s)
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(-0.2, 0.2, (n, 2))
        obs, *_ = venv.step(a)
        obs_s = np.array([e.step(a[i])[0] for i, e in enumerate(singles)])
    np.testing.assert_allclose(obs, obs_s, atol=1e-12)


def test_residual_base_with_its_own_model_is_the_mismatched_law():
    """``controller=``: the base keeps a linear model on a neo-Hookean plant (the mismatch
    residual on the native vector env); without it the base would use the plant's own law."""
    kw = dict(coupling="neo_hookean", random_target=True)
    mismatched = {"coupling": "linear"}
    venv = VectorResidualAction(
        gym.make_vec(
            "softrigid/Finger-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw
        ),
        base="pd:feedforward",
        controller=mismatched,
    )
    single = ResidualAction(
        gym.make("softrigid/Finger-v0", **kw), base="pd:feedforward", controller=mismatched
    )
    exact = ResidualAction(gym.make("softrigid/Finger-v0", **kw), base="pd:feedforward")
    plain = gym.make("softrigid/Finger-v0", **kw)
    law = CollocatedPD.for_env(plain, compensation="feedforward", coupling="linear")
    obs_v, _ = venv.reset(seed=7)
    obs, _ = single.reset(seed=7)
    exact.reset(seed=7)
    obs2, _ = plain.reset(seed=7)
    for _ in range(100):
        obs_v, *_ = venv.step(np.zeros((2, 2)))
        obs, _, _, _, info = single.step(np.zeros(2))
        _, _, _, _, info_exact = exact.step(np.zeros(2))
        obs2, *_ = plain.step(law(obs2))
    np.testing.assert_array_equal(obs, obs2)
    np.testing.assert_allclose(obs_v[0], obs, atol=1e-12)
    assert np.abs(info["base_tau"] - info_exact["base_tau"]).max() > 1e-4  # the models differ
    with pytest.raises(UsageError, match="controller.coupling='linaer'"):
        ResidualAction(plain, base="pd:feedforward", controller={"coupling": "linaer"})
    with pytest.raises(UsageError, match="^base=force-pid serves the force task"):
        ResidualAction(plain, base="force-pid")  # the wrapper's argument, not --policy


def test_domain_randomization_is_seeded_and_changes_the_plant():
    def run(seed):
        env = DomainRandomization(
            gym.make("softrigid/Finger-v0"),
            coupling_stiffness=(0.5, 4.0),
            link_mass=(0.8, 1.2),
            coupling=["linear", "neo_hookean"],
            seed=seed,
        )
        draws = []
        for _ in range(4):
            _, info = env.reset()
            model = env.unwrapped.model
            draws.append(
                (info["randomization"]["coupling"], model.couplings[0].model.name, model.mass[0])
            )
            assert env.observation_space.shape == (8,)
            env.step(np.zeros(2))
        return draws, env

    a, env = run(7)
    b, _ = run(7)
    assert a == b  # seeded
    assert len({d[2] for d in a}) > 1  # the masses change from episode to episode
    assert all(name == model for name, model, _ in a)  # the drawn law is the plant's
    assert 0.08 <= min(d[2] for d in a) and max(d[2] for d in a) <= 0.12
    with pytest.raises(ValueError, match=r"coupling_stiffness=\(4, 1\)"):
        DomainRandomization(gym.make("softrigid/Finger-v0"), coupling_stiffness=(4, 1))
    with pytest.raises(ValueError, match="not a coupling model"):
        DomainRandomization(gym.make("softrigid/Finger-v0"), coupling=["rubber"])


@pytest.mark.parametrize(
    ("items", "expected"),
    [
        (["coupling_stiffness=0.5:4"], {"coupling_stiffness": (0.5, 4.0)}),
        (
            ["coupling=linear,neo_hookean", "seed=2"],
            {"coupling": ["linear", "neo_hookean"], "seed": 2},
        ),
    ],
)
def test_parse_randomize(items, expected):
    assert parse_randomize(items) == expected


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["mass=1:2"], "'mass' is not understood"),
        (["link_mass=a:b"], "LOW:HIGH"),
        (["seed"], "NAME=VALUE"),
        # issue 20, probe 4 row 17: numpy's "expected non-negative integer" at the first reset
        (["seed=-1"], "--randomize seed=-1: expected an integer >= 0"),
        (["coupling_stiffness=2:1"], "--randomize coupling_stiffness=2:1: expected LOW <= HIGH"),
        (["coupling_stiffness=-1:1"], "expected N m/rad LOW >= 0"),
        (["link_mass=0:1"], "expected factors LOW > 0"),
        (["link_mass=1:inf"], "LOW and HIGH must be finite numbers"),
    ],
)
def test_parse_randomize_refuses(items, message):
    with pytest.raises(ValueError, match=message):
        parse_randomize(items)


def test_domain_randomization_names_a_negative_seed():
    """Was numpy's "expected non-negative integer", which named no argument."""
    with pytest.raises(ValueError, match=r"seed=-1 is out of range; expected an integer >= 0"):
        DomainRandomization(gym.make("softrigid/Finger-v0"), link_mass=(0.9, 1.1), seed=-1)


# ----------------------------------------------------------------------------- hyperparameters
@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_hyperparams_parse_in_the_zoo_format(path):
    """rl-baselines3-zoo's own loader reads every shipped file for every env id."""
    rl_zoo3 = pytest.importorskip(
        "rl_zoo3", reason="rl-zoo3 is not installed (pip install rl-zoo3)"
    )
    from rl_zoo3.exp_manager import ExperimentManager

    table = yaml.safe_load(path.read_text())
    algo = path.stem.split("-")[0]
    for env_id in [k for k in table if k != "default"] or ["softrigid/Finger-v0"]:
        import argparse

        manager = ExperimentManager(
            argparse.Namespace(), algo, env_id, "/tmp/zoo-check", config=str(path), n_timesteps=0
        )
        hyperparams, saved = manager.read_hyperparameters()
        hyperparams, env_wrapper, _, _ = manager._preprocess_hyperparams(hyperparams)
        assert manager.n_envs >= 1 and manager.n_timesteps > 0
        assert env_wrapper is not None  # RescaleAction (and the residual base) are applied
        env = env_wrapper(gym.make(env_id, **manager.env_kwargs))
        assert env.action_space.high.tolist() == [1.0] * env.action_space.shape[0]
        assert rl_zoo3 is not None


def test_resolve_hyperparams_adds_rescaling_residual_and_randomization():
    entry = load_hyperparams("ppo", "softrigid/Finger-v0")
    r = resolve_hyperparams(
        entry,
        overrides=parse_set(["n_steps=64", "learning_rate=lin_1e-3"]),
        timesteps=500,
        env_kwargs={"random_target": False},
        residual="pd:none",
        randomize={"coupling_stiffness": (1.0, 2.0)},
    )
    names = [n for n, _ in r["env_wrapper"]]
    assert names == [
        "softrigid.experiments.rl_wrappers.DomainRandomization",
        "softrigid.experiments.rl_wrappers.ResidualAction",
        "gymnasium.wrappers.RescaleAction",
    ]
    assert r["n_timesteps"] == 500 and r["algo_kwargs"]["n_steps"] == 64
    assert r["env_kwargs"] == {"random_target": False, "random_start": True}
    assert "env_kwargs" not in r["algo_kwargs"] and "n_envs" not in r["algo_kwargs"]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: load_hyperparams("ppo", "x", "/nonexistent.yml"), "no hyperparameter file"),
        (lambda: parse_set(["gamma"]), "expected KEY=VALUE"),
        (lambda: parse_set(["gamma=[1"]), "not valid YAML"),
        (lambda: resolve_hyperparams({"n_envs": 0}), "expected an integer >= 1"),
        (lambda: resolve_hyperparams({"n_timesteps": float("nan")}), "n_timesteps=nan"),
        (lambda: resolve_hyperparams({"n_envs": True}), "n_envs=True"),
    ],
)
def test_bad_hyperparams(call, message):
    with pytest.raises(TrainError, match=message):
        call()


# ----------------------------------------------------------------------------- the agent
class _Constant:
    """A stand-in SB3 model: a fixed action in [-1, 1], to check the mapping to torques."""

    def __init__(self, env, value):
        from gymnasium import spaces

        self.observation_space = env.observation_space
        self.action_space = spaces.Box(-1.0, 1.0, shape=env.action_space.shape)
        self.value = value

    def predict(self, obs, deterministic=True):
        return np.tile(self.value, (obs.shape[0], 1)).astype(np.float32), None


def test_agent_maps_its_action_space_to_torques_batched_and_single():
    from softrigid.controllers import ObservationLayout

    env = gym.make("softrigid/Finger-v0")  # torque limit 10 N m
    agent = SB3Agent(_Constant(env, [0.5, -1.0]), ObservationLayout.from_env(env))
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(agent(obs), [5.0, -10.0])
    np.testing.assert_allclose(agent(np.stack([obs, obs])), [[5.0, -10.0]] * 2)
    # an agent trained on a 2 N m limit acts in that range on this 10 N m env too
    trained_small = SB3Agent(
        _Constant(env, [0.5, -1.0]), ObservationLayout.from_env(env), torque_limit=2.0
    )
    np.testing.assert_allclose(trained_small(obs), [1.0, -2.0])
    base = CollocatedPD.for_env(env, compensation="none")
    residual = SB3Agent(_Constant(env, [0.0, 0.0]), ObservationLayout.from_env(env), base=base)
    np.testing.assert_allclose(residual(obs), base(obs))
    testbed = gym.make("softrigid/Testbed-v0")
    with pytest.raises(ValueError, match="acts on 2 joint"):
        SB3Agent(_Constant(env, [0.0, 0.0]), ObservationLayout.from_env(testbed))


# ----------------------------------------------------------------------------- the command
def _softrigid(*args, **kwargs):
    return subprocess.run(
        ["softrigid", *args], capture_output=True, text=True, timeout=600, **kwargs
    )


TINY = [
    "--timesteps", "256", "--n-envs", "2", "--set", "n_steps=64", "--set", "batch_size=64",
    "--set", "n_epochs=1", "--env-kwargs", "max_episode_steps=40", "--eval-episodes", "2",
    "--no-progress",
]  # fmt: skip
RUN_FILES = {
    "config.yml", "run.yml", "progress.csv", "monitor.csv", "evaluations.csv", "best_model.zip",
    "model.zip", "vecnormalize.pkl", "training.png",
}  # fmt: skip


def test_train_writes_a_complete_run_folder_that_evaluate_loads(tmp_path):
    out = tmp_path / "run"
    r = _softrigid("train", "softrigid/Finger-v0", "--seed", "3", "--out", str(out), *TINY)
    assert r.returncode == 0, r.stderr
    assert RUN_FILES <= {p.name for p in out.iterdir()}
    assert list((out / "checkpoints").glob("step-*.zip"))
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["env_id"] == "softrigid/Finger-v0" and config["seed"] == 3
    assert config["resolved"]["n_timesteps"] == 256 and config["versions"]["stable-baselines3"]
    record = yaml.safe_load((out / "run.yml").read_text())
    assert record["command"] == "train" and record["args"]["trained_timesteps"] >= 256
    rows = (out / "evaluations.csv").read_text().splitlines()
    assert rows[0] == "timesteps,mean_return,final_error,wall_time_s" and len(rows) >= 2
    ev = _softrigid(
        "evaluate", "softrigid/Finger-v0", "--policy", f"sb3:{out}", "--policy", "pd:none",
        "--episodes", "2", "--env-kwargs", "max_episode_steps=40", "--out", str(tmp_path / "ev"),
    )  # fmt: skip
    assert ev.returncode == 0, ev.stderr
    assert f"sb3:{out}" in ev.stdout


def test_train_residual_and_resume(tmp_path):
    out = tmp_path / "res"
    r = _softrigid(
        "train", "softrigid/Finger-v0", "--residual", "pd:none", "--out", str(out), *TINY
    )
    assert r.returncode == 0, r.stderr
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["resolved"]["env_wrapper"][0] == [
        "softrigid.experiments.rl_wrappers.ResidualAction",
        {"base": "pd:none"},
    ]
    steps = yaml.safe_load((out / "run.yml").read_text())["args"]["trained_timesteps"]
    r = _softrigid(
        "train", "softrigid/Finger-v0", "--resume", str(out), "--timesteps", "512", "--no-progress"
    )
    assert r.returncode == 0, r.stderr
    record = yaml.safe_load((out / "run.yml").read_text())
    after = record["args"]["trained_timesteps"]
    assert after >= 512 > steps
    assert record["duration_s"] > 0  # the run's own time, not 0
    # The run's final model.zip, named by its path, gets the run's residual base back too.
    from softrigid.experiments.evaluate import load_agent

    env = gym.make("softrigid/Finger-v0")
    final = load_agent(f"sb3:{out / 'model.zip'}", env)
    assert final.base is not None and final.base.compensation == "none"
    ev = _softrigid(
        "evaluate", "softrigid/Finger-v0", "--policy", f"sb3:{out}", "--episodes", "1",
        "--env-kwargs", "max_episode_steps=20", "--out", str(tmp_path / "ev"),
    )  # fmt: skip
    assert ev.returncode == 0, ev.stderr


def test_train_refuses_bad_options(tmp_path):
    for args, message in [
        (["softrigid/Nope-v0"], "unknown env id"),
        (["softrigid/Finger-v0", "--algo", "dqn"], "algorithm 'dqn' is not known"),
        (["softrigid/Finger-v0", "--set", "gamma"], "expected KEY=VALUE"),
        (["softrigid/Finger-v0", "--randomize", "mass=1:2"], "'mass' is not understood"),
    ]:
        r = _softrigid("train", *args, "--out", str(tmp_path / "x"))
        assert r.returncode != 0 and message in r.stderr, (args, r.stderr)
        assert "Traceback" not in r.stderr


# ----------------------------------------------------------------------------- practitioner options
def test_observation_transform_error_integral_and_reset():
    from softrigid.controllers import ObservationLayout
    from softrigid.experiments.rl_wrappers import ObservationTransform

    layout = ObservationLayout.from_env(gym.make("softrigid/Finger-v0"))  # n=3, actuated 0, 1
    t = ObservationTransform(layout, ["error", "integral"], integral_limit=0.05)
    obs = np.zeros((2, 8))
    obs[:, 6:] = [[1.0, -2.0], [0.5, 0.0]]  # goals
    obs[:, :2] = [[0.25, 0.0], [0.5, 1.0]]  # q_a
    out = t(obs)
    np.testing.assert_allclose(out[:, 6:8], [[0.75, -2.0], [0.0, -1.0]])  # goal -> error
    np.testing.assert_allclose(out[:, 8:], [[0.0075, -0.02], [0.0, -0.01]])  # e dt, dt 10 ms
    for _ in range(10):
        out = t(obs)
    np.testing.assert_allclose(out[:, 8:], [[0.05, -0.05], [0.0, -0.05]])  # anti-windup
    t.reset(np.array([False, True]))
    np.testing.assert_allclose(t(obs)[:, 8:], [[0.05, -0.05], [0.0, -0.01]])  # row 1 restarted
    only_integral = ObservationTransform(layout, ["integral"])
    np.testing.assert_allclose(only_integral(obs)[:, 6:8], obs[:, 6:])  # the raw goal kept
    with pytest.raises(ValueError, match="'speed' is not known"):
        ObservationTransform(layout, ["speed"])
    force = ObservationLayout.from_env(gym.make("softrigid/TestbedForce-v0"))
    with pytest.raises(ValueError, match="needs a joint-angle goal"):
        ObservationTransform(force, ["error"])


def test_error_reward_adds_an_l1_term_and_keeps_the_env_reward():
    from softrigid.experiments.rl_wrappers import ErrorReward

    env = ErrorReward(gym.make("softrigid/Finger-v0"), weight=2.0)
    plain = gym.make("softrigid/Finger-v0")
    obs, _ = env.reset(seed=4)
    plain.reset(seed=4)
    obs, r, *_, info = env.step(np.zeros(2))
    _, r0, *_ = plain.step(np.zeros(2))
    assert info["reward_env"] == r0
    np.testing.assert_allclose(r, r0 - 2.0 * np.abs(obs[6:] - obs[:2]).sum())


def test_residual_scale_bounds_the_agent_action():
    env = ResidualAction(gym.make("softrigid/Finger-v0"), base="pd:none", scale=1.5)
    assert env.action_space.high.tolist() == [1.5, 1.5]
    with pytest.raises(TrainError, match="--residual-scale needs a residual base"):
        resolve_hyperparams({}, residual_scale=1.0)
    with pytest.raises(TrainError, match="residual_scale=0.0 is out of range"):
        resolve_hyperparams({}, residual="pd:none", residual_scale=0.0)


def test_training_evaluation_equals_the_loaded_agent_with_every_option(tmp_path):
    """The native vector wrappers (error and integral observation, a 1 N m residual on pd:none,
    the L1 reward for training only) and the agent loaded by sb3: give the same returns on the
    same seeds: an agent sees at evaluation what it saw in training."""
    import csv

    from softrigid.experiments.cli import main
    from softrigid.experiments.evaluate import load_agent, rollout
    from softrigid.experiments.train import EVAL_SEED

    out = tmp_path / "opts"
    args = [*TINY[:-1], "--observation", "error", "integral", "--residual", "pd:none"]
    args += ["--residual-scale", "1", "--error-reward", "1", "--no-progress"]
    assert main(["train", "--out", str(out), *args]) == 0
    last = list(csv.DictReader((out / "evaluations.csv").open()))[-1]
    env = gym.make(
        "softrigid/Finger-v0", random_target=True, random_start=True, max_episode_steps=40
    )
    agent = load_agent(f"sb3:{out / 'model.zip'}", env)
    assert agent.observation.kinds == ("error", "integral")
    np.testing.assert_allclose(agent._trained, [1.0, 1.0])
    returns = [rollout(env, agent, EVAL_SEED + i).reward.sum() for i in range(2)]
    np.testing.assert_allclose(np.mean(returns), float(last["mean_return"]), rtol=1e-5)


def test_set_reads_a_number_yaml_keeps_as_text_as_that_number():
    """``--set learning_rate=1e-3`` was the string '1e-3' (YAML 1.1 wants 1.0e-3) and refused as
    "expected a number or a schedule"; on a command line it means the number."""
    from softrigid.experiments.train import parse_set

    got = parse_set(["learning_rate=1e-3", "n_timesteps=3E5", "ent_coef=auto", "lr=lin_1e-3"])
    assert got == {"learning_rate": 1e-3, "n_timesteps": 3e5, "ent_coef": "auto", "lr": "lin_1e-3"}
    assert isinstance(got["learning_rate"], float)


def test_a_batch_above_one_rollout_is_sb3s_until_ten_rollouts():
    """SB3 trains on the whole rollout when batch_size is larger (a shipped entry's batch with
    fewer copies); only a batch of more than BATCH_OVER_ROLLOUT rollouts is refused."""
    from softrigid.experiments.train import BATCH_OVER_ROLLOUT, TrainError, check_batch_size
    from stable_baselines3 import PPO, SAC

    check_batch_size(PPO, {"n_steps": 128, "batch_size": 2048}, 2)  # 8 rollouts: SB3's warning
    with pytest.raises(TrainError, match=r"batch_size=2,561 is above one PPO rollout"):
        check_batch_size(PPO, {"n_steps": 128, "batch_size": BATCH_OVER_ROLLOUT * 256 + 1}, 2)
    check_batch_size(SAC, {"batch_size": 10**9}, 1)  # off-policy: a batch of the replay buffer
