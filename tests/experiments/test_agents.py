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

AGENTS = pathlib.Path(__file__).resolve().parents[2] / "experiments" / "agents"

# name: (env id, metric, the agent's mean return measured on seeds 0..9 (random targets), the
# threshold it must beat). Measured alongside: zero -2146 / random -3012 on Finger-v0, pd:none -149
# (so the residual agent's threshold also says it improves on its base), zero -1951 / random -7968 on
# TestbedForce-v0; the 2-episode means were -131, -90 and -51.
CASES = {
    "finger-ppo": ("softrigid/Finger-v0", "return", -233.0, -400.0),
    "finger-residual-ppo": ("softrigid/Finger-v0", "return", -91.6, -120.0),
    "testbedforce-ppo": ("softrigid/TestbedForce-v0", "return", -49.7, -100.0),
}


def _mean_metric(env, policy, metric, episodes):
    layout = env.unwrapped.observation_layout
    values = []
    for seed in range(episodes):
        traj = rollout(env, policy, seed)
        values.append(
            episode_metrics(traj, layout.actuated, layout.task, layout.dt)[metric]
        )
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
