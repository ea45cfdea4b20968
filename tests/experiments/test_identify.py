"""Identification of the coupling models from trial logs (paper section "Model Validation")."""

from __future__ import annotations

import json
import math
import re
import subprocess
import warnings

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from softrigid.experiments.collect import collect
from softrigid.experiments.identify import (
    IdentificationError,
    IdentificationWarning,
    identify,
    write_model_file,
)
from softrigid.experiments.run_record import read_run_record
from softrigid.hardware.trial_log import (
    COLUMNS,
    TrialData,
    TrialLog,
    TrialLogError,
    load_trials,
)

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("identify")

MODELS = ("linear", "distance", "rejection", "neo_hookean")
NEGATIVE_SPRING = "ignore:.*negative spring:softrigid.experiments.identify.IdentificationWarning"


@pytest.fixture(scope="module")
def trial_logs(tmp_path_factory):
    """Simulated trials of every plant model, without and with measurement noise."""
    root = tmp_path_factory.mktemp("trials")
    logs = {}
    for model in MODELS:
        for noise in (0.0, 1.0):
            path = root / f"{model}-{noise}.csv"
            collect(
                "softrigid/Testbed-v0",
                trials=30,
                out=path,
                env_kwargs={"coupling": model},
                noise_q=2e-3 * noise,
                noise_tau=5e-3 * noise,
                seed=1,
                progress=False,
            )
            logs[model, noise] = path
    return logs


@pytest.mark.filterwarnings(NEGATIVE_SPRING)  # the wrong models on the neo-Hookean plant
@pytest.mark.parametrize("model", MODELS)
def test_each_model_recovers_its_own_stiffness(trial_logs, model):
    fits, summary = identify(trial_logs[model, 0.0])
    params = gym.make("softrigid/Testbed-v0", coupling=model).unwrapped.model.couplings[0]
    fit = fits[model]
    assert fit.k == pytest.approx(params.k, rel=0.01)
    assert fit.coupling_stiffness == pytest.approx(0.25, rel=0.01)
    assert fit.k_d1 == pytest.approx(0.05, rel=0.02)
    # the true model explains the data best (the range, +-1.2 rad with held trials, tells them apart)
    assert max(fits.values(), key=lambda f: f.r2).model == model
    assert fit.r2 > 0.999 and fit.r2_cv > 0.999
    assert summary["excluded_non_static"] > 0  # counted, not silently dropped


@pytest.mark.filterwarnings(NEGATIVE_SPRING)  # the wrong models on the neo-Hookean plant
@pytest.mark.parametrize("model", MODELS)
def test_with_noise_the_estimate_lies_within_its_standard_error_band(trial_logs, model):
    fits, _ = identify(trial_logs[model, 1.0])
    true_k = gym.make("softrigid/Testbed-v0", coupling=model).unwrapped.model.couplings[0].k
    fit = fits[model]
    assert abs(fit.k - true_k) < 4 * fit.k_se  # 4 sigma: this test must not flake
    assert fit.k_se > 0 and abs(fit.k - true_k) / true_k < 0.05


def test_rejection_fails_at_large_angles_and_agrees_when_restricted(trial_logs):
    wide, _ = identify(trial_logs["linear", 0.0])
    narrow, summary = identify(trial_logs["linear", 0.0], delta_max=0.3)
    assert wide["rejection"].r2 < wide["linear"].r2 - 0.05  # its periodicity shows at large delta
    assert narrow["rejection"].r2 > 0.99  # close to the others within a small range
    assert abs(narrow["rejection"].r2 - narrow["linear"].r2) < 0.01
    assert summary["excluded_delta_range"] > 0


