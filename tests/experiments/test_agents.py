"""The committed agents (experiments/agents/, each made by `softrigid train` from a committed config and
seed; docs/rl.md gives the commands) load with `sb3:` and are real trained agents: far better than
the zero and random policies on seeded episodes. Thresholds measured on seeds 0..9 and stated here;
the quick variants run 2 episodes, the slow ones the 10 the thresholds were measured on."""

from __future__ import annotations

import pathlib

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from softrigid.controllers import RandomPolicy, ZeroPolicy
from softrigid.experiments.evaluate import episode_metrics, load_agent, rollout

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("agents")

AGENTS = pathlib.Path(__file__).resolve().parents[2] / "experiments" / "agents"

# name: (env id, metric, the agent's mean return measured on seeds 0..9 (random targets), the
# threshold it must beat). Measured alongside: zero -2146 / random -3012 on Finger-v0, pd:none -149
# (so the residual agent's threshold also says it improves on its base), zero -1951 / random -7968 on
# TestbedForce-v0; the 2-episode means were -131, -90 and -51.
CASES = {
    "finger-ppo": ("softrigid/Finger-v0", "return", -233.0, -400.0),
    "finger-residual-ppo": ("softrigid/Finger-v0", "return", -91.6, -120.0),
    "testbedforce-ppo": ("softrigid/TestbedForce-v0", "return", -49.7, -100.0),
    # rl-zoo3's layout: seed 1 of the 5-seed residual group (ppo-finger-residual.yml, final model;
    # 2-episode mean -101) and seed 0 of the +-1 N m residual with the integral observation
    # (-157 on 2 episodes: about pd:none, docs/rl.md)
    "ppo/softrigid-Finger-v0_8": ("softrigid/Finger-v0", "return", -100.3, -120.0),
    "ppo/softrigid-Finger-v0_1": ("softrigid/Finger-v0", "return", -139.4, -200.0),
    # SAC from scratch, seeds 0-4 of sac.yml's Finger entry (final models; 2-episode means -28.8,
    # -25.4, -20.8, -23.6, -18.3): each must beat pd:none's -149 by a margin, not only zero
    "sac/softrigid-Finger-v0_1": ("softrigid/Finger-v0", "return", -34.5, -80.0),
    "sac/softrigid-Finger-v0_2": ("softrigid/Finger-v0", "return", -30.7, -80.0),
    "sac/softrigid-Finger-v0_3": ("softrigid/Finger-v0", "return", -42.4, -80.0),
    "sac/softrigid-Finger-v0_4": ("softrigid/Finger-v0", "return", -37.5, -80.0),
    "sac/softrigid-Finger-v0_5": ("softrigid/Finger-v0", "return", -36.7, -80.0),
    # TQC from scratch, seeds 0-4 of tqc.yml's Finger entry (final models; 2-episode means -28.0,
    # -20.2, -56.2, -39.9, -24.2)
    "tqc/softrigid-Finger-v0_1": ("softrigid/Finger-v0", "return", -39.6, -80.0),
    "tqc/softrigid-Finger-v0_2": ("softrigid/Finger-v0", "return", -28.8, -80.0),
    "tqc/softrigid-Finger-v0_3": ("softrigid/Finger-v0", "return", -51.1, -100.0),
    "tqc/softrigid-Finger-v0_4": ("softrigid/Finger-v0", "return", -40.5, -80.0),
    "tqc/softrigid-Finger-v0_5": ("softrigid/Finger-v0", "return", -35.6, -80.0),
    # seed 0 of the residual SAC on pd:none (2-episode mean -29.0), of the mismatch residual on
    # pd:feedforward here on the nominal plant (-28.8), and of SAC on the ideal Testbed-v0 (-0.92;
    # zero -288, random -8757 there on seeds 0..9)
    "sac/softrigid-Finger-v0_6": ("softrigid/Finger-v0", "return", -35.9, -80.0),
    "ppo/softrigid-Finger-v0_16": ("softrigid/Finger-v0", "return", -40.1, -80.0),
    "sac/softrigid-Testbed-v0_1": ("softrigid/Testbed-v0", "return", -7.07, -30.0),
}


def _mean_metric(env, policy, metric, episodes):
    layout = env.unwrapped.observation_layout
    values = []
    for seed in range(episodes):
        traj = rollout(env, policy, seed)
        values.append(episode_metrics(traj, layout.actuated, layout.task, layout.dt)[metric])
    return float(np.mean(values))


def _check(name, episodes):
    env_id, metric, _, threshold = CASES[name]
    folder = AGENTS / name
    if not folder.is_dir():
        pytest.fail(f"{folder} is missing: the committed agents are part of the repository")
    env = gym.make(env_id, random_target=True)
    agent = load_agent(f"sb3:{folder}", env)
    ours = _mean_metric(env, agent, metric, episodes)
    zero = _mean_metric(env, ZeroPolicy.for_env(env), metric, episodes)
    random = _mean_metric(env, RandomPolicy.for_env(env, seed=0), metric, episodes)
    assert ours > threshold, (name, ours, threshold)
    assert ours > zero and ours > random, (name, ours, zero, random)
    return ours, zero, random


