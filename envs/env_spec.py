"""What a robot's env declares once, for its single and its vector env, and what both offer
beyond the Gymnasium API.

:class:`RobotSpec`: the robot's parameter class, its task (and the env options it adds), turned into
a :class:`~softrigid.envs.simulation.Simulation` of any number of copies. :class:`RobotView`: the
description a controller builds itself from (``model``, ``params``, ``coupling``, ``dt``,
``observation_layout``; the hardware env offers the same), the simulation itself, and frame drawing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .multibody import MultibodyModel
from .observation_layout import ObservationLayout
from .robot_params import RobotParams, params_from
from .simulation import Simulation
from .task import Task

__all__ = ["RobotSpec", "RobotView", "COMMON_OPTIONS"]

#: Options every simulated env accepts, handed on to :class:`Simulation`.
COMMON_OPTIONS: tuple[str, ...] = (
    "target",
    "random_start",
    "random_target",
    "start_noise",
    "start",
    "target_range",
    "disturbance",
    "reward_weights",
)


@dataclass(frozen=True)
class RobotSpec:
    """One robot's env declaration.

    ``task(params, options)`` returns the :class:`Task` and any further ``Simulation`` arguments
    (a clamp, walls), popping the env-specific ``extra_options`` it reads from ``options``.
    """

    name: str
    params_cls: type[RobotParams]
    task: Callable[[RobotParams, dict[str, Any]], tuple[Task, dict[str, Any]]]
    extra_options: tuple[str, ...] = ()

    def simulation(
        self,
        num_envs: int,
        *,
        parallel: bool,
        coupling: Any = "linear",
        model: Any = None,
        **options: Any,
    ) -> Simulation:
        """A :class:`Simulation` of ``num_envs`` copies from the env's keyword arguments."""
        unknown = sorted(set(options) - set(COMMON_OPTIONS) - set(self.extra_options))
        if unknown:
            accepted = ("coupling", "model", "render_mode") + COMMON_OPTIONS + self.extra_options
            raise TypeError(
                f"{self.name} got unexpected argument(s) {', '.join(map(repr, unknown))}; "
                f"accepted: {', '.join(accepted)}"
            )
        params = params_from(self.params_cls, model)
        task, extra = self.task(params, options)
        return Simulation(params, coupling, task, num_envs, parallel=parallel, **extra, **options)


class RobotView:
    """Shared by the single and the vector env: the robot's description and frame drawing."""

    _sim: Simulation
    _renderer: Any = None
    metadata: dict[str, Any]

    @property
    def simulation(self) -> Simulation:
        """The batched simulation this env runs (its state, goals and last step's outcome)."""
        return self._sim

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
    def observation_layout(self) -> ObservationLayout:
        """Where things are in the observation: joints, actuation, goal size, task, step."""
        sim = self._sim
        return ObservationLayout(
            n=sim.n,
            actuated=tuple(int(i) for i in sim.actuated),
            unactuated=tuple(int(i) for i in sim.unactuated),
            goal_dim=sim.task.goal_dim(sim.m),
            task=sim.task.kind,
            dt=float(sim.dt),
            torque_limit=tuple(float(v) for v in sim.torque_limit),
        )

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
            ghost[sim.actuated] = sim.qbar_a(slice(row, row + 1))[0]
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
