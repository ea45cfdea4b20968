"""The ``softrigid`` command line: one subcommand per job.

softrigid reproduce [--out DIR] [--quick] [--only NAME[,NAME...]] [--jobs N]
softrigid sweep SWEEP.yml [--address auto|HOST:PORT] [--out DIR] [--resume DIR]
softrigid list
softrigid train ENV_ID [--algo ALGO] [--timesteps N] [--seed S] [--out DIR] [--resume DIR] ...
softrigid evaluate ENV_ID --policy SPEC [--policy SPEC ...] [--episodes N] [--seed S]
                   [--env-kwargs k=v ...] [--kp ...] [--kd ...] [--ki ...] [--out DIR] [--force]
softrigid certify ENV_ID [--kp ...] [--kd ...] [--env-kwargs k=v ...] [--q-range RAD] [--out FILE]
softrigid collect ENV_ID [--trials N] [--out trials.csv] [--force] [--env-kwargs k=v ...] ...
softrigid identify TRIALS_CSV [--models ...] [--out DIR] [--force] ...
softrigid emulate [--motor-ids 1,3] [--encoder-id 2|none] [--calibration FILE] | calibrate ...
softrigid --version

Also ``python -m softrigid.experiments``. Every run that writes results also writes its run record
(``experiments.run_record``): ``DIR/run.yml`` in the output folder (evaluate, identify),
``NAME.run.yml`` beside a single output file ``NAME.ext`` (collect, certify).

Each command is one module of :mod:`softrigid.experiments.commands`, which declares its options
(``add_arguments``) and does its work (``run``); this module assembles them and alone turns an
error into an exit status and a message. Every option is checked before any work (``experiments.checks``), and so is every output: nothing
is overwritten without ``--force``, and a default output folder that is taken is numbered
(``runs/evaluate-Finger-v0-2``). A refusal, or an error of the run, is one line on stderr,
``softrigid COMMAND: error: ...``, and exit status 2 (130 after Ctrl-C); no traceback."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

__all__ = ["COMMANDS", "build_parser", "main"]

#: ``softrigid COMMAND``: the module of :mod:`softrigid.experiments.commands` that serves it.
COMMANDS = {
    "list": "list_envs",
    "evaluate": "evaluate",
    "train": "train",
    "certify": "certify",
    "emulate": "emulate",
    "collect": "collect",
    "identify": "identify",
    "calibrate": "calibrate",
    "reproduce": "reproduce",
    "sweep": "sweep",
}

#: Exit statuses: a usage error (a refused option or input), a check that ran and failed, Ctrl-C.
EXIT_USAGE, EXIT_FAILED, EXIT_INTERRUPTED = 2, 1, 130


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("softrigid")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, unless the help already says it (a default
    of None is explained in words, never printed as "None")."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """argparse, with its refusals on one line: ``softrigid evaluate: error: ... (see ...)``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``softrigid`` parser, one subparser per entry of :data:`COMMANDS`."""
    parser = _Parser(
        prog="softrigid",
        description="Soft-rigid robots with intrinsic elastic coupling (Patterson, Della Santina, "
        "Rus, ICRA 2024): simulation, control, identification and hardware.",
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"softrigid {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f".commands.{module_name}", __package__)
        kwargs = {"help": module.HELP}
        if module.DESCRIPTION:
            kwargs["description"] = module.DESCRIPTION
        p = sub.add_parser(name, formatter_class=_Formatter, **kwargs)
        module.add_arguments(p)
        p.set_defaults(func=module.run, _parser=p)
    return parser


def _one_line(err: BaseException) -> str:
    if isinstance(err, OSError) and err.strerror:
        where = err.filename if err.filename is not None else ""
        text = f"{where}: {err.strerror}" if where else err.strerror
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split("\n"))


def _reported(err: BaseException) -> bool:
    """Errors that are the input's or the world's (shown in one line), not a bug (a traceback)."""
    return isinstance(
        err, (ValueError, TypeError, RuntimeError, OSError, EOFError, argparse.ArgumentTypeError)
    ) or type(err).__module__.startswith("gymnasium")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # refused by the command's own parser, so the message names the command
        getattr(args, "_parser", parser).error(f"unrecognized arguments: {' '.join(unknown)}")
    args._argv = argv  # the run records keep the command line as given
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as err:
        detail = f": {_one_line(err)}" if str(err) else ""
        print(f"softrigid {args.command}: interrupted{detail}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:
        if not _reported(err):
            raise
        print(f"softrigid {args.command}: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_USAGE


def run_module(command: str) -> NoReturn:
    """``python -m softrigid.experiments.<command>`` (and the emulator's): the same command line,
    the same error policy, as ``softrigid <command>``."""
    sys.exit(main([command, *sys.argv[1:]]))


if __name__ == "__main__":
    sys.exit(main())
