"""controllers/baselines.py: the zero and random policies."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from softrigid.controllers import (
    ObservationLayout,
    RandomPolicy,
    ZeroPolicy,
)


def test_zero_and_random_policies():
    env = gym.make("softrigid/Testbed-v0")
    layout = ObservationLayout.from_env(env)
    obs, _ = env.reset(seed=0)
    assert np.all(ZeroPolicy(layout)(obs) == 0)
    a = RandomPolicy(layout, seed=3)(np.tile(obs, (4, 1)))
    b = RandomPolicy(layout, seed=3)(np.tile(obs, (4, 1)))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (4, 1) and np.all(np.abs(a) <= 2.0)
