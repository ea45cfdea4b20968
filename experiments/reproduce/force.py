"""The ``force`` part of ``softrigid reproduce`` (paper Figs. 6 and 8): the sensorless force controller
on ``TestbedForce-v0``. On the twin with effects (neo-Hookean silicone, ``effects="testbed"``) the
linear model is calibrated as the paper did (calibration trials, then a gain and an offset fitted
against the force sensor over the operating range) and run calibrated and uncalibrated, at four
desired forces and at the demonstration's 2.7 N; on the ideal plant the controller on the plant's
own model is the consistency check. See ``docs/reproduce.md``."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np
from softrigid.controllers import SensorlessForcePID

from .common import Progress, episode_metrics_of, pyplot, save_figure, write_json
from .settings import (
    FORCE,
    Settings,
    force_settings,
)


def linear_controller(
    env: Any, gains: dict[str, float], calibration: tuple[float, float] | None = None
) -> SensorlessForcePID:
    """The controller on the linear law at the plant's small-angle stiffness (the paper's model on
    its hardware), calibrated with ``calibration=(gain, offset)`` (``SensorlessForcePID``'s
    ``F_k,cal = gain F_k + offset``) or not (None)."""
    return SensorlessForcePID.for_env(env, **gains, coupling="linear", calibration=calibration)


def calibrate(kw: dict[str, Any], gains: dict[str, float]) -> dict[str, Any]:
    """The calibration trials: the uncalibrated linear controller pressed at each of
    ``kw["calibration_forces"]`` (N, as it estimates them) on the twin; at the end of each (the last
    10% of the episode, at rest) the estimate ``F_k`` and the sensor's ``F``; then ``F = gain F_k +
    offset`` by least squares over the trials whose ``F`` is in ``kw["operating_range"]`` (N).
    ``relative``: the fit of the relative residual ``(F - gain F_k - offset) / F`` of the same
    trials, for comparison (not used)."""
    import gymnasium as gym

    from ..evaluate import rollout

    est, true = [], []
    for F in kw["calibration_forces"]:
        env = gym.make(FORCE, **kw["twin"], target=F)
        try:
            traj = rollout(env, linear_controller(env, gains), kw["seed"])
        finally:
            env.close()
        tail = slice(int(0.9 * len(traj.contact_force)), -1)
        est.append(float(np.mean(traj.force_estimate[tail])))
        true.append(float(np.mean(traj.contact_force[tail])))
    lo, hi = kw["operating_range"]
    used = [lo <= F <= hi for F in true]
    if sum(used) < 2:
        raise RuntimeError(
            f"calibration: {sum(used)} of {len(true)} trials read a force in [{lo:g}, {hi:g}] N "
            f"(sensor readings {', '.join(f'{F:.3g}' for F in true)} N); two are needed"
        )
    x, y = np.array(est)[used], np.array(true)[used]
    A = np.column_stack([x, np.ones(len(x))])
    (gain, offset), *_ = np.linalg.lstsq(A, y, rcond=None)
    (rel_gain, rel_offset), *_ = np.linalg.lstsq(A / y[:, None], np.ones(len(y)), rcond=None)
    resid = y - A @ [gain, offset]
    return {
        "gain": float(gain),
        "offset_N": float(offset),
        "relative": {"gain": float(rel_gain), "offset_N": float(rel_offset)},
        "max_relative_residual": float(np.max(np.abs(resid) / y)),
        "trials": int(sum(used)),
        "operating_range_N": [lo, hi],
        "used": used,
        "forces_N": list(kw["calibration_forces"]),
        "estimate_N": est,
        "sensor_N": true,
        "rms_residual_N": float(np.sqrt(np.mean(resid**2))),
    }


def _run(env_kwargs: dict[str, Any], F: float, make: Any, seed: int) -> tuple[dict, Any]:
    import gymnasium as gym

    from ..evaluate import rollout

    env = gym.make(FORCE, **env_kwargs, target=F)
    try:
        traj = rollout(env, make(env), seed)
        return episode_metrics_of(env, traj), traj
    finally:
        env.close()


def demonstration(kw: dict[str, Any], make: Any, plant: str) -> dict[str, Any]:
    """Fig. 8: the controller ``make(env)`` pressing with ``kw["demo_force"]`` (2.7 N) on the twin;
    ``force`` (N) is the sensor's mean over the last 10% of the episode."""
    m, traj = _run(kw["twin"], kw["demo_force"], make, kw["seed"])
    return {
        "F_d": kw["demo_force"],
        "force": float(np.mean(traj.contact_force[int(0.9 * len(traj.contact_force)) :])),
        "error": m["force_error_rel"],
        "estimate_error": m["force_estimate_error_rel"],
        "plant": plant,
    }


