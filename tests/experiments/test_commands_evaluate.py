"""experiments/commands/evaluate.py: `softrigid evaluate` run as a user runs it: its folders, files,
run record and refusals."""

from __future__ import annotations

import json
import subprocess

import pytest
import yaml
from run_record_checks import assert_describes_this_install


def test_evaluate_numbers_a_taken_default_folder_and_refuses_a_given_one(tmp_path):
    base = ["softrigid", "evaluate", "softrigid/Finger-v0", "--policy", "zero"]
    base += ["--env-kwargs", "max_episode_steps=5"]
    for _ in range(2):
        subprocess.run(base, capture_output=True, text=True, check=True, cwd=tmp_path)
    runs = tmp_path / "runs"
    assert sorted(p.name for p in runs.iterdir()) == ["evaluate-Finger-v0", "evaluate-Finger-v0-2"]
    assert (runs / "evaluate-Finger-v0-2" / "run.yml").is_file()
    given = runs / "evaluate-Finger-v0"
    before = (given / "metrics.json").stat().st_mtime_ns
    refused = subprocess.run(
        [*base, "--out", str(given)], capture_output=True, text=True, cwd=tmp_path
    )
    assert refused.returncode == 2 and "already holds" in refused.stderr
    assert "steady_state_error" not in refused.stdout  # refused before any episode
    assert (given / "metrics.json").stat().st_mtime_ns == before
    forced = subprocess.run(
        [*base, "--out", str(given), "--force"], capture_output=True, text=True, cwd=tmp_path
    )
    assert forced.returncode == 0, forced.stderr
    assert (given / "metrics.json").stat().st_mtime_ns > before
    assert yaml.safe_load((given / "run.yml").read_text())["args"]["force"] is True
    assert sorted(p.name for p in runs.iterdir()) == ["evaluate-Finger-v0", "evaluate-Finger-v0-2"]


def test_evaluate_command_writes_table_metrics_and_plots(tmp_path):

    out = subprocess.run(
        [
            "softrigid",
            "evaluate",
            "softrigid/Testbed-v0",
            "--policy",
            "pd:feedback",
            "--policy",
            "pd:none",
            "--episodes",
            "2",
            "--env-kwargs",
            "max_episode_steps=300",
            "random_target=True",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "steady_state_error" in out.stdout and "pd:feedback" in out.stdout
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["pd:feedback"]["steady_state_error"] < metrics["pd:none"]["steady_state_error"]
    assert (tmp_path / "trajectories.png").exists() and (tmp_path / "torques.png").exists()

    from softrigid.experiments.run_record import read_run_record

    record = read_run_record(tmp_path)
    assert record == yaml.safe_load((tmp_path / "run.yml").read_text())
    assert record["command"] == "evaluate"
    assert record["argv"][:3] == ["softrigid", "evaluate", "softrigid/Testbed-v0"]
    assert record["argv"][-2:] == ["--out", str(tmp_path)]
    assert record["env_id"] == "softrigid/Testbed-v0"
    assert record["env_kwargs"] == {"max_episode_steps": 300, "random_target": True}
    assert record["seed"] == 0 and record["seeds"] == [0, 1]
    assert record["gains"] == {"K_P": 0.5, "K_D": 0.02}  # Testbed's defaults, none given
    assert record["policies"] == {
        "pd:feedback": {"K_P": 0.5, "K_D": 0.02},
        "pd:none": {"K_P": 0.5, "K_D": 0.02},
    }
    assert record["args"]["specs"] == ["pd:feedback", "pd:none"] and record["args"]["episodes"] == 2
    assert record["outputs"] == ["metrics.json", "trajectories.png", "torques.png"]
    assert_describes_this_install(record)


def test_evaluate_force_task(tmp_path):
    out = subprocess.run(
        [
            "softrigid",
            "evaluate",
            "softrigid/TestbedForce-v0",
            "--policy",
            "force-pid",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "force_error_rel" in out.stdout
    assert (tmp_path / "force.png").exists()
    record = yaml.safe_load((tmp_path / "run.yml").read_text())
    assert record["env_id"] == "softrigid/TestbedForce-v0" and record["env_kwargs"] == {}
    assert record["policies"] == {"force-pid": {"K_P": 0.02, "K_I": 0.2, "K_D": 0.01}}
    assert "force.png" in record["outputs"]


def test_evaluate_bad_policy_is_a_clear_error(tmp_path):
    out = subprocess.run(
        [
            "softrigid",
            "evaluate",
            "softrigid/Finger-v0",
            "--policy",
            "pd:full",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert "policy 'pd:full' is not known; choose one of: pd:feedforward, pd:feedback" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # refused before any work: nothing written


def test_the_commands_episode_bound_is_the_librarys():
    """The option's bound is written apart (parsing imports no env): it must not drift."""
    from softrigid.experiments import evaluate as library
    from softrigid.experiments.commands import evaluate as command

    assert command.MAX_EPISODES == library.MAX_EPISODES


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            ["--env-kwargs", "max_episode_steps=1000000000"],
            "--env-kwargs max_episode_steps=1000000000 is out of range; expected an integer >= 1 "
            "and <= 1,000,000",
        ),
        (
            ["--episodes", "100", "--env-kwargs", "max_episode_steps=1000000"],
            "--env-kwargs max_episode_steps=1000000 with 100 episodes keeps up to 100,000,000",
        ),
    ],
    ids=["1e9 steps", "1e8 steps over the episodes"],
)
def test_an_evaluation_without_a_bound_on_its_steps_is_refused(tmp_path, capsys, extra, message):
    """Issue 20, probe 4 (low): ``max_episode_steps=1e9`` ran 30 s and more with no output, its
    trajectory growing; refused at once, named as the option, nothing written."""
    out = tmp_path / "ev"
    from softrigid.experiments.cli import main

    args = ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", str(out), *extra]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert message in err, err
    assert not out.exists()
