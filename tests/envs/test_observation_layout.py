"""envs/observation_layout.py: the typed env-controller seam."""

from __future__ import annotations

import gymnasium as gym
import pytest
from softrigid.controllers import (
    ObservationLayout,
)


def test_observation_layout_is_typed_and_the_same_for_single_and_vector_envs():
    """The env-controller seam: one typed ObservationLayout from envs, not a dict read by getattr."""
    from softrigid.envs import ObservationLayout as EnvLayout

    single = gym.make("softrigid/Finger-v0")
    vector = gym.make_vec("softrigid/Finger-v0", num_envs=3)
    layout = single.unwrapped.observation_layout
    assert isinstance(layout, EnvLayout) and ObservationLayout is EnvLayout
    assert vector.unwrapped.observation_layout == layout == ObservationLayout.from_env(single)
    assert layout.dim == single.observation_space.shape[0]

    class NotSoftrigid:
        observation_layout = {"n": 3}  # the old dict form is refused, not read by getattr

    with pytest.raises(TypeError, match="not a softrigid env"):
        ObservationLayout.from_env(NotSoftrigid())
    single.close()
    vector.close()
