"""envs/simulation.py: what the Simulation holds for every env (the clamp that holds link 2)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def test_clamp_holds_link_2():
    env = gym.make("softrigid/Testbed-v0", clamp=0.2)
    env.reset(seed=0)
    for _ in range(100):
        obs, *_ = env.step(np.array([0.1]))
        assert obs[1] == 0.2 and obs[3] == 0.0
    assert obs[0] > 0.3  # link 1 still moves
