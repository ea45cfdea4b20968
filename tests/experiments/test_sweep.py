"""softrigid sweep: vectorized evaluate, the sweep file's checks, and sweeps on Ray (a local
instance, a real head node started with ``ray start``, a killed worker, Ctrl-C and --resume,
training trials and the resources they ask for)."""

from __future__ import annotations

import csv
import json
import math
import os
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest
import yaml
from softrigid.experiments.checks import UsageError
from softrigid.experiments.evaluate import evaluate
from softrigid.experiments.sweep import (
    SweepError,
    plot_sweep,
    read_results,
    run_sweep,
    trial_resources,
    validate_sweep,
)

# one worker runs every Ray test (a cluster and local instances side by side on 2 cores are slow
# to start and to schedule): pytest-xdist's loadgroup
pytestmark = pytest.mark.xdist_group("ray")

ENV_KW = {"random_target": True, "max_episode_steps": 150}
SWEEP = {
    "name": "t",
    "job": {
        "evaluate": {
            "env_id": "softrigid/Finger-v0",
            "episodes": 3,
            "env_kwargs": ENV_KW,
            "trial_plots": False,
        }
    },
    "axes": [
        {"field": "policy", "values": ["pd:feedforward", "pd:none"]},
        {"field": "gains.K_P", "values": [0.5, 2.0]},
    ],
    "metrics": ["steady_state_error", "rms_tracking_error", "control_effort"],
    "plots": False,
}


def _close(a, b, tol=1e-9):
    for key, v in a.items():
        if key == "action_time_us":
            continue
        x, y = np.array(v, float), np.array(b[key], float)
        assert np.array_equal(np.isnan(x), np.isnan(y)), key
        assert np.allclose(x, y, rtol=0, atol=tol, equal_nan=True), (key, v, b[key])


def _write(tmp_path, sweep, name="s.yml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(sweep))
    return path


# ------------------------------------------------------------------ no Ray
@pytest.mark.parametrize(
    "env_id, specs, kw",
    [
        ("softrigid/Finger-v0", ["pd:feedforward", "pd:feedback", "pd:none", "zero"], ENV_KW),
        (
            "softrigid/Finger-v0",
            ["pd:feedforward"],
            ENV_KW | {"coupling": "neo_hookean", "random_start": True},
        ),
        ("softrigid/TestbedForce-v0", ["force-pid"], ENV_KW),
    ],
)
def test_vectorized_evaluate_equals_sequential(env_id, specs, kw):
    seq, tseq = evaluate(env_id, specs, episodes=5, seed=3, env_kwargs=kw, progress=False)
    vec, tvec = evaluate(
        env_id, specs, episodes=5, seed=3, env_kwargs=kw, progress=False, vectorized=True
    )
    for spec in specs:
        _close(seq[spec], vec[spec])
        assert [len(t.t) for t in tseq[spec]] == [len(t.t) for t in tvec[spec]]


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda s: s.update(axis=[]), ["unknown key 'axis'"]),
        # issue 20's probe: n: 100000000 checked silently for minutes (10 GB with --seeds alike)
        (
            lambda s: s["axes"].append(
                {"field": "gains.K_D", "random": {"low": 1, "high": 2, "n": 100_000_000}}
            ),
            ["n=100,000,000 draws", "at most 10,000 trials"],
        ),
        (
            lambda s: s["axes"].extend(
                [
                    {"field": "gains.K_D", "random": {"low": 0.1, "high": 2, "n": 100}},
                    {"field": "seed", "random": {"low": 0, "high": 1e6, "n": 30, "integer": True}},
                ]
            ),
            ["trials; a sweep runs at most 10,000"],
        ),
        (lambda s: s["job"]["evaluate"].update(episode=3), ["unknown field 'episode'"]),
        (lambda s: s["axes"][0].update(values=[]), ["axes[0].values", "policy", "empty"]),
        (lambda s: s["job"]["evaluate"].update(episodes="ten"), ["episodes='ten'", "integer"]),
        (lambda s: s["axes"].append({"field": "gainz.K_D", "values": [1]}), ["'gainz'"]),
        (lambda s: s.update(metrics=["steady_error"]), ["unknown metric 'steady_error'"]),
        (lambda s: s["axes"][0].update(values=["pd:nope"]), ["trial t0000", "pd:nope"]),
        (lambda s: s.update(job={"fit": {}}), ["job:", "evaluate or train"]),
        (
            lambda s: s["axes"].append({"field": "seed", "random": {"low": 0, "high": 1}}),
            ["axes[2].random", "n are required"],
        ),
        # a trial value its env refuses: found by making the env and the policy, not on Ray
        (
            lambda s: s["axes"].append({"field": "env_kwargs.coupling_stifness", "values": [1]}),
            ["trial t0000", "coupling_stifness", "Finger-v0 refuses"],
        ),
        (
            lambda s: s["axes"].append(
                {"field": "env_kwargs.model.coupling_stiffness", "values": [2.0, -1.0]}
            ),
            ["trial t0001", "coupling_stiffness=-1.0", "env_kwargs="],
        ),
        (
            lambda s: s["job"]["evaluate"]["env_kwargs"].update(coupling="linaer"),
            ["trial t0000", "linaer"],
        ),
        (
            lambda s: s["axes"].append(
                {"field": "controller.model.coupling_stiffness", "values": [-2.0]}
            ),
            ["trial t0000", "policy 'pd:feedforward'", "coupling_stiffness=-2.0"],
        ),
        (
            lambda s: s["axes"].append({"field": "controller.model.stifness", "values": [1.0]}),
            ["trial t0000", "controller=", "stifness"],
        ),
        # an axis with a value twice: the same trial twice
        (lambda s: s["axes"][1].update(values=[0.5, 0.5]), ["axes[1].values", "twice"]),
        (lambda s: s["axes"][1].update(values=[2, 0.5, 2.0]), ["axes[1].values", "2.0", "twice"]),
        (lambda s: s["axes"][0].update(values=["pd:none", "pd:none"]), ["'pd:none'", "twice"]),
        (
            lambda s: s["axes"].append(
                {"field": "seed", "random": {"low": 0, "high": 2, "n": 6, "integer": True}}
            ),
            ["axes[2].random (seed)", "repeat", "widen"],
        ),
        # two axes on one value: the second overwrites the first
        (
            lambda s: s["axes"].append({"field": "gains", "name": "g", "values": [{"K_D": 1}]}),
            ["axes[2].field='gains' overlaps", "gains.K_P"],
        ),
        (
            lambda s: s["axes"].append({"field": "policies", "values": [["zero"]]}),
            ["overlaps", "'policy'"],
        ),
        # no axes: a grid of nothing
        (lambda s: s.pop("axes"), ["axes: none given"]),
        (lambda s: s.update(axes=[]), ["axes: none given"]),
    ],
)
def test_bad_sweep_file_names_the_key(tmp_path, change, words):
    sweep = json.loads(json.dumps(SWEEP))
    change(sweep)
    with pytest.raises(SweepError) as err:
        run_sweep(_write(tmp_path, sweep), out=tmp_path / "out")
    for w in words:
        assert w in str(err.value)
    assert not (tmp_path / "out").exists()  # refused before any work


