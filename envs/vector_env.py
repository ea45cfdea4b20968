"""The native Gymnasium vector env shared by every simulated robot: ``num_envs`` copies of its
simulation stepped by one kernel call.

A robot's vector env subclasses :class:`SoftRigidVectorEnv` and sets the same ``robot``
(:class:`~softrigid.envs.env_spec.RobotSpec`) as its single env.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from .env_spec import RobotSpec, RobotView
from .episode import check_reset
from .single_env import env_spaces
from .validation import check_number

# Fewer copies than this step on one thread: numba's threads (sleeping between steps, see
# envs/__init__.py) cost more to wake than a chunk of a small batch takes (measured on 2 cores,
# Finger-v0: 8 copies 9.7 us a copy serial, 10.6 threaded; 32 copies 7.5 and 5.3).
MIN_THREADED_BATCH = 16
# The most copies one vector env holds (a million, each a few hundred bytes of state and step
# output per array); 10**12 was numpy's "Unable to allocate 124. TiB" from inside the simulation.
MAX_NUM_ENVS = 2**20

__all__ = ["SoftRigidVectorEnv"]


class SoftRigidVectorEnv(RobotView, VectorEnv):
    """Base of the native vector envs: ``num_envs`` copies stepped by one compiled kernel call.

    Copy ``i`` reset with ``seed=s`` follows the single env reset with ``seed=s + i``. Autoreset
    is ``NEXT_STEP``: the step after an episode ends resets that copy (its action is ignored).
    ``options`` at reset apply to every copy (``reset_mask``, a bool array (num_envs,), selects
    copies). Actions are (num_envs, m) torques in N m.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 100,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    robot: ClassVar[RobotSpec]

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or not 1 <= num_envs <= MAX_NUM_ENVS
        ):
            raise ValueError(
                f"num_envs={num_envs!r}: expected an integer from 1 to {MAX_NUM_ENVS:,} (copies "
                "of the robot in one vector env)"
            )
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps={max_episode_steps!r}: expected None or an integer >= 1"
            )
        self._check_render_mode(render_mode)
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self._sim = self.robot.simulation(
            self.num_envs, parallel=self.num_envs >= MIN_THREADED_BATCH, **kwargs
        )
        self.single_observation_space, self.single_action_space = env_spaces(self._sim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=max(1, round(1.0 / self._sim.dt)))
        self._renderer = None
        self._rngs: list[np.random.Generator] | None = None
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._prev_done = np.zeros(self.num_envs, dtype=bool)

    def _mask_rows(self, mask: Any) -> NDArray[np.int64]:
        if mask is None:
            return np.arange(self.num_envs)
        arr = np.asarray(mask)
        if arr.shape != (self.num_envs,) or arr.dtype != np.bool_:
            raise ValueError(
                f"reset_mask has shape {arr.shape} and dtype {arr.dtype}; expected a bool array "
                f"of shape ({self.num_envs},)"
            )
        return np.flatnonzero(arr)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options={options!r}: expected None or a dict")
        options = dict(options or {})
        rows = self._mask_rows(options.pop("reset_mask", None))
        # every option checked before a seed is taken or a disturbance installed
        check_reset(self._sim.starts, options, self._sim.n, self._sim.torque_limit)
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed has {len(seed)} entries, expected num_envs={self.num_envs}")
            seeds = [None if s is None else _seed(f"seed[{i}]", s) for i, s in enumerate(seed)]
        else:
            # as the single env (Gymnasium's seeding) takes it: an integer >= 0, never truncated
            first = None if seed is None else _seed("seed", seed)
            seeds = [None if first is None else first + i for i in range(self.num_envs)]
        super().reset(seed=seeds[0])
        if self._rngs is None or seed is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._sim.reset_rows(rows, [self._rngs[i] for i in rows], options)
        self._steps[rows] = 0
        self._prev_done[rows] = False
        info = self._sim.reset_info(np.arange(self.num_envs))
        return self._sim.observation(), _with_masks(info, np.ones(self.num_envs, bool))

    def step(
        self, actions: NDArray[np.float64]
    ) -> tuple[
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        dict[str, Any],
    ]:
        if self._rngs is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated = self._sim.step(actions)
        info = self._sim.info()
        self._steps += 1
        if self.max_episode_steps is not None:
            truncated = self._steps >= self.max_episode_steps
        else:
            truncated = np.zeros(self.num_envs, dtype=bool)
        done = self._prev_done
        if done.any():
            rows = np.flatnonzero(done)
            self._sim.reset_rows(rows, [self._rngs[i] for i in rows], None)
            obs = self._sim.observation()
            reset_info = self._sim.reset_info(rows)
            for key in list(info):
                if key in reset_info:
                    info[key] = info[key].copy()
                    info[key][rows] = reset_info[key]
                elif key != "termination_reason":
                    info[key] = info[key].copy()
                    info[key][rows] = 0
            reward = reward.copy()
            reward[rows] = 0.0
            terminated = terminated.copy()
            terminated[rows] = False
            truncated[rows] = False
            self._steps[rows] = 0
            if "termination_reason" in info:
                info["termination_reason"][rows] = ""
        self._prev_done = terminated | truncated
        out = _with_masks(info, np.ones(self.num_envs, bool))
        if "termination_reason" in info:
            out["_termination_reason"] = terminated.copy()
        return obs, reward, terminated, truncated, out

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() was called without a render mode; pass render_mode='rgb_array'"
            )
            return None
        return tuple(self._frame(b) for b in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._close_renderer()


def _with_masks(info: dict[str, Any], mask: NDArray[np.bool_]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = value
        out["_" + key] = mask
    return out


def _seed(name: str, value: Any) -> int:
    """A seed as the single env accepts it: an integer >= 0 (``1.7`` or ``True`` refused, not
    truncated)."""
    return check_number(name, value, low=0, integer=True)
