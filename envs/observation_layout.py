"""Where things are in a softrigid env's observation: the typed seam between envs and controllers.

Every softrigid env, simulated (single or batched) and hardware, returns one
:class:`ObservationLayout` from its ``observation_layout`` property; a policy reads joints, goal,
task, control step and torque limits from it instead of from the env (docs/design.md, "Seams").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from numpy.typing import NDArray

__all__ = ["ObservationLayout"]


@dataclass(frozen=True)
class ObservationLayout:
    """Where things are in an env's observation ``[q (n), q' (n), goal (g)]``.

    ``actuated``/``unactuated``: joint indices; ``task``: ``"regulate"``, ``"track"`` or
    ``"force"``; ``dt``: the env's control step (s); ``torque_limit`` (m,) in N m.
    """

    n: int
    actuated: tuple[int, ...]
    unactuated: tuple[int, ...]
    goal_dim: int
    task: str
    dt: float
    torque_limit: tuple[float, ...]

    @property
    def m(self) -> int:
        return len(self.actuated)

    @property
    def dim(self) -> int:
        return 2 * self.n + self.goal_dim

    @classmethod
    def from_env(cls, env: Any) -> ObservationLayout:
        """The layout of a softrigid env (simulated or hardware; a ``gymnasium.make`` result,
        an unwrapped env or a vector env)."""
        base = getattr(env, "unwrapped", env)
        layout = getattr(base, "observation_layout", None)
        if not isinstance(layout, ObservationLayout):
            raise TypeError(
                f"{env!r} is not a softrigid env; build the policy from its parts instead "
                "(a MultibodyModel and an ObservationLayout)"
            )
        return layout

    def split(self, obs: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """``(q (B, n), q' (B, n), goal (B, g))`` views of a batch of observations."""
        n = self.n
        return obs[:, :n], obs[:, n : 2 * n], obs[:, 2 * n :]
