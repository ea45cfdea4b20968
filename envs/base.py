"""The Gymnasium front ends shared by every robot: a single env and a native vector env.

Both wrap one :class:`~softrigid.envs.core.Simulation` (``num_envs`` copies for the vector env, one
for the single env); a robot's env only says how to build it (``_simulation``) and documents itself.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from .core import Simulation, Task
from .multibody import MultibodyModel
from .robots import RobotParams, params_from

__all__ = ["SoftRigidEnv", "SoftRigidVectorEnv"]


def _spaces(sim: Simulation) -> tuple[spaces.Box, spaces.Box]:
    dim = 2 * sim.n + sim.task.goal_dim(sim.m)
    obs = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float64)
    act = spaces.Box(-sim.torque_limit, sim.torque_limit, shape=(sim.m,), dtype=np.float64)
    return obs, act


class _Rendering:
    """What the single and vector envs share beyond the Gymnasium API: frame drawing, and the
    description a controller builds itself from (``model``, ``params``, ``coupling``,
    ``observation_layout``; the hardware env offers the same)."""

    _sim: Simulation
    _renderer: Any = None

    @property
    def model(self) -> MultibodyModel:
        """The plant's multibody model (what a model-based controller may copy)."""
        return self._sim.model

    @property
    def params(self) -> RobotParams:
        """The robot's parameter object."""
        return self._sim.params

    @property
    def coupling(self) -> Any:
        """The coupling law as given to the env (a name, a model or a factory)."""
        return self._sim.coupling

    @property
    def dt(self) -> float:
        """Control step in s."""
        return self._sim.dt

    @property
    def observation_layout(self) -> dict[str, Any]:
        """Where things are in the observation: joints, actuation, goal size, task, step."""
        sim = self._sim
        return {
            "n": sim.n,
            "actuated": tuple(sim.actuated),
            "unactuated": tuple(sim.unactuated),
            "goal_dim": sim.task.goal_dim(sim.m),
            "task": sim.task.kind,
            "dt": sim.dt,
            "torque_limit": tuple(float(v) for v in sim.torque_limit),
        }

    def _check_render_mode(self, render_mode: str | None) -> None:
        modes = self.metadata["render_modes"]
        if render_mode is not None and render_mode not in modes:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; choose one of {modes} or None"
            )

    def _frame(self, row: int, human: bool = False) -> NDArray[np.uint8] | None:
        from .rendering import Renderer

        sim = self._sim
        if self._renderer is None:
            self._renderer = Renderer(
                sim.model, title=type(self).__name__.replace("VectorEnv", "").replace("Env", "")
            )
        q = sim.X[row, : sim.n]
        ghost = None
        if sim.task.kind != "force":
            ghost = q.copy()
            ghost[sim.actuated] = sim.reference(sim.target[row : row + 1], sim.t[row : row + 1])[0]
            ghost[sim.unactuated] = sim.q_u_eq[row]
            goal = f"qbar_a={np.round(ghost[sim.actuated], 3).tolist()}"
        else:
            goal = f"F_d={sim.target[row, 0]:.2f} N"
        label = f"t={sim.t[row]:6.2f} s  {goal}"
        if human:
            self._renderer.show(q, ghost, label, fps=self.metadata.get("render_fps", 30))
            return None
        return self._renderer.frame(q, ghost, label)

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None  # matplotlib figures do not pickle; a new one is made on demand
        return state


