"""Cross-cutting: `softrigid sweep` refuses a sweep file, or a sweep folder to resume, that would run something
other than it says (issue 20's second probe, one row each): exit 2, one line naming the file and
what is accepted, nothing written; and `--resume` keeps only records that belong to the sweep."""

from __future__ import annotations

import json
from datetime import datetime, timezone

import pytest
import yaml
from softrigid.experiments.cli import main
from softrigid.experiments.strict_yaml import load_unique
from softrigid.experiments.sweep import read_results, validate_sweep
from softrigid.experiments.sweep.results import _record, repair_results
from softrigid.experiments.sweep.spec import expand_trials

# one worker runs every Ray test (a cluster and local instances side by side on 2 cores are slow
# to start and to schedule): pytest-xdist's loadgroup
pytestmark = pytest.mark.xdist_group("ray")

JOB = {
    "env_id": "softrigid/Finger-v0",
    "episodes": 1,
    "seed": 0,
    "env_kwargs": {"max_episode_steps": 20},
    "trial_plots": False,
}
SWEEP_TEXT = """\
job:
  evaluate:
    env_id: softrigid/Finger-v0
    episodes: 1
    env_kwargs: {max_episode_steps: 20}
    trial_plots: false
axes:
  - {field: gains.K_P, values: [1, 2]}
plots: false
"""
TRAIN_JOB = "  train: {env_id: softrigid/Finger-v0, timesteps: 128, n_envs: 2,\n"
TRAIN_JOB += "          overrides: {n_steps: 64, batch_size: 64}}\n"


def _axes(*axes: str) -> str:
    return "axes:\n" + "".join(f"  - {a}\n" for a in axes)


