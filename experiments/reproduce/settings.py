"""What each part of ``softrigid reproduce`` runs with: the paper's envs, gains and reference, the
:class:`Settings` of a run (quick, seed, command line) and one ``*_settings`` function per part that
returns the arguments it passes to the project's functions (an ``EvaluationJob`` where it evaluates),
so a test or a reader can call them with the very same ones. See ``docs/reproduce.md``."""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..evaluate import EvaluationJob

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
# One function per part returns the arguments it passes to the project's functions (an
# EvaluationJob where the part evaluates), so that a test (or a reader) can call those functions
# with the very same settings.
def _pd_episode(
    env_id: str, s: Settings, env_kwargs: dict[str, Any], gains: dict[str, Any] | None = None
) -> EvaluationJob:
    """The ``EvaluationJob`` of one episode of every PD variant on ``env_id`` (``gains`` None:
    the env's defaults, ``config/gains.yml``)."""
    from ..evaluate import EvaluationJob

    return EvaluationJob(
        env_id, PD_SPECS, episodes=1, seed=s.seed, env_kwargs=env_kwargs, gains=gains
    )


def finger_settings(s: Settings) -> EvaluationJob:
    """The ``EvaluationJob`` of the finger part: paper parameters, gains and reference, 20 s."""
    return _pd_episode(FINGER, s, {"target": list(PAPER_REFERENCE)}, dict(PAPER_FINGER_GAINS))


def flipper_settings(s: Settings, task: str) -> EvaluationJob:
    """The ``EvaluationJob`` of the flipper's ``task`` (``"regulate"`` or ``"track"``); the gains
    are the env's defaults (``config/gains.yml``)."""
    return _pd_episode(FLIPPER, s, {"task": task})


def flipper_grid_settings(s: Settings) -> dict[str, Any]:
    """The flipper's tracking over a grid (the paper gives no frequency or gains for it):
    frequencies (Hz) of ``0.5 sin(2 pi f t)`` and ``K_P`` (N m/rad), ``K_D`` the env's default; both
    grids hold the paper's 0.5 Hz and the default ``K_P = 2``. ``evaluate(vectorized=True)`` of
    one ``EvaluationJob`` per point (``flipper.tracking_grid``)."""
    return {
        "env_id": FLIPPER,
        "specs": list(PD_SPECS),
        "frequencies_hz": [0.5, 1.0] if s.quick else [0.25, 0.5, 1.0],
        "K_P": [2.0, 4.0] if s.quick else [1.0, 2.0, 4.0],
        "K_D": 0.3,
        "seed": s.seed,
    }


def identification_range(torque_limit: float | None = None) -> dict[str, float]:
    """The set-point range of the identification on the twin: as far as the paper's hardware could
    go without saturating the motor. A held trial (link 2 at 0) at set point ``q`` needs the static
    torque ``k_d1 q + k phi'(q)`` of the neo-Hookean twin; the range ends where that reaches the
    torque at the end of the XM430's e-Manual torque-current graph (``curve_end_current``, 1.8 A:
    beyond it the curve bends towards stall), and the env's torque limit is raised to that torque
    (the servo's own Current Limit, ~3.2 A, is above it). Returns ``{"angle_max" (rad),
    "torque_limit" (N m)}``."""
    from scipy.optimize import brentq
    from softrigid.envs.coupling import NeoHookean
    from softrigid.envs.effects import load_effects, motor_torque
    from softrigid.envs.robot_params import TestbedParams

    motor = load_effects("testbed").motor
    tau = (
        float(motor_torque(motor.curve_end_current, motor))
        if torque_limit is None
        else torque_limit
    )
    p = TestbedParams()
    k_d1 = float(np.ravel(p.joint_stiffness)[0])
    k = float(np.ravel(p.coupling_stiffness)[0])
    law = NeoHookean()
    q_max = brentq(lambda q: k_d1 * q + k * float(law.dphi(q)) - tau, 1e-3, 1.5)
    return {"angle_max": float(q_max), "torque_limit": tau}


