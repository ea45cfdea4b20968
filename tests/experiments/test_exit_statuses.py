"""Cross-cutting: one error policy for every command and every ``python -m`` entry point (issue
16): a bad option is one line on stderr and status 2, a check that ran and failed is status 1."""

from __future__ import annotations

import subprocess
import sys

import pytest
from softrigid.experiments.cli import COMMANDS, main

# what each command needs before an unknown option is the only thing wrong
REQUIRED = {
    "evaluate": ["softrigid/Finger-v0", "--policy", "pd:none"],
    "certify": ["softrigid/Finger-v0"],
    "collect": ["softrigid/Testbed-v0"],
    "identify": ["trials.csv"],
    "calibrate": ["--port", "/dev/null"],
}
# (command line, what the one line must say) for every command: an unknown option and a bad value
BAD_OPTIONS = [
    *[
        ([name, *REQUIRED.get(name, []), "--no-such-option"], "unrecognized arguments")
        for name in COMMANDS
    ],
    (["evaluate", "softrigid/Finger-v0", "--policy", "pd:none", "--episodes", "0"], "--episodes"),
    (["train", "softrigid/Finger-v0", "--timesteps", "-5"], "--timesteps"),
    (["certify", "softrigid/Finger-v0", "--samples", "x"], "--samples"),
    (["certify", "softrigid/Finger-v0", "--samples", "1000000000000"], "--samples"),
    (["certify", "softrigid/Finger-v0", "--q-range", "1e6"], "--q-range"),
    (["emulate", "--baudrate", "0"], "--baudrate"),
    (["emulate", "--motor-ids", "1,1"], "an id appears twice"),
    (["collect", "softrigid/Testbed-v0", "--trials", "1"], "--trials"),
    (["identify", "trials.csv", "--folds", "1"], "--folds"),
    (["calibrate"], "--port"),
    (["reproduce", "--jobs", "0"], "--jobs"),
    (["sweep", "--num-cpus", "zero"], "--num-cpus"),
]


def _one_error_line(err: str, command: str | None) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    prefix = f"softrigid {command}: error: " if command else "softrigid: error: "
    assert lines[0].startswith(prefix), lines[0]
    return lines[0]


@pytest.mark.parametrize(
    ("argv", "says"), BAD_OPTIONS, ids=lambda v: " ".join(v) if isinstance(v, list) else None
)
def test_a_bad_option_is_one_line_and_status_2(argv, says, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written; if it were, it lands here
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    line = _one_error_line(capsys.readouterr().err, argv[0])
    assert says in line
    assert list(tmp_path.iterdir()) == []


# issue 20's second probe: options that were accepted and then silently ignored or overridden
REFUSED_AFTER_PARSING = [
    (["train", "--seeds", "0-1", "--seed", "3"], "train", "--seed and --seeds: give one"),
    (["train", "--randomize"], "train", "--randomize without values"),
    (
        ["train", "--randomize", "coupling_stiffness=1:2", "coupling_stiffness=3:4"],
        "train",
        "coupling_stiffness= is given twice",
    ),
    (["sweep", "--resume", "some-dir", "--out", "other"], "sweep", "exclude each other"),
    (["calibrate", "--port", "/dev/null", "--encoder-id", "1"], "calibrate", "both 1"),
]


@pytest.mark.parametrize(("argv", "command", "says"), REFUSED_AFTER_PARSING)
def test_options_that_would_be_ignored_are_refused(
    argv, command, says, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert says in _one_error_line(capsys.readouterr().err, command)
    assert list(tmp_path.iterdir()) == []


def test_a_refused_input_after_parsing_is_one_line_and_status_2(capsys, tmp_path):
    """Refusals a command makes itself (UsageError / ValueError): the same line, status 2."""
    assert main(["certify", "softrigid/Finger-v0", "--kp", "1,2,3"]) == 2
    assert "--kp" in _one_error_line(capsys.readouterr().err, "certify")
    assert main(["evaluate", "softrigid/NoSuchEnv-v0", "--policy", "pd:none"]) == 2
    _one_error_line(capsys.readouterr().err, "evaluate")
    assert main(["sweep"]) == 2
    assert "give a sweep file" in _one_error_line(capsys.readouterr().err, "sweep")
    assert main(["identify", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o")]) == 2
    _one_error_line(capsys.readouterr().err, "identify")


def test_a_failed_check_is_status_1(capsys, tmp_path):
    """certify: the paper's finger gains do not meet its sufficient condition (docs/stability.md);
    the report is still printed and written."""
    out = tmp_path / "r.json"
    argv = ["certify", "softrigid/Testbed-v0", "--samples", "200", "--out", str(out)]
    assert main(argv) == 1
    assert "NOT SATISFIED" in capsys.readouterr().out and out.is_file()
    assert main([*argv[:-2], "--kp", "10000", "--kd", "1"]) == 0  # gains that meet it
    assert "SATISFIED" in capsys.readouterr().out


ENTRY_POINTS = [
    ("softrigid.experiments", []),
    ("softrigid.experiments.reproduce", ["reproduce"]),
    ("softrigid.experiments.sweep", ["sweep"]),
    ("softrigid.hardware.emulator", ["emulate"]),
]


@pytest.mark.parametrize(("module", "command"), ENTRY_POINTS, ids=[m for m, _ in ENTRY_POINTS])
def test_python_m_entry_points_follow_the_same_policy(module, command, tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", module, "--no-such-option"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    line = _one_error_line(r.stderr, command[0] if command else None)
    assert "unrecognized arguments: --no-such-option" in line
    assert r.stdout == ""
