"""``softrigid identify``: the command's options and its run."""

from __future__ import annotations

import argparse
import pathlib
import sys
import warnings

from softrigid.envs.robot_params import BOUNDS

from ..checks import UsageError
from ..identify import MAX_STATIC_VELOCITY
from .common import (
    FOLDER_FORCE,
    WarningLines,
    add_force,
    add_number,
    add_out_folder,
    argv_of,
    default_out,
    out_dir,
)

HELP = "fit the coupling models to a trial log by least squares (table, JSON, plot)"
DESCRIPTION = (
    "OLS of the static torque balance of link 1, tau = k_d1 q1 + k phi'(q1 - q2), for "
    "every coupling model; k, its standard error, coupling_stiffness, R^2, cross-validated R^2. "
    "Data that cannot determine a fit (one trial, link 2 never held, or held at one angle in "
    "every trial) is refused, and nothing is written. Every model is a row; one that is not "
    "physical (k <= 0, a negative joint spring) is marked and gets no parameter file. Exit "
    "status 1 when no model is physical."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid identify``."""
    parser.add_argument("trials", metavar="TRIALS_CSV", help="a trial log (softrigid collect)")
    parser.add_argument(
        "--models",
        nargs="+",
        default=None,
        help="coupling models to fit (default: linear distance rejection neo_hookean)",
    )
    add_number(
        parser,
        "--joint-stiffness",
        0,
        BOUNDS["joint_stiffness"][1],
        default=None,
        help="fix k_d1 (N m/rad, 0 to 1e9) instead of fitting it (default: fitted)",
    )
    add_number(
        parser,
        "--static-velocity",
        0,
        MAX_STATIC_VELOCITY,
        low_open=True,
        default=0.01,
        help=f"rad/s below which a sample is static (at most {MAX_STATIC_VELOCITY:g})",
    )
    add_number(
        parser,
        "--link-lengths",
        *BOUNDS["link_length"],
        nargs=2,
        default=(0.08, 0.08),
        metavar=("L1", "L2"),
        help="m (1 mm to 10 m), for the geometric models",
    )
    add_number(
        parser,
        "--folds",
        2,
        integer=True,
        default=5,
        help="cross-validation folds (by trial), >= 2",
    )
    add_number(
        parser,
        "--delta-max",
        0,
        low_open=True,
        default=None,
        help="fit only |q1 - q2| <= this, rad (default: every static sample)",
    )
    add_out_folder(parser, "runs/identify-<name>")
    add_force(parser, FOLDER_FORCE)


def run(args: argparse.Namespace) -> int:
    from softrigid.envs.coupling import coupling_names

    from ..identify import IdentificationWarning, format_fits, identify

    models = args.models or coupling_names()[:4]
    twice = sorted({m for m in models if models.count(m) > 1})
    if twice:  # one row per model: named twice is a typo for another one, not a second fit
        raise UsageError(f"--models {' '.join(twice)} given twice; give each model once")
    names = ["identify.json", "identify-summary.json", "identify.png", "run.yml"]
    names += [f"fitted-{m}.toml" for m in models]
    out = out_dir(args, default_out("identify", pathlib.Path(args.trials).stem), names)
    # other warnings (numpy's) one line each, never with a source line
    with WarningLines("identify"), warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentificationWarning)  # printed below, one line each
        fits, summary = identify(
            args.trials,
            args.models,
            joint_stiffness=args.joint_stiffness,
            static_velocity=args.static_velocity,
            link_lengths=tuple(args.link_lengths),
            folds=args.folds,
            delta_max=args.delta_max,
            out=out,
            force=args.force,
            argv=argv_of(args),
        )
    print(format_fits(fits, summary))
    for text in [*summary["warnings"], *(w for f in fits.values() for w in f.warnings)]:
        print(f"softrigid identify: warning: {text}", file=sys.stderr)
    if not summary["ranking"]:
        print(
            f"\nwrote {out / 'identify.json'}, {out / 'identify.png'} and the run record run.yml; "
            "no parameter file: no model gives physical parameters",
        )
        return 1  # a failed check: the comparison ran, and no model describes the robot
    best = summary["ranking"][0]
    print(
        f"\nwrote {out / 'identify.json'}, {out / 'identify.png'}, fitted-<model>.toml parameter "
        f"files ({', '.join(summary['ranking'])}) and the run record run.yml;"
    )
    print(
        f'use one with gym.make("softrigid/Testbed-v0", coupling="{best}", model="{out / f"fitted-{best}.toml"}")'
    )
    return 0