@pytest.mark.parametrize(
    "change, words",
    [
        (
            lambda j: j["env_kwargs"].update(model={"coupling_stiffness": -1.0}),
            ["trial t0000", "env_kwargs=", "coupling_stiffness=-1.0"],
        ),
        (
            lambda j: j.update(eval_env_kwargs={"random_targt": True}),
            ["eval_env_kwargs=", "random_targt"],
        ),
        (
            lambda j: j["overrides"].update(n_stepz=64),
            ["trial t0000", "'n_stepz' is not a hyperparameter of PPO"],
        ),
        (lambda j: j["overrides"].update(gamma=1.5), ["trial t0000", "gamma=1.5"]),
        (
            lambda j: j["env_kwargs"].update(max_episode_steps=-1),
            ["trial t0000", "env_kwargs.max_episode_steps=-1 is out of range"],
        ),
        (
            lambda j: j.update(eval_env_kwargs={"max_episode_steps": 0}),
            ["eval_env_kwargs.max_episode_steps=0 is out of range"],
        ),
        (lambda j: j["overrides"].update(gamma=math.nan), ["trial t0000", "gamma", "not finite"]),
    ],
)
def test_bad_train_trial_env_refused_before_any_folder(tmp_path, change, words):
    sweep = json.loads(json.dumps(TRAIN_SWEEP))
    change(sweep["job"]["train"])
    with pytest.raises(SweepError) as err:
        run_sweep(_write(tmp_path, sweep), out=tmp_path / "out")
    for w in words:
        assert w in str(err.value)
    assert not (tmp_path / "out").exists()


