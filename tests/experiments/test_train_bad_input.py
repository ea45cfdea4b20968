"""Cross-cutting: `softrigid train` refuses what would train silently wrong, before the run folder holds a file,
and keeps what it learned when it is stopped (issue 20's training cases, one row each)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import zipfile

import numpy as np
import pytest
import yaml
from softrigid.experiments.cli import main
from softrigid.experiments.train import (
    latest_checkpoint,
    resume_candidates,
    run_length,
    save_model,
    saved_steps,
)

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("train-bad-input")

COMMON = [
    "--timesteps", "128", "--n-envs", "2", "--env-kwargs", "max_episode_steps=40",
    "--eval-episodes", "1", "--no-progress",
]  # fmt: skip
TINY = [*COMMON, "--set", "n_steps=64", "--set", "batch_size=64", "--set", "n_epochs=1"]

# (arguments after `softrigid train`, a part of the message). Each trains silently wrong (NaN
# weights, a CPU run recorded as cuda) or wrote config.yml/monitor.csv before refusing.
REFUSED = [
    (["--set", "gamma=.nan"], "gamma=nan is not finite"),
    (["--set", "gamma=1.5"], "gamma=1.5 is out of range"),
    (["--set", "gamma=0"], "gamma=0 is out of range"),
    (["--set", "learning_rate=-0.001"], "learning_rate=-0.001 is out of range"),
    (["--set", "learning_rate=lin_-1e-3"], "learning_rate=-0.001 is out of range"),
    (["--set", "learning_rate=.inf"], "learning_rate=inf is not finite"),
    (["--set", "batch_size=0"], "batch_size=0 is out of range"),
    (["--set", "n_epochs=2.5"], "n_epochs=2.5 is not an integer"),
    (["--set", "gae_lambda=-0.1"], "gae_lambda=-0.1 is out of range"),
    (["--set", "ent_coef=-1"], "ent_coef=-1 is out of range"),
    (["--set", "clip_range=0"], "clip_range=0 is out of range"),
    (["--set", "policy_kwargs={log_std_init: .nan}"], "policy_kwargs.log_std_init=nan is not"),
    (["--set", "not_a_key=1"], "'not_a_key' is not a hyperparameter of PPO"),
    (["--set", "seed=3"], "'seed' is set by softrigid train itself"),
    (["--env-kwargs", "not_a_kwarg=1"], "the training env cannot be made"),
    (["--env-kwargs", "coupling=rubber"], "the training env cannot be made"),
    (["--randomize", "coupling_stiffness=4:1"], "--randomize coupling_stiffness=4:1: expected LOW"),
    (["--randomize", "coupling=rubber"], "not a coupling model"),
    (["--residual", "pd:bogus"], "the training env cannot be made"),
    (["--algo", "sac", "--set", "tau=2"], "tau=2 is out of range"),
    (["--algo", "sac", "--set", "ent_coef=auto_-1"], "ent_coef='auto_-1'"),
    (["--algo", "sac", "--set", "gradient_steps=0"], "gradient_steps=0 is out of range"),
    # issue 20, probe 5 (low): unbounded gradient steps; a target entropy SAC fails on in setup
    (["--algo", "sac", "--set", "gradient_steps=1000000000"], "gradient_steps=1000000000 is out"),
    (["--algo", "sac", "--set", "target_entropy=bogus"], "target_entropy='bogus': expected"),
    (["--algo", "sac", "--set", "train_freq=[1, 'hour']"], "the unit must be"),
    # issue 20, probe 2. W1: a value the algorithm takes but cannot use (PPO failed in its first
    # update, after writing the run folder)
    (["--set", "ent_coef=auto"], "ent_coef='auto' is for SAC and TQC"),
    (["--algo", "a2c", "--set", "ent_coef=auto_0.1"], "A2C needs a number >= 0"),
    (["--algo", "td3", "--set", "action_noise=normal"], "action_noise='normal': TD3 takes a"),
    # U4: one rollout far past --timesteps (n_envs: 100000 ran 100,000x the steps asked)
    (["--set", "n_steps=2000"], "one PPO rollout is n_steps 2000 x n_envs 2 = 4,000 steps (31x)"),
    (["--n-envs", "64"], "n_steps 64 x n_envs 64 = 4,096 steps"),
    (["--algo", "sac", "--set", "train_freq=2000"], "train_freq 2000 x n_envs 2 = 4,000 steps"),
    # S10: a residual range 100x the torque limit, almost all of it clipped
    (
        ["--residual", "pd:none", "--residual-scale", "1000"],
        "scale 1000 N m is above the env's torque limit (10 N m)",
    ),
    # M5's class in train: a key given twice in a --set value (YAML kept the last)
    (["--set", "policy_kwargs={net_arch: [8], net_arch: [16]}"], "key 'net_arch' given twice"),
    # issue 20, probe 3. W1: a randomization range whose end makes a plant outside
    # robot_params.BOUNDS (refused at the first reset, after the run folder was written)
    (["--randomize", "link_mass=1:1e9"], "--randomize link_mass=1:1e9: a factor of 1e+09"),
    (["--randomize", "link_mass=1e-9:1"], "--randomize link_mass=1e-9:1: a factor of 1e-09"),
    (
        ["--randomize", "coupling_stiffness=1:1e12"],
        "--randomize coupling_stiffness=1:1e12: 1e+12 N m/rad",
    ),
    # S14: an error weight that trains into NaN weights (was torch's "invalid values: nan")
    (["--error-reward", "1e300"], "argument --error-reward: '1e300' is out of range"),
    # M2: the evaluation's copies named by an internal num_envs
    (["--eval-episodes", "1000000000"], "argument --eval-episodes: '1000000000' is out of range"),
    # M3: make_vec's own "got multiple values for keyword argument 'num_envs'"
    (["--env-kwargs", "num_envs=4"], "--env-kwargs num_envs=4: the copies are --n-envs"),
    # issue 20, probe 4. Row 10: a hyperparameter set twice (the last won without a word)
    (
        ["--set", "gamma=0.9", "--set", "gamma=0.8"],
        "--set gamma given twice (gamma=0.9, gamma=0.8)",
    ),
    # row 11: a mini-batch above the rollout (SB3 warned in its words and used the rollout)
    (
        ["--set", "batch_size=1000000000"],
        "batch_size=1,000,000,000 is above one PPO rollout (n_steps 64 x n_envs 2 = 128 steps); "
        "expected a batch_size <= 128",
    ),
    # row 12: gradient passes over each rollout (1e9 hung in the first update)
    (["--set", "n_epochs=1000000000"], "n_epochs=1000000000 is out of range; expected an integer"),
    # row 15: a seed numpy cannot take (was "PPO refuses these hyperparameters")
    (["--seed", "18446744073709551616"], "argument --seed: '18446744073709551616' is out of range"),
    # row 16: a layer size torch refused in its words ("negative dimension -1"), or that trained
    # an empty layer (0) or a linear network (a key the algorithm ignores) without a word
    (
        ["--set", "policy_kwargs=dict(net_arch=[-1])"],
        "policy_kwargs net_arch=[-1]: the layer size -1 is not an integer 1 to 10,000",
    ),
    (
        ["--set", "policy_kwargs=dict(net_arch=dict(pi=[0], vf=[8]))"],
        "policy_kwargs net_arch pi=[0]: the layer size 0 is not an integer 1 to 10,000",
    ),
    (["--set", "policy_kwargs=dict(net_arch=[8.5])"], "net_arch=[8.5]: the layer size 8.5 is"),
    (["--set", "policy_kwargs=dict(net_arch=[100000])"], "the layer size 100000 is not an"),
    (
        ["--set", "policy_kwargs=dict(net_arch=dict(pi=[8], qf=[8]))"],
        "policy_kwargs net_arch: unknown network 'qf'; PPO takes pi (the actor) and vf",
    ),
    (
        ["--algo", "sac", "--set", "policy_kwargs=dict(net_arch=dict(pi=[8]))"],
        "SAC needs both pi and qf; qf is missing",
    ),
    # row 17: numpy's words and the wrapper's internal class paths; a --policy not given
    (["--randomize", "seed=-1", "link_mass=0.9:1.1"], "--randomize seed=-1: expected an integer"),
    (["--randomize", "coupling_stiffness=2:1"], "--randomize coupling_stiffness=2:1: expected LOW"),
    (["--randomize", "link_mass=nan:1"], "--randomize link_mass=nan:1: LOW and HIGH must be"),
    (["--residual", "force-pid"], "--residual force-pid serves the force task"),
]


def _drops(items: list[str], i: int, keys: set[str]) -> bool:
    """Whether ``items[i]`` is a ``--set KEY=...`` (or its value) of one of ``keys``."""
    if items[i] == "--set":
        return i + 1 < len(items) and items[i + 1].partition("=")[0] in keys
    return i > 0 and items[i - 1] == "--set" and items[i].partition("=")[0] in keys


@pytest.mark.parametrize(("args", "message"), REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_refused_before_the_first_file(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    tiny = COMMON if "--algo" in args else TINY  # n_steps, batch_size, n_epochs: PPO's
    # a key the row sets is not TINY's too (a key given twice is refused)
    keys = {a.partition("=")[0] for a in args[1::2] if "=" in a}
    tiny = [t for i, t in enumerate(tiny) if not _drops(tiny, i, keys)]
    try:
        status = main(["train", "softrigid/Finger-v0", "--out", str(out), *tiny, *args])
    except SystemExit as exit_:  # argparse's refusals (an option's range)
        status = exit_.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert message in err, err
    assert "Traceback" not in err
    assert not out.exists() or not any(out.iterdir()), sorted(out.iterdir())


def test_a_key_twice_in_a_hyperparameter_file_is_refused(tmp_path, capsys):
    """M5's class in train: ``policy:`` twice, and YAML took the second without a word."""
    path = tmp_path / "hp.yml"
    path.write_text("softrigid/Finger-v0:\n  policy: MlpPolicy\n  n_steps: 64\n  policy: Cnn\n")
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *COMMON, "--hyperparams", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{path} is not valid YAML: key 'policy' given twice, lines 2 and 4" in err, err
    assert not out.exists()


