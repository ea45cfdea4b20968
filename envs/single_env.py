"""The Gymnasium single env shared by every simulated robot: one copy of its simulation.

A robot's env subclasses :class:`SoftRigidEnv`, sets ``robot`` (its
:class:`~softrigid.envs.env_spec.RobotSpec`) and documents itself in its docstring.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from .env_spec import RobotSpec, RobotView
from .simulation import Simulation
from .step_contract import STATUS_OK

__all__ = ["SoftRigidEnv", "env_spaces"]


def env_spaces(sim: Simulation) -> tuple[spaces.Box, spaces.Box]:
    """The observation and action spaces of one copy of ``sim`` (float64, torques in N m)."""
    obs = spaces.Box(-np.inf, np.inf, shape=(sim.obs_dim,), dtype=np.float64)
    act = spaces.Box(-sim.torque_limit, sim.torque_limit, shape=(sim.m,), dtype=np.float64)
    return obs, act


class SoftRigidEnv(RobotView, gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """Base of the single envs; see a robot's env (e.g. ``FingerEnv``) for its documentation."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    robot: ClassVar[RobotSpec]

    def __init__(self, *, render_mode: str | None = None, **kwargs: Any) -> None:
        self._check_render_mode(render_mode)
        self._sim = sim = self.robot.simulation(1, parallel=False, **kwargs)
        self.observation_space, self.action_space = env_spaces(sim)
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=max(1, round(1.0 / sim.dt)))
        self._renderer = None
        self._rows = np.array([0])
        self._d = sim.obs_dim
        self._c_reward = sim.layout.column("reward")
        self._c_status = sim.layout.column("status")

    @property
    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Copies of ``(q, q')`` (n,) in rad and rad/s."""
        n = self._sim.n
        return self._sim.X[0, :n].copy(), self._sim.X[0, n : 2 * n].copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        super().reset(seed=seed)
        self._sim.reset_rows(self._rows, [self.np_random], options)
        if self.render_mode == "human":
            self._frame(0, human=True)
        info = {
            k: (v[0].item() if v.ndim == 1 else v[0])
            for k, v in self._sim.reset_info(self._rows).items()
        }
        return self._sim.observation()[0], info

    def step(
        self, action: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        sim = self._sim
        sim.advance(action)
        if self.render_mode == "human":
            self._frame(0, human=True)
        row = sim.out[0]
        return (
            row[: self._d].copy(),
            float(row[self._c_reward]),
            bool(row[self._c_status] != STATUS_OK),
            False,
            sim.info(0),
        )

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() was called without a render mode; pass render_mode='rgb_array' or "
                "'human' to gymnasium.make"
            )
            return None
        return self._frame(0, human=self.render_mode == "human")

    def close(self) -> None:
        self._close_renderer()
