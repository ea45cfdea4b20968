"""experiments/commands/reproduce.py: the --jobs bound (4 x the cores this process may use) and
the note when the parts would share the cores."""

from __future__ import annotations

import pytest
from softrigid.experiments.cli import main
from softrigid.experiments.commands import reproduce as command


@pytest.mark.parametrize(
    ("cores", "jobs", "fragment"),
    [
        (
            1,
            "5",
            "argument --jobs: '5' is out of range; expected an integer >= 1 and <= 4 (4 x the 1",
        ),
        (2, "9", "expected an integer >= 1 and <= 8 (4 x the 2 cores this process may use;"),
        (2, "1e9", "argument --jobs: '1e9': expected an integer >= 1 and <= 8"),
    ],
)
def test_jobs_beyond_four_per_core_are_refused_naming_the_cores(
    tmp_path, monkeypatch, capsys, cores, jobs, fragment
):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(command, "default_jobs", lambda: cores)
    with pytest.raises(SystemExit) as exit_:
        main(["reproduce", "--jobs", jobs, "--out", "r"])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], lines
    assert list(tmp_path.iterdir()) == []


def test_jobs_above_the_cores_run_with_a_note(tmp_path, monkeypatch, capsys):
    """Probe 5 (low): --jobs 1e9 started one process per part on 2 cores without a word."""
    monkeypatch.setattr(command, "default_jobs", lambda: 1)
    rc = main(
        [
            "reproduce",
            "--quick",
            "--only",
            "disturbance,stability",
            "--jobs",
            "3",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert rc in (0, 1)
    err = capsys.readouterr().err
    assert (
        "softrigid reproduce: --jobs 3 is more than the 1 cores this process may use: up to 2 "
        "parts run at once and share them (each runs slower)"
    ) in err
    assert (tmp_path / "r" / "summary.md").exists()


def test_no_note_when_the_parts_fit_the_cores(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(command, "default_jobs", lambda: 1)
    main(["reproduce", "--quick", "--only", "disturbance", "--jobs", "3", "--out", str(tmp_path)])
    assert "more than the 1 cores" not in capsys.readouterr().err
