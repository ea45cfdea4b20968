"""``softrigid collect``: the command's options and its run."""

from __future__ import annotations

import argparse

from softrigid.envs.episode import ANGLE_LIMIT

from ..checks import COLLECT_MAX_NOISE_Q as MAX_NOISE_Q
from ..checks import COLLECT_MAX_NOISE_TAU as MAX_NOISE_TAU
from ..checks import COLLECT_MAX_TRIALS as MAX_TRIALS
from ..checks import UsageError
from .common import (
    WarningLines,
    add_env_kwargs,
    add_force,
    add_number,
    add_seed,
    argv_of,
    parse_env_kwargs,
)

HELP = "run the paper's model-validation protocol and write a trial log"
DESCRIPTION = (
    "Set points across the angle range with link 2 free or held (clamp in "
    "simulation, a hand on hardware), each held until static; every sample logged. Serves "
    "softrigid/Testbed-v0 and softrigid/TestbedHardware-v0. The log is written to a "
    "temporary file beside --out and renamed when every trial has run."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid collect``."""
    parser.add_argument(
        "env_id", metavar="ENV_ID", help="softrigid/Testbed-v0 or softrigid/TestbedHardware-v0"
    )
    add_number(
        parser,
        "--trials",
        2,
        MAX_TRIALS,
        integer=True,
        default=90,
        help=f"trials, half with link 2 free and half held (2 to {MAX_TRIALS:,})",
    )
    parser.add_argument(
        "--out",
        default="trials.csv",
        help="the trial log, a .csv name; its run record goes beside it (trials.run.yml)",
    )
    add_force(parser, "replace an existing --out and its run record")
    add_env_kwargs(parser)
    add_number(
        parser,
        "--range",
        nargs=2,
        default=(-1.2, 1.2),
        metavar=("LOW", "HIGH"),
        help="set points, rad, LOW < HIGH",
    )
    # simulation only (default 0 there): refused on the hardware env, whose log holds what the
    # sensors measured
    # bounded here, at parse time: the env's own refusal names its kwarg clamp, which the user
    # of the command line never gave
    add_number(
        parser,
        "--held-angle",
        -ANGLE_LIMIT,
        ANGLE_LIMIT,
        default=None,
        help="where link 2 is held, rad, -pi to pi (softrigid/Testbed-v0 only; default 0)",
    )
    add_number(
        parser,
        "--noise-q",
        0,
        MAX_NOISE_Q,
        default=None,
        help="measurement noise on q1, q2, rad (softrigid/Testbed-v0 only; default 0)",
    )
    add_number(
        parser,
        "--noise-tau",
        0,
        MAX_NOISE_TAU,
        default=None,
        help="measurement noise on tau, N m (softrigid/Testbed-v0 only; default 0)",
    )
    add_seed(parser, "trial order and noise; trial i is reset with S + i")


def run(args: argparse.Namespace) -> int:
    from ..collect import collect

    low, high = args.range
    if not low < high:  # collect() would name its own angle_range
        raise UsageError(
            f"argument --range: '{low:g} {high:g}': expected LOW < HIGH (set points, rad)"
        )
    # warnings (an env without calibration, ...) one line each, shown when the trials start
    with WarningLines("collect") as shown:
        report = collect(
            args.env_id,
            trials=args.trials,
            out=args.out,
            force=args.force,
            env_kwargs=parse_env_kwargs(args.env_kwargs),
            angle_range=(low, high),
            held_angle=args.held_angle,
            noise_q=args.noise_q,
            noise_tau=args.noise_tau,
            seed=args.seed,
            argv=argv_of(args),
            on_start=shown.flush,
        )
    print(report.summary())
    return 0
