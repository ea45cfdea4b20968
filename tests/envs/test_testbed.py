"""envs/testbed.py: the force task reports the wall's contact force and never observes it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest


def test_contact_force_is_reported_never_observed():
    env = gym.make("softrigid/TestbedForce-v0")
    obs, info = env.reset(seed=0)
    assert obs.shape == (5,)
    assert info["contact_force"] == 0.0
    for _ in range(300):
        obs, _, _, _, info = env.step(np.array([0.1]))
    assert info["contact_force"] > 0.1
    # static balance of link 2: the wall's torque equals the coupling and spring torques on it
    model = env.unwrapped.model
    q = obs[:2]
    r_c = env.unwrapped.params.contact_radius
    assert info["contact_force"] * r_c == pytest.approx(-model.elastic_force(q)[1], rel=1e-6)
