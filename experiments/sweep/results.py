"""The sweep folder's records: ``results.jsonl`` (one line a finished trial), ``results.csv``,
``sweep.yml`` and ``run.yml``, the trials' run folders under ``trials/``, :func:`read_results`,
and :func:`repair_results` (a line a crash cut short, before more are appended). The folder's
layout: ``docs/sweeps.md``."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import pathlib
import re
import shutil
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from typing import Any

import yaml

from ..checks import atomic_write_text
from ..run_record import json_safe, write_run_record
from .spec import STATUSES


def _flatten(sweep: Mapping[str, Any], metrics: Mapping[str, Mapping[str, Any]]) -> dict:
    """The metric columns of one trial: ``metric`` when it ran one policy, else ``spec/metric``."""
    out: dict[str, Any] = {}
    single = len(metrics) == 1
    for spec, m in metrics.items():
        for key in sweep["metrics"]:
            col = key if single else f"{spec}/{key}"
            v = m.get(key)
            out[col] = json.dumps(v) if isinstance(v, list) else (math.nan if v is None else v)
    return out


def read_results(folder: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """The finished trials of a sweep folder, ``{trial id: its results.jsonl line}`` (the last
    line of a trial wins: a trial rerun by ``--resume``)."""
    path = pathlib.Path(folder) / "results.jsonl"
    out: dict[str, dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a crash: that trial runs again
            out[row["id"]] = row
    return out


def _record_line(raw: bytes) -> dict[str, Any] | None:
    """One ``results.jsonl`` line read as a trial's record, or None when it is not one."""
    try:
        row = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    return row if isinstance(row, dict) and "id" in row and "status" in row else None


def repair_results(
    folder: str | os.PathLike[str], trial_ids: Sequence[str] | None = None
) -> list[str]:
    """Make ``results.jsonl`` whole before lines are appended to it (``--resume``, or a run into
    a folder that holds one). A line that is not a record goes to ``results.jsonl.torn``: the
    last line cut short by a crash (its trial runs again), a fragment that an earlier run
    appended a record to (the record is kept), or a line in the middle that is not a result at
    all (no trial lost when the trial it names, if any, is recorded elsewhere). A last record
    that lost only its newline gets it back. A record ``ok`` without metrics is torn too (its
    trial runs again); a second copy of a record, or a second ``ok`` record of a trial, is
    dropped (the first stands); with ``trial_ids`` (the sweep's trials) a record of another
    trial is dropped (it would be counted as one of this sweep's). Returns one sentence a
    repair (empty: the file was whole)."""
    path = pathlib.Path(folder) / "results.jsonl"
    if not path.is_file():
        return []
    known = None if trial_ids is None else dict.fromkeys(trial_ids, 0)  # a lookup per line
    data = path.read_bytes()
    pieces = data.split(b"\n")
    tail = pieces.pop()  # the bytes after the last newline: b"" when the file ends whole
    keep: list[bytes] = []
    torn: list[bytes] = []
    # one entry a repair, in line order: a sentence, or a fragment whose consequence (does its
    # trial run again?) is known only once every line was read
    said: list[str | tuple[str, str | None, str]] = []
    first_ok: dict[str, int] = {}  # trial id -> the line of its first ok record kept
    copies: dict[bytes, int] = {}  # a kept record's bytes -> its line

    def keep_record(number: int, raw: bytes, row: Mapping[str, Any]) -> str:
        """Keep the record ``raw`` of line ``number``; why it is dropped instead (``""``: kept)."""
        key = raw.strip(b" \t\r")
        if key in copies:
            return f"a copy of line {copies[key]} (trial {row['id']}), dropped"
        if row["status"] == "ok" and row["id"] in first_ok:
            return (
                f"a second ok record of trial {row['id']} (line {first_ok[row['id']]} is the "
                "first, which stands), dropped"
            )
        copies[key] = number
        if row["status"] == "ok":
            first_ok[row["id"]] = number
        keep.append(raw)
        return ""

    for number, raw in enumerate([*pieces, tail] if tail else pieces, start=1):
        last = number == len(pieces) + 1
        if not raw.strip(b" \t\r\0"):  # blanks, or the zeros a file system leaves
            if raw:
                torn.append(raw)
                said.append(f"line {number}: {len(raw)} bytes of no record, dropped")
            continue
        row = _record_line(raw)
        if row is not None:
            problem = _record_problem(row, known)
            if problem:
                torn.append(raw)
                said.append(f"line {number}: {problem}; the line is in results.jsonl.torn")
                continue
            dropped = keep_record(number, raw, row)
            if dropped:
                said.append(f"line {number}: {dropped}")
            elif last:
                said.append(f"line {number}: a whole record without its newline, kept")
            continue
        # a fragment, then perhaps a whole record appended to it (before the file was repaired)
        start = raw.rfind(b'{"id": ')
        glued = _record_line(raw[start:]) if start > 0 else None
        if glued is not None and _record_problem(glued, known):
            glued = None
        fragment = raw[:start] if glued is not None else raw
        match = re.search(rb'"id": "([^"]+)"', fragment)
        trial = match.group(1).decode("utf-8", "replace") if match else None
        torn.append(fragment)
        # only the last write can be cut short (each record is written whole with its newline),
        # or a fragment an earlier run appended a record to; any other line is not a result
        cut = last or glued is not None
        text = f"line {number}: {len(fragment)} bytes " + ("cut short" if cut else "not a result")
        after = ""
        if glued is not None:
            dropped = keep_record(number, raw[start:], glued)
            after = f", and the record of trial {glued['id']} after them " + (
                "kept" if not dropped else dropped.replace(", dropped", ": dropped")
            )
        said.append((text, trial, after))
    if not said:
        return []
    out: list[str] = []
    for entry in said:
        if isinstance(entry, str):
            out.append(entry)
            continue
        text, trial, after = entry
        if trial is not None and trial in first_ok:
            whose = f"trial {trial}, recorded ok on line {first_ok[trial]}: no trial lost"
        elif trial is not None:
            whose = f"trial {trial}, which runs again"
        elif text.endswith("cut short"):
            whose = "a trial, which runs again"
        else:
            whose = "it names no trial: no trial lost"
        out.append(f"{text} ({whose}){after}; the bytes are in results.jsonl.torn")
    if torn:
        with open(path.with_name("results.jsonl.torn"), "ab") as f:
            f.write(b"\n".join(torn) + b"\n")
    atomic_write_text(path, "".join(line.decode("utf-8") + "\n" for line in keep))
    return [f"{path}: {s}" for s in out]


