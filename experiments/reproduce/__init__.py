"""``softrigid reproduce``: the paper's results, and where we go beyond or disagree, in one command.

    softrigid reproduce [--out runs/reproduce] [--quick] [--only NAME[,NAME...]] [--jobs N] [--seed S]

Every part runs on the simulated robots (the hardware-in-the-loop part on the in-process emulator), has
its own folder in ``--out`` and a progress bar, and is reported in ``summary.md`` and
``summary.json``; a part that raises is reported with its error and does not stop the others. Parts:

``finger`` (Fig. 3)
    the compensated regulator (feedforward, feedback) against the coupling-unaware PD in both readings
    (the whole coupling dropped, the code's ``pd:none``; only ``K_au qbar_u`` dropped, ``pd:no-K_au``),
    paper parameters, gains and reference ``(-1.1, 0.7)``, 20 s from rest.
``flipper`` (Fig. 4)
    regulation to 0.6 rad and tracking of ``0.5 sin(pi t)``, ours against ``pd:none``, and a strip of
    rendered snapshots along the tracking trajectory.
``identification`` (Fig. 5, the R^2 ranking)
    ``collect`` of 90 trials on a simulated neo-Hookean testbed with measurement noise, ``identify`` of
    the four models, R^2 next to the paper's 0.90 / 0.89 / 0.89 / 0.75, and R^2 of the coupling torque
    alone (``tau - k_d1 q1``); the full run repeats the data set with four more noise seeds.
``force`` (Fig. 6)
    estimated, true and desired force for ``F_d`` = 0.5, 1, 1.5, 2 N, with the controller on the plant's
    (neo-Hookean) model and on the linear one (what the paper's hardware did).
``disturbance`` (Fig. 7)
    feedforward, feedback and no compensation on the simulated testbed, torque pulses on link 2.
``stability`` (Theorem 2)
    ``check_stability`` for the paper's finger gains: the printed and re-derived bounds, the verdict,
    the counterexample to the proof's ``Vdot <= 0``, and the numerical check of the closed loop.
``hil``
    the regulator on ``TestbedHardware-v0`` over dynamixel-sdk to the emulator, beside ``Testbed-v0``.
``rl``
    the committed agents under ``experiments/agents/<name>/`` beside the controllers; skipped, with the
    reason, when there is none or stable-baselines3 is not installed.

``--quick`` runs the same claims with fewer samples and shorter runs where that does not change what
is judged (the stability samples and basin, the hardware-in-the-loop episode, one identification data
set). ``--jobs N`` runs parts in N processes. Same seed, same numbers. Exit status 0 only when every
part ran. The claims and their tolerances are :mod:`softrigid.experiments.claims`. See
``docs/reproduce.md``.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import importlib.util
import io
import json
import math
import multiprocessing
import pathlib
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

import numpy as np
from numpy.typing import NDArray
from softrigid.controllers import CollocatedPD
from softrigid.controllers.stability import StabilityReport

from ..checks import (
    UsageError,
    atomic_write_text,
    check_number,
    check_output_dir,
)
from ..run_record import json_safe, package_versions, write_run_record

__all__ = [
    "PARTS",
    "PART_FUNCTIONS",
    "Settings",
    "reproduce",
    "finger_settings",
    "flipper_settings",
    "identification_settings",
    "force_settings",
    "disturbance_settings",
    "stability_settings",
    "hil_settings",
]

PARTS = ("finger", "flipper", "identification", "force", "disturbance", "stability", "hil", "rl")
DEFAULT_OUT = pathlib.Path("runs") / "reproduce"
AGENTS_DIR = pathlib.Path(__file__).resolve().parents[1] / "agents"

FINGER = "softrigid/Finger-v0"
FLIPPER = "softrigid/Flipper-v0"
TESTBED = "softrigid/Testbed-v0"
FORCE = "softrigid/TestbedForce-v0"
HARDWARE = "softrigid/TestbedHardware-v0"
PD_SPECS = ("pd:feedforward", "pd:feedback", "pd:none")
PAPER_FINGER_GAINS = {"K_P": 1.0, "K_D": 0.5}  # paper section "Simulations"
PAPER_REFERENCE = (-1.1, 0.7)  # rad, the finger's qbar_a
_STYLES = {
    "pd:feedforward": "-",
    "pd:feedback": "--",
    "pd:none": "-.",
    "pd:no-K_au": ":",
}


@dataclass(frozen=True)
class Settings:
    """What a run of the parts depends on: ``quick``, the base ``seed`` (every episode, trial order,
    noise and sample draw derives from it), and the command line its run records keep."""

    quick: bool = False
    seed: int = 0
    argv: tuple[str, ...] = ("softrigid", "reproduce")


# ----------------------------------------------------------------------------------- settings
# One function per part returns the arguments it passes to the project's functions, so that a test
# (or a reader) can call those functions with the very same settings.
def finger_settings(s: Settings) -> dict[str, Any]:
    """``evaluate`` arguments of the finger part: paper parameters, gains and reference, 20 s."""
    return {
        "env_id": FINGER,
        "specs": list(PD_SPECS),
        "episodes": 1,
        "seed": s.seed,
        "env_kwargs": {"target": list(PAPER_REFERENCE)},
        "gains": dict(PAPER_FINGER_GAINS),
    }


def flipper_settings(s: Settings, task: str) -> dict[str, Any]:
    """``evaluate`` arguments of the flipper's ``task`` (``"regulate"`` or ``"track"``); the gains
    are the env's defaults (``config/gains.yml``)."""
    return {
        "env_id": FLIPPER,
        "specs": list(PD_SPECS),
        "episodes": 1,
        "seed": s.seed,
        "env_kwargs": {"task": task},
        "gains": None,
    }