def identification_settings(s: Settings) -> dict[str, Any]:
    """``collect`` and ``identify`` arguments: 90 trials (the paper's N) on the twin (neo-Hookean
    silicone with the testbed's effects; its sensing is the twin's, no added noise) over
    :func:`identification_range`; ``ideal``: the same protocol on the ideal neo-Hookean plant with
    noise 2 mrad on the angles and 5 mN m on the torque (identify must recover its law);
    the small-angle fit at ``|delta| <= 0.3`` rad. One data set, quick or full: the twin's
    preset has no random noise (its encoder quantizes), so another seed gives the same data."""
    reach = identification_range()
    angle_range = (-round(reach["angle_max"], 3), round(reach["angle_max"], 3))
    return {
        "collect": {
            "env_id": TESTBED,
            "trials": 90,
            "env_kwargs": {
                "coupling": "neo_hookean",
                "effects": "testbed",
                "model": {"torque_limit": round(reach["torque_limit"], 3)},
            },
            "angle_range": angle_range,
            "noise_q": 0.0,
            "noise_tau": 0.0,
            "seed": s.seed,
        },
        "ideal": {
            "env_id": TESTBED,
            "trials": 90,
            "env_kwargs": {"coupling": "neo_hookean"},
            "noise_q": 0.002,
            "noise_tau": 0.005,
            "seed": s.seed,
        },
        "reach": reach,
        "identify": {"static_velocity": 0.01, "link_lengths": (0.08, 0.08)},
        "delta_max": 0.3,
    }


def force_settings(s: Settings) -> dict[str, Any]:
    """The force part: four ``F_d`` (N) and the demonstration's 2.7 N (Fig. 8) on
    ``TestbedForce-v0``; the twin (neo-Hookean silicone with the testbed's effects) where the linear
    model is calibrated from trials pressing with ``calibration_forces`` (N, as the uncalibrated
    controller estimates them) whose sensor reading falls in ``operating_range`` (N: 0.5-2.7 N and a
    margin) and run; the ideal neo-Hookean plant for the controller on its own model."""
    from softrigid.envs.robot_params import TestbedParams

    return {
        "env_id": FORCE,
        "forces": [0.5, 1.0, 1.5, 2.0],
        "demo_force": 2.7,
        # the same nine with quick: five (0.3, 0.6, ..., 1.8) put 0.5 N at 27% instead of 12%
        "calibration_forces": [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8],
        "operating_range": (0.4, 3.0),
        "plant": "neo_hookean",
        "twin": {"coupling": "neo_hookean", "effects": "testbed"},
        "ideal": {"coupling": "neo_hookean"},
        "stiffness": TestbedParams().coupling_stiffness,
        "seed": s.seed,
    }


def disturbance_settings(s: Settings) -> EvaluationJob:
    """The ``EvaluationJob`` of the disturbance part: ``Testbed-v0`` regulating to 0.5 rad, pulses
    of +-0.05 N m on link 2 at 3-4 s and 6-7 s."""
    pulses = [
        {"joint": 1, "start": 3.0, "duration": 1.0, "torque": 0.05},
        {"joint": 1, "start": 6.0, "duration": 1.0, "torque": -0.05},
    ]
    return _pd_episode(TESTBED, s, {"disturbance": pulses})


def stability_settings(s: Settings) -> dict[str, Any]:
    """``check_stability`` arguments (besides the model and targets) for the paper's finger gains:
    the configuration range rest +- pi (as ``softrigid certify``), fewer samples with quick; the
    starts of Theorem 1's zero-dynamics check per robot."""
    return {
        "K_P": PAPER_FINGER_GAINS["K_P"],
        "K_D": PAPER_FINGER_GAINS["K_D"],
        "q_range": math.pi,
        "samples": 4000 if s.quick else 20000,
        "basin_samples": 32 if s.quick else 256,
        "zero_dynamics_samples": 32 if s.quick else 256,
        "seed": s.seed,
    }


def hil_settings(s: Settings) -> dict[str, Any]:
    """The hardware-in-the-loop part: ``pd:feedback`` for ``steps`` control steps of 5 ms (the
    emulator's lock step) on both envs. ``retries``: reads the bus tries again (the env's default
    is 3): the emulator is a thread of this process, and on a loaded machine its reply can miss
    dynamixel-sdk's deadline (about 34 ms) several times in a row; in lock step only a goal write
    advances the physics of a servo under current control, so a retried read changes no number. The
    bus watchdog is the servo's longest (2.54 s): at a load of 20 on two cores this process
    stalled for over a second between packets and the 1 s watchdog tripped."""
    return {
        "spec": "pd:feedback",
        "steps": 400 if s.quick else 2000,
        "dt": 0.005,
        "retries": 10,
        "effects": "testbed",  # the twin, in the emulator and in Testbed-v0 alike
        "seed": s.seed,
    }