class SoftRigidEnv(_Rendering, gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """Base of the single envs; see a robot's env (e.g. ``FingerEnv``) for its documentation."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    params_cls: ClassVar[type[RobotParams]]

    def __init__(self, *, render_mode: str | None = None, **kwargs: Any) -> None:
        self._check_render_mode(render_mode)
        self._sim = self._simulation(1, parallel=False, **kwargs)
        self.observation_space, self.action_space = _spaces(self._sim)
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=max(1, round(1.0 / self._sim.dt)))
        self._renderer = None
        self._rows = np.array([0])

    #: Task options every env accepts, handed on to :class:`~softrigid.envs.core.Simulation`.
    COMMON_OPTIONS: ClassVar[tuple[str, ...]] = (
        "target",
        "random_start",
        "random_target",
        "start_noise",
        "start",
        "target_range",
        "disturbance",
        "reward_weights",
    )

    @classmethod
    def _task(cls, params: RobotParams, options: dict[str, Any]) -> tuple[Task, dict[str, Any]]:
        """The env's task and extra ``Simulation`` arguments; pops env-specific ``options``."""
        raise NotImplementedError

    @classmethod
    def _simulation(
        cls,
        num_envs: int,
        *,
        parallel: bool,
        coupling: Any = "linear",
        model: Any = None,
        **options: Any,
    ) -> Simulation:
        params = params_from(cls.params_cls, model)
        task, extra = cls._task(params, options)
        unknown = sorted(set(options) - set(cls.COMMON_OPTIONS))
        if unknown:
            raise TypeError(
                f"{cls.__name__} got unexpected argument(s) {', '.join(map(repr, unknown))}; accepted: "
                f"coupling, model, render_mode, {', '.join(cls.COMMON_OPTIONS)}{cls._extra_arguments()}"
            )
        return Simulation(params, coupling, task, num_envs, parallel=parallel, **extra, **options)

    @classmethod
    def _extra_arguments(cls) -> str:
        """The env-specific arguments, for error messages (", clamp", say)."""
        return ""

    # ------------------------------------------------------------------ introspection
    @property
    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Copies of ``(q, q')`` (n,) in rad and rad/s."""
        n = self._sim.n
        return self._sim.X[0, :n].copy(), self._sim.X[0, n:].copy()

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        super().reset(seed=seed)
        self._sim.reset_rows(self._rows, [self.np_random], options)
        if self.render_mode == "human":
            self._frame(0, human=True)
        return self._sim.observation()[0], _row(self._sim.reset_info(self._rows), 0)

    def step(
        self, action: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        sim = self._sim
        sim.advance(action)
        if self.render_mode == "human":
            self._frame(0, human=True)
        row = sim.out[0]
        return (
            row[: sim.obs_dim].copy(),
            float(row[sim.col["reward"]]),
            bool(row[sim.col["status"]] != 0),
            False,
            sim.info_row(0),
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


def _row(info: dict[str, Any], b: int) -> dict[str, Any]:
    out = {}
    for key, value in info.items():
        v = value[b]
        out[key] = v.item() if isinstance(v, np.generic) else v
    return out


class SoftRigidVectorEnv(_Rendering, VectorEnv):
    """Base of the native vector envs: ``num_envs`` copies stepped by one compiled kernel call.

    Copy ``i`` reset with ``seed=s`` follows the single env reset with ``seed=s + i``. Autoreset
    is ``NEXT_STEP``: the step after an episode ends resets that copy (its action is ignored).
    ``options`` at reset apply to every copy (``reset_mask`` selects copies).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 100,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    env_cls: ClassVar[type[SoftRigidEnv]]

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
            or num_envs < 1
        ):
            raise ValueError(f"num_envs={num_envs!r}: expected an integer >= 1")
        if max_episode_steps is not None and (
            not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps={max_episode_steps!r}: expected None or an integer >= 1"
            )
        self._check_render_mode(render_mode)
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self._sim = self.env_cls._simulation(self.num_envs, parallel=True, **kwargs)
        self.single_observation_space, self.single_action_space = _spaces(self._sim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=max(1, round(1.0 / self._sim.dt)))
        self._renderer = None
        self._rngs: list[np.random.Generator] | None = None
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._prev_done = np.zeros(self.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed has {len(seed)} entries, expected num_envs={self.num_envs}")
            seeds = list(seed)
        else:
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        super().reset(seed=seeds[0])
        if self._rngs is None or seed is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        rows = np.arange(self.num_envs) if mask is None else np.flatnonzero(np.asarray(mask, bool))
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
        masks = np.ones(self.num_envs, bool)
        out = _with_masks(info, masks)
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
