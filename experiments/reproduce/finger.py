"""The ``finger`` part of ``softrigid reproduce`` (paper Fig. 3): the compensated regulator against
the coupling-unaware PD in both readings (``pd:none``, ``pd:no_kau``) on ``Finger-v0``, the paper's
parameters, gains and reference. See ``docs/reproduce.md``."""

from __future__ import annotations

import pathlib
from typing import Any

from softrigid.controllers import CollocatedPD

from .common import Progress, episode_metrics_of, evaluated, pyplot, save_figure, write_json
from .settings import (
    FINGER,
    PAPER_REFERENCE,
    STYLES,
    Settings,
    finger_settings,
)


def part_finger(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """Fig. 3: trajectories and torques of the compensated regulator and both uncompensated PDs."""
    import gymnasium as gym

    from ..evaluate import rollout

    job = finger_settings(s)
    metrics, trajs = evaluated(job, bar)
    env = gym.make(FINGER, **job.env_kwargs)
    try:
        policy = CollocatedPD.for_env(env, **job.gains, compensation="no_kau")
        traj = rollout(env, policy, job.seed)
        metrics["pd:no-K_au"] = episode_metrics_of(env, traj)
        q_u_eq = float(env.unwrapped.simulation.q_u_eq[0, 0])
    finally:
        env.close()
    trajs["pd:no-K_au"] = [traj]
    bar.update("pd:no-K_au")

    plt = pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    labels = {
        "pd:feedforward": "ours, feedforward",
        "pd:feedback": "ours, feedback",
        "pd:none": "PD, whole coupling dropped",
        "pd:no-K_au": "PD, K_au qbar_u dropped",
    }
    targets = [*PAPER_REFERENCE, q_u_eq]
    for spec, (tr,) in trajs.items():
        for j in range(3):
            axes[j, 0].plot(
                tr.t, tr.q[:, j], STYLES[spec], color=f"C{j}", lw=1.4, label=labels[spec]
            )
        for i in range(2):
            axes[i, 1].plot(
                tr.t[1:], tr.tau[:, i], STYLES[spec], color=f"C{i}", lw=1.4, label=labels[spec]
            )
    for j in range(3):
        axes[j, 0].axhline(targets[j], color="0.4", lw=0.8, ls=(0, (1, 2)))
        axes[j, 0].set_ylabel(f"$q_{j + 1}$ (rad)")
        axes[j, 0].grid(alpha=0.3)
    for i in range(2):
        axes[i, 1].set_ylabel(rf"$\tau_{i + 1}$ (N m)")
        axes[i, 1].grid(alpha=0.3)
    axes[2, 1].axis("off")
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[2, 0].set_xlabel("t (s)")
    axes[1, 1].set_xlabel("t (s)")
    axes[0, 0].set_title("a) trajectories (dotted: qbar_a and q_u,eq)")
    axes[0, 1].set_title("b) control torques")
    fig.suptitle("Finger (paper Fig. 3): reference (-1.1, 0.7), K_P = 1, K_D = 0.5")
    fig.tight_layout()
    save_figure(fig, out / "finger.png")
    result = {
        "env_id": FINGER,
        "reference": list(PAPER_REFERENCE),
        "q_u_eq": q_u_eq,
        "gains": job.gains,
        "episode_s": float(traj.t[-1]),
        "metrics": metrics,
    }
    write_json(out / "finger.json", result)
    bar.update("plots")
    return result
