"""Cross-cutting: ``softrigid identify`` and :func:`softrigid.experiments.identify.identify` against bad input, one
table a class: an option outside what its parameter file may hold (``robot_params.BOUNDS``) or
beyond a static sample's velocity, a model named twice, a log no collect run writes (a trial held
and free, ``t`` negative or going back, a negative trial id), each refused in one line before any
file is written; a collect run's partial log is fitted with a warning that says so.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
from softrigid.experiments.cli import main
from softrigid.experiments.identify import identify

HEADER = "t,q1,q2,dq1,dq2,tau,held,trial"


def _rows(change=None) -> list[list[float]]:
    """Static samples of a linear testbed (k = 0.25, k_d1 = k_d2 = 0.05): twelve trials over
    +-1 rad, even ones with link 2 held at 0, three samples each at t = 0, 0.01, 0.02 s;
    ``change(rows)`` edits the rows (lists of the header's columns) in place."""
    rows = []
    for i, q1 in enumerate(np.linspace(-1.0, 1.0, 12)):
        held = i % 2 == 0
        q2 = 0.0 if held else 0.25 / 0.30 * q1
        tau = 0.05 * q1 + 0.25 * (q1 - q2)
        for j in range(3):
            e = 1e-3 * (j - 1)
            rows.append([0.01 * j, q1 + e, q2 - e, 0.0, 0.0, tau + e, int(held), i])
    if change is not None:
        change(rows)
    return rows


def _write(path: pathlib.Path, rows) -> pathlib.Path:
    lines = [
        HEADER,
        *(",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in r) for r in rows),
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _set(row: int, column: str, value):
    def change(rows):
        rows[row][HEADER.split(",").index(column)] = value

    return change


def _alternate_held(rows):
    """S7: held alternating 0/1 row by row inside each trial."""
    for n, r in enumerate(rows):
        r[6] = n % 2


def _moving(rows):
    """Samples moving at 1 rad/s in every trial but one sample (so that a 1e9 bound fits them)."""
    for r in rows:
        r[3] = 1.0


# (id, argv after the log, fragment of the one-line message)
CLI_CASES = [
    ("S4-link-lengths-1e9", ["--link-lengths", "1e9", "1e9"], "argument --link-lengths: '1e9'"),
    (
        "S4-link-length-1e-6",
        ["--link-lengths", "0.08", "1e-6"],
        "expected a finite number >= 0.001",
    ),
    (
        "S5-joint-stiffness-1e12",
        ["--joint-stiffness", "1e12"],
        "argument --joint-stiffness: '1e12'",
    ),
    ("S6-static-velocity-1e9", ["--static-velocity", "1e9"], "argument --static-velocity: '1e9'"),
    ("S6-static-velocity-1", ["--static-velocity", "1"], "<= 0.5"),
    ("S8-models-twice", ["--models", "linear", "linear"], "--models linear given twice"),
    ("S8-models-twice-among", ["--models", "linear", "distance", "linear"], "linear given twice"),
]


@pytest.mark.parametrize(
    ("argv", "fragment"), [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES]
)
def test_the_command_refuses_in_one_line_and_writes_nothing(
    tmp_path, monkeypatch, capsys, argv, fragment
):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path / "t.csv", _rows())
    try:
        rc = main(["identify", "t.csv", "--out", "o", *argv])
    except SystemExit as exit_:  # argparse's refusals
        rc = exit_.code
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("softrigid identify: error: "), err
    assert fragment in lines[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


# (id, identify()'s keyword arguments, the log's change, fragment of the message)
FUNCTION_CASES = [
    ("S4-link-lengths-1e9", {"link_lengths": (1e9, 1e9)}, None, "link length 1=1000000000.0"),
    (
        "S4-link-length-11m",
        {"link_lengths": (0.08, 11.0)},
        None,
        "expected a finite number >= 0.001 and <= 10",
    ),
    ("S5-joint-stiffness-1e12", {"joint_stiffness": 1e12}, None, "<= 1e+09"),
    ("S6-static-velocity-1e9", {"static_velocity": 1e9}, _moving, "static_velocity=1000000000.0"),
    ("S8-models-twice", {"models": ["linear", "linear"]}, None, "'linear' given twice"),
    ("S7-held-alternating", {}, _alternate_held, "trial 0 has rows with held=0 and held=1"),
    ("S7-held-one-row", {}, _set(4, "held", 1), "trial 1 has rows with held=0 and held=1"),
    ("low-t-negative", {}, _set(5, "t", -0.01), "t = -0.01 s (trial 1) is negative"),
    ("low-t-back", {}, _set(2, "t", 0.005), "in trial 0, t goes back from 0.01 s to 0.005 s"),
    ("low-trial-negative", {}, _set(0, "trial", -3), "trial id -3 is negative"),
    # probe 4 (low): a clock that never moved, accepted and fitted (t stays only in part above)
    (
        "P4-low-every-t-equal",
        {},
        lambda rows: [r.__setitem__(0, 0.01) for r in rows],
        "all 3 rows of trial 0 have t = 0.01 s; expected the time since the trial began, advancing",
    ),
    (
        "P4-low-one-trial-frozen",
        {},
        lambda rows: [r.__setitem__(0, 0.5) for r in rows[6:9]],
        "all 3 rows of trial 2 have t = 0.5 s",
    ),
    # probe 5 (low): a header-only log said "no static sample to fit ... loosen --static-velocity"
    ("P5-low-header-only", {}, list.clear, "t.csv holds no rows, only its header"),
]


@pytest.mark.parametrize(
    ("kwargs", "change", "fragment"),
    [c[1:] for c in FUNCTION_CASES],
    ids=[c[0] for c in FUNCTION_CASES],
)
def test_identify_refuses_before_any_file(tmp_path, kwargs, change, fragment):
    path = _write(tmp_path / "t.csv", _rows(change))
    with pytest.raises(ValueError) as caught:  # IdentificationError, or a UsageError
        identify(path, out=tmp_path / "o", **kwargs)
    message = str(caught.value)
    assert fragment in message and "\n" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"link_lengths": (1e-3, 10.0)},
        {"joint_stiffness": 1e9},
        {"static_velocity": 0.5},
        {"models": ["linear", "distance"]},
    ],
    ids=[
        "link-lengths-at-the-bounds",
        "stiffness-at-the-bound",
        "velocity-at-the-bound",
        "two-models",
    ],
)
@pytest.mark.filterwarnings("ignore::softrigid.experiments.identify.IdentificationWarning")
def test_the_bounds_themselves_are_accepted(tmp_path, kwargs):
    path = _write(tmp_path / "t.csv", _rows())
    fits, summary = identify(path, out=tmp_path / "o", **kwargs)
    assert list(fits) == kwargs.get("models", ["linear", "distance", "rejection", "neo_hookean"])
    assert (tmp_path / "o" / "run.yml").exists()