# (the sweep file's text, a part of the one-line message). Each ran the same trial twice, ran
# something other than the file's first key, or failed with a traceback or an unnamed file.
REFUSED_FILES = [
    # S4: values equal once normalised: dicts deeply (numbers as numbers), algorithm names
    (
        SWEEP_TEXT.replace("gains.K_P, values: [1, 2]", "gains, values: [{K_P: 1}, {K_P: 1.0}]"),
        "{'K_P': 1.0} is there twice (as {'K_P': 1} before)",
    ),
    (
        SWEEP_TEXT.replace(
            "values: [1, 2]",
            "values: [1, 2]}\n  - {field: env_kwargs, values: "
            "[{model: {coupling_stiffness: 2}}, {model: {coupling_stiffness: 2.0}}]",
        ),
        "axes[1].values (env_kwargs): {'model': {'coupling_stiffness': 2.0}} is there twice",
    ),  # fmt: skip
    (
        "job:\n" + TRAIN_JOB + _axes("{field: algo, values: [ppo, PPO]}"),
        "axes[0].values (algo): 'PPO' is there twice (as 'ppo' before)",
    ),
    (
        "job:\n" + TRAIN_JOB + _axes("{field: algo, values: [a2c, A2C, ppo]}"),
        "'A2C' is there twice",
    ),
    # W1, U4 in a training trial: refused as train refuses them, before Ray
    (
        "job:\n" + TRAIN_JOB + _axes("{field: overrides.ent_coef, values: [auto, 0.0]}"),
        "trial t0000 (overrides.ent_coef=auto): hyperparams: ent_coef='auto' is for SAC and TQC",
    ),
    (
        "job:\n"
        + TRAIN_JOB.replace("n_steps: 64", "n_steps: 5000")
        + _axes("{field: seed, values: [0, 1]}"),
        "one PPO rollout is n_steps 5000 x n_envs 2 = 10,000 steps",
    ),
    # M5: a key given twice: YAML kept the last one silently
    (SWEEP_TEXT + "job:\n  evaluate: {}\n", "key 'job' given twice, lines 1 and 10"),
    (
        SWEEP_TEXT.replace("    episodes: 1\n", "    episodes: 1\n    episodes: 5\n"),
        "key 'episodes' given twice, lines 4 and 5",
    ),
    # M2 for a file: not YAML
    ("job: [\n", "not valid YAML"),
    # issue 20, probe 3. S15: episodes the evaluation cannot run (failed in every trial on Ray)
    (
        SWEEP_TEXT.replace("    episodes: 1\n", "    episodes: 1000000000\n"),
        "episodes=1000000000 is out of range; expected an integer >= 1 and <= 10000",
    ),
    # the training trial's evaluation episodes: its copies, under their own name too
    (
        "job:\n"
        + TRAIN_JOB.replace("n_envs: 2,", "n_envs: 2, eval_episodes: 1000000000,")
        + _axes("{field: seed, values: [0, 1]}"),
        "(seed=0): eval_episodes=1000000000 is out of range; expected an integer >= 1 and <= 10000",
    ),
    # M4: YAML 1.1 reads 1e9 (and 1.0e9: no signed exponent) as text; the env's "expected 2 finite number(s)" alone
    # did not say why a number was not one
    (
        SWEEP_TEXT.replace("gains.K_P, values: [1, 2]", "env_kwargs.target, values: [[1e9, 0]]"),
        "'1e9' is text to YAML; write 1.0e+9 (a YAML 1.1 float has a dot and a signed exponent)",
    ),
    (
        SWEEP_TEXT.replace("values: [1, 2]", "values: [1e300, 0.1]"),
        "'1e300' is text to YAML; write 1.0e+300",
    ),
    # issue 20, probe 4. Row 8: a gain evaluate's --kp refuses (<= 1e9) ran as a bang-bang law
    (
        SWEEP_TEXT.replace("values: [1, 2]", "values: [1.0e+300, 1.0]"),
        "(gains.K_P=1e+300): gains.K_P=1e+300 is above 1e+09; expected gains <= 1e+09",
    ),
    (
        SWEEP_TEXT.replace("gains.K_P, values: [1, 2]", "gains.K_D, values: [[1.0, 2.0e+9]]"),
        "gains.K_D=[1.0, 2000000000.0] is above 1e+09",
    ),
    # row 14: a seed numpy cannot take failed its trial on Ray (after t0000 trained)
    (
        "job:\n" + TRAIN_JOB + _axes("{field: seed, values: [0, 18446744073709551616]}"),
        "(seed=18446744073709551616): seed=18446744073709551616 is out of range; expected an "
        "integer >= 0 and <= ",
    ),
    # row 11 in a sweep: a mini-batch above the rollout (SB3 warned and used the rollout)
    (
        "job:\n"
        + TRAIN_JOB.replace("batch_size: 64", "batch_size: 1000000000")
        + _axes("{field: seed, values: [0, 1]}"),
        "hyperparams: batch_size=1,000,000,000 is above one PPO rollout (n_steps 64 x n_envs 2",
    ),
    # row 25: a sweep has no --env-kwargs option: the file's field is named
    (
        SWEEP_TEXT.replace(
            "gains.K_P, values: [1, 2]", "env_kwargs.max_episode_steps, values: [-1, 5]"
        ),
        "(env_kwargs.max_episode_steps=-1): env_kwargs.max_episode_steps=-1 is out of range",
    ),
    (
        SWEEP_TEXT.replace("max_episode_steps: 20", "max_episode_steps: 1000000000"),
        "env_kwargs.max_episode_steps=1000000000 is out of range; expected an integer >= 1 and "
        "<= 1,000,000",
    ),
    # the low list: NaN said "expected low <= high"; bounds on retries and converge_tol
    (
        SWEEP_TEXT.replace("values: [1, 2]", "random: {low: .nan, high: 2.0, n: 2}"),
        "axes[0].random.low (gains.K_P): nan is not finite; expected a finite number",
    ),
    (
        SWEEP_TEXT + "retries: 1000000000\n",
        "retries=1000000000 is out of range; expected an integer >= 0 and <= 100",
    ),
    (
        SWEEP_TEXT.replace(
            "    trial_plots: false\n", "    trial_plots: false\n    converge_tol: 1.0e+300\n"
        ),
        "converge_tol=1e+300 is out of range; expected a finite number > 0 and <= 3.14159",
    ),
]


@pytest.mark.parametrize(
    ("text", "message"), REFUSED_FILES, ids=[m.split(":")[0][:40] for _, m in REFUSED_FILES]
)
def test_a_bad_sweep_file_is_one_line_exit_2(tmp_path, capsys, text, message):
    path = tmp_path / "s.yml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert message in err, err
    assert str(path) in err, err  # the file is named
    assert not out.exists()


