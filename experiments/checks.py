"""What every ``softrigid`` command checks before it starts work, in one place.

A command refuses bad input before it runs an episode, opens a port or writes a byte: every refusal
is a :class:`UsageError` (a ``ValueError``) whose one-line message names what was wrong and what is
accepted. Here: env ids and the policies an env serves (:func:`check_env_id`,
:func:`check_policy_for_env`), numbers (:func:`check_number`, :func:`number_type`, from
:mod:`softrigid.envs.validation`), and outputs: :func:`check_output_file` / :func:`check_output_dir`
(writable, nothing overwritten without ``force``, a taken default folder numbered; neither creates
anything) and :func:`atomic_write_text`. The rules with examples: docs/evaluation.md.
"""

from __future__ import annotations

import difflib
import functools
import os
import pathlib
import tempfile
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from softrigid.envs.validation import check_number as _check_number
from softrigid.envs.validation import expected_number, number_problem

__all__ = [
    "UsageError",
    "known_env_ids",
    "check_env_id",
    "is_force_task",
    "check_policy_for_env",
    "check_number",
    "expected_number",
    "number_problem",
    "check_output_file",
    "check_output_dir",
    "next_free_dir",
    "atomic_write_text",
    "RECORD_SUFFIXES",
    "COLLECT_MAX_TRIALS",
    "COLLECT_MAX_NOISE_Q",
    "COLLECT_MAX_NOISE_TAU",
]

RECORD_SUFFIXES = ("run.yml",)  # a file output must not be named like a run record
# collect's bounds, here so that its command line states them without importing the protocol:
#: the most trials of one run (the paper's protocol has 90; 1e9 built its plan for minutes)
COLLECT_MAX_TRIALS = 10_000
#: the largest simulated measurement noise, rad and N m: more hides every set point (the range
#: is 2.4 rad) and the testbed's torque (its limit is 2 N m)
COLLECT_MAX_NOISE_Q = 1.0
COLLECT_MAX_NOISE_TAU = 2.0


class UsageError(ValueError):
    """A refusal before any work: bad input, an unknown id, an output that cannot be written or
    would overwrite something. Its message is one line: what was wrong and what is accepted."""


# ------------------------------------------------------------------------------------- env ids
FORCE_ENV_ID = "softrigid/TestbedForce-v0"


def known_env_ids() -> tuple[str, ...]:
    """Every id ``softrigid list`` shows: the simulated envs and the hardware env."""
    import softrigid.envs as se

    return (*se.ENV_IDS, se.HARDWARE_ENV_ID)


def check_env_id(
    env_id: Any,
    *,
    serves: Iterable[str] | None = None,
    command: str = "this command",
    why: str = "",
) -> str:
    """``env_id`` if it is one of :func:`known_env_ids` (and, with ``serves``, one of those), else
    a :class:`UsageError` listing the accepted ids (and ``why`` the command serves only those)."""
    known = known_env_ids()
    if not isinstance(env_id, str) or env_id not in known:
        hint = ""
        if isinstance(env_id, str):
            short = {i.split("/")[-1].lower(): i for i in known}
            name = env_id.split("/")[-1].lower()
            close = difflib.get_close_matches(name, list(short), n=1, cutoff=0.8)
            if close:
                hint = f" (did you mean {short[close[0]]}?)"
        raise UsageError(
            f"unknown env id {env_id!r}{hint}; the ids are those of `softrigid list`: "
            f"{', '.join(known)}"
        )
    if serves is not None:
        serves = tuple(serves)
        if env_id not in serves:
            raise UsageError(
                f"{command} does not serve {env_id}; it serves {_and(serves)}"
                + (f" ({why})" if why else "")
            )
    return env_id


def _and(items: Iterable[str]) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} and {items[-1]}"


