"""What every ``softrigid`` command shares: the ``--env-kwargs`` and ``--force`` options, gains
from the command line, the output folder rule, and the run record's view of the command line."""

from __future__ import annotations

import argparse
import ast
import math
import pathlib
import sys
from collections.abc import Sequence
from typing import Any

from ..checks import UsageError, check_output_dir

__all__ = [
    "add_env_kwargs",
    "add_force",
    "argv_of",
    "default_out",
    "gain",
    "options_of",
    "out_dir",
    "parse_env_kwargs",
]

_LITERAL_STARTS = ("{", "[", "(", "'", '"')


def parse_env_kwargs(items: Sequence[str] | None) -> dict[str, Any]:
    """``["coupling=neo_hookean", "random_target=True", "model={'link_mass': 0.2}"]`` -> dict;
    each value is a Python literal if it parses as one, else a string.

    A value that starts like a literal (``{``, ``[``, ``(``, a quote) but does not parse is a
    :class:`~.checks.UsageError` (never passed on as a string, where it would become a file
    path); so are an item without ``=`` and a key given twice."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            raise UsageError(
                f"--env-kwargs {item!r}: expected key=value, e.g. coupling=neo_hookean"
            )
        if key in out:
            raise UsageError(f"--env-kwargs {key}= is given twice; give each keyword once")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError) as err:
            if value.lstrip().startswith(_LITERAL_STARTS):
                why = err.msg if isinstance(err, SyntaxError) and err.msg else type(err).__name__
                raise UsageError(
                    f"--env-kwargs {key}={value}: the value is a malformed Python literal "
                    f"({why}); write a dict, list, number, string, True/False or None, e.g. "
                    f"\"{key}={{'link_mass': 0.2}}\""
                ) from None
            out[key] = value
    return out


def gain(text: str) -> Any:
    """A gain from the command line: a number >= 0 or a comma-separated diagonal of them."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected a number >= 0 or numbers separated by commas"
        ) from None
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected finite numbers >= 0 (a gain, or a comma-separated diagonal)"
        )
    return values[0] if len(values) == 1 else values


def argv_of(args: argparse.Namespace) -> list[str]:
    """The command line of this run, as the run record keeps it."""
    return ["softrigid", *getattr(args, "_argv", sys.argv[1:])]


def options_of(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed options (the run record's ``args`` where a command has no function of its own)."""
    return {k: v for k, v in vars(args).items() if k != "func" and not k.startswith("_")}


def default_out(command: str, name: str) -> pathlib.Path:
    return pathlib.Path("runs") / f"{command}-{name}"


def out_dir(args: argparse.Namespace, default: pathlib.Path) -> pathlib.Path:
    """The output folder: ``--out`` (new, empty, or any with ``--force``), or the default, numbered
    when it is taken (``experiments.checks.check_output_dir``)."""
    if args.out:
        return check_output_dir(args.out, force=args.force)
    return check_output_dir(default, force=args.force, numbered=True)


def add_env_kwargs(parser: argparse.ArgumentParser) -> None:
    """``--env-kwargs K=V ...``: ``gymnasium.make`` keyword arguments (:func:`parse_env_kwargs`)."""
    parser.add_argument(
        "--env-kwargs",
        nargs="*",
        metavar="K=V",
        help="gymnasium.make keyword arguments, values Python literals, e.g. "
        "coupling=neo_hookean \"model={'link_mass': 0.2}\" (default: none)",
    )


def add_force(parser: argparse.ArgumentParser, what: str) -> None:
    """``--force``: ``what`` it allows (without it an existing output is refused)."""
    parser.add_argument(
        "--force",
        action="store_true",
        help=f"{what} (without it an existing output is refused)",
    )