def test_cli_bad_trial_is_one_line_exit_2(tmp_path, capsys):
    from softrigid.experiments.cli import main

    sweep = json.loads(json.dumps(SWEEP))
    sweep["axes"].append({"field": "env_kwargs.model.coupling_stiffness", "values": [-1.0]})
    rc = main(["sweep", str(_write(tmp_path, sweep)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "trial t0000" in err and "coupling_stiffness=-1.0" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "address, words",
    [
        ("127.0.0.1:1", ["127.0.0.1:1", "no Ray head", "ray start --head --port=1"]),
        ("nosuchhost.invalid:6379", ["'nosuchhost.invalid' is not known"]),
        ("127.0.0.1", ["expected auto or HOST:PORT"]),
        ("127.0.0.1:0", ["expected auto or HOST:PORT"]),
        ("127.0.0.1:port", ["expected auto or HOST:PORT"]),
    ],
)
def test_address_without_a_head_is_refused(tmp_path, address, words):
    """Checked before Ray starts (no Ray needed) and before any folder is made."""
    from softrigid.experiments.sweep.engine import check_address

    with pytest.raises(UsageError) as err:
        check_address(address)
    for w in words:
        assert w in str(err.value)
    with pytest.raises(UsageError):
        run_sweep(_write(tmp_path, SWEEP), out=tmp_path / "out", address=address, quiet=True)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("answer", [None, b"HTTP/1.1 400 Bad Request\r\n\r\n"])
def test_address_that_is_not_a_ray_head_is_refused(answer):
    """A port that accepts connections but is not Ray's (one that never answers, an HTTP/1
    server) is refused within the timeout instead of Ray retrying it for minutes."""
    from softrigid.experiments.sweep.engine import check_address

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(4)
        port = server.getsockname()[1]

        def serve():
            conn, _ = server.accept()
            with conn:
                conn.recv(64)
                if answer is not None:
                    conn.sendall(answer)
                time.sleep(1.0)

        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        with pytest.raises(UsageError, match=r"does not answer as a Ray head \(a gRPC server\)"):
            check_address(f"127.0.0.1:{port}", timeout=0.5)
        thread.join(5)


SHIPPED = [
    "finger-mismatch",
    "finger-sac-search",
    "finger-tqc-search",
    "flipper-sac-search",
    "gains-vs-certificate",
    "ppo-search",
    "rl-seeds",
    "testbed-force-mismatch",
    "testbed-sac-search",
    "testbedforce-ppo-search",
    "testbedforce-sac-search",
    "tqc-search",
]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_sweep_by_name_from_anywhere(tmp_path, monkeypatch, name):
    """A shipped sweep found by its name through the package's resources (not the working
    directory: run from an empty folder), the same sweep as its file; every trial checked."""
    import softrigid.experiments
    from softrigid.experiments.sweep import load_sweep, shipped_sweeps

    file = pathlib.Path(softrigid.experiments.__file__).parent / "sweeps" / f"{name}.yml"
    monkeypatch.chdir(tmp_path)
    assert list(shipped_sweeps()) == SHIPPED
    by_name = load_sweep(name)
    assert by_name == load_sweep(file) == load_sweep(f"{name}.yml")
    assert by_name["name"] == name


@pytest.mark.parametrize(
    "argv, rc, words",
    [
        (["--list"], 0, SHIPPED + ["plant coupling law x plant stiffness", "softrigid sweep NAME"]),
        (["finger-mismatc"], 2, ["finger-mismatc: no such file or shipped sweep", *SHIPPED]),
        (["sweeps/finger-mismatch"], 2, ["no such file;", "--list", *SHIPPED]),
        (["nothing.yml"], 2, ["nothing.yml: no such file;", *SHIPPED]),
        (["--list", "finger-mismatch"], 2, ["--list takes no sweep file"]),
        ([], 2, ["shipped sweep's name (--list)", "--resume DIR"]),
    ],
)
def test_sweep_names_and_list_on_the_command_line(tmp_path, monkeypatch, capsys, argv, rc, words):
    from softrigid.experiments.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["sweep", *argv]) == rc
    out = capsys.readouterr()
    text = out.out if rc == 0 else out.err
    if rc:
        assert len(text.strip().splitlines()) == 1
    for w in words:
        assert w in text
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_random_axis_is_seeded():
    sweep = json.loads(json.dumps(SWEEP))
    sweep["axes"][1] = {
        "field": "gains.K_P",
        "random": {"low": 0.1, "high": 10, "n": 3, "log": True},
    }
    a, b = validate_sweep(sweep), validate_sweep(sweep)
    assert a["axes"][1]["values"] == b["axes"][1]["values"]
    assert all(0.1 <= v <= 10 for v in a["axes"][1]["values"])


def test_certify_trial_gives_check_stability_numbers():
    """A trial with ``certify: true`` (run in this process) against check_stability called as the
    sweep did before it used controllers.stability.certify: rest +- pi, the target range's
    corners and default target, 4000 samples, seed 0, 16 basin samples. Equal, not close."""
    import gymnasium as gym
    from softrigid.controllers.stability import check_stability
    from softrigid.experiments.evaluate import policy_gains
    from softrigid.experiments.sweep import expand_trials, run_trial

    job = {"env_id": "softrigid/Finger-v0", "episodes": 1, "certify": True, "trial_plots": False}
    job["env_kwargs"] = {"max_episode_steps": 20, "coupling": "neo_hookean"}
    metrics = ["certified", "kp_lower_bound", "lambda_min_KP_Kaa", "max_real_eig"]
    sweep = validate_sweep(
        {"name": "c", "job": {"evaluate": job}, "metrics": metrics, "plots": False}
        | {"axes": [{"field": "gains.K_P", "values": [0.5]}]}
    )
    (trial,) = expand_trials(sweep)
    result = run_trial("evaluate", trial, "c")
    assert result["status"] == "ok", result["error"]
    got = result["metrics"]["pd:feedforward"]
    env = gym.make("softrigid/Finger-v0", **job["env_kwargs"])
    sim = env.unwrapped.simulation
    g = policy_gains("pd:feedforward", "softrigid/Finger-v0", {"K_P": 0.5})
    rest = np.array(sim.params.joint_rest)
    report = check_stability(
        sim.model,
        g["K_P"],
        g["K_D"],
        q_low=rest - math.pi,
        q_high=rest + math.pi,
        targets=np.vstack([sim.target_low, sim.target_high, sim.default_target]),
        samples=4000,
        seed=0,
        basin_samples=16,
    )
    env.close()
    assert got["certified"] == float(report.satisfied)
    assert got["kp_lower_bound"] == report.kp_lower_bound
    assert got["lambda_min_KP_Kaa"] == report.lambda_min_KP_Kaa
    assert got["max_real_eig"] == max(report.numerical.max_real_eig)


TRAIN_JOB = {
    "env_id": "softrigid/Finger-v0",
    "algo": "ppo",
    "timesteps": 300,  # two rollouts of n_steps x n_envs = 256: SB3 trains 512 steps
    "n_envs": 2,
    "torch_threads": 2,
    "eval_freq": 512,
    "eval_episodes": 4,
    "env_kwargs": {"max_episode_steps": 150},
    "overrides": {"n_steps": 128, "batch_size": 128},
}
TRAIN_SWEEP = {
    "name": "rl",
    "job": {"train": TRAIN_JOB},
    "axes": [{"field": "seed", "values": [0, 1]}],
    "metrics": ["train_time_s", "trained_steps", "steady_state_error", "return"],
    "plots": False,
}


def test_trial_resources_cpus_and_gpus():
    job = validate_sweep(TRAIN_SWEEP)["job"]
    assert trial_resources("evaluate", SWEEP["job"]["evaluate"], 4) == {"num_cpus": 1}
    assert trial_resources("train", job | {"torch_threads": 3}, 4) == {"num_cpus": 3}
    assert trial_resources("train", job | {"device": "auto"}, 0) == {"num_cpus": 2}
    assert trial_resources("train", job | {"device": "auto"}, 1) == {"num_cpus": 2, "num_gpus": 1}
    assert trial_resources("train", job | {"device": "cuda"}, 2) == {"num_cpus": 2, "num_gpus": 1}
    with pytest.raises(SweepError, match=r"job\.train\.device=cuda.* has 0 GPUs"):
        trial_resources("train", job | {"device": "cuda"}, 0)


def test_plots_are_of_the_metrics_only(tmp_path):
    axes = [{"field": "algo", "values": ["ppo", "a2c"]}, {"field": "seed", "values": [0, 1]}]
    job = TRAIN_JOB | {"overrides": {"n_steps": 128}}  # batch_size: PPO's, A2C has none
    sweep = {"job": {"train": job}, "axes": axes, "metrics": ["return", "train_time_s"]}
    sweep = validate_sweep(TRAIN_SWEEP | sweep)
    lines = ["trial,algo,seed,return,train_time_s,status,attempts,wall_time_s,error"]
    for i, (algo, seed) in enumerate([("ppo", 0), ("ppo", 1), ("a2c", 0), ("a2c", 1)]):
        lines.append(f"t{i:04d},{algo},{seed},{-100 - i},{1 + i},ok,{1 + (i == 2)},2.5,")
    (tmp_path / "results.csv").write_text("\n".join(lines) + "\n")
    written = plot_sweep(tmp_path, sweep)  # one categorical axis besides the seeds
    assert sorted(p.name for p in written) == ["plot-return.png", "plot-train_time_s.png"]
    assert all(p.stat().st_size > 0 for p in written)


# ------------------------------------------------------------------ Ray
ray = pytest.importorskip("ray")


def _direct(point):
    spec = point["policy"]
    res, _ = evaluate(
        "softrigid/Finger-v0",
        [spec],
        episodes=3,
        env_kwargs=ENV_KW,
        gains={"K_P": point["gains.K_P"]},
        progress=False,
    )
    return res[spec]


def _metrics(folder):
    return {k: v["metrics"] for k, v in read_results(folder).items()}


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    folder = run_sweep(_write(tmp, SWEEP), out=tmp / "out", num_cpus=2, quiet=True)
    assert not ray.is_initialized()  # the local instance is stopped again
    return folder


def test_local_sweep_equals_evaluate_one_by_one(local_run):
    rows = read_results(local_run)
    state = yaml.safe_load((local_run / "sweep.yml").read_text())
    assert state["status"] == "finished" and "versions" in state and "git_commit" in state
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows.values())
    for t in state["trials"]:
        got = rows[t["id"]]["metrics"][t["policy"]]
        _close({k: v for k, v in _direct(t).items()}, got)
        assert (local_run / "trials" / t["id"] / "run.yml").is_file()
    csv_lines = (local_run / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and csv_lines[0].startswith("trial,policy,gains.K_P,")
    assert "status,attempts,wall_time_s" in csv_lines[0]
    assert all(r["attempts"] == 1 for r in rows.values())


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_HEAD: dict[str, tuple[int, str]] = {}  # address -> (process group, temp dir) of the head fixture


@pytest.fixture(scope="module")
def head():
    """A Ray head of this test's own, stopped by its process group: `ray stop --force` would
    stop every Ray instance on the machine, a user's running sweep too (it stopped one)."""
    port = _free_port()
    ray_bin = str(pathlib.Path(sys.executable).with_name("ray"))
    temp = tempfile.mkdtemp(prefix="rayt", dir="/tmp")  # short: Ray's socket paths have a limit
    cmd = [ray_bin, "start", "--head", f"--port={port}", "--num-cpus=2", f"--temp-dir={temp}"]
    cmd += ["--include-dashboard=false", "--disable-usage-stats"]
    # its own session: the daemons it starts stay in the group whose id is this pid
    start = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL)
    try:
        assert start.wait(timeout=300) == 0
    except BaseException:  # a head half started: what it started goes too
        _stop_group(start.pid)
        raise
    address = f"127.0.0.1:{port}"
    _HEAD[address] = (start.pid, temp)
    try:
        yield address
    finally:
        if ray.is_initialized():
            ray.shutdown()
        _stop_group(start.pid)
        shutil.rmtree(temp, ignore_errors=True)