def part_force(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """Figs. 6 and 8: calibration on the twin, the calibrated and uncalibrated linear controller on
    it, and the controller on the ideal plant's own model."""
    from ..evaluate import policy_gains

    kw = force_settings(s)
    gains = policy_gains("force-pid", FORCE)
    calibration = calibrate(kw, gains)
    bar.update("calibration")
    plant = f"{kw['plant']}, effects={kw['twin'].get('effects')!r}"
    makers = {
        "same_model": (
            kw["ideal"],
            kw["plant"],
            lambda env: SensorlessForcePID.for_env(env, **gains),
        ),
        "uncalibrated": (
            kw["twin"],
            "linear (small-angle stiffness)",
            lambda env: linear_controller(env, gains),
        ),
        "calibrated": (
            kw["twin"],
            "linear, calibrated",
            lambda env: linear_controller(
                env, gains, (calibration["gain"], calibration["offset_N"])
            ),
        ),
    }
    cases: dict[str, dict[str, Any]] = {}
    trajs: dict[str, list[Any]] = {}
    for case, (env_kwargs, controller, make) in makers.items():
        cases[case] = {
            "plant": plant if env_kwargs is kw["twin"] else f"{kw['plant']}, ideal",
            "controller": controller,
            "errors": [],
            "estimate_errors": [],
        }
        trajs[case] = []
        for F in kw["forces"]:
            m, traj = _run(env_kwargs, F, make, kw["seed"])
            cases[case]["errors"].append(m["force_error_rel"])
            cases[case]["estimate_errors"].append(m["force_estimate_error_rel"])
            trajs[case].append(traj)
        bar.update(case)
    demo = demonstration(kw, makers["calibrated"][2], plant)
    bar.update("demo 2.7 N")

    plt = pyplot()
    titles = {
        "calibrated": "twin with effects, linear model calibrated (the paper's procedure)",
        "uncalibrated": "twin with effects, linear model at the small-angle stiffness",
        "same_model": "ideal plant, controller on its own (neo-Hookean) model",
    }
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True, sharey=True)
    for ax, (case, title) in zip(axes, titles.items()):
        for k, (F, tr) in enumerate(zip(kw["forces"], trajs[case])):
            ax.plot(tr.t, tr.contact_force, color=f"C{k}", lw=1.5, label=f"true, F_d = {F:g} N")
            ax.plot(tr.t, tr.force_estimate, "--", color=f"C{k}", lw=1.1)
            ax.axhline(F, color=f"C{k}", lw=0.8, ls=(0, (1, 2)))
        ax.set_ylabel("force (N)")
        ax.set_title(f"{title}: solid true (sensor), dashed estimated, dotted desired", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Sensorless force control (paper Fig. 6a)")
    fig.tight_layout()
    save_figure(fig, out / "force.png")

    fig, ax = plt.subplots(figsize=(8, 3.8))
    x = np.arange(len(kw["forces"]))
    for offset, case in ((-0.27, "calibrated"), (0.0, "uncalibrated"), (0.27, "same_model")):
        percent = 100 * np.array(cases[case]["errors"])
        bars = ax.bar(x + offset, percent, 0.26, label=case.replace("_", " "))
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
        "coupling_stiffness": float(np.ravel(kw["stiffness"])[0]),
        "calibration": calibration,
        "demo": demo,
        **cases,
    }
    write_json(out / "force.json", result)
    bar.update("plots")
    return result