def test_num_cpus_is_bounded_by_the_machine(capsys):
    """Probe 4 (low): ``--num-cpus 1000000`` on 2 cores was taken ("Ray (local, 1e+06 CPUs)"): a
    local instance starts a worker a CPU. Up to the cores: silent; above: a warning; above 4x
    the cores: refused, the bound and its reason named."""
    from softrigid.experiments.checks import UsageError
    from softrigid.experiments.sweep.engine import check_num_cpus

    assert check_num_cpus(2, cores=2) == 2
    assert capsys.readouterr().err == ""
    assert check_num_cpus(3, cores=2) == 3
    assert "--num-cpus 3 is more than this machine's 2 cores" in capsys.readouterr().err
    with pytest.raises(UsageError, match=r"--num-cpus=9 is out of range; expected an integer >= 1 "
                       r"and <= 8 \(4 x this machine's 2 cores"):  # fmt: skip
        check_num_cpus(9, cores=2)
    with pytest.raises(UsageError, match="--num-cpus=1000000 is out of range"):
        check_num_cpus(1_000_000)


def test_a_sweep_with_too_many_cpus_is_refused_before_ray(tmp_path, capsys):
    path = tmp_path / "s.yml"
    path.write_text(SWEEP_TEXT)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--num-cpus", "1000000"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "--num-cpus=1000000 is out of range; expected an integer >= 1 and <= " in err, err
    assert not out.exists()


def test_a_binary_sweep_file_is_named(tmp_path, capsys):
    """M4: was "'utf-8' codec can't decode byte 0xff in position 0" without the file's name."""
    path = tmp_path / "binary.yml"
    path.write_bytes(b"\xff\xfe\x00j\x00o\x00b")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"sweep file {path} is not a text file" in err, err
    assert not (tmp_path / "out").exists()


def test_distinct_values_stay_distinct():
    """The normalisation merges only what a trial sees as one value."""
    sweep = yaml.safe_load(SWEEP_TEXT)
    sweep["axes"] = [
        {"field": "gains", "values": [{"K_P": 1}, {"K_P": 1.5}, {"K_P": 1, "K_D": 1}]},
        {"field": "seed", "values": [0, 1]},
    ]
    assert len(expand_trials(validate_sweep(sweep))) == 6


def test_load_unique_reads_what_safe_load_reads():
    """Merge keys (the zoo's ``<<: *default``) are YAML's own override, not a duplicate."""
    text = "d: &d {a: 1, b: 2}\ne:\n  <<: *d\n  b: 3\nl: [{x: 1}, {x: 2}]\n"
    assert load_unique(text) == yaml.safe_load(text)
    with pytest.raises(yaml.YAMLError, match="key 'x' given twice, lines 1 and 1"):
        load_unique("l: [{x: 1, x: 2}]")


# ------------------------------------------------------------------------- --resume
def _folder(tmp_path, records, edit=None):
    """A sweep folder as an interrupted `softrigid sweep` leaves it: sweep.yml (edited by
    ``edit``, a function of its text) and results.jsonl holding ``records``."""
    sweep = validate_sweep(yaml.safe_load(SWEEP_TEXT), default_name="s")
    trials = expand_trials(sweep)
    out = tmp_path / "sweep"
    out.mkdir()
    _record(
        out, sweep, trials, {}, argv=["softrigid"], started=datetime.now(timezone.utc),
        status="interrupted", address=None,
    )  # fmt: skip
    if edit is not None:
        (out / "sweep.yml").write_text(edit((out / "sweep.yml").read_text()))
    lines = [json.dumps(r) + "\n" for r in records]
    (out / "results.jsonl").write_text("".join(lines))
    return out


def _ok(trial_id, metrics=None):
    m = {"pd:feedforward": {"steady_state_error": 0.5}} if metrics is None else metrics
    return {"id": trial_id, "status": "ok", "metrics": m, "error": "", "wall_time_s": 1.0}


REFUSED_RESUMES = [
    # W3: the recorded sweep is checked as a new one is (was: Ray started, every trial failed)
    (lambda t: t.replace("episodes: 1\n", "episodes: 0\n"), "episodes=0"),
    (
        lambda t: t.replace("max_episode_steps: 20", "max_episode_steps: 20\n      bogus: 1"),
        "bogus",
    ),
    (lambda t: t.replace("field: gains.K_P", "field: gainz.K_P"), "unknown field 'gainz'"),
    (lambda t: t.replace("- 2\n", "- 1\n", 1), "1 is there twice"),
    # M2: sweep.yml not YAML (was: a yaml ParserError traceback, exit 1)
    (lambda t: "garbage: [\n", "sweep.yml is not valid YAML"),
    (lambda t: "- 1\n", "sweep.yml: expected the record softrigid sweep writes"),
    (lambda t: t.replace("status: interrupted", "status: interrupted\nstatus: done"), "twice"),
]