def _stop_group(pgid: int, timeout: float = 30.0) -> None:
    """SIGTERM to every process of the group, then SIGKILL to what is left after ``timeout``."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + timeout
        while _live_members(pgid) and time.monotonic() < deadline:
            time.sleep(0.2)
        if not _live_members(pgid):
            return


def _live_members(pgid: int) -> list[int]:
    """The processes of group ``pgid`` that still run (a zombie waits only to be reaped)."""
    live = []
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            state, _ppid, group = stat.read_text().rsplit(")", 1)[1].split()[:3]
        except (OSError, ValueError):
            continue
        if int(group) == pgid and state != "Z":
            live.append(int(stat.parent.name))
    return live


def test_the_head_fixture_stops_only_its_own_ray(head):
    """Every process of the fixture's head is in its process group (so the teardown's signal
    reaches them all), and a process of another group outlives ``_stop_group``."""
    pgid, temp = _HEAD[head]
    ours = []
    for proc in pathlib.Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and temp in (proc / "cmdline").read_text(errors="replace"):
                ours.append(int(proc.name))
        except OSError:  # gone meanwhile
            continue
    assert ours, "no process of the fixture's head found by its temp dir"
    assert {os.getpgid(pid) for pid in ours} == {pgid}
    group = subprocess.Popen(["sh", "-c", "sleep 600 & sleep 600"], start_new_session=True)
    other = subprocess.Popen(["sleep", "600"], start_new_session=True)
    try:
        time.sleep(0.5)  # sh has started its two sleeps
        assert len(_live_members(group.pid)) == 3
        _stop_group(group.pid, timeout=10)
        assert _live_members(group.pid) == [] and group.wait(timeout=10) != 0
        assert other.poll() is None
    finally:
        other.kill()
        other.wait()


def test_cluster_sweep_equals_local(head, local_run, tmp_path):
    folder = run_sweep(_write(tmp_path, SWEEP), out=tmp_path / "out", address=head, quiet=True)
    assert not ray.is_initialized()
    rows = read_results(folder)
    assert all(r["status"] == "ok" for r in rows.values()), {k: r["error"] for k, r in rows.items()}
    assert _metrics(folder).keys() == _metrics(local_run).keys()
    for tid, m in _metrics(local_run).items():
        for spec, values in m.items():
            _close(values, _metrics(folder)[tid][spec])
    assert yaml.safe_load((folder / "sweep.yml").read_text())["ray"]["address"] == head


def test_killed_worker_trial_is_retried(head, tmp_path, monkeypatch):
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("SOFTRIGID_SWEEP_PID_DIR", str(pids))
    monkeypatch.setenv("SOFTRIGID_SWEEP_TRIAL_DELAY", "2")
    killed = []

    def killer():
        deadline = time.time() + 60
        while time.time() < deadline and not killed:
            for p in sorted(pids.glob("t0001.*.pid")):
                pid = int(p.read_text())
                os.kill(pid, signal.SIGKILL)  # the worker running trial t0001, mid-trial
                killed.append(pid)
                break
            time.sleep(0.05)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    folder = run_sweep(_write(tmp_path, SWEEP), out=tmp_path / "out", address=head, quiet=True)
    thread.join(5)
    assert killed
    rows = read_results(folder)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows.values())
    attempts = sorted(pids.glob("t0001.*.pid"))
    assert len(attempts) == 2 and str(killed[0]) in attempts[0].name + attempts[1].name
    assert {tid: r["attempts"] for tid, r in rows.items()} == {
        "t0000": 1,
        "t0001": 2,
        "t0002": 1,
        "t0003": 1,
    }
    table = list(csv.DictReader((folder / "results.csv").open()))
    assert len(table) == 4 and [r["attempts"] for r in table] == ["1", "2", "1", "1"]


def test_trial_killed_on_every_attempt_is_failed_with_attempts(head, tmp_path, monkeypatch):
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("SOFTRIGID_SWEEP_PID_DIR", str(pids))
    monkeypatch.setenv("SOFTRIGID_SWEEP_TRIAL_DELAY", "2")
    killed: list[int] = []
    done = threading.Event()

    def killer():  # every attempt of the one trial, mid-trial
        while not done.is_set():
            for p in pids.glob("t0000.*.pid"):
                pid = int(p.read_text())
                if pid not in killed:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
            time.sleep(0.05)

    sweep = json.loads(json.dumps(SWEEP)) | {"retries": 1}
    sweep["axes"] = [{"field": "policy", "values": ["pd:feedforward"]}]
    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    try:
        folder = run_sweep(_write(tmp_path, sweep), out=tmp_path / "out", address=head, quiet=True)
    finally:
        done.set()
        thread.join(5)
    assert len(killed) == 2  # the first run and its one retry
    row = read_results(folder)["t0000"]
    assert row["status"] == "failed" and row["attempts"] == 2
    assert "WorkerCrashedError" in row["error"]
    (line,) = csv.DictReader((folder / "results.csv").open())
    assert (line["status"], line["attempts"]) == ("failed", "2")
    assert "WorkerCrashedError" in line["error"]


def test_interrupt_then_resume_skips_finished(head, tmp_path, monkeypatch):
    sweep_file = _write(tmp_path, SWEEP)
    out = tmp_path / "out"
    pids = tmp_path / "pids"
    pids.mkdir()
    env = os.environ | {"SOFTRIGID_SWEEP_TRIAL_DELAY": "1.5", "SOFTRIGID_SWEEP_PID_DIR": str(pids)}
    cmd = [sys.executable, "-m", "softrigid.experiments.sweep", str(sweep_file)]
    proc = subprocess.Popen(
        [*cmd, "--address", head, "--out", str(out), "--quiet"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 60
    while time.time() < deadline and len(read_results(out)) < 1:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    first = read_results(out)
    assert 1 <= len(first) < 4
    assert yaml.safe_load((out / "sweep.yml").read_text())["status"] == "interrupted"
    for p in pids.iterdir():
        p.unlink()
    monkeypatch.setenv("SOFTRIGID_SWEEP_PID_DIR", str(pids))
    folder = run_sweep(None, resume=out, address=head, quiet=True)
    rows = read_results(folder)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows.values())
    rerun = {p.name.split(".")[0] for p in pids.iterdir()}
    assert not rerun & set(first)  # finished trials were not run again
    assert rerun == set(rows) - set(first)
    for tid in first:
        assert rows[tid]["finished"] == first[tid]["finished"]
    assert not math.isnan(rows["t0000"]["metrics"]["pd:feedforward"]["steady_state_error"])


def _cut_last(lines):  # a crash in the middle of the last write
    return b"".join(lines[:-1]) + lines[-1][:40]


def _lost_newline(lines):  # the record whole, its newline not
    return b"".join(lines)[:-1]


def _zeros(lines):  # a file system that left the block's tail as zeros
    return b"".join(lines) + b"\0" * 17 + b"\n"


def _glued(lines):  # what an earlier --resume made of a cut line: the rerun appended to it
    return b"".join(lines[:-1]) + lines[-1][:40] + lines[-1]


@pytest.mark.parametrize(
    "tear, rerun, words",
    [
        (_cut_last, {"{last}"}, ["line 4: 40 bytes cut short (trial {last}, which runs again)"]),
        (_lost_newline, set(), ["line 4: a whole record without its newline, kept"]),
        (_zeros, set(), ["line 5: 17 bytes of no record, dropped"]),
        (_glued, set(), ["line 4: 40 bytes cut short", "record of trial {last} after them kept"]),
    ],
)
def test_resume_repairs_a_torn_results_line(
    head, local_run, tmp_path, monkeypatch, capsys, tear, rerun, words
):
    """--resume of a finished folder whose results.jsonl a crash left torn: the torn bytes go to
    results.jsonl.torn, the trial they held runs again, every line parses, and it says so."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(local_run, out)
    path = out / "results.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    assert len(lines) == 4
    path.write_bytes(tear(lines))
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("SOFTRIGID_SWEEP_PID_DIR", str(pids))
    run_sweep(None, resume=out, address=head, quiet=True)
    err = capsys.readouterr().err
    last = json.loads(lines[-1])["id"]  # the trial that finished last
    for w in words:
        assert w.format(last=last) in err
    assert str(path) in err
    text = path.read_text()
    assert text.endswith("\n")
    rows = [json.loads(line) for line in text.splitlines()]  # every line a record
    assert sorted(r["id"] for r in rows) == ["t0000", "t0001", "t0002", "t0003"]
    assert all(r["status"] == "ok" for r in rows)
    assert {p.name.split(".")[0] for p in pids.iterdir()} == {r.format(last=last) for r in rerun}
    assert yaml.safe_load((out / "sweep.yml").read_text())["status"] == "finished"
    if tear is not _lost_newline:
        assert (out / "results.jsonl.torn").stat().st_size > 0


