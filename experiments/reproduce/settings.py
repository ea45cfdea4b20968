"""What each part of ``softrigid reproduce`` runs with: the paper's envs, gains and reference, the
:class:`Settings` of a run (quick, seed, command line) and one ``*_settings`` function per part that
returns the arguments it passes to the project's functions, so a test or a reader can call them with
the very same ones. See ``docs/reproduce.md``."""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Any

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
STYLES = {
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