def test_cuda_without_a_gpu_is_refused_and_auto_says_what_ran(tmp_path, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU: --device cuda is honest here")
    out = tmp_path / "cuda"
    assert main(["train", "--out", str(out), *TINY, "--device", "cuda"]) == 2
    assert "torch sees no CUDA GPU" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())
    auto = tmp_path / "auto"
    assert main(["train", "--out", str(auto), *TINY, "--device", "auto"]) == 0
    config = yaml.safe_load((auto / "config.yml").read_text())
    assert config["device"] == "cpu" and config["device_requested"] == "auto"


def test_a_refused_run_leaves_the_folder_usable(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY, "--set", "gamma=.nan"]) == 2
    assert main(["train", "--out", str(out), *TINY]) == 0, capsys.readouterr().err
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["hyperparams_file"] == "experiments/config/ppo.yml"  # no machine path


# ------------------------------------------------------------------------- atomic writes, resume
class _HalfWriter:
    """A model whose save writes part of a file and then fails, as on a full disk."""

    def save(self, path):
        with open(path, "wb") as f:
            f.write(b"PK\x03\x04 half")
        raise OSError(28, "No space left on device")


def test_a_failed_save_keeps_the_previous_model(tmp_path):
    path = tmp_path / "model.zip"
    path.write_bytes(b"the previous model")
    with pytest.raises(OSError, match="No space left"):
        save_model(_HalfWriter(), path)
    assert path.read_bytes() == b"the previous model"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]  # no partial file left


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    ("damage", "skipped"),
    [
        (lambda out: (out / "model.zip").write_bytes(b""), "model.zip"),
        (lambda out: _truncate(out / "model.zip"), "model.zip"),
        (lambda out: (out / "model.zip").write_bytes(b"not a zip at all"), "model.zip"),
    ],
    ids=["0-byte model.zip", "truncated model.zip", "not a zip"],
)
def test_resume_takes_the_newest_model_that_loads(tmp_path, capsys, damage, skipped):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY, "--timesteps", "256"]) == 0
    checkpoints = sorted((out / "checkpoints").glob("step-*.zip"), key=saved_steps)
    assert saved_steps(out / "model.zip") == 256
    damage(out)
    assert saved_steps(out / "model.zip") is None
    newest = latest_checkpoint(out)
    assert newest is not None and newest[0] == checkpoints[-1]
    assert [c[1] for c in resume_candidates(out)] == checkpoints[::-1]
    capsys.readouterr()
    assert main(["train", "--resume", str(out), "--timesteps", "384", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"continuing from {checkpoints[-1]}" in err, err
    assert saved_steps(out / "model.zip") == 384
    assert zipfile.is_zipfile(out / "model.zip")
    del skipped


def test_resume_refuses_when_nothing_loads(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY]) == 0
    for p in [out / "model.zip", *(out / "checkpoints").glob("*.zip")]:
        p.write_bytes(b"")
    capsys.readouterr()
    assert main(["train", "--resume", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "no checkpoint and no model.zip that loads (unreadable: model.zip, checkpoints/" in err
    # M12: best_model.zip is intact: it is not what resume reads, and not called unreadable
    assert "unreadable: best_model.zip" not in err and "best_model.zip, " not in err
    assert "best_model.zip is there but is not resumed from" in err, err


def test_resume_without_model_or_checkpoints_does_not_blame_best_model(tmp_path, capsys):
    """M12: was "no checkpoint and no model.zip that loads (unreadable: best_model.zip)"."""
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY]) == 0
    (out / "model.zip").unlink()
    for p in (out / "checkpoints").glob("*"):
        p.unlink()
    assert saved_steps(out / "best_model.zip") is not None  # intact
    capsys.readouterr()
    assert main(["train", "--resume", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "unreadable" not in err, err
    assert "no checkpoint and no model.zip that loads; best_model.zip is there" in err, err


def _files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_resume_of_a_complete_run_changes_nothing(tmp_path, capsys):
    """S3: a finished run resumed: "complete", exit 0, every file as it was (was: "continuing
    from model.zip", progress.csv emptied, model.zip, training.png and run.yml rewritten)."""
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY]) == 0
    before = _files(out)
    assert len(before["progress.csv"].splitlines()) == 2  # a header, a row for the rollout
    capsys.readouterr()
    for extra in ([], ["--timesteps", "128"], ["--timesteps", "100"]):
        assert main(["train", "--resume", str(out), "--no-progress", *extra]) == 0
        said = capsys.readouterr().out
        assert f"--resume {out}: the run is complete (128 steps trained" in said, said
        assert _files(out) == before
    from softrigid.experiments.train import train

    # the function too (a sweep or a script resumes through it): nothing written, said on stderr
    assert train("softrigid/Finger-v0", out=out, resume=True, progress=False) == out
    assert "the run is complete" in capsys.readouterr().err
    assert _files(out) == before


def test_a_resumed_run_appends_to_progress_csv(tmp_path, capsys):
    """S3: SB3's CSV logger truncates progress.csv when it opens it: the history before a
    resume was lost. Resumed, the rows of both parts are there, the first ones unchanged."""
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY]) == 0
    first = (out / "progress.csv").read_text().splitlines()
    assert main(["train", "--resume", str(out), "--timesteps", "256", "--no-progress"]) == 0
    lines = (out / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert lines[: len(first)] == first  # the first part's rows, as they were
    steps = [int(float(row.split(",")[header.index("time/total_timesteps")])) for row in lines[1:]]
    assert steps == [128, 256], lines  # a row a rollout of 2 x 64 steps


# ------------------------------------------------------------------------- sb3: loading
@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """A tiny PPO run folder (normalize: true, as the shipped file)."""
    out = tmp_path_factory.mktemp("sb3") / "run"
    assert main(["train", "--out", str(out), *TINY]) == 0
    return out


def _copy_zip(run, name, damage=None):
    folder = run.parent / name
    folder.mkdir()
    data = (run / "model.zip").read_bytes()
    (folder / "model.zip").write_bytes(data if damage is None else damage(data))
    return folder / "model.zip"


# (the spec's text after "sb3:", RUN standing for the run folder; a part of the one-line error)
SB3_REFUSED = [
    # M1: a PPO run loaded as SAC: a traceback ('ActorCriticPolicy' has no attribute 'actor')
    ("sac:{run}", "the run is PPO (config.yml), not SAC"),
    ("TD3:{run}/model.zip", "the run is PPO (config.yml), not TD3"),
    ("sac:{bare}", "the run is PPO (the zip's own data), not SAC"),
    # M3: a truncated or non-zip file blamed on missing statistics
    ("{truncated}", "is not a stable-baselines3 model file (.zip)"),
    ("{fake}", "is not a stable-baselines3 model file (.zip)"),
]


@pytest.mark.parametrize(("spec", "message"), SB3_REFUSED, ids=[s for s, _ in SB3_REFUSED])
def test_sb3_refusals_name_the_fault(ppo_run, tmp_path, capsys, spec, message):
    names = {
        "run": ppo_run,
        "bare": _copy_zip(ppo_run, f"bare-{tmp_path.name}"),
        "truncated": _copy_zip(ppo_run, f"trunc-{tmp_path.name}", lambda d: d[:2000]),
        "fake": _copy_zip(ppo_run, f"fake-{tmp_path.name}", lambda d: b"notzip\n"),
    }
    for name in ("truncated", "fake"):  # a config beside it that says normalize: true
        (names[name].parent / "config.yml").write_bytes((ppo_run / "config.yml").read_bytes())
    text = "sb3:" + spec.format(**names)
    args = ["evaluate", "softrigid/Finger-v0", "--policy", text, "--episodes", "1"]
    args += ["--env-kwargs", "max_episode_steps=20", "--out", str(tmp_path / "ev")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert message in err, err
    assert "statistics" not in err  # the file's fault, not the normalization's
    assert not (tmp_path / "ev").exists()


def test_sb3_with_its_own_algorithm_loads(ppo_run, tmp_path):
    """The check above refuses a wrong name only: the run's own (any case) and none load."""
    import gymnasium as gym
    import softrigid.envs  # noqa: F401
    from softrigid.controllers import SB3Agent

    env = gym.make("softrigid/Finger-v0")
    for algo in (None, "ppo", "PPO"):
        agent = SB3Agent.load(ppo_run, env, algo=algo)
        assert type(agent.model).__name__ == "PPO"


# ------------------------------------------------------------------------- how long a run is
def test_2048_steps_run_one_rollout_and_one_evaluation(tmp_path, capsys):
    """The shipped PPO entry collects 16 x 512 steps a rollout: --timesteps 2048 runs 8192 steps
    (said), evaluates once, and the progress total is what runs (was: 41 evaluations, 4 min)."""
    out = tmp_path / "run"
    t0 = time.perf_counter()
    assert main(["train", "--out", str(out), "--timesteps", "2048"]) == 0
    err = capsys.readouterr().err
    assert "2048 steps asked; PPO collects whole rollouts, so 8192 will run" in err
    assert "/8192" in err  # the progress bar's total
    record = yaml.safe_load((out / "run.yml").read_text())
    assert record["args"]["trained_timesteps"] == 8192
    assert record["args"]["evaluations"] == 1
    assert len((out / "evaluations.csv").read_text().splitlines()) == 2
    assert time.perf_counter() - t0 > 0


def test_run_length_counts_whole_rollouts():
    from stable_baselines3 import PPO, SAC

    assert run_length(PPO, {"n_steps": 512}, 16, 2048) == 8192
    assert run_length(PPO, {"n_steps": 512}, 16, 8193) == 16384
    assert run_length(PPO, {}, 1, 10) == 2048  # PPO's own n_steps
    assert run_length(SAC, {}, 4, 10) == 12
    assert run_length(SAC, {"train_freq": [2, "step"]}, 4, 10) == 16


# ------------------------------------------------------------------------- signals
@pytest.mark.parametrize(
    "sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"]
)
def test_a_stop_signal_saves_a_loadable_model(tmp_path, sig):
    """Ctrl-C, and SIGTERM and SIGHUP as Ctrl-C is: the model, its statistics and run.yml kept."""
    out = tmp_path / "sig"
    proc = subprocess.Popen(
        ["softrigid", "train", "softrigid/Finger-v0", "--out", str(out), "--timesteps", "1000000",
         "--n-envs", "2", "--set", "n_steps=64", "--set", "batch_size=64", "--no-progress",
         "--eval-episodes", "1", "--env-kwargs", "max_episode_steps=40"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )  # fmt: skip
    deadline = time.monotonic() + 240

    def rows() -> int:
        path = out / "progress.csv"
        return len(path.read_text().splitlines()) - 1 if path.exists() else 0

    while rows() < 2:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err
    assert f"training interrupted ({sig.name})" in err, err
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip")
    assert 0 < model.num_timesteps < 1_000_000
    assert (out / "vecnormalize.pkl").exists()
    record = yaml.safe_load((out / "run.yml").read_text())
    assert record["args"]["interrupted"] and record["args"]["signal"] == sig.name
    assert np.isfinite(record["args"]["wall_time_s"])


@pytest.mark.parametrize(
    ("text", "seeds"), [("0-4", [0, 1, 2, 3, 4]), ("3", [3]), ("0,5,7", [0, 5, 7]), ("2-2", [2])]
)
def test_seeds_are_read(text, seeds):
    from softrigid.experiments.commands.train import parse_seeds

    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["4-0", "a-b", "1,1", "-1", "", "0-"])
def test_bad_seeds_are_refused(text, capsys):
    assert main(["train", "--seeds", text, "--no-progress"]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_sb3_spec_with_an_unknown_algorithm_names_it(ppo_run, tmp_path, capsys):
    """M13: ``sb3:bogus:RUN`` was "bogus:RUN does not exist": the path blamed, not the name; the
    command line says it too (evaluate's spec check goes through split_agent_spec)."""
    from softrigid.controllers.sb3_agent import split_agent_spec

    out = tmp_path / "ev"
    args = ["evaluate", "softrigid/Finger-v0", "--episodes", "1", "--out", str(out)]
    assert main([*args, "--policy", f"sb3:bogus:{ppo_run}"]) == 2
    err = capsys.readouterr().err
    assert "unknown algorithm 'bogus'; choose one of: ppo, sac" in err and not out.exists()
    assert len(err.strip().splitlines()) == 1

    with pytest.raises(ValueError, match=r"unknown algorithm 'bogus'; choose one of: ppo, sac"):
        split_agent_spec(f"sb3:bogus:{ppo_run}")
    assert split_agent_spec(f"sb3:PPO:{ppo_run}") == ("ppo", ppo_run)
    assert split_agent_spec(f"sb3:{ppo_run}") == (None, ppo_run)
    odd = tmp_path / "a:b"  # a path with a colon that exists is a path
    odd.mkdir()
    assert split_agent_spec(f"sb3:{odd}") == (None, odd)
    with pytest.raises(ValueError, match="does not exist and is not a committed agent"):
        split_agent_spec(f"sb3:{tmp_path / 'missing'}")


def test_a_randomization_range_is_checked_when_the_wrapper_is_made(tmp_path):
    """W1 (probe 3) through the library: the wrapper checks both ends of a range at
    construction, so train refuses before the run folder (was: at the first reset drawing it)."""
    import gymnasium as gym
    from softrigid.experiments.rl_wrappers import DomainRandomization
    from softrigid.experiments.train import TrainError, train

    env = gym.make("softrigid/Finger-v0")
    with pytest.raises(ValueError, match=r"link_mass=\(1, 1e\+09\): a factor of 1e\+09 draws"):
        DomainRandomization(env, link_mass=(1.0, 1e9))
    with pytest.raises(ValueError, match=r"coupling_stiffness=\(1, 2e\+09\): 2e\+09 N m/rad"):
        DomainRandomization(env, coupling_stiffness=(1.0, 2e9))
    DomainRandomization(env, link_mass=(0.5, 2.0), coupling_stiffness=(0.0, 1e9))  # in BOUNDS
    out = tmp_path / "run"
    with pytest.raises(TrainError, match="a factor of 1e-09 draws a plant the env refuses"):
        train("softrigid/Finger-v0", out=out, randomize={"link_mass": (1e-9, 1.0)}, progress=False)
    assert not out.exists()
    with pytest.raises(TrainError, match="env_kwargs num_envs=4: the copies of the training env"):
        train("softrigid/Finger-v0", out=out, env_kwargs={"num_envs": 4}, progress=False)
    with pytest.raises(TrainError, match=r"error_reward=1e\+300 is out of range"):
        train("softrigid/Finger-v0", out=out, error_reward=1e300, progress=False)
    with pytest.raises(TrainError, match="eval_episodes=1000000000 is out of range"):
        train("softrigid/Finger-v0", out=out, eval_episodes=10**9, progress=False)
    assert not out.exists()


# issue 20, probe 4, row 9: options --resume ignored without a word (config.yml kept its own)
IGNORED_BY_RESUME = [
    (["--set", "gamma=0.5"], "--set"),
    (["--algo", "sac"], "--algo"),
    (["--env-kwargs", "coupling='neo_hookean'"], "--env-kwargs"),
    (["--n-envs", "2"], "--n-envs"),
    (["--randomize", "link_mass=0.9:1.1"], "--randomize"),
    (["--seed", "7"], "--seed"),
    (["--seed", "0"], "--seed"),  # the default, given: ignored as well
    (["--out", "x"], "--out"),
    (["softrigid/Finger-v0"], "ENV_ID softrigid/Finger-v0 (the run's is softrigid/Testbed-v0)"),
]


def test_resume_refuses_the_options_it_does_not_take(tmp_path, capsys):
    """Each option is named, one line, nothing touched; ``--resume DIR`` (with ``--no-progress``,
    ``--timesteps``) still continues, and its closing hint names the run's env, not the default."""
    out = tmp_path / "run"
    assert main(["train", "softrigid/Testbed-v0", "--out", str(out), *TINY]) == 0
    before = _files(out)
    capsys.readouterr()
    for extra, named in IGNORED_BY_RESUME:
        assert main(["train", "--resume", str(out), "--timesteps", "256", *extra]) == 2, extra
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert f"--resume continues the run with its own config.yml: {named}" in err, err
        assert "not taken; with --resume give only --timesteps" in err, err
        assert _files(out) == before
    assert not (tmp_path / "x").exists()
    args = ["train", "softrigid/Testbed-v0", "--resume", str(out), "--timesteps", "256"]
    assert main([*args, "--no-progress"]) == 0
    said = capsys.readouterr()
    assert "--resume: continuing from" in said.err, said.err
    assert f"evaluate it: softrigid evaluate softrigid/Testbed-v0 --policy sb3:{out}" in said.out
    assert main(["train", "--resume", str(out), "--no-progress"]) == 0  # complete: exit 0
    assert "the run is complete (256 steps trained" in capsys.readouterr().out


def test_the_hardware_env_is_refused_with_its_twin_named(tmp_path, capsys):
    """Probe 4 row 18: gymnasium's "doesn't have a vector entry point defined" before."""
    out = tmp_path / "run"
    assert main(["train", "softrigid/TestbedHardware-v0", "--out", str(out), *TINY]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "train does not serve softrigid/TestbedHardware-v0" in err, err
    assert "train on its twin softrigid/Testbed-v0" in err and "vector entry point" not in err
    assert not out.exists()
    from softrigid.experiments.train import TrainError, train

    with pytest.raises(TrainError, match="train does not serve softrigid/TestbedHardware-v0"):
        train("softrigid/TestbedHardware-v0", out=out, progress=False)
    assert not out.exists()


def test_resume_names_what_config_yml_lacks(tmp_path, capsys):
    """Probe 4, low: a config.yml without env_id said "(KeyError: 'env_id')"."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.yml").write_text("algo: ppo\nseed: 0\n")
    assert main(["train", "--resume", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"--resume {out}: its config.yml lacks env_id, resolved; expected the config.yml" in err
    assert "KeyError" not in err
    assert sorted(p.name for p in out.iterdir()) == ["config.yml"]


@pytest.mark.parametrize(
    "args",
    [
        ["--randomize", "link_mass=0.9:1.1", "--env-kwargs", "not_a_kwarg=1"],
        ["--residual", "pd:none", "--env-kwargs", "max_episode_steps=-1"],
    ],
    ids=["randomized", "residual"],
)
def test_an_env_refusal_names_no_internal_wrapper(tmp_path, capsys, args):
    """Probe 4 row 17: the prefix listed the wrappers the options add by their class paths
    (``softrigid.experiments.rl_wrappers.DomainRandomization``), which the user never wrote."""
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY, *args]) == 2
    err = capsys.readouterr().err.strip()
    assert "the training env cannot be made with --" in err, err
    assert "rl_wrappers" not in err and "gymnasium.wrappers" not in err, err
    assert not out.exists() or not any(out.iterdir())


# issue 20, probe 5, rows 1, 2, 9: the residual's action was made float64 and added to the base
# before the env saw it (True read as 1 N m, a (1,) action broadcast to both actuators)
RESIDUAL_ACTIONS = [
    (np.array([True, True]), "has dtype bool; expected real 2 torque"),
    (np.array([0.1]), r"action has shape \(1,\); expected 2 torque"),
    (0.1, r"action has shape \(\); expected 2 torque"),
    (np.zeros(7), r"action has shape \(7,\); expected 2 torque"),
    ("abc", "has dtype <U3; expected real 2 torque"),
]


@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
@pytest.mark.parametrize(("action", "message"), RESIDUAL_ACTIONS, ids=lambda v: repr(v)[:20])
def test_a_residual_action_is_checked_as_the_env_checks_it(action, message, vector):
    import gymnasium as gym
    from softrigid.experiments.rl_wrappers import ResidualAction, VectorResidualAction

    if vector:
        env = VectorResidualAction(gym.make_vec("softrigid/Finger-v0", 1), "pd:none")
    else:
        env = ResidualAction(gym.make("softrigid/Finger-v0"), "pd:none")
    env.reset(seed=0)
    if vector and isinstance(action, np.ndarray) and action.shape == (2,):
        action = action[None]
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_a_residual_beyond_its_scale_is_clipped_to_its_space():
    """Low (probe 5): a +-0.01 N m residual applied 5 N m; SB3 clips to the space, so does the
    wrapper now."""
    import gymnasium as gym
    from softrigid.experiments.rl_wrappers import ResidualAction

    env = ResidualAction(gym.make("softrigid/Finger-v0"), "pd:none", scale=0.01)
    env.reset(seed=0)
    *_, info = env.step(np.array([5.0, -5.0]))
    np.testing.assert_allclose(info["tau"] - info["base_tau"], [0.01, -0.01], atol=1e-12)


# rows 3, 6, 8, 9: the wrapper's arguments
RESIDUAL_ARGUMENTS = [
    ({"base": 5}, ValueError, "base=5 is not a controller spec; expected one of pd:feedforward"),
    ({"base": None}, ValueError, "base=None is not a controller spec"),
    ({"gains": [1, 2]}, ValueError, r"gains=\[1, 2\]: expected a mapping"),
    ({"gains": {"KP": 5}}, ValueError, "gains: unknown name 'KP' for pd:none; expected K_P, K_D"),
    ({"gains": {"K_Q": 1}}, ValueError, "unknown name 'K_Q'"),
    ({"gains": {"K_I": 1}}, ValueError, "K_I is not a gain of pd:none; expected K_P, K_D"),
    ({"bse": "pd:none"}, TypeError, "ResidualAction got an unknown argument 'bse'; accepted: base"),
]


@pytest.mark.parametrize(("kwargs", "error", "message"), RESIDUAL_ARGUMENTS, ids=str)
def test_residual_arguments_are_named(kwargs, error, message):
    import gymnasium as gym
    from softrigid.experiments.rl_wrappers import ResidualAction

    with pytest.raises(error, match=message):
        ResidualAction(gym.make("softrigid/Finger-v0"), **kwargs)


def test_a_misspelt_force_pid_gain_is_refused():
    from softrigid.experiments.evaluate import policy_gains

    with pytest.raises(ValueError, match="unknown name 'Ki' for force-pid; expected K_P, K_I, K_D"):
        policy_gains("force-pid", "softrigid/TestbedForce-v0", {"Ki": 1})
    assert policy_gains("force-pid", "softrigid/TestbedForce-v0", {"K_I": 2})["K_I"] == 2


def test_a_lone_string_is_a_one_item_list():
    """Row 8: "error" was read letter by letter ("observation 'e' is not known")."""
    import gymnasium as gym
    from softrigid.experiments.rl_wrappers import AgentObservation, DomainRandomization

    assert AgentObservation(gym.make("softrigid/Finger-v0"), kinds="error").transform.kinds == (
        "error",
    )
    dr = DomainRandomization(gym.make("softrigid/Finger-v0"), coupling="neo_hookean")
    assert dr.couplings == ["neo_hookean"]


def test_the_vector_error_reward_needs_a_joint_angle_goal():
    """Row 4: VectorErrorReward shaped a force goal (N) minus an angle (rad)."""
    import gymnasium as gym
    from softrigid.experiments.rl_wrappers import VectorErrorReward

    with pytest.raises(ValueError, match="softrigid/TestbedForce-v0's task is 'force'"):
        VectorErrorReward(gym.make_vec("softrigid/TestbedForce-v0", 2))


# rows 4, 6, 7 through the command: one line, naming the option given, nothing written
def _hyperparams(tmp_path, wrapper):
    path = tmp_path / "h.yml"
    entry = {"env_wrapper": [{"softrigid.experiments.rl_wrappers.ResidualAction": wrapper}]}
    path.write_text(yaml.safe_dump({"softrigid/Finger-v0": entry}), encoding="utf-8")
    return ["--hyperparams", str(path)]


NAMED_OPTIONS = [
    (["--error-reward", "1"], "TestbedForce-v0", "--error-reward 1: ErrorReward needs a joint"),
    (["--observation", "error", "error"], "Testbed-v0", "--observation error error: "),
    (["--residual", "pd:bogus"], "Testbed-v0", "--residual pd:bogus: "),
    (["--residual", "pd:none", "--residual-scale", "3"], "Testbed-v0", "--residual-scale 3: "),
    (["--randomize", "coupling=linaer"], "Testbed-v0", "--randomize coupling=linaer: "),
    (["--observation", "error"], "TestbedForce-v0", "--observation error: "),
]


@pytest.mark.parametrize(("args", "env", "message"), NAMED_OPTIONS, ids=lambda v: str(v))
def test_an_env_refusal_names_the_option_given(tmp_path, capsys, args, env, message):
    out = tmp_path / "run"
    assert main(["train", f"softrigid/{env}", "--out", str(out), *TINY, *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert message in err, err
    assert "env_kwargs={'random_target'" not in err, err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize(
    ("wrapper", "message"),
    [
        ({"base": 5}, "base=5 is not a controller spec"),
        ({"base": "pd:feedforward", "gains": {"KP": 5}}, "unknown name 'KP'"),
        ({"bse": "pd:none"}, "ResidualAction got an unknown argument 'bse'"),
    ],
    ids=["base=5", "KP", "bse"],
)
def test_a_bad_residual_in_hyperparams_exits_2(tmp_path, capsys, wrapper, message):
    out = tmp_path / "run"
    args = ["train", "softrigid/Finger-v0", "--out", str(out), *TINY]
    assert main([*args, *_hyperparams(tmp_path, wrapper)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists() or not any(out.iterdir())


def test_an_option_replaces_the_files_wrapper_of_its_kind():
    """Probe 5 (low): --observation error over a file's AgentObservation transformed the error
    again; --error-reward over a file's ErrorReward shaped twice. As --residual does, the option
    replaces the file's entry."""
    from softrigid.experiments.train import resolve_hyperparams

    entry = {
        "env_wrapper": [
            {"softrigid.experiments.rl_wrappers.AgentObservation": {"kinds": ["error"]}},
            {"softrigid.experiments.rl_wrappers.ErrorReward": {"weight": 2.0}},
        ]
    }
    out = resolve_hyperparams(entry, observation=["error", "integral"], error_reward=0.5)
    names = [name.rsplit(".", 1)[-1] for name, _ in out["env_wrapper"]]
    assert names == ["ErrorReward", "AgentObservation", "RescaleAction"], names
    kwargs = dict(out["env_wrapper"])
    assert kwargs["softrigid.experiments.rl_wrappers.AgentObservation"] == {
        "kinds": ["error", "integral"]
    }
    assert kwargs["softrigid.experiments.rl_wrappers.ErrorReward"] == {"weight": 0.5}


@pytest.mark.parametrize(
    "bounds",
    [
        {"min_action": 1.0, "max_action": -1.0},
        {"min_action": 0.0, "max_action": 0.0},
        {"min_action": ".nan"},
        {"max_action": "abc"},
    ],  # fmt: skip
    ids=["reversed", "equal", "nan", "text"],
)
def test_a_reversed_rescale_in_hyperparams_is_refused(tmp_path, capsys, bounds):
    """Probe 5 (low): gymnasium's RescaleAction took min 1, max -1 and mirrored every action."""
    bounds = {k: float("nan") if v == ".nan" else v for k, v in bounds.items()}
    path = tmp_path / "h.yml"
    entry = {"env_wrapper": [{"gymnasium.wrappers.RescaleAction": bounds}]}
    path.write_text(yaml.safe_dump({"softrigid/Finger-v0": entry}), encoding="utf-8")
    out = tmp_path / "run"
    args = ["train", "softrigid/Finger-v0", "--out", str(out), *TINY, "--hyperparams", str(path)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "expected finite numbers with min_action < max" in err
    assert not out.exists() or not any(out.iterdir())