def _coarse_clock(rows):
    """t = 0, 0, 0.02 in every trial: a logger's coarse clock repeats a t but advances."""
    for r in rows[1::3]:
        r[0] = 0.0


def test_rows_in_time_order_with_equal_times_are_a_trial(tmp_path):
    """t may stay for a few rows (a logger's coarse clock); going back, or never moving over a
    whole trial, is refused."""
    path = _write(tmp_path / "t.csv", _rows(_coarse_clock))
    fits, _ = identify(path, models=["linear"])
    assert fits["linear"].coupling_stiffness == pytest.approx(0.25, rel=0.02)


@pytest.mark.parametrize("record", [False, True], ids=["by-its-name", "by-its-record"])
def test_a_collect_runs_partial_log_is_fitted_with_a_warning(tmp_path, record):
    from softrigid.experiments.run_record import write_run_record

    path = _write(tmp_path / "k.partial-abc123.csv", _rows())
    if record:
        path = path.rename(tmp_path / "k.csv")  # the name says nothing: the record does
        write_run_record(path, "collect", finished=False, outputs=[path])
    _, summary = identify(path, models=["linear"])
    assert any("partial log of a collect run that did not finish" in w for w in summary["warnings"])


def test_a_finished_log_has_no_partial_warning(tmp_path):
    from softrigid.experiments.run_record import write_run_record

    path = _write(tmp_path / "k.csv", _rows())
    write_run_record(path, "collect", outputs=[path])
    _, summary = identify(path, models=["linear"])
    assert not any("partial" in w for w in summary["warnings"])


def _write_with_set_points(path: pathlib.Path, set_points) -> pathlib.Path:
    """The rows of :func:`_rows` with collect's ``set_point`` column (one value per row)."""
    rows = _rows()
    lines = [
        HEADER + ",set_point",
        *(
            ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in r) + f",{sp:g}"
            for r, sp in zip(rows, set_points, strict=True)
        ),
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_p4_a_set_point_that_changes_inside_a_trial_is_refused(tmp_path):
    """Probe 4 (low): collect writes one set point per trial; one that changes within a trial
    (two trials under one id) was accepted without a word."""
    per_trial = [float(q) for q in np.linspace(-1.0, 1.0, 12) for _ in range(3)]
    moved = list(per_trial)
    moved[4] = 0.7
    path = _write_with_set_points(tmp_path / "t.csv", moved)
    with pytest.raises(ValueError) as caught:
        identify(path, out=tmp_path / "o", models=["linear"])
    assert (
        f"in trial 1, set_point changes from {per_trial[3]:g} to 0.7 rad at t = 0.01 s; a trial "
        "holds one set point"
    ) in str(caught.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
    good = _write_with_set_points(tmp_path / "good.csv", per_trial)
    fits, _ = identify(good, models=["linear"])
    assert fits["linear"].coupling_stiffness == pytest.approx(0.25, rel=0.02)


@pytest.mark.parametrize(
    ("text", "why"),
    [("format: [1\n", "is not valid YAML"), ("just: text\n", "has no integer 'format' key")],
    ids=["P4-low-record-bad-yaml", "P4-low-record-not-a-record"],
)
def test_p4_a_broken_run_record_beside_the_log_is_named(tmp_path, text, why):
    """Probe 4 (low): a k.run.yml that cannot be read was skipped without a word."""
    from softrigid.experiments.identify import IdentificationWarning
    from softrigid.experiments.run_record import record_path

    path = _write(tmp_path / "k.csv", _rows())
    record_path(path).write_text(text)
    with pytest.warns(IdentificationWarning, match="the run record beside .*k.csv cannot be read"):
        _, summary = identify(path, models=["linear"])
    (line,) = [w for w in summary["warnings"] if "run record beside" in w]
    assert why in line and "fix or remove" in line and "\n" not in line


def test_p5_a_header_only_log_is_refused_as_one_from_the_command_line(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path / "t.csv", [])
    assert main(["identify", "t.csv", "--out", "o"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        "softrigid identify: error: t.csv holds no rows, only its header; a trial log has one "
        "row per control step (softrigid collect writes one)"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
