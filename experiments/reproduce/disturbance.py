"""The ``disturbance`` part of ``softrigid reproduce`` (paper Fig. 7): feedforward, feedback and no
compensation on ``Testbed-v0`` with torque pulses on the unactuated link. See ``docs/reproduce.md``."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from .common import Progress, evaluated, pyplot, save_figure, window, write_json
from .settings import TESTBED, Settings, disturbance_settings


def part_disturbance(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """Fig. 7: feedforward, feedback and no compensation with pulses on the unactuated link."""
    job = disturbance_settings(s)
    metrics, trajs = evaluated(job, bar)
    pulses = job.env_kwargs["disturbance"]
    first = min(p["start"] for p in pulses)
    for spec, (tr,) in trajs.items():
        e = np.abs(tr.q[:, 0] - tr.qbar_a[:, 0])
        during = np.concatenate(
            [window(tr.t, e, p["start"], p["start"] + p["duration"] + 0.5) for p in pulses]
        )
        metrics[spec]["error_before_pulses"] = float(np.mean(window(tr.t, e, first - 0.5, first)))
        metrics[spec]["max_error_during_pulses"] = float(during.max())

    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True, sharey="row")
    letters = "abcdef"
    for k, (spec, (tr,)) in enumerate(trajs.items()):
        top, bottom = axes[0, k], axes[1, k]
        top.plot(tr.t, tr.q[:, 0], color="C0", lw=1.4, label="$q_1$ (actuated)")
        top.plot(tr.t, tr.q[:, 1], color="C1", lw=1.2, label="$q_2$ (unactuated)")
        top.plot(tr.t, tr.qbar_a[:, 0], color="0.3", lw=0.9, ls=(0, (1, 2)), label=r"$\bar q_a$")
        bottom.plot(tr.t[1:], tr.tau[:, 0], color="C2", lw=1.3)
        for ax in (top, bottom):
            for p in pulses:
                ax.axvspan(p["start"], p["start"] + p["duration"], color="C3", alpha=0.12, lw=0)
            ax.grid(alpha=0.3)
        top.set_title(f"{letters[k]}) {spec}: trajectories", fontsize=10)
        bottom.set_title(f"{letters[k + 3]}) {spec}: torque", fontsize=10)
        bottom.set_xlabel("t (s)")
    axes[0, 0].set_ylabel("rad")
    axes[1, 0].set_ylabel(r"$\tau$ (N m)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Testbed, pulses of +-0.05 N m on link 2 (shaded) (paper Fig. 7, in simulation)")
    fig.tight_layout()
    save_figure(fig, out / "disturbance.png")
    result = {
        "env_id": TESTBED,
        "pulses": pulses,
        "pulse_torque": max(abs(p["torque"]) for p in pulses),
        "target": float(trajs["pd:feedforward"][0].qbar_a[0, 0]),
        "metrics": metrics,
    }
    write_json(out / "disturbance.json", result)
    bar.update("plots")
    return result