def identification_settings(s: Settings) -> dict[str, Any]:
    """``collect`` and ``identify`` arguments: 90 trials (the paper's N) on a neo-Hookean testbed,
    noise 2 mrad on the angles and 5 mN m on the torque; ``extra_seeds`` more data sets in the
    full run; the small-angle fit at ``|delta| <= 0.3`` rad."""
    return {
        "collect": {
            "env_id": TESTBED,
            "trials": 90,
            "env_kwargs": {"coupling": "neo_hookean"},
            "noise_q": 0.002,
            "noise_tau": 0.005,
            "seed": s.seed,
        },
        "identify": {"static_velocity": 0.01, "link_lengths": (0.08, 0.08)},
        "delta_max": 0.3,
        "extra_seeds": [] if s.quick else [s.seed + k for k in range(1, 5)],
    }


def force_settings(s: Settings) -> dict[str, Any]:
    """The force part: four ``F_d`` (N) on a neo-Hookean ``TestbedForce-v0``; the controller on the
    same model (``evaluate``) and on the linear one."""
    return {
        "env_id": FORCE,
        "forces": [0.5, 1.0, 1.5, 2.0],
        "plant": "neo_hookean",
        "mismatch": "linear",
        "seed": s.seed,
    }


def disturbance_settings(s: Settings) -> dict[str, Any]:
    """``evaluate`` arguments of the disturbance part: ``Testbed-v0`` regulating to 0.5 rad, pulses
    of +-0.05 N m on link 2 at 3-4 s and 6-7 s."""
    pulses = [
        {"joint": 1, "start": 3.0, "duration": 1.0, "torque": 0.05},
        {"joint": 1, "start": 6.0, "duration": 1.0, "torque": -0.05},
    ]
    return {
        "env_id": TESTBED,
        "specs": list(PD_SPECS),
        "episodes": 1,
        "seed": s.seed,
        "env_kwargs": {"disturbance": pulses},
        "gains": None,
    }


def stability_settings(s: Settings) -> dict[str, Any]:
    """``check_stability`` arguments (besides the model and targets) for the paper's finger gains:
    the configuration range rest +- pi (as ``softrigid certify``), fewer samples with quick."""
    return {
        "K_P": PAPER_FINGER_GAINS["K_P"],
        "K_D": PAPER_FINGER_GAINS["K_D"],
        "q_range": math.pi,
        "samples": 4000 if s.quick else 20000,
        "basin_samples": 32 if s.quick else 256,
        "seed": s.seed,
    }


def hil_settings(s: Settings) -> dict[str, Any]:
    """The hardware-in-the-loop part: ``pd:feedback`` for ``steps`` control steps of 5 ms (the
    emulator's lock step) on both envs."""
    return {"spec": "pd:feedback", "steps": 400 if s.quick else 2000, "dt": 0.005, "seed": s.seed}