def _record_problem(row: Mapping[str, Any], trial_ids: Mapping[str, int] | None) -> str:
    """Why a parsed ``results.jsonl`` record cannot stand as a finished trial (``""``: it can);
    ``trial_ids``: the sweep's trials (ids in grid order, as keys)."""
    if trial_ids is not None and row["id"] not in trial_ids:
        ids = list(trial_ids)
        first, last = (ids[0], ids[-1]) if ids else ("none", "none")
        return (
            f"a record of trial {row['id']!r}, which is not a trial of this sweep ({first} .. "
            f"{last}), dropped"
        )
    metrics = row.get("metrics")
    if row["status"] == "ok" and not (isinstance(metrics, dict) and metrics):
        return (
            f"trial {row['id']} is recorded ok but without metrics (metrics: "
            f"{json.dumps(metrics)}), treated as torn: it runs again"
        )
    return ""


def _write_csv(out: pathlib.Path, sweep: Mapping[str, Any], trials: list[dict], done: dict) -> None:
    rows = []
    metric_cols: list[str] = []
    for trial in trials:
        res = done.get(trial["id"])
        if res is None:
            continue
        cols = _flatten(sweep, res.get("metrics") or {})
        for c in cols:
            if c not in metric_cols:
                metric_cols.append(c)
        rows.append((trial, res, cols))
    if not metric_cols:
        metric_cols = list(sweep["metrics"])
    header = ["trial", *[a["name"] for a in sweep["axes"]], *metric_cols]
    header += ["status", "attempts", "wall_time_s", "error"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for trial, res, cols in rows:
        axis_values = [
            json.dumps(v) if isinstance(v, (list, dict)) else v for v in trial["point"].values()
        ]
        w.writerow(
            [trial["id"], *axis_values, *[cols.get(c, math.nan) for c in metric_cols]]
            + [res["status"], res.get("attempts") if res.get("attempts") is not None else ""]
            + [f"{res['wall_time_s']:.3f}", res.get("error", "")]
        )
    atomic_write_text(out / "results.csv", buf.getvalue())


def _record(
    out: pathlib.Path,
    sweep: Mapping[str, Any],
    trials: list[dict],
    done: dict,
    *,
    argv: Sequence[str] | None,
    started: datetime,
    status: str,
    address: str | None,
    outputs: Sequence[pathlib.Path] = (),
    extra: Mapping[str, Any] | None = None,
) -> pathlib.Path:
    """Write ``sweep.yml`` (the resolved sweep, its status, versions, git commit: what
    ``--resume`` reads) and the run record ``run.yml`` every command writes."""
    import platform

    from ..run_record import _yaml_safe, git_commit, package_versions

    job = sweep["job"]
    counts = {s: sum(1 for r in done.values() if r["status"] == s) for s in STATUSES}
    commit, dirty = git_commit()
    state = {
        "format": 1,
        "status": status,
        "time": started.isoformat(timespec="seconds"),
        "trials_total": len(trials),
        "trials_ok": counts["ok"],
        "trials_failed": counts["failed"],
        "sweep": dict(sweep),
        "trials": [{"id": t["id"], **t["point"]} for t in trials],
        "ray": dict(extra or {}),
        "git_commit": commit,
        "git_dirty": dirty,
        "versions": package_versions() | {"ray": (extra or {}).get("ray_version")},
        "platform": platform.platform(),
    }
    text = yaml.safe_dump(_yaml_safe(state), sort_keys=False, default_flow_style=False)
    atomic_write_text(
        out / "sweep.yml", "# softrigid sweep: the resolved file and its state\n" + text
    )
    return write_run_record(
        out,
        "sweep",
        argv=argv,
        env_id=job["env_id"],
        env_kwargs=job["env_kwargs"],
        gains=job.get("gains") or None,
        seed=sweep["seed"],
        seeds=[job["seed"]],
        args={"address": address, "out": str(out)},
        started=started,
        finished=status != "running",
        status=status,
        trials_total=len(trials),
        trials_ok=counts["ok"],
        trials_failed=counts["failed"],
        outputs=[out / "sweep.yml", *outputs],
    )


def _write_result(out: pathlib.Path, result: dict[str, Any]) -> dict[str, Any]:
    """Store one finished trial: its files under ``trials/<id>/``, then a ``results.jsonl`` line."""
    folder = out / "trials" / result["id"]
    if folder.exists():
        shutil.rmtree(folder)  # a partial folder of an earlier, killed attempt
    for rel, data in (result.pop("files", None) or {}).items():
        p = folder / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    line = {k: v for k, v in result.items()} | {
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds")
    }
    with open(out / "results.jsonl", "a", encoding="utf-8") as f:
        f.write(json.dumps(json_safe(line)) + "\n")
        f.flush()
        os.fsync(f.fileno())
    return line
