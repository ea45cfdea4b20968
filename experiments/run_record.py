"""Run records: every run of a ``softrigid`` command says what made it, in one YAML file, ``run.yml``
in the folder it wrote or ``NAME.run.yml`` beside the one file it wrote (as rl-baselines3-zoo keeps
``config.yml`` in its run folders). The keys are listed in :func:`write_run_record`'s docstring; an example and the
rules are in docs/evaluation.md, "Run records".
"""

from __future__ import annotations

import datetime as _dt
import functools
import importlib.metadata
import importlib.util
import math
import os
import pathlib
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import yaml

__all__ = [
    "FORMAT",
    "RECORD_NAME",
    "RunRecordError",
    "git_commit",
    "json_safe",
    "package_versions",
    "read_run_record",
    "record_path",
    "write_run_record",
]

FORMAT = 1
RECORD_NAME = "run.yml"
_RECORD_SUFFIX = ".run.yml"
# the source tree: experiments/ sits at the repository root
SOURCE_ROOT = pathlib.Path(__file__).resolve().parents[1]

# distribution names, always recorded
_PACKAGES = {
    "softrigid": "softrigid",
    "numpy": "numpy",
    "gymnasium": "gymnasium",
    "scipy": "scipy",
    "numba": "numba",
    "pyyaml": "PyYAML",
}
# recorded when importable: key -> (module, distribution)
_OPTIONAL_PACKAGES = {
    "stable-baselines3": ("stable_baselines3", "stable-baselines3"),
    "torch": ("torch", "torch"),
    "dynamixel-sdk": ("dynamixel_sdk", "dynamixel-sdk"),
}


class RunRecordError(ValueError):
    """A file that is not a run record of a format this version reads."""


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats as ``None`` (JSON has no NaN), recursively through dicts,
    lists and tuples; numpy scalars and arrays become plain numbers and lists."""
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def _yaml_safe(value: Any) -> Any:
    """``value`` as the plain types ``yaml.safe_dump`` writes (module docstring)."""
    if value is None or type(value) in (bool, int, float, str):
        return value
    if isinstance(value, Mapping):
        return {
            (k if isinstance(k, (str, int, bool)) else str(k)): _yaml_safe(v)
            for k, v in value.items()
        }
    if isinstance(value, (list, tuple)):
        return [_yaml_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _yaml_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return str(value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return repr(value)


def record_path(path_or_dir: str | os.PathLike[str]) -> pathlib.Path:
    """Where the record of a run writing ``path_or_dir`` goes (module docstring).

    ``DIR`` (an existing folder, or a path without a suffix) -> ``DIR/run.yml``; ``k.csv`` ->
    ``k.run.yml``; a path named ``run.yml`` or ``*.run.yml`` is the record itself.
    """
    path = pathlib.Path(path_or_dir)
    if path.name == RECORD_NAME or path.name.endswith(_RECORD_SUFFIX):
        return path
    if path.is_dir() or not path.suffix:
        return path / RECORD_NAME
    return path.with_suffix(_RECORD_SUFFIX)


@functools.lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str | None], ...]:
    def version(dist: str) -> str | None:
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    out: list[tuple[str, str | None]] = [("python", platform.python_version())]
    out += [(key, version(dist)) for key, dist in _PACKAGES.items()]
    for key, (module, dist) in _OPTIONAL_PACKAGES.items():
        try:
            importable = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            importable = False
        if importable:  # found without importing it (torch takes seconds to import)
            out.append((key, version(dist)))
    return tuple(out)


def package_versions() -> dict[str, str | None]:
    """``{package: version}`` for the ``versions`` key (module docstring)."""
    return dict(_versions())


def _git(root: pathlib.Path, *args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            timeout=10,
            # a read-only look: never take the index lock another process may hold
            env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"},
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_commit(root: str | os.PathLike[str] | None = None) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the source tree ``root`` (default: the tree this package runs from)
    when it is a git checkout, else ``(None, None)``; never raises.

    Only a tree that has its own ``.git`` counts, so an installed copy inside some other checkout
    (a virtual environment in a repository) does not report that repository's commit.
    """
    root = pathlib.Path(root) if root is not None else SOURCE_ROOT
    if not (root / ".git").exists():
        return None, None
    head = _git(root, "rev-parse", "HEAD")
    commit = head.strip() if head else ""
    if len(commit) != 40 or any(c not in "0123456789abcdef" for c in commit):
        return None, None
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    return commit, (bool(status.strip()) if status is not None else None)


def _now() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)


