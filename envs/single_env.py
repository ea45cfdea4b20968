"""The Gymnasium single env shared by every simulated robot: one copy of its simulation.

A robot's env subclasses :class:`SoftRigidEnv`, sets ``robot`` (its
:class:`~softrigid.envs.env_spec.RobotSpec`) and documents itself in its docstring.

A known limitation of Gymnasium 1.4, not of these envs: ``gym.make`` wraps an env in its
``PassiveEnvChecker``, which marks its first ``reset`` as checked before the env runs it; when
that first ``reset`` is refused (a bad ``seed`` or ``options``), the checker's first ``step``
later fails with ``TypeError: cannot unpack non-iterable NoneType object`` however the env is
reset. An env cannot reach the wrapper around it, so the message of a refused first reset says
so: make the env again, or make it with ``gym.make(id, disable_env_checker=True)`` (our envs are
checked by the test suite). A refused later reset leaves the env usable either way.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from .env_spec import RobotSpec, RobotView
from .episode import check_reset
from .simulation import Simulation
from .step_contract import STATUS_OK
from .validation import check_number

#: appended to the message of a refused first reset of an env made by ``gym.make`` (module
#: docstring: Gymnasium 1.4's env checker does not recover from it)
FIRST_RESET_NOTE = (
    " (this was the env's first reset: under gym.make's env checker, Gymnasium's "
    "PassiveEnvChecker, the env's first step will fail whatever reset follows; make the env "
    "again, or make it with disable_env_checker=True)"
)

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
        if "num_envs" in kwargs:  # was "RobotSpec.simulation() got multiple values for ..."
            raise TypeError(
                f"num_envs={kwargs['num_envs']!r} is for a vector env: "
                "gymnasium.make_vec(id, num_envs=N); a single env is one copy"
            )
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
        self._was_reset = False

    @property
    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Copies of ``(q, q')`` (n,) in rad and rad/s."""
        n = self._sim.n
        return self._sim.X[0, :n].copy(), self._sim.X[0, n : 2 * n].copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        try:
            if seed is not None:  # as the vector env: 1.7 or True refused, named, not truncated
                check_number("seed", seed, low=0, integer=True)
                seed = int(seed)  # a NumPy integer, as the vector env takes it (Gymnasium does not)
            # every option checked before the generator is reseeded or a disturbance installed
            check_reset(self._sim.starts, options, self._sim.n, self._sim.torque_limit)
            super().reset(seed=seed)
            self._sim.reset_rows(self._rows, [self.np_random], options)
        except (ValueError, TypeError) as err:
            if not self._was_reset and self.spec is not None and err.args:  # made by gym.make
                err.args = (f"{err.args[0]}{FIRST_RESET_NOTE}", *err.args[1:])
            raise
        self._was_reset = True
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