@pytest.mark.parametrize("name", list(CASES))
def test_committed_agent_beats_zero_and_random(name):
    _check(name, episodes=2)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_committed_agent_beats_zero_and_random_on_ten_episodes(name):
    _check(name, episodes=10)


# SAC and TQC from scratch (sac.yml's and tqc.yml's Finger entries, seeds 0-4 as
# ALGO/softrigid-Finger-v0_1..5; docs/rl.md): issue 18's "done when" for a from-scratch agent, on
# the protocol of softrigid.experiments.rl_eval.


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_from_scratch_beats_pd_none_over_five_seeds(algo):
    """The IQM over the 5 seeds' final models on the 20 protocol episodes (seeds 0..19, random
    targets) is below pd:none's steady-state error and above its return, and so is the whole
    95 % interval (measured: SAC 0.0781 rad [0.0719, 0.0851], return -29.4 [-32.1, -26.8]; TQC
    0.0803 [0.0689, 0.0924], -30.4 [-34.7, -27.1]; pd:none 0.187, -132)."""
    from softrigid.experiments.evaluate import make_policy
    from softrigid.experiments.rl_eval import episode_scores, iqm_interval

    kwargs = {"random_target": True}
    runs = [AGENTS / name for name in CASES if name.startswith(f"{algo}/softrigid-Finger-v0_")]
    assert len(runs) == 5, runs
    scores = [
        episode_scores(
            "softrigid/Finger-v0",
            lambda env, run=run: load_agent(f"sb3:{run}", env),
            episodes=20,
            env_kwargs=kwargs,
        )
        for run in runs
    ]
    pd = episode_scores(
        "softrigid/Finger-v0",
        lambda env: make_policy("pd:none", env),
        episodes=20,
        env_kwargs=kwargs,
    )
    error = iqm_interval(np.array([s["steady_state_error"] for s in scores]))
    ret = iqm_interval(np.array([s["return"] for s in scores]))
    pd_error = iqm_interval(pd["steady_state_error"][None])[0]
    pd_return = iqm_interval(pd["return"][None])[0]
    assert error[2] < pd_error, (error, pd_error)  # the interval's upper end
    assert ret[1] > pd_return, (ret, pd_return)  # the interval's lower end


# ----------------------------------------------------------------------------- sb3: refusals
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from softrigid.experiments.cli import main

    out = tmp_path_factory.mktemp("agents") / "run"
    args = ["--timesteps", "256", "--n-envs", "2", "--set", "n_steps=64", "--set", "batch_size=64"]
    args += ["--set", "n_epochs=1", "--env-kwargs", "max_episode_steps=40", "--eval-episodes", "1"]
    assert main(["train", "--out", str(out), *args, "--no-progress"]) == 0
    return out


def _copy(run, tmp_path):
    import shutil

    return pathlib.Path(shutil.copytree(run, tmp_path / "copy"))


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (
            lambda r: (r / "best_vecnormalize.pkl").unlink(),
            "says normalize: True but no statistics",
        ),
        (lambda r: (r / "config.yml").write_text("resolved: [unclosed\n"), "cannot be read"),
        (lambda r: (r / "config.yml").write_bytes(b"\xff\xfe\x00bin"), "cannot be read"),
        (lambda r: (r / "config.yml").write_text("- a list\n"), "is not a mapping"),
    ],
    ids=["normalize without statistics", "bad YAML", "binary config", "not a mapping"],
)
def test_sb3_refuses_what_would_run_silently_wrong(tiny_run, tmp_path, damage, message):
    run = _copy(tiny_run, tmp_path)
    damage(run)
    env = gym.make("softrigid/Finger-v0")
    with pytest.raises(ValueError, match=message):
        load_agent(f"sb3:{run}", env)


def test_a_checkpoint_takes_its_own_statistics(tiny_run):
    import pickle

    env = gym.make("softrigid/Finger-v0")
    first = sorted((tiny_run / "checkpoints").glob("step-*.zip"), key=lambda p: len(p.name))[0]
    agent = load_agent(f"sb3:{first}", env)
    own = pickle.loads(first.with_name(f"{first.stem}-vecnormalize.pkl").read_bytes())
    final = pickle.loads((tiny_run / "vecnormalize.pkl").read_bytes())
    np.testing.assert_array_equal(agent.normalizer.obs_rms.mean, own.obs_rms.mean)
    assert not np.array_equal(own.obs_rms.mean, final.obs_rms.mean)  # the two differ
    (first.with_name(f"{first.stem}-vecnormalize.pkl")).rename(tiny_run / "moved.pkl")
    try:
        with pytest.raises(ValueError, match="no statistics file"):
            load_agent(f"sb3:{first}", env)  # not the final model's statistics instead
    finally:
        (tiny_run / "moved.pkl").rename(first.with_name(f"{first.stem}-vecnormalize.pkl"))


