"""What every ``softrigid`` command shares: the ``--env-kwargs`` and ``--force`` options, gains
from the command line, the output folder rule, and the run record's view of the command line."""

from __future__ import annotations

import argparse
import ast
import math
import pathlib
import sys
import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from softrigid.controllers.gains import MAX_GAIN  # one bound for the API and the command line

from ..checks import UsageError, check_output_dir, number_type

__all__ = [
    "FOLDER_FORCE",
    "WarningLines",
    "add_env_kwargs",
    "add_force",
    "add_number",
    "add_out_folder",
    "add_seed",
    "any_gain",
    "argv_of",
    "default_out",
    "gain",
    "gain_type",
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


def gain_type(*, positive: bool) -> Callable[[str], Any]:
    """An argparse ``type`` for a gain: a number or a comma-separated diagonal of them, finite,
    ``<= MAX_GAIN`` and ``> 0`` (``positive``: the PD law needs positive definite gains) or
    ``>= 0``."""
    bound = ("> 0" if positive else ">= 0") + f" and <= {MAX_GAIN:g}"

    def parse(text: str) -> Any:
        try:
            if "_" in text:  # float() reads 1_000; a command line means a typo
                raise ValueError(text)
            values = [float(v) for v in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r}: expected a number {bound} or numbers separated by commas"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(
                f"{text!r}: expected finite numbers {bound} (a gain, or a comma-separated diagonal)"
            )
        if not all((v > 0 if positive else v >= 0) and v <= MAX_GAIN for v in values):
            raise argparse.ArgumentTypeError(
                f"{text!r} is out of range; expected a number {bound} (or a comma-separated "
                "diagonal of them)"
                + (": the PD law needs positive definite gains" if positive else "")
            )
        return values[0] if len(values) == 1 else values

    parse.__name__ = "gain"
    return parse


#: a PD gain (``certify``'s ``--kp``, ``--kd``): finite and > 0, a number or a diagonal
gain = gain_type(positive=True)
#: a gain of any policy (``evaluate``: ``force-pid`` may take 0); the PD's > 0 is checked
#: before work, against the policies chosen (``experiments.evaluate.check_policy_gains``)
any_gain = gain_type(positive=False)


class WarningLines:
    """Python warnings as the command's one-line ``softrigid COMMAND: warning: ...`` on stderr
    (no source line), held back until :meth:`flush` (the work starts) and then shown as they
    come; those of a setup that fails are dropped, its one-line error says what went wrong.
    Inside it, a kernel numba must compile (not in its cache: seconds of silence) is said once,
    at once, as ``softrigid COMMAND: note: compiling the kernels for a 3-link tree (...)``
    (``softrigid.envs.dispatch.announce_compiles``).

    Use as a context manager around the command's work."""

    def __init__(self, command: str) -> None:
        self.command = command
        self.held: list[str] = []
        self.live = False
        self._seen: set[str] = set()
        self._catch = warnings.catch_warnings()
        self._stop_note: Callable[[], None] | None = None

    def _show(self, message: Any, category: Any, *args: Any, **kwargs: Any) -> None:
        text = " ".join(str(message).split())
        if text in self._seen:
            return
        self._seen.add(text)
        if self.live:
            self._print(text)
        else:
            self.held.append(text)

    def _print(self, text: str) -> None:
        from tqdm import tqdm

        tqdm.write(f"softrigid {self.command}: warning: {text}", file=sys.stderr)

    def flush(self) -> None:
        """Show the warnings held back, and the next ones as they come."""
        self.live = True
        for text in self.held:
            self._print(text)
        self.held = []

    def _note(self, text: str) -> None:
        from tqdm import tqdm

        tqdm.write(f"softrigid {self.command}: note: {text}", file=sys.stderr)

    def __enter__(self) -> WarningLines:
        self._catch.__enter__()
        warnings.showwarning = self._show
        from softrigid.envs.dispatch import announce_compiles

        self._stop_note = announce_compiles(self._note)
        return self

    def __exit__(self, kind: Any, err: Any, tb: Any) -> None:
        if self._stop_note is not None:
            self._stop_note()
            self._stop_note = None
        self._catch.__exit__(kind, err, tb)
        if err is None:
            self.flush()


def argv_of(args: argparse.Namespace) -> list[str]:
    """The command line of this run, as the run record keeps it."""
    return ["softrigid", *getattr(args, "_argv", sys.argv[1:])]


def options_of(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed options (the run record's ``args`` where a command has no function of its own)."""
    return {k: v for k, v in vars(args).items() if k != "func" and not k.startswith("_")}


def default_out(command: str, name: str) -> pathlib.Path:
    return pathlib.Path("runs") / f"{command}-{name}"


def out_dir(
    args: argparse.Namespace, default: pathlib.Path, names: Iterable[str] = ()
) -> pathlib.Path:
    """The output folder: ``--out`` (new, empty, or any with ``--force``), or the default, numbered
    when it is taken (``experiments.checks.check_output_dir``; ``names``: the files the command
    writes there)."""
    if args.out is not None:  # --out '' is refused, not the default
        return check_output_dir(args.out, force=args.force, names=names)
    return check_output_dir(default, force=args.force, numbered=True, names=names)


def add_env_kwargs(parser: argparse.ArgumentParser) -> None:
    """``--env-kwargs K=V ...``: ``gymnasium.make`` keyword arguments (:func:`parse_env_kwargs`)."""
    parser.add_argument(
        "--env-kwargs",
        nargs="*",
        metavar="K=V",
        help="gymnasium.make keyword arguments, values Python literals, e.g. "
        "coupling=neo_hookean \"model={'link_mass': 0.2}\" (default: none)",
    )


#: what ``--force`` allows for a command that writes into an output folder
FOLDER_FORCE = "write into an --out folder that holds files, replacing those of the same names"


def add_force(
    parser: argparse.ArgumentParser,
    what: str,
    note: str = "(without it an existing output is refused)",
) -> None:
    """``--force``: ``what`` it allows, then ``note`` (by default: without it an existing output
    is refused)."""
    parser.add_argument("--force", action="store_true", help=f"{what} {note}".rstrip())


def add_out_folder(
    parser: argparse.ArgumentParser, default: str, numbered: str = "numbered -2, -3, ... when taken"
) -> None:
    """``--out DIR``: the output folder (:func:`out_dir`); ``default`` names the folder used
    without it, ``numbered`` how a taken one is numbered (the help)."""
    parser.add_argument(
        "--out", default=None, help=f"output folder, new or empty (default: {default}, {numbered})"
    )


def add_number(
    parser: argparse.ArgumentParser,
    flag: str,
    low: float | None = None,
    high: float | None = None,
    *,
    integer: bool = False,
    low_open: bool = False,
    **options: Any,
) -> None:
    """A number option: ``flag`` takes a finite number (``integer``: a whole one) from ``low`` to
    ``high`` (``low_open``: above ``low``), refused in one line otherwise
    (:func:`~..checks.number_type`); ``options``: the rest of ``add_argument``'s (``default``,
    ``help``, ``nargs``, ...)."""
    kind = number_type(low, high, integer=integer, low_open=low_open)
    parser.add_argument(flag, type=kind, **options)


def add_seed(parser: argparse.ArgumentParser, what: str) -> None:
    """``--seed S``: a whole number >= 0, default 0; ``what`` it seeds (the help)."""
    parser.add_argument("--seed", type=number_type(0, integer=True), default=0, help=what)