def test_fixed_joint_stiffness_option(trial_logs):
    fits, summary = identify(trial_logs["linear", 0.0], joint_stiffness=0.05, models=["linear"])
    assert fits["linear"].k == pytest.approx(0.25, rel=1e-3) and fits["linear"].k_d1 == 0.05
    assert fits["linear"].k_d1_se is None and summary["joint_stiffness"] == 0.05
    zero, _ = identify(trial_logs["linear", 0.0], joint_stiffness=0.0, models=["linear"])
    assert zero["linear"].r2 < fits["linear"].r2  # the spring's torque now goes unexplained


@pytest.mark.filterwarnings(NEGATIVE_SPRING)  # the wrong models on the neo-Hookean plant
def test_round_trip_collect_identify_make(trial_logs, tmp_path):
    fits, _ = identify(trial_logs["neo_hookean", 0.0], out=tmp_path)
    data = json.loads((tmp_path / "identify.json").read_text())
    assert set(data) == set(MODELS)
    assert {"k", "k_se", "coupling_stiffness", "r2", "r2_cv", "rmse"} <= set(data["neo_hookean"])
    assert (tmp_path / "identify.png").stat().st_size > 10_000
    env = gym.make(
        "softrigid/Testbed-v0",
        coupling="neo_hookean",
        model=str(tmp_path / "fitted-neo_hookean.toml"),
    )
    element = env.unwrapped.model.couplings[0]
    assert element.k * element.model.ddphi0 == pytest.approx(0.25, rel=0.01)
    assert env.unwrapped.params.joint_stiffness[0] == pytest.approx(0.05, rel=0.02)
    assert env.unwrapped.params.joint_stiffness[1] == pytest.approx(
        0.05, rel=0.05
    )  # from the free trials


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,q1,q2,dq1,dq2,tau,trial\n0,0,0,0,0,0,0\n", r"missing column\(s\) held"),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0,abc,0,0,0,0,0\n",
            r"row 2, column q2: 'abc' is not a number",
        ),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0,0,0,0,nan,0,0\n",
            r"row 2, column tau: nan is not finite",
        ),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0,0,0,0,0,2,0\n",
            r"row 2, column held: expected 0 or 1",
        ),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0.1,0,0,0,0.1,0,0\n0,0.2,0,0,0,0.2,0,1\n",
            r"2 static sample\(s\) for 2 parameter",
        ),
        ("", r"is empty"),
        (
            b"\xef\xbb\xbft,q1,q2,dq1,dq2,tau,held,trial\n0,0,0,0,0,0,0,0\n",
            r"bad.csv starts with a UTF-8 byte-order mark",
        ),
        (b"\xff\xfet\x00,\x00q\x001\x00", r"bad.csv is UTF-16 text"),
        (
            b"t,q1,q2\n\x00\x9c\xfe\x01",
            r"bad.csv is not a text CSV file: byte 9 \(0x9c\) is not utf-8",
        ),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n"
            + "0,0.5,0,0,0,0.1,1,0\n0,0.5,0,0,0,0.1,1,1\n0,-0.5,0,0,0,0.1,0,2\n",
            r"tau is 0.1 N m in every static sample",
        ),
        ("t,q1,q2,dq1,dq2,tau,held,trial\n0,0.5,0,1,0,0.1,1,0\n", r"no static sample to fit"),
    ],
)
def test_bad_input_is_a_clear_error(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(IdentificationError, match=message):
        identify(path, out=tmp_path / "id")
    assert not (tmp_path / "id").exists()  # nothing written


def test_unknown_model_and_missing_file(tmp_path, trial_logs):
    with pytest.raises(IdentificationError, match="'hookean' is not a coupling model"):
        identify(trial_logs["linear", 0.0], models=["hookean"])
    with pytest.raises(IdentificationError, match="cannot read trial log .*nope.csv"):
        identify(tmp_path / "nope.csv")


def test_commands(tmp_path):
    collect_argv = [
        "softrigid",
        "collect",
        "softrigid/Testbed-v0",
        "--trials",
        "10",
        "--out",
        str(tmp_path / "t.csv"),
        "--env-kwargs",
        "coupling=distance",
        "--seed",
        "3",
    ]
    subprocess.run(collect_argv, check=True, capture_output=True)
    identify_argv = [
        "softrigid",
        "identify",
        str(tmp_path / "t.csv"),
        "--out",
        str(tmp_path / "id"),
    ]
    out = subprocess.run(identify_argv, check=True, capture_output=True, text=True)
    assert "excluded as non-static" in out.stdout and "distance" in out.stdout.splitlines()[3]

    collected = read_run_record(tmp_path / "t.run.yml")
    assert collected["command"] == "collect" and collected["argv"] == collect_argv
    assert collected["env_id"] == "softrigid/Testbed-v0"
    assert collected["env_kwargs"] == {"coupling": "distance"}
    assert collected["gains"] == {"K_P": 1.0, "K_D": 0.05}  # the protocol's PD
    assert collected["seed"] == 3 and collected["seeds"] == list(range(3, 13))
    assert collected["args"]["trials"] == 10 and collected["args"]["angle_range"] == [-1.2, 1.2]
    assert collected["outputs"] == ["t.csv"] and collected["duration_s"] > 0
    assert collected["versions"]["numpy"] == np.__version__
    assert collected["versions"]["gymnasium"] == gym.__version__

    identified = read_run_record(tmp_path / "id")
    assert identified["command"] == "identify" and identified["argv"] == identify_argv
    # the env that made the data, from the trial log's own record
    assert identified["env_id"] == "softrigid/Testbed-v0"
    assert identified["env_kwargs"] == {"coupling": "distance"}
    assert identified["inputs"] == {
        "trials": str(tmp_path / "t.csv"),
        "trials_record": str(tmp_path / "t.run.yml"),
    }
    assert identified["gains"] is None and identified["seed"] == 0 and identified["seeds"] == []
    assert identified["args"]["models"] == ["linear", "distance", "rejection", "neo_hookean"]
    assert identified["args"]["folds"] == 5 and identified["args"]["static_velocity"] == 0.01
    assert "identify.json" in identified["outputs"]
    assert "fitted-distance.toml" in identified["outputs"]
    assert all((tmp_path / "id" / f).is_file() for f in identified["outputs"])
    assert identified["versions"] == collected["versions"]
    assert identified["git_commit"] == collected["git_commit"]
    bad = subprocess.run(
        ["softrigid", "identify", str(tmp_path / "missing.csv")], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "cannot read trial log" in bad.stderr


def test_identify_of_a_log_without_a_record(tmp_path, trial_logs):
    """A trial log from elsewhere (no run record beside it): env id and kwargs are unknown."""
    path = tmp_path / "foreign.csv"
    path.write_text(trial_logs["linear", 0.0].read_text())
    identify(path, models=["linear"], out=tmp_path / "id", argv=["x"])
    record = read_run_record(tmp_path / "id" / "run.yml")
    assert record["env_id"] is None and record["env_kwargs"] is None
    assert record["inputs"] == {"trials": str(path), "trials_record": None}
    assert record["argv"] == ["x"] and record["args"]["models"] == ["linear"]


def test_trial_log_reader_reads_what_the_writer_writes(tmp_path):
    path = tmp_path / "sub" / "log.csv"
    rng = np.random.default_rng(5)
    rows = []
    with TrialLog(path, extra_columns=("set_point", "note")) as log:
        assert not log.closed
        for i in range(7):
            row = {
                "t": np.float64(0.01 * (i + 1)),
                "q1": float(rng.normal()),
                "q2": np.float32(rng.normal()),
                "dq1": rng.normal() * 1e-9,
                "dq2": -rng.normal() * 1e7,
                "tau": 1 / 3,
                "held": bool(i % 2),
                "trial": np.int64(i // 3),
            }
            log.write(**row, set_point=0.5)
            rows.append(row)
        assert log.rows == 7
    assert log.closed
    log.close()  # closing twice is fine
    data = load_trials(path)
    assert isinstance(data, TrialData) and len(data) == 7 and data.path == str(path)
    for c in COLUMNS:
        expected = np.array([float(r[c]) for r in rows])
        np.testing.assert_array_equal(getattr(data, c), expected)  # exact: floats round-trip
    np.testing.assert_array_equal(data.held, [0, 1, 0, 1, 0, 1, 0])
    chosen = data.select(data.held == 1)
    np.testing.assert_array_equal(chosen.trial, [0, 1, 1])
    assert path.read_text().splitlines()[0] == "t,q1,q2,dq1,dq2,tau,held,trial,set_point,note"
    with pytest.raises(ValueError, match="trial log row misses held, trial"):
        TrialLog(tmp_path / "other.csv").write(t=0, q1=0, q2=0, dq1=0, dq2=0, tau=0)


def test_trial_log_reader_errors_name_the_row(tmp_path):
    import softrigid.experiments.identify as identify_module

    # one reader: identify re-exports the trial-log module's
    assert identify_module.load_trials is load_trials and identify_module.TrialData is TrialData
    path = tmp_path / "bad.csv"
    path.write_text("t,q1,q2,dq1,dq2,tau,held,trial\n0,0,0,0,0,0,0,0\n\n0,0,0,0,0,0,2,0\n")
    with pytest.raises(TrialLogError, match=r"row 4, column held: expected 0 or 1, got '2'"):
        load_trials(path)
    with pytest.raises(IdentificationError, match=r"row 4, column held"):
        identify(path)
    with pytest.raises(TrialLogError, match="cannot read trial log"):
        load_trials(tmp_path / "nope.csv")


def _with_column(source, path, name, change) -> object:
    """A copy of the trial log ``source`` at ``path`` with each cell of column ``name`` replaced by
    ``change(cell)`` (text to text)."""
    lines = source.read_text().splitlines()
    col = lines[0].split(",").index(name)

    def changed(line: str) -> str:
        cells = line.split(",")
        cells[col] = change(cells[col])
        return ",".join(cells)

    path.write_text("\n".join([lines[0], *map(changed, lines[1:])]) + "\n")
    return path


@pytest.mark.filterwarnings(NEGATIVE_SPRING)
def test_trial_ids_are_read_as_integers(trial_logs, tmp_path):
    """Ids above 2**53 (written as integers) were read as floats, and neighbours merged into
    one trial (refused as "a single trial"); they are int64 now, and the fit is the same as
    with small ids. A float id beyond 2**53, inexact, is refused."""
    source = trial_logs["linear", 1.0]
    big = _with_column(source, tmp_path / "big.csv", "trial", lambda v: str(2**60 + int(v)))
    data = load_trials(big)
    assert data.trial.dtype == np.int64
    assert len(np.unique(data.trial)) == len(np.unique(load_trials(source).trial)) == 30
    fits, summary = identify(big)
    small, _ = identify(source)
    assert summary["trials"] == 30
    assert fits["linear"].k == small["linear"].k and fits["linear"].r2_cv == small["linear"].r2_cv
    assert float(2**60) == float(2**60 + 1)  # as floats, neighbouring ids were one


def test_a_fit_of_absurd_magnitude_names_what_overflowed(trial_logs, tmp_path):
    """tau x 1e200: the sums of squares overflow. Was: 2 numpy RuntimeWarnings with their source
    lines, and "the fit is not finite (k = 2.5e+199, ...)" showing finite numbers."""
    source = trial_logs["linear", 1.0]
    huge = _with_column(source, tmp_path / "huge.csv", "tau", lambda v: repr(float(v) * 1e200))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # numpy's overflow warnings: none
        warnings.simplefilter("ignore", IdentificationWarning)
        fits, summary = identify(huge)
    assert summary["ranking"] == []
    for fit in fits.values():
        assert not fit.fitted
        assert "the residual sum of squares" in fit.problems[0] and "overflow" in fit.problems[0]
        assert "check the units of the tau column" in fit.problems[0]


# ---------------------------------------------------------------- data that cannot determine a fit
def _subset(source, tmp_path, name, keep) -> object:
    """A trial log of the rows of ``source`` that ``keep(held, trial)`` selects."""
    lines = source.read_text().splitlines()
    header = lines[0].split(",")
    h, tr = header.index("held"), header.index("trial")
    rows = [r for r in lines[1:] if keep(int(r.split(",")[h]), int(r.split(",")[tr]))]
    path = tmp_path / f"{name}.csv"
    path.write_text("\n".join([lines[0], *rows]) + "\n")
    return path


@pytest.mark.parametrize(
    ("plant", "noise", "keep", "joint_stiffness", "fragment"),
    [
        # the case: held-only, linear k = k_d1 = 0.150 with SE 1.5e-6 and R^2 = 1
        ("linear", 0.0, lambda held, trial: held == 1, None, "add trials with link 2 free"),
        ("linear", 1.0, lambda held, trial: held == 1, None, "condition number of [delta, q1] 7"),
        ("neo_hookean", 1.0, lambda held, trial: held == 1, None, "link 2 held (q2 from -0.0"),
        ("linear", 0.0, lambda held, trial: held == 0, None, "add trials with link 2 held"),
        ("linear", 1.0, lambda held, trial: held == 0, None, "or fix k_d1 with --joint-stiffness"),
        ("linear", 0.0, lambda held, trial: trial == 3, None, "add trials at other set points"),
        (
            "linear",
            1.0,
            lambda held, trial: trial == 3,
            0.05,
            "from a single trial (one set point)",
        ),
    ],
    ids=["held", "held-noisy", "held-neo", "free", "free-noisy", "one-trial", "one-trial-fixed"],
)
def test_unidentifiable_data_is_refused_and_nothing_is_written(
    trial_logs, tmp_path, plant, noise, keep, joint_stiffness, fragment
):
    path = _subset(trial_logs[plant, noise], tmp_path, "subset", keep)
    with pytest.raises(IdentificationError) as err:
        identify(path, joint_stiffness=joint_stiffness, out=tmp_path / "id")
    assert fragment in str(err.value)
    assert not (tmp_path / "id").exists()


def test_the_same_held_only_data_with_a_known_spring_fits(trial_logs, tmp_path):
    """With k_d1 fixed the held trials determine k; k_d2 (no free samples) is not made up."""
    path = _subset(trial_logs["linear", 1.0], tmp_path, "held", lambda held, trial: held == 1)
    with pytest.warns(IdentificationWarning, match="k_d2 is not identified"):
        fits, summary = identify(path, models=["linear"], joint_stiffness=0.05, out=tmp_path / "id")
    assert fits["linear"].coupling_stiffness == pytest.approx(0.25, rel=0.02)
    assert fits["linear"].k_d2 is None and summary["condition_number"] is None
    text = (tmp_path / "id" / "fitted-linear.toml").read_text()
    assert "k_d2 was not identified" in text and "joint_stiffness = [0.05, 0.05]" in text


def test_the_cli_refuses_free_only_trials_with_exit_2(trial_logs, tmp_path):
    path = _subset(trial_logs["linear", 0.0], tmp_path, "free", lambda held, trial: held == 0)
    out = subprocess.run(
        ["softrigid", "identify", str(path), "--out", str(tmp_path / "id")],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "link 2 free" in out.stderr and "add trials with link 2 held" in out.stderr
    assert not (tmp_path / "id").exists()


def _near_collinear_log(path):
    """Link 2 held by hand near 0.8 q1 in every trial: [delta, q1] nearly dependent."""
    rows = ["t,q1,q2,dq1,dq2,tau,held,trial"]
    for i, q1 in enumerate(np.linspace(-1.0, 1.0, 12)):
        q2 = 0.8 * q1 + 0.01 * (-1) ** i
        tau = 0.05 * q1 + 0.25 * (q1 - q2)
        for j in range(3):
            rows.append(f"{0.01 * j},{q1},{q2},0,0,{tau + 1e-4 * (j - 1)},1,{i}")
    path.write_text("\n".join(rows) + "\n")
    return path


def test_near_collinear_data_gives_a_result_with_a_warning_and_its_condition_number(tmp_path):
    from softrigid.experiments.identify import COND_ERROR, COND_WARN

    path = _near_collinear_log(tmp_path / "near.csv")
    out = subprocess.run(
        ["softrigid", "identify", str(path), "--models", "linear", "--out", str(tmp_path / "id")],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert "softrigid identify: warning: near-collinear data (condition number of [delta, q1]" in (
        out.stderr
    )
    fit = json.loads((tmp_path / "id" / "identify.json").read_text())["linear"]
    summary = json.loads((tmp_path / "id" / "identify-summary.json").read_text())
    assert COND_WARN < summary["condition_number"] < COND_ERROR
    assert COND_WARN < fit["condition_number"] < COND_ERROR
    assert any("near-collinear" in w for w in summary["warnings"])
    assert fit["coupling_stiffness"] == pytest.approx(0.25, rel=0.05)
    assert fit["parameter_file"] == "fitted-linear.toml"


def test_a_model_with_a_negative_spring_gets_no_parameter_file(trial_logs, tmp_path):
    """On a neo-Hookean plant the linear model fits k_d1 < 0: reported, warned, never clipped."""
    with pytest.warns(IdentificationWarning) as caught:
        fits, _ = identify(trial_logs["neo_hookean", 0.0], out=tmp_path)
    texts = [str(w.message) for w in caught]
    assert any(re.match(r"linear: fitted k_d1 = -0.1\d+ N m/rad < 0", t) for t in texts), texts
    assert fits["linear"].k_d1 < 0 and fits["linear"].problems
    data = json.loads((tmp_path / "identify.json").read_text())
    assert data["linear"]["parameter_file"] is None and data["linear"]["problems"]
    assert data["neo_hookean"]["parameter_file"] == "fitted-neo_hookean.toml"
    assert not (tmp_path / "fitted-linear.toml").exists()
    assert "fitted-linear.toml" not in read_run_record(tmp_path)["outputs"]
    with pytest.raises(IdentificationError, match="not physical"):
        write_model_file(fits["linear"], tmp_path / "x.toml")
    assert not (tmp_path / "x.toml").exists()


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ({"coupling_stiffness": -0.1}, "coupling_stiffness = -0.1: expected N m/rad > 0"),
        ({"coupling_stiffness": 0.0}, "coupling_stiffness = 0.0"),
        ({"coupling_stiffness": math.nan}, "coupling_stiffness = nan"),
        ({"k_d1": -0.01}, "k_d1 = -0.01"),
        ({"k_d2": math.inf}, "k_d2 = inf"),
        ({"problems": ("fitted k_d1 < 0",)}, "not physical"),
    ],
)
def test_the_parameter_file_is_never_clipped(tmp_path, trial_logs, change, fragment):
    import dataclasses

    fits, _ = identify(trial_logs["linear", 0.0], models=["linear"])
    bad = dataclasses.replace(fits["linear"], **change)
    with pytest.raises(IdentificationError, match=re.escape(fragment)):
        write_model_file(bad, tmp_path / "f.toml")
    assert not (tmp_path / "f.toml").exists()


def test_cross_validation_that_cannot_run_says_so(trial_logs, tmp_path):
    """Two trials, one free and one held: the fit is determined, but a fold trained on one trial
    is not; r2_cv is NaN with a warning, never silently."""
    free_trial = held_trial = None
    for line in trial_logs["linear", 1.0].read_text().splitlines()[1:]:
        cells = line.split(",")
        if cells[6] == "0" and free_trial is None and abs(float(cells[-1])) > 0.5:
            free_trial = int(cells[7])
        if cells[6] == "1" and held_trial is None and abs(float(cells[-1])) > 0.5:
            held_trial = int(cells[7])
    path = _subset(
        trial_logs["linear", 1.0], tmp_path, "two", lambda h, t: t in (free_trial, held_trial)
    )
    with pytest.warns(IdentificationWarning) as caught:
        fits, summary = identify(path, models=["linear"])
    texts = [str(w.message) for w in caught]
    assert any("no cross-validated R^2: fold 1/2" in t for t in texts)
    assert any("with 2 folds (one trial each)" in t for t in texts)
    assert math.isnan(fits["linear"].r2_cv) and summary["folds"] == 2


def test_r2_is_the_textbook_formula_around_the_mean_of_the_data(tmp_path):
    """R^2 = 1 - SS_res / SS_tot, SS_tot about the mean of the measured tau, on a bias the model
    (no intercept) cannot fit, worked by hand: tau = 0.25 q1 + 0.05 at q1 = 0.1 ... 0.4, link 2
    held at 0, k_d1 fixed at 0, the linear model (phi'(delta) = delta).

    k = sum(q tau) / sum(q^2) = 0.25 + 0.05 * 1.0 / 0.3 = 5/12; residuals 0.05 - q/6 =
    (1/30, 1/60, 0, -1/60), SS_res = 1/600; tau = (0.075, 0.1, 0.125, 0.15) about its mean 0.1125,
    SS_tot = 1/320; R^2 = 1 - 320/600 = 7/15. About the mean of the fitted values instead
    (k * mean(q) = 0.1042) it would be 0.510: a fit with an intercept cannot tell them apart, this
    one can."""
    rows = [f"0,{q},0,0,0,{0.25 * q + 0.05},1,{i}" for i, q in enumerate((0.1, 0.2, 0.3, 0.4))]
    path = tmp_path / "bias.csv"
    path.write_text("t,q1,q2,dq1,dq2,tau,held,trial\n" + "\n".join(rows) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentificationWarning)  # k_d2 not identified, 4 folds
        fits, _ = identify(path, models=["linear"], joint_stiffness=0.0)
    fit = fits["linear"]
    assert fit.k == pytest.approx(5 / 12, rel=1e-12)
    assert fit.rmse == pytest.approx(math.sqrt(1 / 600 / 4), rel=1e-12)
    assert fit.r2 == pytest.approx(7 / 15, rel=1e-12)


# ------------------------------------------------------------- every model reported, physical ranked
def _held_at_varying_angles_log(path, held_angles):
    """Static samples of a neo-Hookean testbed (coupling_stiffness 0.25, k_d1 = k_d2 = 0.05) by
    the paper's protocol: link 2 free, or held by hand at each of ``held_angles`` (rad), at nine
    set points over +-1.2 rad; three samples per trial with 0.1 mN m of torque noise."""
    from scipy.optimize import brentq
    from softrigid.envs.coupling import make_coupling

    law = make_coupling("neo_hookean", 0.08, 0.08)
    k, k_d1, k_d2 = 0.125, 0.05, 0.05

    def coupling(delta):
        return k * float(law.dphi(np.array([delta]))[0])

    rows, trial = ["t,q1,q2,dq1,dq2,tau,held,trial"], 0
    for q1 in np.linspace(-1.2, 1.2, 9):
        free_q2 = brentq(lambda q2, q1=q1: k_d2 * q2 - coupling(q1 - q2), q1 - 1.5, q1 + 1.5)
        for held, q2 in [(0, free_q2), *((1, a) for a in held_angles)]:
            tau = k_d1 * q1 + coupling(q1 - q2)
            rows += [
                f"{0.01 * j},{q1},{q2},0,0,{tau + 1e-4 * (j - 1)},{held},{trial}" for j in range(3)
            ]
            trial += 1
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.filterwarnings("ignore::softrigid.experiments.identify.IdentificationWarning")
def test_held_trials_at_varying_angles_report_every_model_and_rank_the_physical_ones(tmp_path):
    """The issue's case: held at -0.3, 0 and 0.3 rad, the rejection model fits k < 0. It used to
    abort the whole comparison; now it is a row marked not physical, without a parameter file."""
    path = _held_at_varying_angles_log(tmp_path / "held.csv", (-0.3, 0.0, 0.3))
    fits, summary = identify(path, out=tmp_path / "id")
    assert set(fits) == set(MODELS)
    rejection = fits["rejection"]
    assert rejection.fitted and not rejection.physical and rejection.k < 0
    assert any("fitted k = " in p and "<= 0" in p for p in rejection.problems)
    assert math.isfinite(rejection.r2)  # its statistics are part of the comparison
    assert fits["neo_hookean"].physical and fits["neo_hookean"].coupling_stiffness == pytest.approx(
        0.25, rel=1e-3
    )
    assert summary["ranking"][0] == "neo_hookean" and "rejection" not in summary["ranking"]
    assert set(summary["not_physical"]) == {m for m in MODELS if not fits[m].physical}
    data = json.loads((tmp_path / "id" / "identify.json").read_text())
    assert data["rejection"]["physical"] is False and data["rejection"]["parameter_file"] is None
    assert data["rejection"]["rank"] is None and data["neo_hookean"]["rank"] == 1
    assert list(data) == [*summary["ranking"], *summary["not_physical"]]  # ranked, then the rest
    assert not (tmp_path / "id" / "fitted-rejection.toml").exists()
    assert (tmp_path / "id" / "fitted-neo_hookean.toml").is_file()
    # again into the same folder, over an earlier run that had a rejection parameter file
    (tmp_path / "id" / "fitted-rejection.toml").write_text("coupling_stiffness = 0.3\n")
    identify(path, out=tmp_path / "id", force=True)
    assert not (tmp_path / "id" / "fitted-rejection.toml").exists()  # it would contradict
    cli = subprocess.run(
        ["softrigid", "identify", str(path), "--out", str(tmp_path / "cli")],
        capture_output=True,
        text=True,
    )
    assert cli.returncode == 0, cli.stderr
    row = next(line for line in cli.stdout.splitlines() if line.startswith("rejection"))
    assert row.endswith(" *") and "rejection: fitted k = " in cli.stderr


@pytest.mark.filterwarnings("ignore::softrigid.experiments.identify.IdentificationWarning")
def test_no_physical_model_is_a_failed_check_with_every_row_reported(tmp_path):
    """Held at +-0.5 rad the neo-Hookean samples leave its valid range (not fitted) and the other
    models fit k <= 0 or a negative spring: the comparison is written, no parameter file, rc 1."""
    path = _held_at_varying_angles_log(tmp_path / "held.csv", (-0.5, 0.5))
    with pytest.warns(IdentificationWarning, match="no model gives physical parameters"):
        fits, summary = identify(path)
    assert summary["ranking"] == [] and set(summary["not_physical"]) == set(MODELS)
    neo = fits["neo_hookean"]
    assert not neo.fitted and math.isnan(neo.k) and "outside its valid range" in neo.problems[0]
    cli = subprocess.run(
        ["softrigid", "identify", str(path), "--out", str(tmp_path / "id")],
        capture_output=True,
        text=True,
    )
    assert cli.returncode == 1, cli.stderr
    assert "no model gives physical parameters" in cli.stdout and "Traceback" not in cli.stderr
    written = sorted(p.name for p in (tmp_path / "id").iterdir())
    assert written == ["identify-summary.json", "identify.json", "identify.png", "run.yml"]
    data = json.loads((tmp_path / "id" / "identify.json").read_text())
    assert data["neo_hookean"]["fitted"] is False and data["neo_hookean"]["k"] is None
    assert all(data[m]["parameter_file"] is None for m in MODELS)