def is_force_task(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> bool:
    """Whether ``gym.make(env_id, **env_kwargs)`` is the force task (``TestbedForce-v0``, or
    ``TestbedHardware-v0`` with ``task="force"``), decided without making the env."""
    import softrigid.envs as se

    if env_id == FORCE_ENV_ID:
        return True
    return env_id == se.HARDWARE_ENV_ID and (env_kwargs or {}).get("task") == "force"


def check_policy_for_env(
    spec: str,
    env_id: str,
    env_kwargs: Mapping[str, Any] | None = None,
    *,
    option: str = "--policy",
) -> None:
    """A :class:`UsageError` when policy ``spec`` cannot run on the env: ``force-pid`` serves the
    force task only, the PD regulator (``pd:*``) every other task. ``option``: how the message
    names where the spec was given (``--policy``, ``--residual``; ``base=`` for a wrapper's
    argument)."""
    import softrigid.envs as se

    force = is_force_task(env_id, env_kwargs)
    hw = se.HARDWARE_ENV_ID
    given = f"{option}{spec}" if option.endswith("=") else f"{option} {spec}"
    if spec == "force-pid" and not force:
        raise UsageError(
            f"{given} serves the force task: {FORCE_ENV_ID}, and {hw} with "
            f"--env-kwargs task=force; {env_id} is not a force task (use pd:feedforward, "
            "pd:feedback or pd:none there)"
        )
    if spec.startswith("pd:") and force:
        raise UsageError(
            f"{given} regulates joint angles; {env_id}"
            + (" with task=force" if env_id == hw else "")
            + f" is the force task: use {option}{'' if option.endswith('=') else ' '}force-pid there"
        )


# ------------------------------------------------------------------------------------- numbers
def number_type(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    integer: bool = False,
) -> Callable[[str], Any]:
    """An argparse ``type``: a finite number (an integer) in range, or a one-line refusal in the
    words of :func:`number_problem` (shared by every command's options)."""
    import argparse

    expected = expected_number(low, high, low_open=low_open, integer=integer)

    def parse(text: str) -> Any:
        try:
            if "_" in text:  # int() and float() read 1_000 (Python source); a typo here
                raise ValueError(text)
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {expected}") from None
        problem = number_problem(value, low, high, low_open=low_open, integer=integer)
        if problem is not None:
            raise argparse.ArgumentTypeError(f"{text!r} is {problem}; expected {expected}")
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse


#: :func:`softrigid.envs.validation.check_number` raising the command line's :class:`UsageError`.
check_number = functools.partial(_check_number, error=UsageError)


# ------------------------------------------------------------------------------------- outputs
def _nearest_existing(path: pathlib.Path) -> pathlib.Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return pathlib.Path(path.anchor or ".")


def _probe_writable(folder: pathlib.Path) -> str | None:
    """None if a file can be created in ``folder``; else why not (the probe file is removed)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return "permission denied"
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".softrigid-probe-")
    except OSError as err:
        return err.strerror or str(err)
    os.close(fd)
    os.unlink(name)
    return None


def _check_writable_place(folder: pathlib.Path, option: str, shown: pathlib.Path) -> None:
    """``folder`` (or the nearest one above it that exists) is a writable folder; ``shown`` is
    the output named in the message."""
    where = _nearest_existing(folder)
    if not where.is_dir():
        raise UsageError(
            f"{option} {shown}: {where} is a file, not a folder; choose a path in a folder"
        )
    why = _probe_writable(where)
    if why is not None:
        raise UsageError(
            f"{option} {shown}: cannot create files in {where} ({why}); choose a folder you "
            "can write to"
        )


def _check_not_dangling(path: pathlib.Path, option: str) -> None:
    """A :class:`UsageError` when ``path`` is a symbolic link to nothing: writing through it
    would fail (``File exists``) only after the work, or replace the link."""
    if path.is_symlink() and not path.exists():
        raise UsageError(
            f"{option} {path} is a symbolic link to {os.readlink(path)}, which does not exist; "
            "remove the link, create its target, or choose another name"
        )


def _check_not_empty(path: str | os.PathLike[str], option: str) -> None:
    """An empty name is refused: ``pathlib.Path("")`` is the working folder, never meant."""
    if not str(os.fspath(path)).strip():
        raise UsageError(
            f"{option} {str(os.fspath(path))!r}: expected a file or folder name, not an empty one"
        )


def check_output_file(
    path: str | os.PathLike[str],
    *,
    force: bool = False,
    option: str = "--out",
    suffixes: tuple[str, ...] | None = None,
    record: bool = True,
) -> pathlib.Path:
    """Check the single-file output ``path`` before any work (module docstring); return it.

    ``suffixes``: the accepted file name endings (e.g. ``(".csv",)``); ``record``: the output
    has a run record beside it (``k.csv`` -> ``k.run.yml``), checked the same way.
    """
    from .run_record import record_path

    _check_not_empty(path, option)
    path = pathlib.Path(path)
    _check_not_dangling(path, option)
    if not path.name or path.name in (".", ".."):
        raise UsageError(f"{option} {str(path)!r}: expected a file name")
    if path.name.endswith(RECORD_SUFFIXES):
        raise UsageError(
            f"{option} {path}: a name ending in run.yml is reserved for run records; choose another"
        )
    if suffixes and not path.name.lower().endswith(tuple(s.lower() for s in suffixes)):
        raise UsageError(f"{option} {path}: expected a file name ending in {' or '.join(suffixes)}")
    if not path.suffix:
        raise UsageError(f"{option} {path}: expected a file name with a suffix, e.g. {path}.json")
    if path.is_dir():
        raise UsageError(f"{option} {path} is a folder; expected a file name")
    targets = [path] + ([record_path(path)] if record else [])
    existing = [p for p in targets if p.exists() or p.is_symlink()]
    if existing and not force:
        names = " and ".join(str(p) for p in existing)
        raise UsageError(
            f"{option} {path}: {names} already exist{'s' if len(existing) == 1 else ''}; "
            "pass --force to replace it, or choose another name"
        )
    for p in existing:
        if p.is_dir():
            raise UsageError(f"{option} {path}: {p} is a folder; it cannot be replaced by a file")
    _check_writable_place(path.parent, option, path)
    return path


def check_output_dir(
    path: str | os.PathLike[str],
    *,
    force: bool = False,
    option: str = "--out",
    numbered: bool = False,
    names: Iterable[str] = (),
) -> pathlib.Path:
    """Check the output folder ``path`` before any work (module docstring); return the folder to
    use: ``path``, or with ``numbered`` (a default the command chose) and without ``force`` the
    next free numbered folder when ``path`` holds files already.

    ``names``: the files the command writes into the folder (``metrics.json``, ...): with
    ``force``, one that is a folder there is refused now, as it could not be replaced later."""
    _check_not_empty(path, option)
    path = pathlib.Path(path)
    _check_not_dangling(path, option)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path} is a file; expected a folder (new or empty)")
    if path.is_dir():
        held = sorted(p.name for p in path.iterdir())
        if held and not force:
            if numbered:
                return check_output_dir(next_free_dir(path), option=option, names=names)
            shown = ", ".join(held[:4]) + (", ..." if len(held) > 4 else "")
            raise UsageError(
                f"{option} {path} already holds {len(held)} file(s) ({shown}); pass --force "
                "to write into it (files of the same names are replaced), or choose a new folder"
            )
        in_the_way = [n for n in names if (path / n).is_dir()]
        if in_the_way:
            raise UsageError(
                f"{option} {path}: {', '.join(str(path / n) for n in in_the_way)} "
                f"{'is a folder' if len(in_the_way) == 1 else 'are folders'}, where this run "
                "writes a file of that name; remove it, or choose another --out"
            )
        why = _probe_writable(path)
        if why is not None:
            raise UsageError(
                f"{option} {path}: cannot write in it ({why}); choose a folder you can write to"
            )
        return path
    _check_writable_place(path, option, path)
    return path


def next_free_dir(path: str | os.PathLike[str]) -> pathlib.Path:
    """``path`` if it does not exist or is an empty folder, else the first of ``path-2``,
    ``path-3``, ... that is."""
    path = pathlib.Path(path)

    def free(p: pathlib.Path) -> bool:
        return not p.exists() or (p.is_dir() and not any(p.iterdir()))

    if free(path):
        return path
    i = 2
    while not free(path.with_name(f"{path.name}-{i}")):
        i += 1
    return path.with_name(f"{path.name}-{i}")


def atomic_write_text(path: str | os.PathLike[str], text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename: a
    reader sees the old file or the new one, never half of one."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
