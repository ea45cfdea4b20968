"""The ``hil`` part of ``softrigid reproduce``: the regulator on ``TestbedHardware-v0`` over
dynamixel-sdk to the in-process emulator (lock step), beside ``Testbed-v0`` at the same step. See
``docs/reproduce.md``."""

from __future__ import annotations

import contextlib
import io
import math
import pathlib
from typing import Any

import numpy as np

from .common import Progress, pyplot, save_figure, write_json
from .settings import (
    HARDWARE,
    TESTBED,
    Settings,
    hil_settings,
)


def part_hil(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """The regulator on ``TestbedHardware-v0`` against the in-process emulator (dynamixel-sdk on a
    pty, lock step), beside ``Testbed-v0`` with the same 5 ms step, both on the twin with its
    effects (``hil_settings``: the emulator and the simulation run the same twin)."""
    from softrigid.hardware import Calibration, Emulator
    from softrigid.hardware.config import LONGEST_WATCHDOG_MS

    from ..evaluate import EvaluationJob, evaluate

    kw = hil_settings(s)
    spec, steps, dt = kw["spec"], kw["steps"], kw["dt"]
    log = out / "hil-trial-log.csv"
    log.unlink(missing_ok=True)
    effects = kw["effects"]
    with (
        Emulator(lockstep_dt=dt, effects=effects) as emu,
        contextlib.redirect_stdout(io.StringIO()),
    ):
        hardware = EvaluationJob(
            HARDWARE,
            [spec],
            seed=kw["seed"],
            env_kwargs={
                "port": emu.port,
                "calibration": Calibration(),
                "control_hz": 0,
                "log": str(log),
                "watchdog_ms": LONGEST_WATCHDOG_MS,  # hil_settings: why the longest
                "retries": kw["retries"],
                "max_episode_steps": steps,
            },
        )
        hw_metrics, hw = evaluate(hardware, progress=False)
    bar.update("hardware env")
    simulation = EvaluationJob(
        TESTBED,
        [spec],
        seed=kw["seed"],
        env_kwargs={
            "model": {"dt": dt, "substeps": 5},
            "max_episode_steps": steps,
            "effects": effects,
        },
    )
    sim_metrics, sim = evaluate(simulation, progress=False)
    bar.update("simulation")
    qh, qs = hw[spec][0].q, sim[spec][0].q
    t = dt * np.arange(len(qs))
    diff = qh - qs
    tail = int(0.8 * len(diff))
    tick = 2 * math.pi / 4096

    plt = pyplot()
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
    save_figure(fig, out / "hil.png")
    result = {
        "spec": spec,
        "steps": steps,
        "dt": dt,
        "effects": effects,
        "quantization_rad": tick,
        "hardware_metrics": hw_metrics[spec],
        "simulation_metrics": sim_metrics[spec],
        "max_abs_diff": np.abs(diff).max(axis=0).tolist(),
        "max_abs_diff_tail": np.abs(diff[tail:]).max(axis=0).tolist(),
    }
    write_json(out / "hil.json", result)
    bar.update("plots")
    return result
