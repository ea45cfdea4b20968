"""envs/rendering.py: rgb_array frames from the single and the vector env of every id."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs as se

IDS = se.ENV_IDS


@pytest.mark.parametrize("env_id", IDS)
def test_rgb_array_frames(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.full(env.action_space.shape, 0.05))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (480, 480, 3)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # more than a blank canvas
    venv = gym.make_vec(env_id, num_envs=2, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (480, 480, 3)
    env.close()
    venv.close()
