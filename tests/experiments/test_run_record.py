"""experiments/run_record.py: run.yml written and read back, where it goes, what it refuses, the
commit it names."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
from run_record_checks import assert_describes_this_install, head_commit


def test_run_record_round_trips(tmp_path):
    from datetime import datetime, timedelta, timezone

    from softrigid.experiments.run_record import read_run_record, write_run_record

    started = datetime.now(timezone.utc) - timedelta(seconds=2)
    (tmp_path / "a.json").write_text("{}")
    path = write_run_record(
        tmp_path,
        "sweep",
        argv=["softrigid", "sweep", "x"],
        env_id="softrigid/Finger-v0",
        env_kwargs={"coupling": "linear", "model": {"link_mass": np.float64(0.2)}, "t": (1, 2)},
        gains={"K_P": np.array([1.0, 2.0]), "K_D": 0.5},
        seed=np.int64(3),
        seeds=range(3, 6),
        args={"path": tmp_path / "a.json", "nan": math.nan, "yes": "yes", "obj": object},
        outputs=[tmp_path / "a.json", "/elsewhere/b.png"],
        started=started,
        note="a key of the command's own",
    )
    assert path == tmp_path / "run.yml"
    record = read_run_record(tmp_path)
    assert list(record)[:3] == ["format", "command", "argv"]
    assert record["command"] == "sweep" and record["argv"] == ["softrigid", "sweep", "x"]
    assert record["env_kwargs"] == {"coupling": "linear", "model": {"link_mass": 0.2}, "t": [1, 2]}
    assert record["gains"] == {"K_P": [1.0, 2.0], "K_D": 0.5}
    assert record["seed"] == 3 and type(record["seed"]) is int and record["seeds"] == [3, 4, 5]
    assert record["args"]["path"] == str(tmp_path / "a.json")
    assert math.isnan(record["args"]["nan"]) and record["args"]["yes"] == "yes"
    assert record["args"]["obj"] == repr(object)
    assert record["outputs"] == ["a.json", "/elsewhere/b.png"]
    assert record["note"] == "a key of the command's own"
    assert datetime.fromisoformat(record["time"]) == started.replace(microsecond=0)
    assert 2.0 <= record["duration_s"] < 60.0
    assert record["cwd"] == str(pathlib.Path.cwd())
    assert_describes_this_install(record)
    # written again from what was read, it reads back the same (apart from the time)
    again = write_run_record(tmp_path / "again", **{k: record[k] for k in ("command", "argv")})
    assert read_run_record(again)["argv"] == record["argv"]
    assert read_run_record(again)["duration_s"] == pytest.approx(0.0, abs=1.0)


def test_run_record_places_and_refusals(tmp_path):
    from softrigid.experiments.run_record import (
        RunRecordError,
        read_run_record,
        record_path,
        write_run_record,
    )

    assert record_path(tmp_path) == tmp_path / "run.yml"
    assert record_path(tmp_path / "new-folder") == tmp_path / "new-folder" / "run.yml"
    assert record_path(tmp_path / "k.csv") == tmp_path / "k.run.yml"
    assert record_path(tmp_path / "config.yml") == tmp_path / "config.run.yml"  # never overwritten
    assert record_path(tmp_path / "k.run.yml") == tmp_path / "k.run.yml"
    start = write_run_record(tmp_path / "k.csv", "collect", finished=False)
    assert start == tmp_path / "k.run.yml" and read_run_record(start)["duration_s"] is None
    assert read_run_record(tmp_path / "k.csv")["command"] == "collect"
    with pytest.raises(ValueError, match="versions"):
        write_run_record(tmp_path, "x", versions={})
    with pytest.raises(FileNotFoundError, match="no run record at"):
        read_run_record(tmp_path / "missing")
    (tmp_path / "other.run.yml").write_text("just: text\n")
    with pytest.raises(RunRecordError, match="not a softrigid run record"):
        read_run_record(tmp_path / "other.run.yml")
    (tmp_path / "new.run.yml").write_text("format: 2\ncommand: evaluate\n")
    with pytest.raises(RunRecordError, match="format 2; this softrigid reads up to 1"):
        read_run_record(tmp_path / "new.run.yml")


def test_git_commit_outside_a_checkout_is_none(tmp_path):
    from softrigid.experiments.run_record import git_commit

    assert git_commit(tmp_path) == (None, None)
    (tmp_path / ".git").mkdir()  # looks like a checkout but is not one: still no error
    assert git_commit(tmp_path) == (None, None)
    commit, dirty = git_commit()
    assert commit == head_commit()
    assert (dirty is None) == (commit is None)
