"""``softrigid calibrate``: the command's options and its run."""

from __future__ import annotations

import argparse

from ..checks import UsageError, check_output_file
from .common import add_force, add_number
from .emulate import add_baudrate

HELP = "walk through the testbed's calibration and write the TOML file"
DESCRIPTION = None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid calibrate``."""
    parser.add_argument("--port", required=True, help="e.g. /dev/ttyUSB0 (required, no default)")
    parser.add_argument(
        "--out", default="calibration.toml", help="the calibration file, a .toml name"
    )
    add_force(parser, "replace an existing --out")
    add_baudrate(parser)
    add_number(parser, "--motor-id", 0, 252, integer=True, default=1, help="the XM430's bus ID")
    add_number(
        parser, "--encoder-id", 0, 252, integer=True, default=2, help="the encoder board's bus ID"
    )


def run(args: argparse.Namespace) -> int:
    from softrigid.hardware.calibration_procedure import calibrate

    if args.motor_id == args.encoder_id:  # the env and emulate refuse this too
        raise UsageError(
            f"--motor-id and --encoder-id are both {args.motor_id}: the servo and the encoder board "
            "each need their own bus id (defaults 1 and 2)"
        )
    out = check_output_file(args.out, force=args.force, suffixes=(".toml",), record=False)
    calibrate(
        args.port,
        out=out,
        baudrate=args.baudrate,
        motor_id=args.motor_id,
        encoder_id=args.encoder_id,
    )
    return 0
