"""controllers/gains.py: gains as typed frozen dataclasses."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from softrigid.controllers import (
    CollocatedPD,
)


def test_gains_are_typed_frozen_dataclasses():
    import dataclasses

    from softrigid.controllers import ForceGains, PDGains

    g = PDGains.of(2, 1.0, [0.5, 0.7])
    np.testing.assert_array_equal(g.K_D, np.diag([0.5, 0.7]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.K_P = np.eye(2)
    with pytest.raises(ValueError, match="K_P=-1 is invalid"):
        PDGains.of(2, -1, 1)
    assert ForceGains(K_I=0.5).K_I == 0.5
    with pytest.raises(ValueError, match="integral_limit=-1 is out of range"):
        ForceGains(integral_limit=-1)
    env = gym.make("softrigid/Finger-v0")
    assert isinstance(CollocatedPD.for_env(env).gains, PDGains)