def test_a_committed_agent_by_its_name():
    from softrigid.controllers.sb3_agent import agent_path, committed_agents

    agents = committed_agents()
    assert agents["finger-ppo"] == AGENTS / "finger-ppo"
    assert agent_path("finger-ppo") == AGENTS / "finger-ppo"
    env = gym.make("softrigid/Finger-v0")
    from softrigid.controllers import SB3Agent

    assert SB3Agent.load("finger-ppo", env).path.endswith("best_model.zip")
    with pytest.raises(ValueError, match="is not a committed agent; .*finger-ppo"):
        agent_path("finger-nope")


def test_an_exported_agent_plays_in_rl_zoo3_and_loads_with_sb3(tiny_run, tmp_path):
    """rl-baselines3-zoo's layout (ALGO/ENV_N/ENV.zip, ENV/config.yml, ENV/vecnormalize.pkl):
    the zoo's own enjoy plays it, sb3: loads it, and no committed file names this machine."""
    import subprocess
    import sys

    pytest.importorskip("rl_zoo3", reason="rl-zoo3 is not installed")
    from softrigid.experiments.train import export_agent

    dest = export_agent(tiny_run, tmp_path / "agents")
    assert dest == tmp_path / "agents" / "ppo" / "softrigid-Finger-v0_1"
    assert (dest / "softrigid-Finger-v0.zip").is_file()
    assert (dest / "softrigid-Finger-v0" / "vecnormalize.pkl").is_file()
    r = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", "softrigid/Finger-v0",
         "--gym-packages", "softrigid.envs", "-f", str(tmp_path / "agents"), "--no-render",
         "-n", "60"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "Mean reward" in r.stdout or "Episode Reward" in r.stdout, r.stdout
    env = gym.make("softrigid/Finger-v0")
    agent = load_agent(f"sb3:{dest}", env)
    assert agent.path.endswith("softrigid-Finger-v0.zip") and agent.normalizer is not None
    repo = str(AGENTS.parents[1])
    for f in dest.rglob("*.y*ml"):
        assert repo not in f.read_text(), f


def test_an_exported_run_made_in_a_scratch_folder_names_no_machine_path(tiny_run, tmp_path):
    """A run trained outside the repository (cwd a scratch folder) kept that folder in its
    exported run.yml, which then named this machine in a committed file."""
    import re

    from softrigid.experiments.train import export_agent

    run = _copy(tiny_run, tmp_path)
    record = run / "run.yml"
    original = record.read_text()
    # elsewhere, and the run's own parent folder (which the path swaps map to the agents' folder)
    for n, cwd in enumerate(["/tmp/scratch-elsewhere", str(run.parent)]):
        record.write_text(re.sub(r"^cwd: .*$", f"cwd: {cwd}", original, flags=re.M))
        exported = (export_agent(run, tmp_path / f"agents{n}") / "run.yml").read_text()
        assert re.search(r"^cwd: \(a folder outside the repository\)$", exported, re.M), cwd


OLD = ("finger-ppo", "finger-residual-ppo", "testbedforce-ppo")


def test_no_committed_config_names_a_machine_path():
    repo = str(AGENTS.parents[1])
    for f in AGENTS.rglob("*.yml"):
        if f.name == "run.yml" and f.parent.name in OLD:
            continue  # the earlier run records keep the command lines they were made with
        text = f.read_text()
        assert repo not in text and "/tmp/" not in text, f


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        # probe 4 row 13: an empty path was "." (a model.zip in the working folder was evaluated)
        ("sb3:", r"'sb3:': sb3: needs a path; expected sb3:PATH, sb3:ALGO:PATH or sb3:NAME"),
        ("sb3:   ", r"sb3: needs a path"),
        ("sb3:ppo:", r"'sb3:ppo:': sb3:ppo: needs a path"),
        ("sb3:sac: ", r"sb3:sac: needs a path"),
    ],
)
def test_sb3_spec_without_a_path_is_refused(spec, message, tmp_path, monkeypatch, capsys):
    from softrigid.controllers.sb3_agent import MissingAgentPathError, split_agent_spec
    from softrigid.experiments.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "model.zip").write_bytes(b"")  # what "." would have picked up
    with pytest.raises(MissingAgentPathError, match=message):
        split_agent_spec(spec)
    assert main(["evaluate", "softrigid/Finger-v0", "--policy", spec, "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "needs a path" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]  # nothing written


def test_sb3_spec_with_a_path_still_splits(tmp_path):
    from softrigid.controllers.sb3_agent import split_agent_spec

    assert split_agent_spec(f"sb3:ppo:{tmp_path}") == ("ppo", tmp_path)
    assert split_agent_spec(f"sb3:{tmp_path}") == (None, tmp_path)
