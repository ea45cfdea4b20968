"""envs/flipper.py: the flipper's tracking task."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import softrigid.envs as se


def test_flipper_tracking_equilibrium_follows_the_reference():
    env = gym.make("softrigid/Flipper-v0", task="track")
    env.reset(seed=0)
    model = env.unwrapped.model
    for _ in range(40):
        obs, _, _, _, info = env.step(np.zeros(1))
    np.testing.assert_allclose(
        info["q_u_eq"], se.unactuated_equilibrium(model, obs[12:13]), atol=1e-9
    )