def test_address_where_nothing_listens_exits_2_at_once(tmp_path):
    """The command line, as the issue ran it: a port where nothing listens answers with one
    line and exit 2 (a hang fails this test by its timeout), and writes no folder."""
    port = _free_port()  # closed again: nothing listens there
    cmd = [sys.executable, "-m", "softrigid.experiments.sweep", str(_write(tmp_path, SWEEP))]
    cmd += ["--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "out")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    (line,) = proc.stderr.strip().splitlines()
    assert f"no Ray head at 127.0.0.1:{port}" in line
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ training trials
TRAIN_FILES = {
    "config.yml",
    "run.yml",
    "model.zip",
    "vecnormalize.pkl",
    "best_model.zip",
    "best_vecnormalize.pkl",
    "evaluations.csv",
    "progress.csv",
    "monitor.csv",
    "training.png",
    "eval-metrics.json",
}


@pytest.fixture(scope="module")
def train_run(tmp_path_factory):
    """Two PPO trials of 2 CPUs each (torch_threads: 2) on a local 2-CPU instance."""
    tmp = tmp_path_factory.mktemp("train")
    folder = run_sweep(_write(tmp, TRAIN_SWEEP), out=tmp / "out", num_cpus=2, quiet=True)
    assert not ray.is_initialized()
    return folder


def test_train_sweep_writes_train_run_folders_and_metrics(train_run):
    rows = read_results(train_run)
    assert sorted(rows) == ["t0000", "t0001"]
    for tid, seed in (("t0000", 0), ("t0001", 1)):
        folder = train_run / "trials" / tid
        assert TRAIN_FILES <= {p.name for p in folder.iterdir()}, sorted(folder.iterdir())
        assert any((folder / "checkpoints").iterdir())
        config = yaml.safe_load((folder / "config.yml").read_text())
        assert (config["algo"], config["seed"], config["resolved"]["n_envs"]) == ("ppo", seed, 2)
        record = yaml.safe_load((folder / "run.yml").read_text())
        assert record["command"] == "train" and record["args"]["trained_timesteps"] == 512
    table = list(csv.DictReader((train_run / "results.csv").open()))
    assert [r["trial"] for r in table] == ["t0000", "t0001"]
    assert [r["seed"] for r in table] == ["0", "1"]
    for r in table:
        assert (r["status"], r["attempts"], r["error"]) == ("ok", "1", "")
        assert r["trained_steps"] == "512"  # what SB3 ran (whole rollouts), not timesteps
        assert float(r["train_time_s"]) > 0
        assert math.isfinite(float(r["steady_state_error"])) and float(r["return"]) < 0
    assert table[0]["return"] != table[1]["return"]  # the seed axis reached the trials


def test_train_trial_gets_the_cpus_it_asks_for(train_run):
    rows = sorted(read_results(train_run).values(), key=lambda r: r["start_unix"])
    for r in rows:
        assert r["resources"] == {"CPU": 2.0}
        assert r["threads"] == {"torch": 2, "numba": 2}
    # 2 + 2 CPUs on a 2-CPU instance: Ray runs them one after the other
    assert rows[1]["start_unix"] >= rows[0]["end_unix"]


_DIRECT = """
import json, sys
from softrigid.experiments.cli import main
from softrigid.experiments.evaluate import evaluate
out, seed = sys.argv[1], sys.argv[2]
assert main(["train", "softrigid/Finger-v0", "--algo", "ppo", "--timesteps", "300",
             "--n-envs", "2", "--seed", seed, "--eval-freq", "512",
             "--set", "n_steps=128", "--set", "batch_size=128",
             "--env-kwargs", "max_episode_steps=150", "--out", out, "--no-progress"]) == 0
spec = f"sb3:ppo:{out}/model.zip"
res, _ = evaluate("softrigid/Finger-v0", [spec], episodes=4, seed=10000, progress=False,
                  env_kwargs={"random_target": True, "max_episode_steps": 150}, vectorized=True)
print(json.dumps(res[spec]))
"""


def test_train_trial_equals_train_then_evaluate(train_run, tmp_path):
    """The trial of seed 1 against `softrigid train` and the same vectorized evaluation of its
    model.zip, in a process with the trial's threads (torch and numba 2: torch's sums depend
    on its thread count, at about 1e-10 here). Equal but the wall times."""
    env = os.environ | {"OMP_NUM_THREADS": "2", "NUMBA_NUM_THREADS": "2"}
    out = tmp_path / "direct"
    proc = subprocess.run(
        [sys.executable, "-c", _DIRECT, str(out), "1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    direct = json.loads(proc.stdout.strip().splitlines()[-1])
    got = read_results(train_run)["t0001"]["metrics"]["ppo"]
    assert got["trained_steps"] == 512
    _close(direct, got, tol=0)  # bit for bit (NaN where NaN), but the policy's call time
    trial = train_run / "trials" / "t0001"
    curve = [r[:-1] for r in csv.reader((trial / "evaluations.csv").open())]
    assert curve == [r[:-1] for r in csv.reader((out / "evaluations.csv").open())]
    ours, theirs = (yaml.safe_load((d / "config.yml").read_text()) for d in (trial, out))
    assert ours["resolved"] == theirs["resolved"] and ours["seed"] == theirs["seed"] == 1


def test_train_sweep_refuses_what_the_cluster_cannot_give(tmp_path):
    ray.init(address="local", num_cpus=2, num_gpus=0, include_dashboard=False)
    try:
        for change, words in (
            ({"device": "cuda"}, ["trial t0000 (seed=0)", "job.train.device=cuda", "0 GPUs"]),
            ({"torch_threads": 3}, ["torch_threads=3", "largest node", "has 2"]),
        ):
            sweep = json.loads(json.dumps(TRAIN_SWEEP))
            sweep["job"]["train"].update(change)
            with pytest.raises(SweepError) as err:
                run_sweep(_write(tmp_path, sweep), out=tmp_path / "out", quiet=True)
            for w in words:
                assert w in str(err.value)
            assert not (tmp_path / "out").exists()  # refused before any folder or trial
    finally:
        ray.shutdown()
