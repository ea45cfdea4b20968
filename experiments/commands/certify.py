"""``softrigid certify``: the command's options and its run."""

from __future__ import annotations

import argparse
import json
import math
from datetime import datetime, timezone

from softrigid.controllers.stability import MAX_Q_RANGE, MAX_SAMPLES

from ..checks import atomic_write_text, check_env_id, check_output_file
from .common import (
    add_env_kwargs,
    add_force,
    add_number,
    argv_of,
    gain,
    options_of,
    parse_env_kwargs,
)

#: the envs `certify` serves: the PD regulator's conditions on a simulated model
CERTIFY_ENV_IDS = ("softrigid/Finger-v0", "softrigid/Flipper-v0", "softrigid/Testbed-v0")

HELP = "check the paper's sufficient gain conditions for the PD regulator"
DESCRIPTION = (
    "Compute the bounds of the paper's stability proof over the configuration "
    "range, the lower bounds on gamma_1 and lambda_min(K_P + K_aa), and whether the gains meet "
    "them (the paper's sufficient condition; where K_au != 0 its proof does not establish convergence, so a numerical check of the closed loop is reported too); also the elastic-dominance test. Serves "
    + ", ".join(CERTIFY_ENV_IDS)
    + "."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid certify``."""
    parser.add_argument("env_id", metavar="ENV_ID", help=" or ".join(CERTIFY_ENV_IDS))
    parser.add_argument("--kp", type=gain, help="K_P (default: the env's, config/gains.yml)")
    parser.add_argument("--kd", type=gain, help="K_D (default: the env's, config/gains.yml)")
    add_env_kwargs(parser)
    add_number(
        parser,
        "--q-range",
        0,
        MAX_Q_RANGE,
        low_open=True,
        default=math.pi,
        help="half-width of the configuration range around the rest pose, rad, at most 2 pi "
        "(default: pi)",
    )
    add_number(
        parser,
        "--samples",
        1,
        MAX_SAMPLES,
        integer=True,
        default=20000,
        help=f"configurations sampled for the bounds, at most {MAX_SAMPLES:,}",
    )
    parser.add_argument(
        "--out",
        metavar="FILE",
        help="write the report as JSON to this .json file, and its run record beside it "
        "(r.json -> r.run.yml) (default: print only)",
    )
    add_force(parser, "replace an existing --out and its run record")


def run(args: argparse.Namespace) -> int:
    import softrigid.envs  # noqa: F401
    from softrigid.controllers.stability import certify

    from ..evaluate import GAIN_OPTIONS, check_policy_gains, default_gains
    from ..run_record import write_run_record

    started = datetime.now(timezone.utc)
    check_env_id(
        args.env_id,
        serves=CERTIFY_ENV_IDS,
        command="certify",
        why="it checks the PD regulator's conditions on a simulated model; for the real testbed "
        "certify softrigid/Testbed-v0 with --env-kwargs model=<its parameter file>",
    )
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    # the gains of the PD law it certifies, checked as evaluate checks them (named by option)
    check_policy_gains(
        args.env_id, ["pd:feedforward"], {"K_P": args.kp, "K_D": args.kd}, options=GAIN_OPTIONS
    )
    path = None
    if args.out is not None:  # --out '' is refused (it was taken as no --out: nothing written)
        path = check_output_file(args.out, force=args.force, suffixes=(".json",))
    gains = default_gains(args.env_id)
    K_P = gains["K_P"] if args.kp is None else args.kp
    K_D = gains["K_D"] if args.kd is None else args.kd
    seed = 0  # certify's default: the sampled configurations are reproducible
    report = certify(
        args.env_id,
        K_P,
        K_D,
        env_kwargs=env_kwargs,
        q_range=args.q_range,
        samples=args.samples,
        seed=seed,
        progress=True,
    )
    print(f"{args.env_id}: K_P={K_P}, K_D={K_D}, configuration range rest +- {args.q_range} rad")
    print(report.summary(), flush=True)
    if path is not None:
        atomic_write_text(path, json.dumps(report.to_dict(), indent=2) + "\n")
        record = write_run_record(
            path,
            "certify",
            argv=argv_of(args),
            env_id=args.env_id,
            env_kwargs=env_kwargs,
            gains={"K_P": K_P, "K_D": K_D},
            seed=seed,
            seeds=[],
            args=options_of(args),
            outputs=[path],
            started=started,
        )
        print(f"wrote {path} and its run record {record}")
    return 0 if report.satisfied else 1  # a failed check: status 1 (the report is written)
