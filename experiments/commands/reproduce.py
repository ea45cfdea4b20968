"""``softrigid reproduce``: the command's options and its run (the work: :mod:`..reproduce`)."""

from __future__ import annotations

import argparse
import sys

from ..checks import number_type
from ..reproduce import PARTS, reproduce
from ..reproduce.summary import format_ours
from .common import FOLDER_FORCE, add_force, add_out_folder, add_seed, argv_of

HELP = "the paper's results on the simulated robots, and where we differ (summary.md)"
DESCRIPTION = (
    "Run the paper's experiments (Figs. 3-7, the identification table, Theorem 2) "
    "on the simulated robots, a hardware-in-the-loop run on the emulator and the committed RL "
    "agents; write each part's plots and numbers, and summary.md / summary.json: every claim "
    "of the paper against ours with its tolerance, and where we differ. Parts: "
    + ", ".join(PARTS)
    + "."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid reproduce``."""
    add_out_folder(parser, "runs/reproduce")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="fewer samples and shorter runs, the same claims (default: off, the full run)",
    )
    parser.add_argument(
        "--only",
        default=None,
        metavar="NAME[,NAME...]",
        help=f"run only these parts, of {', '.join(PARTS)} (default: all)",
    )
    parser.add_argument(
        "--jobs",
        type=_jobs,
        default=None,
        help="parts run in this many processes, 1 to 4 x the cores this process may use "
        "(default: those cores, at most one per part; the claims do not depend on it)",
    )
    add_seed(parser, "base seed of every episode, trial order, noise and sample (default: 0)")
    add_force(parser, FOLDER_FORCE, note="(default: off; without it such a folder is refused)")


def default_jobs() -> int:
    """The cores this process may use (:func:`~..reproduce.runner.available_cores`): the parts
    are independent and seeded, so running them side by side changes no number, only the wall
    time."""
    from ..reproduce.runner import available_cores

    return available_cores()


def _jobs(text: str) -> int:
    """``--jobs``: an integer from 1 to ``MAX_CPUS_PER_CORE`` x :func:`default_jobs` (sweep's
    bound on ``--num-cpus``): 1e9 used to start one process per part on 2 cores without a word."""
    from ..sweep.engine import MAX_CPUS_PER_CORE  # here, not at import: the CLI starts faster

    cores = default_jobs()
    try:
        return number_type(1, MAX_CPUS_PER_CORE * cores, integer=True)(text)
    except argparse.ArgumentTypeError as err:
        raise argparse.ArgumentTypeError(
            f"{err} ({MAX_CPUS_PER_CORE} x the {cores} cores this process may use; each part "
            "runs in a process of its own)"
        ) from None


def run(args: argparse.Namespace) -> int:
    """The ``reproduce`` command: 0 when every part ran, 1 when one failed (reported in the
    summary); a refusal of the options is a :class:`~.checks.UsageError` (the CLI's status 2)."""
    argv = argv_of(args)
    cores = default_jobs()
    names = PARTS if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
    at_once = min(args.jobs or 1, len(names))
    # only for an --only that reproduce() accepts: a refusal stays the one line it says
    if at_once > cores and set(names) <= set(PARTS):
        print(
            f"softrigid reproduce: --jobs {args.jobs} is more than the {cores} cores this process "
            f"may use: up to {at_once} parts run at once and share them (each runs slower)",
            file=sys.stderr,
            flush=True,
        )
    summary = reproduce(
        args.out,
        quick=args.quick,
        only=args.only,
        jobs=args.jobs if args.jobs is not None else default_jobs(),
        seed=args.seed,
        force=args.force,
        argv=argv,
    )
    claims = summary["claims"]
    width = max((len(c["id"]) for c in claims), default=10)
    for c in claims:
        mark = "agrees  " if c["agrees"] else "DIFFERS "
        print(f"{mark} {c['id']:{width}s}  {format_ours(c['ours'])}")
    failed = {n: e["error"] for n, e in summary["parts"].items() if not e["ok"]}
    for name, error in failed.items():
        print(f"softrigid reproduce: part {name} failed: {error}", file=sys.stderr)
    agree = sum(c["agrees"] for c in claims)
    print(
        f"\n{agree} of {len(claims)} claims agree; {len(summary['parts']) - len(failed)} of "
        f"{len(summary['parts'])} parts ran in {summary['wall_time_s']:.1f} s; wrote "
        f"{summary['out']}/summary.md, summary.json and each part's folder"
    )
    return 0 if not failed else 1