@pytest.mark.parametrize(("edit", "message"), REFUSED_RESUMES, ids=[m for _, m in REFUSED_RESUMES])
def test_resume_checks_the_recorded_sweep_before_ray(tmp_path, capsys, edit, message):
    out = _folder(tmp_path, [_ok("t0000")], edit)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["sweep", "--resume", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"--resume {out}: sweep.yml" in err and message in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing written


@pytest.mark.parametrize(
    ("record", "words"),
    [
        # S5: a record of a trial the sweep has not (was: "3 trials" of a 2-trial sweep)
        (_ok("t9999"), ["trial 't9999', which is not a trial of this sweep (t0000 .. t0001)"]),
        # S6: ok without metrics (was: counted done, nan metrics in results.csv)
        (_ok("t0001", metrics={}), ["trial t0001 is recorded ok but without metrics"]),
        ({**_ok("t0001"), "metrics": None}, ["metrics: null", "runs again"]),
    ],
    ids=["unknown trial", "empty metrics", "null metrics"],
)
def test_resume_drops_records_that_are_not_finished_trials(tmp_path, record, words):
    out = _folder(tmp_path, [_ok("t0000"), record])
    said = repair_results(out, ["t0000", "t0001"])
    assert len(said) == 1
    for w in words:
        assert w in said[0], said
    assert list(read_results(out)) == ["t0000"]
    assert json.loads((out / "results.jsonl.torn").read_text()) == record
    assert repair_results(out, ["t0000", "t0001"]) == []  # whole now


def _failed(trial_id):
    return {"id": trial_id, "status": "failed", "metrics": {}, "error": "E", "wall_time_s": 1.0}


def _line(record):
    return json.dumps(record) + "\n"


# issue 20, probe 4 row 24 and its low list: (results.jsonl's text, the sentence said, the
# trials read after the repair). A line in the middle was "cut short (a trial, which runs
# again)" though nothing was cut short and nothing ran again; a duplicated line was kept.
MIDDLE_LINES = [
    (
        _line(_ok("t0000")) + "{not json\n" + _line(_ok("t0001")),
        "line 2: 9 bytes not a result (it names no trial: no trial lost); the bytes are in",
        ["t0000", "t0001"],
    ),
    (
        _line(_ok("t0000")) + '{"id": "t0001", "sta\n' + _line(_ok("t0001")),
        "line 2: 20 bytes not a result (trial t0001, recorded ok on line 3: no trial lost)",
        ["t0000", "t0001"],
    ),
    (
        _line(_ok("t0000")) + '{"id": "t0001", "sta\n' + _line(_failed("t0001")),
        "line 2: 20 bytes not a result (trial t0001, which runs again)",
        ["t0000", "t0001"],
    ),
    (
        _line(_ok("t0000")) + _line(_ok("t0000")) + _line(_ok("t0001")),
        "line 2: a copy of line 1 (trial t0000), dropped",
        ["t0000", "t0001"],
    ),
    (
        _line(_ok("t0000")) + _line(_ok("t0000", {"pd:feedforward": {"x": 1}})),
        "line 2: a second ok record of trial t0000 (line 1 is the first, which stands), dropped",
        ["t0000"],
    ),
]


@pytest.mark.parametrize(
    ("text", "words", "ids"),
    MIDDLE_LINES,
    ids=["not json", "a fragment of a recorded trial", "a fragment of a failed trial", "a copy",
         "a second ok record"],
)  # fmt: skip
def test_a_bad_middle_line_is_told_from_a_torn_last_one(tmp_path, text, words, ids):
    out = _folder(tmp_path, [])
    (out / "results.jsonl").write_text(text)
    first = json.loads(text.splitlines()[0])
    said = repair_results(out, ["t0000", "t0001"])
    assert len(said) == 1, said
    assert words in said[0], said
    assert "cut short" not in said[0]
    assert sorted(read_results(out)) == ids
    assert read_results(out)["t0000"] == first  # the first record stands
    assert repair_results(out, ["t0000", "t0001"]) == []  # whole now


def test_a_failed_record_and_its_rerun_are_both_kept(tmp_path):
    """A trial that failed and ran again (--resume) has two records: neither is a duplicate."""
    out = _folder(tmp_path, [_failed("t0000"), _ok("t0000"), _ok("t0001")])
    assert repair_results(out, ["t0000", "t0001"]) == []
    assert read_results(out)["t0000"]["status"] == "ok"


def test_resume_reruns_the_torn_trial_and_counts_the_sweeps_own(tmp_path, capsys):
    """End to end on a local Ray instance: the unknown record dropped, the record without
    metrics rerun, the counts those of the sweep's two trials."""
    out = _folder(tmp_path, [_ok("t9999"), {**_ok("t0000"), "metrics": None}, _ok("t0001")])
    assert main(["sweep", "--resume", str(out), "--num-cpus", "1"]) == 0
    captured = capsys.readouterr()
    assert "which is not a trial of this sweep" in captured.err
    assert "trial t0000 is recorded ok but without metrics" in captured.err
    assert "1 done, 1 to run" in captured.out
    assert "sweep: 2 trials, 0 failed" in captured.out, captured.out
    rows = read_results(out)
    assert sorted(rows) == ["t0000", "t0001"]
    assert rows["t0000"]["metrics"]["pd:feedforward"]["steady_state_error"] >= 0
    state = yaml.safe_load((out / "sweep.yml").read_text())
    assert (state["trials_ok"], state["trials_total"]) == (2, 2)


@pytest.mark.parametrize(
    ("text", "fix"),
    [("1e9", "1.0e+9"), ("1.0e9", "1.0e+9"), ("-2E-3", "-2.0e-3"), (".5e3", "0.5e+3"),
     ("1e+9", "1.0e+9"), ("nan", ".nan"), ("-inf", "-.inf"), ("1.0e+9", None), ("0.5", None),
     ("lin_1e-3", None), ("auto", None), ("1_000", None)],
)  # fmt: skip
def test_a_number_yaml_reads_as_text_is_rewritten_so_it_reads_as_one(text, fix):
    """M4 (probe 3): the spelling the hint proposes is one YAML reads as that float."""
    from softrigid.experiments.strict_yaml import text_number_hint, yaml_float

    assert yaml_float(text) == fix
    if fix is not None:
        assert load_unique(f"x: {fix}")["x"] == pytest.approx(float(text), nan_ok=True)
        assert fix in text_number_hint({"a": [text]}, f"a=[{text!r}]: not a number")
    # a string the message does not name is never blamed
    assert text_number_hint({"a": [text]}, "an unrelated refusal") is None


def _shipped(name: str) -> str:
    from softrigid.experiments.sweep.spec import shipped_sweeps

    return shipped_sweeps()[name].read_text(encoding="utf-8")


_ERROR_OBS = "AgentObservation: {kinds: [error]}"
# issue 20, probe 5, row 5: a shipped sweep edited with a bad env_wrapper entry passed load_sweep
# and failed only on Ray, after results.csv, run.yml and sweep.yml were written
SHIPPED_EDITS = [
    (_ERROR_OBS, "AgentObservation: {kinds: [eror]}", "observation 'eror' is not known"),
    (
        _ERROR_OBS,
        "AgentObservation: {kinds: [integral], integral_limit: -1}",
        "integral_limit=-1 is out of range",
    ),
    (_ERROR_OBS, "AgentObservaton: {kinds: [error]}", "AgentObservaton"),
    (
        _ERROR_OBS,
        "ResidualAction: {base: 'pd:feedforward', controller: {coupling: linaer}}",
        "controller.coupling='linaer'",
    ),
    (_ERROR_OBS, "ResidualAction: {scale: 100.0}", "scale 100 N m is above the env's torque"),
    (_ERROR_OBS, "ResidualAction: {gains: {KP: 5}}", "unknown name 'KP'"),
    (_ERROR_OBS, "ResidualAction: {bse: 'pd:none'}", "ResidualAction got an unknown argument"),
    (
        "env_id: softrigid/Testbed-v0",
        "env_id: softrigid/TestbedForce-v0",
        "needs a joint-angle goal",
    ),
    ("dict(norm_obs=True, norm_reward=False)", "dict(norm_ob=True)", "norm_ob"),
]


@pytest.mark.parametrize(
    ("old", "new", "message"),
    SHIPPED_EDITS,
    ids=[n.split(":")[0][:30] for _, n, _ in SHIPPED_EDITS],
)
def test_a_shipped_sweep_with_a_bad_wrapper_is_refused_before_ray(
    tmp_path, capsys, old, new, message
):
    text = _shipped("testbed-sac-search")
    assert old in text
    path = tmp_path / "s.yml"
    path.write_text(text.replace(old, new, 1))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--num-cpus", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert message in err and "the training env" in err, err
    assert not out.exists()
