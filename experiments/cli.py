"""The ``softrigid`` command line: one subcommand per job, assembled from
:mod:`softrigid.experiments.commands` (each declares its options and does its work), with one error
policy: a refusal or an error of the run is one line ``softrigid COMMAND: error: ...`` on stderr and
status 2, a check that ran and failed status 1, Ctrl-C 130; never a traceback for the input's or the
world's errors. ``softrigid --help`` lists the commands, ``softrigid COMMAND --help`` their options;
the conventions (checks before work, run records, no silent overwrite) are in docs/design.md and
docs/evaluation.md.
"""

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

#: Commands that step envs and say a kernel compile themselves (``commands.common.WarningLines``).
#: ``main`` says it for these others: seconds to minutes of silence on a fresh install.
NOTE_COMPILES = ("train", "certify", "sweep", "reproduce")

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
    stop_note = None
    if args.command in NOTE_COMPILES:  # once, on stderr; the library import stays quiet
        from softrigid.envs.dispatch import announce_compiles

        command = args.command

        def note(text: str) -> None:
            print(f"softrigid {command}: note: {text}", file=sys.stderr, flush=True)

        stop_note = announce_compiles(note)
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
    finally:
        if stop_note is not None:
            stop_note()


def run_module(command: str) -> NoReturn:
    """``python -m softrigid.experiments.<command>`` (and the emulator's): the same command line,
    the same error policy, as ``softrigid <command>``."""
    sys.exit(main([command, *sys.argv[1:]]))


if __name__ == "__main__":
    sys.exit(main())
