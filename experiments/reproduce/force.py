"""The ``force`` part of ``softrigid reproduce`` (paper Fig. 6): the sensorless force controller on
``TestbedForce-v0`` at four desired forces, on the plant's model and on the linear one. See
``docs/reproduce.md``."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from .common import Progress, episode_metrics_of, pyplot, save_figure, write_json
from .settings import (
    FORCE,
    Settings,
    force_settings,
)


def part_force(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """Fig. 6: the force controller on the plant's model (``evaluate``) and on the linear one."""
    import gymnasium as gym
    from softrigid.controllers import SensorlessForcePID

    from ..evaluate import evaluate, policy_gains, rollout

    kw = force_settings(s)
    gains = policy_gains("force-pid", FORCE)
    cases: dict[str, dict[str, Any]] = {
        "same_model": {
            "plant": kw["plant"],
            "controller": kw["plant"],
            "errors": [],
            "estimate_errors": [],
        },
        "mismatch": {
            "plant": kw["plant"],
            "controller": kw["mismatch"],
            "errors": [],
            "estimate_errors": [],
        },
    }
    trajs: dict[str, list[Any]] = {"same_model": [], "mismatch": []}
    stiffness = None
    for F in kw["forces"]:
        env_kwargs = {"coupling": kw["plant"], "target": F}
        metrics, tr = evaluate(
            FORCE, ["force-pid"], seed=kw["seed"], env_kwargs=env_kwargs, progress=False
        )
        cases["same_model"]["errors"].append(metrics["force-pid"]["force_error_rel"])
        cases["same_model"]["estimate_errors"].append(
            metrics["force-pid"]["force_estimate_error_rel"]
        )
        trajs["same_model"].append(tr["force-pid"][0])
        env = gym.make(FORCE, **env_kwargs)
        try:
            stiffness = float(np.ravel(env.unwrapped.params.coupling_stiffness)[0])
            policy = SensorlessForcePID.for_env(env, **gains, coupling=kw["mismatch"])
            traj = rollout(env, policy, kw["seed"])
            m = episode_metrics_of(env, traj)
        finally:
            env.close()
        cases["mismatch"]["errors"].append(m["force_error_rel"])
        cases["mismatch"]["estimate_errors"].append(m["force_estimate_error_rel"])
        trajs["mismatch"].append(traj)
        bar.update(f"F_d = {F:g} N")

    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True, sharey=True)
    for ax, (case, title) in zip(
        axes,
        (
            ("same_model", "controller on the plant's model (neo-Hookean)"),
            ("mismatch", "controller on the linear model, neo-Hookean plant"),
        ),
    ):
        for k, (F, tr) in enumerate(zip(kw["forces"], trajs[case])):
            ax.plot(tr.t, tr.contact_force, color=f"C{k}", lw=1.5, label=f"true, F_d = {F:g} N")
            ax.plot(tr.t, tr.force_estimate, "--", color=f"C{k}", lw=1.1)
            ax.axhline(F, color=f"C{k}", lw=0.8, ls=(0, (1, 2)))
        ax.set_ylabel("force (N)")
        ax.set_title(f"{title}: solid true (sensor), dashed estimated, dotted desired", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].set_xlabel("t (s)")
    fig.suptitle("Sensorless force control (paper Fig. 6a)")
    fig.tight_layout()
    save_figure(fig, out / "force.png")

    fig, ax = plt.subplots(figsize=(7, 3.6))
    x = np.arange(len(kw["forces"]))
    for offset, case, label in (
        (-0.2, "same_model", "same model"),
        (0.2, "mismatch", "linear on neo-Hookean"),
    ):
        percent = 100 * np.array(cases[case]["errors"])
        bars = ax.bar(x + offset, percent, 0.38, label=label)
        ax.bar_label(bars, labels=[f"{v:.2g}%" for v in percent], fontsize=7, padding=2)
    ax.axhline(15, color="C3", lw=1, ls="--", label="paper: under 15%")
    ax.set_xticks(x, [f"{F:g} N" for F in kw["forces"]])
    ax.set_ylabel("|F - F_d| / F_d (%)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title("Force errors, last 10% of each 10 s run (paper Fig. 6b)")
    fig.tight_layout()
    save_figure(fig, out / "force-errors.png")
    result = {
        "forces": kw["forces"],
        "gains": gains,
        "coupling_stiffness": stiffness,
        **cases,
    }
    write_json(out / "force.json", result)
    bar.update("plots")
    return result
