"""One episode and its metrics, the way `softrigid evaluate` computes them (shared by the suites)."""

from __future__ import annotations

from typing import Any

from softrigid.experiments.evaluate import episode_metrics, rollout


def run_episode(env: Any, policy: Any, seed: int = 0, options: dict | None = None) -> tuple:
    """Roll one episode of `policy` on `env`; return (trajectory, metrics dict)."""
    traj = rollout(env, policy, seed, options)
    sim = env.unwrapped._sim
    return traj, episode_metrics(traj, sim.actuated, sim.task.kind, sim.dt)
