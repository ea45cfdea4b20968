"""Figures of an evaluation (matplotlib, Agg): joint trajectories, torques, and forces."""

from __future__ import annotations

import pathlib
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plot_evaluation", "time_axes"]

_STYLES = ["-", "-.", "--", ":"]


def time_axes(ax: Any, ylabel: str) -> None:
    """Label a plot over time: x ``t (s)``, y ``ylabel``, a light grid and a small legend."""
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def plot_evaluation(
    env_id: str, trajectories: dict[str, list[Any]], out: pathlib.Path, env_kwargs: dict
) -> list[pathlib.Path]:
    """Write ``trajectories.png`` and ``torques.png`` (and ``force.png`` for the force task) of the
    first episode of every policy; the first policy solid, the others dash-dotted, as in the
    paper's Fig. 3. Returns the paths written."""
    first = {spec: trajs[0] for spec, trajs in trajectories.items()}
    any_traj = next(iter(first.values()))
    n = any_traj.q.shape[1]
    force_task = any_traj.contact_force is not None
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    paths = []
    name = env_id.split("/")[-1]

    def stacked(series, count: int, ylabel, title: str, filename: str, targets=None) -> None:
        """One panel per coordinate, one line style per policy."""
        fig, axes = plt.subplots(
            count, 1, figsize=(7, 1.9 * count + 0.6), sharex=True, squeeze=False
        )
        for j in range(count):
            ax = axes[j, 0]
            for k, (spec, tr) in enumerate(first.items()):
                t, y = series(tr)
                ax.plot(
                    t, y[:, j], _STYLES[k % 4], color=colors[j % len(colors)], lw=1.4, label=spec
                )
            ax.set_ylabel(ylabel(j))
            ax.grid(alpha=0.3)
        for j, (t, y) in (targets or {}).items():
            axes[j, 0].plot(t, y, color="0.4", lw=0.9, ls=(0, (1, 2)), label=r"$\bar q_a$")
        axes[0, 0].legend(loc="best", fontsize=8)
        axes[-1, 0].set_xlabel("t (s)")
        fig.suptitle(f"{name}: {title}")
        fig.tight_layout()
        fig.savefig(out / filename, dpi=120)
        plt.close(fig)
        paths.append(out / filename)

    targets = None
    if not force_task:
        targets = {
            j: (any_traj.t, any_traj.qbar_a[:, col]) for col, j in enumerate(any_traj.actuated)
        }
    stacked(
        lambda tr: (tr.t, tr.q),
        n,
        lambda j: f"$q_{{{j + 1}}}$ (rad)",
        "joint trajectories",
        "trajectories.png",
        targets,
    )
    m = any_traj.tau.shape[1]
    stacked(
        lambda tr: (tr.t[1:], tr.tau),
        m,
        lambda i: rf"$\tau_{{{i + 1}}}$ (N m)",
        "control torques",
        "torques.png",
    )

    if force_task:
        fig, ax = plt.subplots(figsize=(7, 3.2))
        for k, (spec, tr) in enumerate(first.items()):
            lines = [(tr.contact_force, colors[0], 1.4, "sensor")]
            if tr.force_estimate is not None:
                lines.append((tr.force_estimate, colors[1], 1.2, "estimate"))
            for force, color, lw, what in lines:
                ax.plot(tr.t, force, _STYLES[k % 4], color=color, lw=lw, label=f"{spec}: {what}")
        ax.plot(
            any_traj.t, any_traj.qbar_a[:, 0], color="0.3", lw=0.9, ls=(0, (1, 2)), label=r"$F_d$"
        )
        time_axes(ax, "contact force (N)")
        fig.suptitle(f"{name}: sensorless force control")
        fig.tight_layout()
        path = out / "force.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths
