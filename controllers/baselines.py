"""Reference policies: zero torque and uniformly random torque."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .policy import ObservationLayout, Policy

__all__ = ["ZeroPolicy", "RandomPolicy"]


class ZeroPolicy(Policy):
    """No torque: the robot's free response."""

    def __init__(self, layout: ObservationLayout) -> None:
        self.layout = layout
        self.obs_dim = layout.dim

    @classmethod
    def for_env(cls, env: Any) -> ZeroPolicy:
        return cls(ObservationLayout.from_env(env))

    def _act(self, obs: NDArray) -> NDArray:
        return np.zeros((obs.shape[0], self.layout.m))


class RandomPolicy(Policy):
    """Torques uniform in ``+-torque_limit``, from its own seeded generator."""

    def __init__(self, layout: ObservationLayout, seed: int | None = None) -> None:
        self.layout = layout
        self.obs_dim = layout.dim
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    @classmethod
    def for_env(cls, env: Any, seed: int | None = None) -> RandomPolicy:
        return cls(ObservationLayout.from_env(env), seed)

    def _act(self, obs: NDArray) -> NDArray:
        limit = np.array(self.layout.torque_limit)
        return self.rng.uniform(-limit, limit, (obs.shape[0], self.layout.m))
