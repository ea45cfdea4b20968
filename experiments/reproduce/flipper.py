"""The ``flipper`` part of ``softrigid reproduce`` (paper Fig. 4): regulation to 0.6 rad and tracking
of ``0.5 sin(pi t)``, ours against ``pd:none``, and a strip of rendered snapshots. See
``docs/reproduce.md``."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..plots import time_axes
from .common import Progress, evaluated, layout_of, pyplot, save_figure, write_json
from .settings import (
    FLIPPER,
    STYLES,
    Settings,
    flipper_grid_settings,
    flipper_settings,
)

SNAPSHOT_TIMES = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)  # s along the tracking trajectory


def part_flipper(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """Fig. 4: regulation and tracking, ours against ``pd:none``, and rendered snapshots."""
    import gymnasium as gym

    from ..evaluate import make_policy, policy_gains

    result: dict[str, Any] = {"env_id": FLIPPER, "gains": policy_gains("pd:feedforward", FLIPPER)}
    trajs: dict[str, Any] = {}
    for task in ("regulate", "track"):
        metrics, trajs[task] = evaluated(flipper_settings(s, task), bar, task)
        result[task] = {"metrics": metrics}
    first = trajs["regulate"]["pd:feedforward"][0]
    result["episode_s"] = float(first.t[-1])
    result["regulate"]["target"] = float(first.qbar_a[0, 0])
    track = trajs["track"]["pd:feedforward"][0]
    result["track"]["amplitude"] = float(np.abs(track.qbar_a[:, 0]).max())
    result["track"]["reference_rms"] = float(np.sqrt(np.mean(track.qbar_a[:, 0] ** 2)))

    # snapshots of our tracking regulator (feedforward: qbar_u(t) = q_u,eq(qbar_a(t)))
    env = gym.make(FLIPPER, task="track", render_mode="rgb_array")
    frames = []
    try:
        policy = make_policy("pd:feedforward", env)
        obs, info = env.reset(seed=s.seed)
        policy.reset()
        dt = layout_of(env).dt
        k = 0
        for t_snap in SNAPSHOT_TIMES:
            while k * dt < t_snap - 1e-9:
                obs, *_ = env.step(policy(obs))
                k += 1
            frames.append(env.render())
    finally:
        env.close()
    bar.update("snapshots")

    plt = pyplot()
    for task, title in (("regulate", "regulation to 0.6 rad"), ("track", "tracking 0.5 sin(pi t)")):
        fig, ax = plt.subplots(figsize=(8, 3.6))
        for spec, (tr,) in trajs[task].items():
            ax.plot(tr.t, tr.q[:, 0], STYLES[spec], lw=1.4, label=spec)
        ax.plot(tr.t, tr.qbar_a[:, 0], color="0.3", lw=0.9, ls=(0, (1, 2)), label=r"$\bar q_a$")
        time_axes(ax, "$q_a$ (rad)")
        ax.set_title(f"Flipper (paper Fig. 4a): {title}")
        fig.tight_layout()
        save_figure(fig, out / f"flipper-{task}.png")
    grid = tracking_grid(s)
    result["grid"] = grid
    bar.update("grid")
    _plot_grid(grid, out / "flipper-grid.png")
    frames = _crop(frames)
    fig, axes = plt.subplots(1, len(frames), figsize=(2.6 * len(frames), 3.0))
    for ax, frame, t_snap in zip(axes, frames, SNAPSHOT_TIMES):
        ax.imshow(frame)
        ax.set_title(f"t = {t_snap:g} s", fontsize=9)
        ax.axis("off")
    fig.suptitle("Flipper tracking, pd:feedforward (paper Fig. 4b); faint: the target pose")
    fig.tight_layout()
    save_figure(fig, out / "flipper-snapshots.png")
    result["snapshot_times_s"] = list(SNAPSHOT_TIMES)
    write_json(out / "flipper.json", result)
    bar.update("plots")
    return result


def tracking_grid(s: Settings) -> dict[str, Any]:
    """rms tracking errors (rad) of each policy over :func:`flipper_grid_settings`' frequency x
    ``K_P`` grid: ``{"rms_tracking_error": {spec: [[per frequency] per K_P]}, ...}``."""
    from ..evaluate import EvaluationJob, evaluate

    kw = flipper_grid_settings(s)
    table: dict[str, list[list[float]]] = {spec: [] for spec in kw["specs"]}
    amplitude = None
    for kp in kw["K_P"]:
        rows: dict[str, list[float]] = {spec: [] for spec in kw["specs"]}
        for f in kw["frequencies_hz"]:
            job = EvaluationJob(
                kw["env_id"],
                kw["specs"],
                seed=kw["seed"],
                env_kwargs={"task": "track", "frequency": f},
                gains={"K_P": kp, "K_D": kw["K_D"]},
            )
            metrics, trajs = evaluate(job, progress=False, vectorized=True)
            amplitude = float(np.abs(trajs[kw["specs"][0]][0].qbar_a[:, 0]).max())
            for spec in kw["specs"]:
                rows[spec].append(float(metrics[spec]["rms_tracking_error"]))
        for spec in kw["specs"]:
            table[spec].append(rows[spec])
    return {
        "frequencies_hz": kw["frequencies_hz"],
        "K_P": kw["K_P"],
        "K_D": kw["K_D"],
        "amplitude": amplitude,
        "rms_tracking_error": table,
    }


def _plot_grid(grid: dict[str, Any], path: pathlib.Path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(
        1, len(grid["K_P"]), figsize=(4.2 * len(grid["K_P"]), 3.6), sharey=True
    )
    for k, (ax, kp) in enumerate(zip(np.atleast_1d(axes), grid["K_P"])):
        for spec, table in grid["rms_tracking_error"].items():
            ax.plot(grid["frequencies_hz"], table[k], STYLES[spec], marker="o", lw=1.4, label=spec)
        ax.set_xscale("log", base=2)
        ax.set_xticks(grid["frequencies_hz"], [f"{f:g}" for f in grid["frequencies_hz"]])
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(f"K_P = {kp:g} N m/rad, K_D = {grid['K_D']:g}", fontsize=10)
        ax.grid(alpha=0.3)
    first = np.atleast_1d(axes)[0]
    first.set_ylabel("rms tracking error (rad)")
    first.legend(fontsize=8)
    fig.suptitle(f"Flipper tracking {grid['amplitude']:g} sin(2 pi f t): ours against pd:none")
    fig.tight_layout()
    save_figure(fig, path)


def _crop(frames: list[NDArray], margin: int = 12) -> list[NDArray]:
    """The frames cut to the box the robot is drawn in, in every one of them (the renderer's view is
    symmetric about the base, the flipper fans to one side), plus ``margin`` pixels; the renderer's
    text label in the top rows is left out (the strip titles say the time)."""
    stack = np.stack(frames)
    ink = np.any(stack < 245, axis=(0, 3))
    ink[: int(0.14 * ink.shape[0])] = False  # the label
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    if len(rows) == 0:
        return frames
    r0, r1 = max(rows[0] - margin, 0), min(rows[-1] + margin + 1, ink.shape[0])
    c0, c1 = max(cols[0] - margin, 0), min(cols[-1] + margin + 1, ink.shape[1])
    return [f[r0:r1, c0:c1] for f in frames]