# ----------------------------------------------------------------------------------- helpers
class _Progress:
    """One part's progress bar (tqdm on stderr; off when not a terminal or not wanted)."""

    def __init__(self, name: str, total: int, position: int | None, enabled: bool) -> None:
        self._bar = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(
                total=total, desc=f"{name:14s}", position=position, leave=True, disable=None
            )

    def update(self, what: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(what, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: pathlib.Path) -> pathlib.Path:
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def _write_json(path: pathlib.Path, data: Any) -> pathlib.Path:
    atomic_write_text(path, json.dumps(json_safe(data), indent=2) + "\n")
    return path


def _layout(env: Any) -> Any:
    from softrigid.controllers import ObservationLayout

    return ObservationLayout.from_env(env)


def _metrics(env: Any, traj: Any) -> dict[str, Any]:
    """``evaluate.episode_metrics`` of one episode on ``env``."""
    from ..evaluate import episode_metrics

    layout = _layout(env)
    return episode_metrics(traj, layout.actuated, layout.task, layout.dt)


def _window(t: NDArray, e: NDArray, start: float, stop: float) -> NDArray:
    return e[(t >= start - 1e-9) & (t < stop - 1e-9)]


# ----------------------------------------------------------------------------------- finger
def part_finger(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
    """Fig. 3: trajectories and torques of the compensated regulator and both uncompensated PDs."""
    import gymnasium as gym

    from ..evaluate import evaluate, rollout

    kw = finger_settings(s)
    metrics, trajs = evaluate(**kw, progress=False)
    bar.update("evaluate")
    env = gym.make(FINGER, **kw["env_kwargs"])
    try:
        policy = CollocatedPD.for_env(env, **kw["gains"], compensation="no_kau")
        traj = rollout(env, policy, kw["seed"])
        metrics["pd:no-K_au"] = _metrics(env, traj)
        q_u_eq = float(env.unwrapped.simulation.q_u_eq[0, 0])
    finally:
        env.close()
    trajs["pd:no-K_au"] = [traj]
    bar.update("pd:no-K_au")

    plt = _pyplot()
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
                tr.t, tr.q[:, j], _STYLES[spec], color=f"C{j}", lw=1.4, label=labels[spec]
            )
        for i in range(2):
            axes[i, 1].plot(
                tr.t[1:], tr.tau[:, i], _STYLES[spec], color=f"C{i}", lw=1.4, label=labels[spec]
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
    _save(fig, out / "finger.png")
    result = {
        "env_id": FINGER,
        "reference": list(PAPER_REFERENCE),
        "q_u_eq": q_u_eq,
        "gains": kw["gains"],
        "episode_s": float(traj.t[-1]),
        "metrics": metrics,
    }
    _write_json(out / "finger.json", result)
    bar.update("plots")
    return result


# ----------------------------------------------------------------------------------- flipper
SNAPSHOT_TIMES = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)  # s along the tracking trajectory


def part_flipper(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
    """Fig. 4: regulation and tracking, ours against ``pd:none``, and rendered snapshots."""
    import gymnasium as gym

    from ..evaluate import evaluate, make_policy, policy_gains

    result: dict[str, Any] = {"env_id": FLIPPER, "gains": policy_gains("pd:feedforward", FLIPPER)}
    trajs: dict[str, Any] = {}
    for task in ("regulate", "track"):
        kw = flipper_settings(s, task)
        metrics, trajs[task] = evaluate(**kw, progress=False)
        result[task] = {"metrics": metrics}
        bar.update(task)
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
        dt = _layout(env).dt
        k = 0
        for t_snap in SNAPSHOT_TIMES:
            while k * dt < t_snap - 1e-9:
                obs, *_ = env.step(policy(obs))
                k += 1
            frames.append(env.render())
    finally:
        env.close()
    bar.update("snapshots")

    plt = _pyplot()
    for task, title in (("regulate", "regulation to 0.6 rad"), ("track", "tracking 0.5 sin(pi t)")):
        fig, ax = plt.subplots(figsize=(8, 3.6))
        for spec, (tr,) in trajs[task].items():
            ax.plot(tr.t, tr.q[:, 0], _STYLES[spec], lw=1.4, label=spec)
        ax.plot(tr.t, tr.qbar_a[:, 0], color="0.3", lw=0.9, ls=(0, (1, 2)), label=r"$\bar q_a$")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("$q_a$ (rad)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"Flipper (paper Fig. 4a): {title}")
        fig.tight_layout()
        _save(fig, out / f"flipper-{task}.png")
    frames = _crop(frames)
    fig, axes = plt.subplots(1, len(frames), figsize=(2.6 * len(frames), 3.0))
    for ax, frame, t_snap in zip(axes, frames, SNAPSHOT_TIMES):
        ax.imshow(frame)
        ax.set_title(f"t = {t_snap:g} s", fontsize=9)
        ax.axis("off")
    fig.suptitle("Flipper tracking, pd:feedforward (paper Fig. 4b); faint: the target pose")
    fig.tight_layout()
    _save(fig, out / "flipper-snapshots.png")
    result["snapshot_times_s"] = list(SNAPSHOT_TIMES)
    _write_json(out / "flipper.json", result)
    bar.update("plots")
    return result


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


# ----------------------------------------------------------------------------------- identification
def _coupling_r2(data: Any, fit: Any, link_lengths: tuple[float, float]) -> float:
    """R^2 of the coupling torque alone: ``tau - k_d1 q1`` against ``k phi'(q1 - q2)``."""
    from softrigid.envs.coupling import make_coupling

    law = make_coupling(fit.model, *link_lengths)
    y = data.tau - fit.k_d1 * data.q1
    resid = y - fit.k * law.dphi(data.q1 - data.q2)
    return float(1.0 - np.sum(resid**2) / np.sum((y - y.mean()) ** 2))


def _static(data: Any, static_velocity: float) -> Any:
    """The samples ``identify`` fits: both links slower than ``static_velocity`` (rad/s)."""
    return data.select((np.abs(data.dq1) < static_velocity) & (np.abs(data.dq2) < static_velocity))


def part_identification(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
    """Fig. 5 and the R^2 ranking: ``collect`` then ``identify`` on a neo-Hookean testbed."""
    from ..collect import collect
    from ..identify import identify, load_trials

    kw = identification_settings(s)
    c, fit_kw = kw["collect"], kw["identify"]
    trials_csv = out / "trials.csv"
    report = collect(
        c["env_id"],
        trials=c["trials"],
        out=trials_csv,
        force=True,
        env_kwargs=c["env_kwargs"],
        noise_q=c["noise_q"],
        noise_tau=c["noise_tau"],
        seed=c["seed"],
        progress=False,
        argv=list(s.argv),
    )
    bar.update("collect")
    fits, summary = identify(
        trials_csv, out=out / "identify", force=True, argv=list(s.argv), **fit_kw
    )
    small, _ = identify(trials_csv, delta_max=kw["delta_max"], **fit_kw)
    data = _static(load_trials(trials_csv), fit_kw["static_velocity"])
    bar.update("identify")
    result: dict[str, Any] = {
        "trials": c["trials"],
        "samples": report.samples,
        "static_samples": summary["static"],
        "noise_q": c["noise_q"],
        "noise_tau": c["noise_tau"],
        "plant": c["env_kwargs"]["coupling"],
        "fits": {
            m: f.as_dict() | {"r2_coupling": _coupling_r2(data, f, fit_kw["link_lengths"])}
            for m, f in fits.items()
        },
        "small_angle": {"delta_max": kw["delta_max"], "r2": {m: f.r2 for m, f in small.items()}},
        "seed_r2": {},
    }
    if kw["extra_seeds"]:
        r2s: dict[str, list[float]] = {m: [fits[m].r2] for m in fits}
        with tempfile.TemporaryDirectory() as tmp:
            for seed in kw["extra_seeds"]:
                path = pathlib.Path(tmp) / f"trials-{seed}.csv"
                collect(
                    c["env_id"],
                    trials=c["trials"],
                    out=path,
                    env_kwargs=c["env_kwargs"],
                    noise_q=c["noise_q"],
                    noise_tau=c["noise_tau"],
                    seed=seed,
                    progress=False,
                    argv=list(s.argv),
                )
                extra, _ = identify(path, **fit_kw)
                for m, f in extra.items():
                    r2s[m].append(f.r2)
        result["seed_r2"] = r2s
    bar.update("seeds")

    from ..claims import PAPER_R2

    plt = _pyplot()
    models = list(PAPER_R2)
    x = np.arange(len(models))
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ax.bar(
        x - 0.27, [PAPER_R2[m] for m in models], 0.26, label="paper (hardware, N = 90)", color="0.6"
    )
    ours = np.array([result["fits"][m]["r2"] for m in models])
    spread = None
    if result["seed_r2"]:  # whiskers: min to max over the noise seeds
        lo = np.array([min(result["seed_r2"][m]) for m in models])
        hi = np.array([max(result["seed_r2"][m]) for m in models])
        spread = np.vstack([ours - lo, hi - ours])
    ax.bar(
        x,
        ours,
        0.26,
        yerr=spread,
        capsize=3,
        label=r"ours: $R^2$ of $\tau$ ($k_{d1}$ fitted)",
    )
    ax.bar(
        x + 0.27,
        [result["fits"][m]["r2_coupling"] for m in models],
        0.26,
        label=r"ours: $R^2$ of the coupling torque $\tau - k_{d1} q_1$",
    )
    ax.set_xticks(x, models)
    ax.set_ylabel("$R^2$")
    ax.set_ylim(min(0.0, ax.get_ylim()[0]), 1.4)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(
        "Identification on a simulated neo-Hookean testbed (Fig. 5: identify/identify.png)"
    )
    fig.tight_layout()
    _save(fig, out / "identification-r2.png")
    _write_json(out / "identification.json", result)
    bar.update("plots")
    return result


# ----------------------------------------------------------------------------------- force
def part_force(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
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
            m = _metrics(env, traj)
        finally:
            env.close()
        cases["mismatch"]["errors"].append(m["force_error_rel"])
        cases["mismatch"]["estimate_errors"].append(m["force_estimate_error_rel"])
        trajs["mismatch"].append(traj)
        bar.update(f"F_d = {F:g} N")

    plt = _pyplot()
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
    _save(fig, out / "force.png")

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
    _save(fig, out / "force-errors.png")
    result = {
        "forces": kw["forces"],
        "gains": gains,
        "coupling_stiffness": stiffness,
        **cases,
    }
    _write_json(out / "force.json", result)
    bar.update("plots")
    return result


# ----------------------------------------------------------------------------------- disturbance
def part_disturbance(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
    """Fig. 7: feedforward, feedback and no compensation with pulses on the unactuated link."""
    from ..evaluate import evaluate

    kw = disturbance_settings(s)
    metrics, trajs = evaluate(**kw, progress=False)
    bar.update("evaluate")
    pulses = kw["env_kwargs"]["disturbance"]
    first = min(p["start"] for p in pulses)
    for spec, (tr,) in trajs.items():
        e = np.abs(tr.q[:, 0] - tr.qbar_a[:, 0])
        during = np.concatenate(
            [_window(tr.t, e, p["start"], p["start"] + p["duration"] + 0.5) for p in pulses]
        )
        metrics[spec]["error_before_pulses"] = float(np.mean(_window(tr.t, e, first - 0.5, first)))
        metrics[spec]["max_error_during_pulses"] = float(during.max())

    plt = _pyplot()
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
    _save(fig, out / "disturbance.png")
    result = {
        "env_id": TESTBED,
        "pulses": pulses,
        "pulse_torque": max(abs(p["torque"]) for p in pulses),
        "target": float(trajs["pd:feedforward"][0].qbar_a[0, 0]),
        "metrics": metrics,
    }
    _write_json(out / "disturbance.json", result)
    bar.update("plots")
    return result


# ----------------------------------------------------------------------------------- stability
def finger_stability_report(s: Settings) -> StabilityReport:
    """``check_stability`` of the finger as ``softrigid certify softrigid/Finger-v0`` runs it
    (range rest +- pi, targets: the target range's corners and the paper's reference, last),
    with :func:`stability_settings`."""
    import gymnasium as gym
    import softrigid.envs  # noqa: F401
    from softrigid.controllers.stability import check_stability

    kw = stability_settings(s)
    env = gym.make(FINGER)
    try:
        sim = env.unwrapped.simulation
        rest = np.array(sim.params.joint_rest)
        targets = np.vstack([sim.target_low, sim.target_high, sim.default_target])
        return check_stability(
            sim.model,
            kw["K_P"],
            kw["K_D"],
            q_low=rest - kw["q_range"],
            q_high=rest + kw["q_range"],
            targets=targets,
            samples=kw["samples"],
            seed=kw["seed"],
            basin_samples=kw["basin_samples"],
        )
    finally:
        env.close()


def part_stability(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
    """Theorem 2: the bounds and verdict for the paper's finger gains, the proof's gap, and the
    numerical check (``check_stability``)."""
    import softrigid.envs as se
    from softrigid.controllers.stability import closed_loop_jacobian, paper_lyapunov_rate
    from softrigid.envs.equilibrium import unactuated_equilibrium

    report = finger_stability_report(s)
    bar.update("check_stability")
    kw = stability_settings(s)
    model = se.FingerParams().build()
    qbar_a = np.array(PAPER_REFERENCE)
    q_u_eq = float(unactuated_equilibrium(model, qbar_a)[0])
    eps = np.linspace(-0.15, 0.35, 201)
    X = np.zeros((len(eps), 6))
    X[:, 0], X[:, 1], X[:, 2] = qbar_a[0], qbar_a[1] + eps, q_u_eq + 0.5
    rate = paper_lyapunov_rate(model, kw["K_P"], kw["K_D"], qbar_a, X, report.gamma_1)
    scale = 1 + 2 * eps**2  # s = 1 + 2 e_a^T e_a
    K_22 = float(model.stiffness_hessian(X[0, :3])[1, 1])  # K_aa's entry of q2 (joint + coupling)
    kept = -2 * (kw["K_P"] + K_22) * eps**2 / scale  # the proof's -2 e_a^T (K_P + K_aa) e_a / s
    text = report.summary()
    atomic_write_text(out / "stability.txt", text + "\n")
    bar.update("counterexample")

    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.plot(eps, rate, lw=1.6, label="Vdot of the proof's V (along the closed loop)")
    a.plot(eps, kept, "--", lw=1.2, label="the term the proof keeps, -2 e_a^T Khat_aa e_a / s")
    a.axhline(0, color="0.3", lw=0.8)
    a.fill_between(eps, 0, rate, where=rate > 0, color="C3", alpha=0.2, label="Vdot > 0")
    a.set_xlabel(r"$\epsilon$ (rad): $e_a = (0, \epsilon)$, $e_u = 0.5$ rad, $\dot q = 0$")
    a.set_ylabel("Vdot (J/s)")
    a.legend(fontsize=7)
    a.grid(alpha=0.3)
    a.set_title("a) the proof's Vdot on the finger, paper gains", fontsize=10)
    num = report.numerical
    for k, target in enumerate(num.targets):
        ev = np.linalg.eigvals(closed_loop_jacobian(model, kw["K_P"], kw["K_D"], target))
        b.scatter(
            ev.real, ev.imag, s=18, label=f"qbar_a = ({target[0]:g}, {target[1]:g})", color=f"C{k}"
        )
    b.axvline(0, color="0.3", lw=0.8)
    b.set_xscale("symlog", linthresh=1.0)
    b.set_xlim(right=0.5)
    b.set_xlabel("Re (1/s)")
    b.set_ylabel("Im (1/s)")
    b.legend(fontsize=7)
    b.grid(alpha=0.3)
    b.set_title(
        f"b) closed-loop eigenvalues; basin {num.basin_converged}/{num.basin_samples} converged",
        fontsize=10,
    )
    fig.tight_layout()
    _save(fig, out / "stability.png")
    result = {"settings": kw, "report": report.to_dict(), "summary": text}
    _write_json(out / "stability.json", result)
    bar.update("plots")
    return result


# ----------------------------------------------------------------------------------- hil
def part_hil(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
    """The regulator on ``TestbedHardware-v0`` against the in-process emulator (dynamixel-sdk on a
    pty, lock step), beside ``Testbed-v0`` with the same 5 ms step."""
    from softrigid.hardware import Calibration, Emulator

    from ..evaluate import evaluate

    kw = hil_settings(s)
    spec, steps, dt = kw["spec"], kw["steps"], kw["dt"]
    log = out / "hil-trial-log.csv"
    log.unlink(missing_ok=True)
    with Emulator(lockstep_dt=dt) as emu, contextlib.redirect_stdout(io.StringIO()):
        hw_metrics, hw = evaluate(
            HARDWARE,
            [spec],
            seed=kw["seed"],
            env_kwargs={
                "port": emu.port,
                "calibration": Calibration(),
                "control_hz": 0,
                "log": str(log),
                "watchdog_ms": 1000,
                "max_episode_steps": steps,
            },
            progress=False,
        )
    bar.update("hardware env")
    sim_metrics, sim = evaluate(
        TESTBED,
        [spec],
        seed=kw["seed"],
        env_kwargs={"model": {"dt": dt, "substeps": 5}, "max_episode_steps": steps},
        progress=False,
    )
    bar.update("simulation")
    qh, qs = hw[spec][0].q, sim[spec][0].q
    t = dt * np.arange(len(qs))
    diff = qh - qs
    tail = int(0.8 * len(diff))
    tick = 2 * math.pi / 4096

    plt = _pyplot()
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for j, name in enumerate(("$q_1$", "$q_2$")):
        a.plot(t, qs[:, j], color=f"C{j}", lw=1.6, label=f"{name} Testbed-v0")
        a.plot(t, qh[:, j], "--", color=f"C{j + 2}", lw=1.2, label=f"{name} TestbedHardware-v0")
        b.plot(t, diff[:, j], color=f"C{j}", lw=1.2, label=f"{name}: hardware - simulation")
    for sign in (-1, 1):
        b.axhline(sign * tick, color="0.4", lw=0.8, ls=":")
    a.set_ylabel("rad")
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
    a.set_title(f"{spec}, target 0.5 rad: the emulator over dynamixel-sdk against the simulation")
    b.set_xlabel("t (s)")
    b.set_ylabel("difference (rad)")
    b.grid(alpha=0.3)
    b.legend(fontsize=8)
    b.set_title("difference (dotted: one encoder tick, 2 pi / 4096)", fontsize=10)
    fig.tight_layout()
    _save(fig, out / "hil.png")
    result = {
        "spec": spec,
        "steps": steps,
        "dt": dt,
        "quantization_rad": tick,
        "hardware_metrics": hw_metrics[spec],
        "simulation_metrics": sim_metrics[spec],
        "max_abs_diff": np.abs(diff).max(axis=0).tolist(),
        "max_abs_diff_tail": np.abs(diff[tail:]).max(axis=0).tolist(),
    }
    _write_json(out / "hil.json", result)
    bar.update("plots")
    return result


# ----------------------------------------------------------------------------------- rl
def _agent_folders(root: pathlib.Path | None = None) -> list[pathlib.Path]:
    """The run folders under ``root`` (default :data:`AGENTS_DIR`) that hold a trained model."""
    root = AGENTS_DIR if root is None else root
    if not root.is_dir():
        return []
    return sorted(
        p
        for p in root.iterdir()
        if p.is_dir()
        and (p / "config.yml").is_file()
        and ((p / "model.zip").is_file() or (p / "best_model.zip").is_file())
    )


def part_rl(out: pathlib.Path, s: Settings, bar: _Progress) -> dict[str, Any]:
    """The committed agents (``experiments/agents/<name>/``, ``softrigid train`` run folders) on
    the seed's episode beside the controllers; skipped when there is none or no SB3."""
    folders = _agent_folders()
    if not folders:
        reason = "skipped: no committed agent under experiments/agents/<name>/ yet"
    elif importlib.util.find_spec("stable_baselines3") is None:
        reason = "skipped: stable-baselines3 is not installed (pip install -e '.[rl]')"
    else:
        reason = None
    if reason is not None:
        atomic_write_text(out / "rl.txt", reason + "\n")
        bar.update("skipped")
        return {"skipped": reason, "agents": {}}
    agents: dict[str, Any] = {}
    failed: dict[str, str] = {}
    for folder in folders:
        try:
            agents[folder.name] = _agent_beside_controllers(folder, s.seed)
        except Exception as err:  # the others still run; the part fails at the end
            failed[folder.name] = f"{type(err).__name__}: {err}"
        bar.update(folder.name)
    _write_json(out / "rl.json", {"agents": agents, "failed": failed})
    if failed:
        raise RuntimeError(
            "agents that could not be evaluated: "
            + "; ".join(f"{name}: {error}" for name, error in failed.items())
        )
    return {"skipped": None, "agents": agents}


def _agent_beside_controllers(folder: pathlib.Path, seed: int) -> dict[str, Any]:
    """One agent (a ``softrigid train`` run folder, ``evaluate``'s ``sb3:PATH``, its residual base
    restored) on the episode of ``seed`` of its env without the training randomization, beside the
    controllers of that task."""
    import yaml

    from ..checks import is_force_task
    from ..evaluate import evaluate

    config = yaml.safe_load((folder / "config.yml").read_text(encoding="utf-8"))
    env_id = config["env_id"]
    env_kwargs = {
        k: v
        for k, v in ((config.get("resolved") or {}).get("env_kwargs") or {}).items()
        if k not in ("random_start", "random_target")
    }
    agent = f"sb3:{folder}"
    controllers = (
        ["force-pid"] if is_force_task(env_id, env_kwargs) else ["pd:feedforward", "pd:none"]
    )
    metrics, _ = evaluate(
        env_id, [agent, *controllers], seed=seed, env_kwargs=env_kwargs, progress=False
    )
    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "algo": config.get("algo"),
        "metrics": {(f"agent:{folder.name}" if k == agent else k): v for k, v in metrics.items()},
    }


PART_FUNCTIONS: dict[str, Callable[[pathlib.Path, Settings, _Progress], dict[str, Any]]] = {
    "finger": part_finger,
    "flipper": part_flipper,
    "identification": part_identification,
    "force": part_force,
    "disturbance": part_disturbance,
    "stability": part_stability,
    "hil": part_hil,
    "rl": part_rl,
}
#: progress-bar steps of each part
PART_STEPS = {
    "finger": 3,
    "flipper": 4,
    "identification": 4,
    "force": 5,
    "disturbance": 2,
    "stability": 3,
    "hil": 3,
    "rl": 1,  # one per agent, counted when it runs
}
#: the order parts are started in with --jobs > 1: the longest first
_COST_ORDER = (
    "hil",
    "stability",
    "identification",
    "force",
    "finger",
    "flipper",
    "disturbance",
    "rl",
)


# ----------------------------------------------------------------------------------- running
def _run_part(
    name: str, out: str, settings: Settings, position: int | None, progress: bool
) -> dict[str, Any]:
    """Run one part into ``out/name`` and report it: ``{ok, wall_time_s, files, results, error,
    traceback, warnings}``. Never raises for an error of the part (module-level: it runs in the
    worker processes of ``--jobs``)."""
    started = time.perf_counter()
    folder = pathlib.Path(out) / name
    folder.mkdir(parents=True, exist_ok=True)
    steps = max(1, len(_agent_folders())) if name == "rl" else PART_STEPS.get(name, 1)
    bar = _Progress(name, steps, position, progress)
    entry: dict[str, Any] = {"ok": False, "error": None, "traceback": None, "results": {}}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            entry["results"] = json_safe(PART_FUNCTIONS[name](folder, settings, bar))
            entry["ok"] = True
        except Exception as err:
            entry["error"] = f"{type(err).__name__}: {err}"
            entry["traceback"] = traceback.format_exc()
        finally:
            bar.close()
    seen = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    entry["warnings"] = seen[:20]
    entry["wall_time_s"] = round(time.perf_counter() - started, 3)
    root = pathlib.Path(out)
    entry["files"] = sorted(
        p.relative_to(root).as_posix() for p in folder.rglob("*") if p.is_file()
    )
    return entry


def _run_parts(
    names: Sequence[str], out: pathlib.Path, settings: Settings, jobs: int, progress: bool
) -> dict[str, dict[str, Any]]:
    """Every part of ``names``, in this process (``jobs == 1``) or in ``jobs`` spawned ones."""
    position = {name: k for k, name in enumerate(names)}
    if jobs == 1 or len(names) == 1:
        return {n: _run_part(n, str(out), settings, None, progress) for n in names}
    entries: dict[str, dict[str, Any]] = {}
    order = sorted(names, key=_COST_ORDER.index)
    context = multiprocessing.get_context("spawn")  # no fork of a process with threads
    with concurrent.futures.ProcessPoolExecutor(min(jobs, len(names)), mp_context=context) as pool:
        futures = {
            pool.submit(_run_part, n, str(out), settings, position[n], progress): n for n in order
        }
        for future in concurrent.futures.as_completed(futures):
            name = futures[future]
            try:
                entries[name] = future.result()
            except Exception as err:  # the worker itself died (BrokenProcessPool, ...)
                entries[name] = {
                    "ok": False,
                    "error": f"{type(err).__name__}: {err}",
                    "traceback": None,
                    "results": {},
                    "warnings": [],
                    "wall_time_s": None,
                    "files": [],
                }
    return {n: entries[n] for n in names}


def _parse_only(only: str | Sequence[str] | None) -> list[str]:
    if only is None:
        return list(PARTS)
    items = only.split(",") if isinstance(only, str) else list(only)
    names = [n.strip() for n in items if n.strip()]
    unknown = [n for n in names if n not in PARTS]
    if unknown or not names:
        raise UsageError(
            f"--only {','.join(items)}: {', '.join(map(repr, unknown)) or 'no part'} is not a part; "
            f"choose from: {', '.join(PARTS)}"
        )
    return [n for n in PARTS if n in names]


def reproduce(
    out: str | pathlib.Path | None = None,
    *,
    quick: bool = False,
    only: str | Sequence[str] | None = None,
    jobs: int = 1,
    seed: int = 0,
    force: bool = False,
    progress: bool = True,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Run the parts (all, or ``only`` those, a comma-separated string or a list) into ``out`` and
    write ``summary.json``, ``summary.md`` and the run record ``run.yml`` there; returns the summary.
    ``argv`` is the command line the records keep (default ``sys.argv``).

    ``out``: a new or empty folder, or any with ``force`` (default ``runs/reproduce``, numbered
    ``-2``, ``-3``, ... when taken; ``experiments.checks.check_output_dir``). Options are checked
    before any work (a :class:`~.checks.UsageError`). A part that raises is reported in the
    summary (``parts[name]["ok"] = False`` with its ``error``) and the others still run.
    """
    started_at = datetime.now(timezone.utc)
    started = time.perf_counter()
    names = _parse_only(only)
    jobs = check_number("jobs", jobs, low=1, integer=True)
    seed = check_number("seed", seed, low=0, integer=True)
    if out is None:
        folder = check_output_dir(DEFAULT_OUT, force=force, numbered=True)
    else:
        folder = check_output_dir(out, force=force)
    folder.mkdir(parents=True, exist_ok=True)
    argv = list(sys.argv if argv is None else argv)
    settings = Settings(quick=bool(quick), seed=seed, argv=tuple(argv))
    entries = _run_parts(names, folder, settings, jobs, progress)

    from ..claims import differences, judge_claims

    results = {n: e["results"] for n, e in entries.items() if e["ok"]}
    claims = judge_claims(results, entries)
    summary = {
        "out": str(folder),
        "claims": claims,
        "differences": differences(results),
        "versions": package_versions(),
        "seed": seed,
        "quick": bool(quick),
        "jobs": jobs,
        "wall_time_s": round(time.perf_counter() - started, 3),
        "parts": entries,
    }
    summary = json_safe(summary)
    _write_json(folder / "summary.json", summary)
    atomic_write_text(folder / "summary.md", format_summary(summary, argv))
    outputs = [folder / "summary.json", folder / "summary.md"]
    outputs += [folder / f for e in entries.values() for f in e["files"]]
    write_run_record(
        folder,
        "reproduce",
        argv=argv,
        seed=seed,
        seeds=[],
        args={
            "out": str(folder),
            "quick": bool(quick),
            "only": names,
            "jobs": jobs,
            "force": force,
        },
        outputs=outputs,
        started=started_at,
    )
    return summary


# ----------------------------------------------------------------------------------- summary.md
def _cell(value: Any) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def _ours(ours: Any) -> str:
    if ours is None:
        return "-"
    if isinstance(ours, dict):
        return "; ".join(f"{k} = {_num(v)}" for k, v in ours.items())
    return _num(ours)


def _num(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    return f"{v:.4g}"


def format_summary(summary: dict[str, Any], argv: Sequence[str]) -> str:
    """``summary.md``: the claims table, where we differ from the paper, the parts, the versions."""
    claims = summary["claims"]
    agree = sum(c["agrees"] for c in claims)
    failed = [n for n, e in summary["parts"].items() if not e["ok"]]
    lines = [
        "# softrigid reproduce",
        "",
        "Z. J. Patterson, C. Della Santina, D. Rus, *Modeling and Control of Intrinsically "
        "Elasticity Coupled Soft-Rigid Robots*, ICRA 2024, reproduced on the simulated robots.",
        "",
        f"`{' '.join(argv)}`: seed {summary['seed']}, {'quick' if summary['quick'] else 'full'} "
        f"run, {summary['wall_time_s']:.1f} s wall time ({summary['jobs']} job(s)); "
        f"**{agree} of {len(claims)} claims agree**; "
        + (f"parts that failed: {', '.join(failed)}." if failed else "every part ran."),
        "",
        "## Claims",
        "",
        "Each claim's tolerance is written next to it in `softrigid/experiments/claims.py`; a claim "
        "that does not agree is reported as such.",
        "",
        "| id | claim | paper | ours | agrees | tolerance | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        lines.append(
            "| "
            + " | ".join(
                _cell(x)
                for x in (
                    c["id"],
                    c["claim"],
                    c["paper"],
                    _ours(c["ours"]),
                    "yes" if c["agrees"] else "**no**",
                    c.get("tolerance", ""),
                    c["note"],
                )
            )
            + " |"
        )
    lines += ["", "## Where we differ from the paper", ""]
    for d in summary["differences"]:
        lines += [f"### {d['title']}", "", d["text"], ""]
    lines += _beyond(summary)
    lines += [
        "## Parts",
        "",
        "| part | ran | wall time (s) | files | note |",
        "|---|---|---|---|---|",
    ]
    for name, e in summary["parts"].items():
        note = e["error"] or (e["results"].get("skipped") if isinstance(e["results"], dict) else "")
        wall = "-" if e["wall_time_s"] is None else f"{e['wall_time_s']:.1f}"
        lines.append(
            f"| {name} | {'yes' if e['ok'] else '**no**'} | {wall} | "
            f"{_cell(', '.join(e['files']))} | {_cell(note or '')} |"
        )
    lines += ["", "## Versions", ""]
    lines += [f"- {k}: {v}" for k, v in summary["versions"].items()]
    return "\n".join(lines) + "\n"


def _beyond(summary: dict[str, Any]) -> list[str]:
    """The section "beyond the paper": the RL agents beside the controllers (or why skipped)."""
    rl = summary["parts"].get("rl")
    if rl is None:
        return []
    lines = ["## Beyond the paper: RL agents beside the controllers", ""]
    results = rl.get("results") or {}
    if not rl["ok"]:
        return [*lines, f"The rl part failed: {rl['error']}", ""]
    if results.get("skipped"):
        return [*lines, str(results["skipped"]), ""]
    lines += [
        "Each committed agent (`experiments/agents/<name>/`) on the seed's episode of its env "
        "without the training randomization, beside the controllers on the same episode.",
        "",
        "| agent | env | policy | steady-state error (rad) | rms tracking error (rad) | force error |",
        "|---|---|---|---|---|---|",
    ]
    for name, agent in results.get("agents", {}).items():
        for policy, m in agent["metrics"].items():
            cells = [
                _num(m.get(k)) if m.get(k) is not None else "-"
                for k in ("steady_state_error", "rms_tracking_error", "force_error_rel")
            ]
            lines.append(f"| {name} | {agent['env_id']} | {policy} | " + " | ".join(cells) + " |")
    return [*lines, ""]