def write_run_record(
    path_or_dir: str | os.PathLike[str],
    command: str,
    *,
    argv: Sequence[str] | None = None,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    gains: Mapping[str, Any] | None = None,
    seed: int | None = None,
    seeds: Iterable[int] = (),
    args: Mapping[str, Any] | None = None,
    outputs: Iterable[str | os.PathLike[str]] = (),
    started: _dt.datetime | None = None,
    finished: bool = True,
    **fields: Any,
) -> pathlib.Path:
    """Write the run record of a run of ``command`` that wrote ``path_or_dir``; return its path.

    Args:
        path_or_dir: the run's output folder or file (:func:`record_path` says where the record
            goes); a folder is created if missing.
        command: the subcommand, e.g. ``"evaluate"``.
        argv: the command line (default ``sys.argv``).
        started: when the run started (aware datetime; default now); ``duration_s`` is the time
            since then when ``finished``, else null (a record written as the run starts).
        outputs: files the run wrote; paths inside the record's folder are written relative to it.
        fields: further keys of the command's own, written after ``args``.

    The other arguments are the keys of the same name:

    Keys, in the order written:

    ``format``
        int, the version of this layout (now 1).
    ``command``
        str, the subcommand: ``evaluate``, ``certify``, ``collect``, ``identify``, ...
    ``argv``
        list of str, the command line: ``["softrigid", "evaluate", ...]`` from the console script,
        ``sys.argv`` when the run was started from Python.
    ``cwd``
        str, the working directory, against which relative paths in ``argv`` resolve.
    ``time``
        str, ISO 8601 UTC time at which the run started (``2026-12-14T05:30:00+00:00``).
    ``duration_s``
        float, wall-clock duration of the run in s; null in a record written as the run starts.
    ``env_id``
        str or null: the env the run used (``identify``: the env of the ``collect`` run that wrote the
        trial log, from that log's record; null when it has none).
    ``env_kwargs``
        mapping: the ``gymnasium.make`` keyword arguments (empty when none; null when no env).
    ``gains``
        mapping gain name -> number or list (a diagonal), e.g. ``{K_P: 1.0, K_D: 0.5}``: the gains the
        run's controller used, the env's defaults (``config/gains.yml``) overlaid with the ones given;
        null when the run has no gain-parametrized controller (``identify``).
    ``seed``
        int or null: the run's base seed (``identify``: the fixed seed of its cross-validation split).
    ``seeds``
        list of int: the ``reset(seed=...)`` seed of every episode or trial, in order (empty if none).
    ``args``
        mapping: every argument of the run as it was resolved (the function's keyword arguments, or
        the command-line options for ``certify``).
    ``outputs``
        list of str: the files the run wrote, relative to the record's folder.
    ``git_commit``
        str or null: ``HEAD`` of the source tree the package runs from, when that tree is a git
        checkout; null otherwise (never an error).
    ``git_dirty``
        bool or null: whether tracked files differ from ``git_commit`` (null when not a checkout).
    ``versions``
        mapping package -> version string: ``python``, ``softrigid``, ``numpy``, ``gymnasium``,
        ``scipy``, ``numba``, ``pyyaml``, and ``stable-baselines3``, ``torch``, ``dynamixel-sdk`` when
        importable (absent otherwise; a version that cannot be found is null).
    ``platform``
        str, ``platform.platform()``.

    A command may add keys of its own after ``args`` (``evaluate``: ``policies``, the gains each
    policy used; ``identify``: ``inputs``). Values are made YAML-safe: tuples become lists, numpy
    scalars and arrays plain numbers and lists, paths strings, and any other object its ``repr``.
    """
    path = record_path(path_or_dir)
    if not path.name.endswith(RECORD_NAME):
        raise ValueError(f"{path}: a run record's name must end in {RECORD_NAME}")
    path.parent.mkdir(parents=True, exist_ok=True)
    now = _now()
    started = started or now
    commit, dirty = git_commit()
    folder = path.parent.resolve()
    rel_outputs = []
    for p in outputs:
        p = pathlib.Path(p)
        try:
            rel_outputs.append(p.resolve().relative_to(folder).as_posix())
        except ValueError:
            rel_outputs.append(str(p))
    reserved = {"format", "versions", "git_commit", "git_dirty", "platform", "time", "duration_s"}
    clash = reserved & set(fields)
    if clash:
        raise ValueError(f"write_run_record: {', '.join(sorted(clash))} are written by the record")
    record: dict[str, Any] = {
        "format": FORMAT,
        "command": command,
        "argv": list(sys.argv if argv is None else argv),
        "cwd": os.getcwd(),
        "time": started.astimezone(_dt.timezone.utc).isoformat(timespec="seconds"),
        "duration_s": round((now - started).total_seconds(), 3) if finished else None,
        "env_id": env_id,
        "env_kwargs": dict(env_kwargs) if env_kwargs is not None else None,
        "gains": dict(gains) if gains is not None else None,
        "seed": seed,
        "seeds": [int(s) for s in seeds],
        "args": dict(args or {}),
        **fields,
        "outputs": rel_outputs,
        "git_commit": commit,
        "git_dirty": dirty,
        "versions": package_versions(),
        "platform": platform.platform(),
    }
    text = yaml.safe_dump(_yaml_safe(record), sort_keys=False, default_flow_style=False)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(f"# softrigid run record (format {FORMAT}): what made this run\n{text}")
    tmp.replace(path)  # a reader never sees half a record
    return path


def read_run_record(path_or_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The record of the run that wrote ``path_or_dir`` (a folder, an output file, or the record
    itself; :func:`record_path`), as the mapping :func:`write_run_record` writes.

    Raises ``FileNotFoundError`` when there is none, :class:`RunRecordError` when the file is not
    a run record or has a newer ``format``.
    """
    path = record_path(path_or_dir)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(
            f"no run record at {path} (written by softrigid evaluate, certify, collect, identify)"
        ) from None
    try:
        record = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise RunRecordError(f"{path} is not valid YAML: {err}") from err
    if not isinstance(record, dict) or not isinstance(record.get("format"), int):
        raise RunRecordError(
            f"{path} is not a softrigid run record: it has no integer 'format' key"
        )
    if record["format"] > FORMAT:
        raise RunRecordError(
            f"{path} has run-record format {record['format']}; this softrigid reads up to "
            f"{FORMAT}: upgrade softrigid"
        )
    return record
