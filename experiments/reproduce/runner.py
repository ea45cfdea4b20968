"""Running ``softrigid reproduce``: the parts by name, each isolated (a part that raises is reported
and the others run), in this process or a pool of spawned ones, then the summary and the run record.
See ``docs/reproduce.md``."""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import pathlib
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from datetime import datetime, timezone
from typing import Any

from ..checks import UsageError, atomic_write_text, check_number, check_output_dir
from ..run_record import json_safe, package_versions, write_run_record
from .common import Progress, write_json
from .disturbance import part_disturbance
from .finger import part_finger
from .flipper import part_flipper
from .force import part_force
from .hil import part_hil
from .identification import part_identification
from .rl import agent_folders, part_rl
from .settings import (
    DEFAULT_OUT,
    PARTS,
    Settings,
)
from .stability import part_stability
from .summary import format_summary

PART_FUNCTIONS: dict[str, Callable[[pathlib.Path, Settings, Progress], dict[str, Any]]] = {
    "finger": part_finger,
    "flipper": part_flipper,
    "identification": part_identification,
    "force": part_force,
    "disturbance": part_disturbance,
    "stability": part_stability,
    "hil": part_hil,
    "rl": part_rl,
}
#: progress-bar steps of each part
PART_STEPS = {
    "finger": 3,
    "flipper": 5,
    "identification": 4,
    "force": 6,
    "disturbance": 2,
    "stability": 4,
    "hil": 3,
    "rl": 1,  # one per agent, counted when it runs
}
#: the order parts are started in with --jobs > 1: the longest first
_COST_ORDER = (
    "force",
    "hil",
    "stability",
    "flipper",
    "rl",
    "identification",
    "finger",
    "disturbance",
)


# ----------------------------------------------------------------------------------- running
def _run_part(
    name: str, out: str, settings: Settings, position: int | None, progress: bool
) -> dict[str, Any]:
    """Run one part into ``out/name`` and report it: ``{ok, wall_time_s, files, results, error,
    traceback, warnings}``. Never raises for an error of the part (module-level: it runs in the
    worker processes of ``--jobs``)."""
    started = time.perf_counter()
    folder = pathlib.Path(out) / name
    folder.mkdir(parents=True, exist_ok=True)
    steps = max(1, len(agent_folders())) if name == "rl" else PART_STEPS.get(name, 1)
    bar = Progress(name, steps, position, progress)
    entry: dict[str, Any] = {"ok": False, "error": None, "traceback": None, "results": {}}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            entry["results"] = json_safe(PART_FUNCTIONS[name](folder, settings, bar))
            entry["ok"] = True
        except Exception as err:
            entry["error"] = f"{type(err).__name__}: {err}"
            entry["traceback"] = traceback.format_exc()
        finally:
            bar.close()
    seen = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    entry["warnings"] = seen[:20]
    entry["wall_time_s"] = round(time.perf_counter() - started, 3)
    root = pathlib.Path(out)
    entry["files"] = sorted(
        p.relative_to(root).as_posix() for p in folder.rglob("*") if p.is_file()
    )
    return entry


def _run_parts(
    names: Sequence[str], out: pathlib.Path, settings: Settings, jobs: int, progress: bool
) -> dict[str, dict[str, Any]]:
    """Every part of ``names``, in this process (``jobs == 1``) or in ``jobs`` spawned ones."""
    position = {name: k for k, name in enumerate(names)}
    if jobs == 1 or len(names) == 1:
        return {n: _run_part(n, str(out), settings, None, progress) for n in names}
    entries: dict[str, dict[str, Any]] = {}
    order = sorted(names, key=_COST_ORDER.index)
    context = multiprocessing.get_context("spawn")  # no fork of a process with threads
    with concurrent.futures.ProcessPoolExecutor(min(jobs, len(names)), mp_context=context) as pool:
        futures = {
            pool.submit(_run_part, n, str(out), settings, position[n], progress): n for n in order
        }
        for future in concurrent.futures.as_completed(futures):
            name = futures[future]
            try:
                entries[name] = future.result()
            except Exception as err:  # the worker itself died (BrokenProcessPool, ...)
                entries[name] = {
                    "ok": False,
                    "error": f"{type(err).__name__}: {err}",
                    "traceback": None,
                    "results": {},
                    "warnings": [],
                    "wall_time_s": None,
                    "files": [],
                }
    return {n: entries[n] for n in names}


