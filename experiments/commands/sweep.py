"""``softrigid sweep``: the command's options and its run (the work: :mod:`..sweep`)."""

from __future__ import annotations

import argparse

from ..checks import UsageError
from ..sweep import read_results, run_sweep, shipped_sweeps
from .common import add_force, add_number, add_out_folder, argv_of

HELP = "a grid of evaluation or training trials on Ray (results.csv, plots)"
DESCRIPTION = (
    "Run every point of a sweep file's axes as one trial (an evaluate or train "
    "job) on Ray: a local instance on this machine's cores, or a cluster with --address. "
    "SWEEP is a file or a shipped sweep's name (--list). "
    "Writes results.csv, sweep.yml, plots and one run folder a trial; see docs/sweeps.md."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid sweep``."""
    parser.add_argument(
        "sweep_file",
        nargs="?",
        default=None,
        metavar="SWEEP",
        help="a sweep file (YAML), or the name of a shipped sweep (--list)",
    )
    parser.add_argument(
        "--list", action="store_true", help="list the shipped sweeps (names and what they answer)"
    )
    parser.add_argument(
        "--address",
        default=None,
        help="a Ray cluster to run on: auto, or HOST:PORT of its head (default: a local Ray "
        "instance started here)",
    )
    add_out_folder(parser, "runs/sweep-<name>", numbered="numbered when taken")
    parser.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the sweep in DIR: run only the trials not finished there (default: off)",
    )
    add_number(
        parser,
        "--num-cpus",
        1,
        integer=True,
        default=None,
        help="CPUs of the local Ray instance (default: all of this machine's)",
    )
    add_force(parser, "write into a folder that holds files", note="")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")


def run(args: argparse.Namespace) -> int:
    """The ``sweep`` command (:func:`add_parser`)."""
    argv = argv_of(args)
    if args.list:
        if args.sweep_file is not None or args.resume is not None:
            raise UsageError("--list takes no sweep file and no --resume")
        _list_shipped()
        return 0
    if args.resume is not None and args.out is not None:  # --resume writes into its own folder
        raise UsageError("--resume DIR continues in DIR: --out and --resume exclude each other")
    if args.sweep_file is None and args.resume is None:
        raise UsageError("give a sweep file or a shipped sweep's name (--list), or --resume DIR")
    folder = run_sweep(
        args.sweep_file,
        out=args.out,
        resume=args.resume,
        address=args.address,
        num_cpus=args.num_cpus,
        force=args.force,
        argv=argv,
        quiet=args.quiet,
    )
    done = read_results(folder)
    failed = sum(1 for r in done.values() if r["status"] == "failed")
    if not args.quiet:
        print(f"sweep: {len(done)} trials, {failed} failed: {folder / 'results.csv'}")
    return 1 if failed else 0


def _list_shipped() -> None:
    """Print each shipped sweep: its name, its description and its file."""
    import yaml

    shipped = shipped_sweeps()
    if not shipped:
        print("no shipped sweeps installed")
        return
    width = max(len(name) for name in shipped)
    for name, file in shipped.items():
        raw = yaml.safe_load(file.read_text(encoding="utf-8")) or {}
        about = raw.get("description", "") if isinstance(raw, dict) else ""
        print(f"{name:<{width}}  {about}")
    print(f"run one with: softrigid sweep NAME (files: {next(iter(shipped.values())).parent})")