def _parse_only(only: str | Sequence[str] | None) -> list[str]:
    if only is None:
        return list(PARTS)
    items = only.split(",") if isinstance(only, str) else list(only)
    names = [n.strip() for n in items if n.strip()]
    unknown = [n for n in names if n not in PARTS]
    if names and not unknown:
        return [n for n in PARTS if n in names]
    parts = ", ".join(PARTS)
    if names:
        problem = f"--only {','.join(items)}: {', '.join(map(repr, unknown))} is not a part; "
        problem += f"choose from: {parts}"
    else:  # the command's words, for a library caller too (was "no part is not a part")
        shown = only if isinstance(only, str) else ",".join(map(str, items))
        problem = f"argument --only {shown!r}: expected at least one part of {parts} "
        problem += "(comma-separated, e.g. --only finger,flipper; leave --only out for all)"
    raise UsageError(problem)


def available_cores() -> int:
    """The cores this process may use (its CPU affinity; the CPU count where there is none)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def reproduce(
    out: str | pathlib.Path | None = None,
    *,
    quick: bool = False,
    only: str | Sequence[str] | None = None,
    jobs: int = 1,
    seed: int = 0,
    force: bool = False,
    progress: bool = True,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Run the parts (all, or ``only`` those, a comma-separated string or a list) into ``out`` and
    write ``summary.json``, ``summary.md`` and the run record ``run.yml`` there; returns the summary.
    ``argv`` is the command line the records keep (default ``sys.argv``).

    ``out``: a new or empty folder, or any with ``force`` (default ``runs/reproduce``, numbered
    ``-2``, ``-3``, ... when taken; ``experiments.checks.check_output_dir``). Options are checked
    before any work (a :class:`~.checks.UsageError`). A part that raises is reported in the
    summary (``parts[name]["ok"] = False`` with its ``error``) and the others still run.
    """
    started_at = datetime.now(timezone.utc)
    started = time.perf_counter()
    names = _parse_only(only)
    from ..sweep.engine import MAX_CPUS_PER_CORE  # the bound sweep's --num-cpus has

    most = MAX_CPUS_PER_CORE * available_cores()  # 1e9 started a process per part on 2 cores
    jobs = check_number("jobs", jobs, low=1, high=most, integer=True)
    seed = check_number("seed", seed, low=0, integer=True)
    if out is None:
        folder = check_output_dir(DEFAULT_OUT, force=force, numbered=True)
    else:
        folder = check_output_dir(out, force=force)
    folder.mkdir(parents=True, exist_ok=True)
    argv = list(sys.argv if argv is None else argv)
    settings = Settings(quick=bool(quick), seed=seed, argv=tuple(argv))
    entries = _run_parts(names, folder, settings, jobs, progress)

    from ..claims import differences, judge_claims

    results = {n: e["results"] for n, e in entries.items() if e["ok"]}
    claims = judge_claims(results, entries)
    summary = {
        "out": str(folder),
        "claims": claims,
        "differences": differences(results),
        "versions": package_versions(),
        "seed": seed,
        "quick": bool(quick),
        "jobs": jobs,
        "wall_time_s": round(time.perf_counter() - started, 3),
        "parts": entries,
    }
    summary = json_safe(summary)
    write_json(folder / "summary.json", summary)
    atomic_write_text(folder / "summary.md", format_summary(summary, argv))
    outputs = [folder / "summary.json", folder / "summary.md"]
    outputs += [folder / f for e in entries.values() for f in e["files"]]
    write_run_record(
        folder,
        "reproduce",
        argv=argv,
        seed=seed,
        seeds=[],
        args={
            "out": str(folder),
            "quick": bool(quick),
            "only": names,
            "jobs": jobs,
            "force": force,
        },
        outputs=outputs,
        started=started_at,
    )
    return summary
