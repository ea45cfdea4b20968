"""``softrigid sweep``: a grid (or random draws) of evaluation or training trials, run on Ray.

A sweep file (YAML, read with ``yaml.safe_load``; ``docs/sweeps.md``)::

    name: finger-mismatch              # the default output folder: runs/sweep-<name>
    job:
      evaluate:                        # or train:
        env_id: softrigid/Finger-v0
        policies: [pd:feedforward]
        episodes: 16
        env_kwargs: {random_target: true}
        controller: {coupling: linear, model: {coupling_stiffness: 2.0}}
    axes:
      - field: env_kwargs.coupling     # a dotted path into the job
        values: [linear, distance, rejection, neo_hookean]
      - field: gains.K_P
        random: {low: 0.1, high: 10, n: 8, log: true}   # drawn once, from the sweep's seed
    metrics: [steady_state_error, settling_time]
    retries: 2                         # re-runs of a trial whose worker died
    seed: 0                            # of the random axes' draws

Every point of the product of the axes is one trial: the job with the axes' values put in, run as
one Ray task into its own run folder ``trials/<id>/`` in the layout ``evaluate`` / ``train`` write
(``metrics.json``, plots, ``run.yml``; ``config.yml``, ``model.zip``, ... for training). The
trial runs in a temporary folder on the worker and returns its files, so it works on a cluster
whose nodes share no disk with the driver. The sweep folder holds ``sweep.yml`` (the run record:
the resolved file, the trials, versions, git commit), ``results.jsonl`` (one line a finished trial,
appended and flushed as each finishes), ``results.csv`` (rewritten after each), the plots, and
``trials/``. ``--resume DIR`` reruns only the trials without an ``ok`` line.

A training trial is ``train(...)`` into its folder (``eval_freq``: its periodic evaluation, as
``train --eval-freq``), then its final ``model.zip`` evaluated vectorized on ``eval_episodes``
episodes of seeds 10000.. (random targets); the metrics add ``train_time_s`` and
``trained_steps`` (what SB3 ran: whole rollouts, so at least ``timesteps``).

Resources (:func:`trial_resources`): an evaluation trial asks Ray for 1 CPU. A training trial asks
for ``torch_threads`` CPUs (default 1) and runs torch's intra-op pool and numba's kernel threads
at that count: the two take turns (an env step, then the policy), so the process keeps that many
cores busy. ``n_envs`` adds none: ``train`` steps every copy in its own process (the native
batched env, one kernel call, or a ``DummyVecEnv``); it never starts a ``SubprocVecEnv``. A GPU is
asked for with ``device: cuda`` (an error when the cluster has none) or ``auto`` when the cluster
has one.

Attempts (the ``attempts`` column): Ray reruns a task whose worker died, on any node, and tells
only the core worker which attempt it runs; the trial reads that count (:func:`_attempt`). A trial
whose worker died on every attempt is recorded ``failed`` with Ray's error and ``retries + 1``
attempts. Not a marker file in the trial's folder: that folder is on the driver, which a worker's
node need not share; not a counting actor: a task blocked in ``ray.get`` lends its CPUs out, and
a second trial then runs on them (seen: two 2-CPU trials at once on 2 CPUs).

Ray is imported only here, and only when a sweep runs: everything else works without it.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import json
import math
import os
import pathlib
import shutil
import tempfile
import time
import warnings
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from typing import Any

import numpy as np
import yaml

from ..checks import UsageError, atomic_write_text, check_number, check_output_dir
from ..run_record import json_safe, write_run_record

__all__ = [
    "SweepError",
    "load_sweep",
    "validate_sweep",
    "expand_trials",
    "run_trial",
    "trial_resources",
    "run_sweep",
    "read_results",
    "plot_sweep",
]

SWEEP_KEYS = ("name", "description", "job", "axes", "metrics", "retries", "seed", "plots")
JOB_KINDS = ("evaluate", "train")
EVALUATE_FIELDS = {
    "env_id": str,
    "policies": list,
    "episodes": int,
    "seed": int,
    "env_kwargs": dict,
    "gains": dict,
    "controller": dict,
    "vectorized": bool,
    "certify": bool,
    "converge_tol": float,
    "trial_plots": bool,
}
TRAIN_FIELDS = {
    "env_id": str,
    "algo": str,
    "seed": int,
    "timesteps": int,
    "n_envs": int,
    "hyperparams": str,
    "overrides": dict,
    "env_kwargs": dict,
    "device": str,
    "torch_threads": int,
    "eval_episodes": int,
    "eval_env_kwargs": dict,
    "eval_freq": int,
}
EVALUATE_DEFAULTS: dict[str, Any] = {
    "policies": ["pd:feedforward"],
    "episodes": 8,
    "seed": 0,
    "env_kwargs": {},
    "gains": {},
    "controller": None,
    "vectorized": True,
    "certify": False,
    "converge_tol": 1e-2,
    "trial_plots": True,
}
TRAIN_DEFAULTS: dict[str, Any] = {
    "algo": "ppo",
    "seed": 0,
    "timesteps": None,
    "n_envs": None,
    "hyperparams": None,
    "overrides": {},
    "env_kwargs": {},
    "device": "cpu",
    "torch_threads": 1,
    "eval_episodes": 8,
    "eval_env_kwargs": None,
    "eval_freq": None,  # train's default: a tenth of the run
}
# fields whose values may be reached into with a dotted path (env_kwargs.model.coupling_stiffness)
_NESTED = ("env_kwargs", "gains", "controller", "overrides", "eval_env_kwargs")
EPISODE_METRICS = (
    "steady_state_error",
    "settling_time",
    "overshoot",
    "rms_tracking_error",
    "control_effort",
    "max_torque",
    "return",
    "action_time_us",
    "force_error_rel",
    "force_estimate_error_rel",
    "terminated_episodes",
    "steady_state_error_per_joint",
)
DERIVED_METRICS = (
    "converged",  # fraction of episodes whose final error is within converge_tol (rad)
    "certified",  # 1 when check_stability's sufficient condition holds, else 0 (certify: true)
    "kp_lower_bound",
    "lambda_min_KP_Kaa",
    "max_real_eig",  # largest real part of the closed loop's Jacobian eigenvalues (certify: true)
)
TRAIN_METRICS = ("train_time_s", "trained_steps")
STATUSES = ("ok", "failed")
# test hooks (docs/sweeps.md): a trial writes its worker's pid into this folder, and waits
_PID_DIR_ENV = "SOFTRIGID_SWEEP_PID_DIR"
_DELAY_ENV = "SOFTRIGID_SWEEP_TRIAL_DELAY"


class SweepError(UsageError):
    """A sweep file that cannot be run: the message names the key."""


# --------------------------------------------------------------------------------- the file
def load_sweep(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate the sweep file ``path`` (:func:`validate_sweep`); the resolved mapping."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {path}: no such file")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        raise SweepError(
            f"sweep file {path}: not valid YAML: {' '.join(str(err).split())}"
        ) from err
    return validate_sweep(raw, where=str(path), default_name=path.stem)


def _type_name(t: type) -> str:
    return {
        str: "a string",
        int: "an integer",
        float: "a number",
        bool: "true or false",
        list: "a list",
        dict: "a mapping",
    }[t]


def _check_type(where: str, key: str, value: Any, t: type) -> Any:
    if value is None:
        return value
    ok = isinstance(value, t) and not (t in (int, float) and isinstance(value, bool))
    if t is float and isinstance(value, int) and not isinstance(value, bool):
        ok, value = True, float(value)
    if not ok:
        raise SweepError(
            f"{where}: {key}={value!r} is {type(value).__name__}; expected {_type_name(t)}"
        )
    return value


def _get(job: Mapping[str, Any], path: str) -> Any:
    cur: Any = job
    for part in path.split("."):
        cur = cur.get(part) if isinstance(cur, Mapping) else None
    return cur


def _set(job: dict[str, Any], path: str, value: Any) -> None:
    if path == "policy":
        job["policies"] = [value]
        return
    parts = path.split(".")
    cur = job
    for part in parts[:-1]:
        if not isinstance(cur.get(part), dict):
            cur[part] = {}
        cur = cur[part]
    cur[parts[-1]] = copy.deepcopy(value)


def validate_sweep(
    raw: Any, *, where: str = "sweep file", default_name: str = "sweep"
) -> dict[str, Any]:
    """The sweep mapping ``raw`` checked and resolved (defaults filled in, random axes drawn); a
    :class:`SweepError` naming the key otherwise. Every trial's job is checked too, as
    ``evaluate`` / ``train`` would check it, before anything runs."""
    if not isinstance(raw, dict):
        raise SweepError(f"{where}: expected a mapping with keys {', '.join(SWEEP_KEYS)}")
    for key in raw:
        if key not in SWEEP_KEYS:
            raise SweepError(f"{where}: unknown key {key!r}; expected {', '.join(SWEEP_KEYS)}")
    name = _check_type(where, "name", raw.get("name", default_name), str)
    if not name or any(c in name for c in "/\\ "):
        raise SweepError(f"{where}: name={name!r}: expected a non-empty name without / or spaces")
    seed = _check_type(where, "seed", raw.get("seed", 0), int)
    check_number("seed", seed, low=0, integer=True)
    retries = _check_type(where, "retries", raw.get("retries", 2), int)
    if retries < 0:
        raise SweepError(f"{where}: retries={retries!r} is out of range; expected an integer >= 0")
    plots = _check_type(where, "plots", raw.get("plots", True), bool)
    job_raw = raw.get("job")
    if not isinstance(job_raw, dict) or len(job_raw) != 1 or next(iter(job_raw)) not in JOB_KINDS:
        raise SweepError(
            f"{where}: job: expected a mapping with one key, evaluate or train, got {job_raw!r}"
        )
    kind, fields = next(iter(job_raw.items()))
    fields = fields or {}
    if not isinstance(fields, dict):
        raise SweepError(f"{where}: job.{kind}: expected a mapping of fields, got {fields!r}")
    known = EVALUATE_FIELDS if kind == "evaluate" else TRAIN_FIELDS
    defaults = EVALUATE_DEFAULTS if kind == "evaluate" else TRAIN_DEFAULTS
    for key, value in fields.items():
        if key not in known:
            raise SweepError(
                f"{where}: job.{kind}: unknown field {key!r}; expected {', '.join(known)}"
            )
        _check_type(where, f"job.{kind}.{key}", value, known[key])
    if "env_id" not in fields:
        raise SweepError(f"{where}: job.{kind}: the field 'env_id' is required")
    job = copy.deepcopy(defaults) | copy.deepcopy(fields)
    if job.get("hyperparams") is not None:
        job["hyperparams"] = _absolute(job["hyperparams"])
    for key, t in known.items():
        if key in job:
            job[key] = _check_type(where, f"job.{kind}.{key}", job[key], t)

    axes_raw = raw.get("axes", [])
    if not isinstance(axes_raw, list):
        raise SweepError(f"{where}: axes: expected a list of {{field, values}} mappings")
    rng = np.random.default_rng(seed)
    axes: list[dict[str, Any]] = []
    for i, axis in enumerate(axes_raw):
        at = f"axes[{i}]"
        if not isinstance(axis, dict):
            raise SweepError(f"{where}: {at}: expected a mapping with field and values (or random)")
        for key in axis:
            if key not in ("field", "values", "random", "name"):
                raise SweepError(
                    f"{where}: {at}: unknown key {key!r}; expected field, values, random, name"
                )
        field = axis.get("field")
        if not isinstance(field, str) or not field:
            raise SweepError(f"{where}: {at}.field: expected a dotted path into the job")
        top = field.split(".")[0]
        if field == "policy" and kind == "evaluate":
            pass
        elif top not in known:
            raise SweepError(
                f"{where}: {at}.field={field!r}: unknown field {top!r} of job.{kind}; expected "
                + ", ".join(known)
                + (" or policy" if kind == "evaluate" else "")
            )
        elif "." in field and top not in _NESTED:
            raise SweepError(
                f"{where}: {at}.field={field!r}: {top} has no fields; a dotted path goes into "
                + ", ".join(n for n in _NESTED if n in known)
            )
        if ("values" in axis) == ("random" in axis):
            raise SweepError(f"{where}: {at} ({field}): give either values or random")
        if "values" in axis:
            values = axis["values"]
            if not isinstance(values, list):
                raise SweepError(f"{where}: {at}.values ({field}): expected a list")
            if not values:
                raise SweepError(f"{where}: {at}.values ({field}): the axis is empty")
            if "." not in field and field in known:
                for v in values:
                    _check_type(where, f"{at}.values ({field})", v, known[field])
        else:
            spec = axis["random"]
            if not isinstance(spec, dict):
                raise SweepError(f"{where}: {at}.random ({field}): expected {{low, high, n}}")
            for key in spec:
                if key not in ("low", "high", "n", "log", "integer"):
                    raise SweepError(
                        f"{where}: {at}.random: unknown key {key!r}; expected low, high, n, log, "
                        "integer"
                    )
            low = _check_type(where, f"{at}.random.low", spec.get("low"), float)
            high = _check_type(where, f"{at}.random.high", spec.get("high"), float)
            n = _check_type(where, f"{at}.random.n", spec.get("n"), int)
            if low is None or high is None or n is None:
                raise SweepError(f"{where}: {at}.random ({field}): low, high and n are required")
            if n < 1:
                raise SweepError(f"{where}: {at}.random.n ({field}): the axis is empty (n={n})")
            if not low <= high or (spec.get("log") and low <= 0):
                raise SweepError(
                    f"{where}: {at}.random ({field}): expected low <= high (> 0 with log)"
                )
            if spec.get("log"):
                draws = np.exp(rng.uniform(math.log(low), math.log(high), n))
            else:
                draws = rng.uniform(low, high, n)
            if spec.get("integer"):
                values = [int(round(v)) for v in draws]
            else:
                values = [float(v) for v in draws]
        name_ = axis.get("name", field)
        if not isinstance(name_, str) or not name_:
            raise SweepError(f"{where}: {at}.name: expected a non-empty string")
        if any(a["name"] == name_ for a in axes):
            raise SweepError(f"{where}: {at}: the axis name {name_!r} is used twice")
        if field == "hyperparams":  # read by the worker: a path that does not hang on its cwd
            values = [_absolute(v) for v in values]
        axes.append({"field": field, "name": name_, "values": values})

    # converged, certified, ...: computed by evaluation trials only
    allowed = EPISODE_METRICS + (TRAIN_METRICS if kind == "train" else DERIVED_METRICS)
    metrics = raw.get("metrics", ["steady_state_error"])
    if not isinstance(metrics, list) or not metrics:
        raise SweepError(f"{where}: metrics: expected a non-empty list of metric names")
    for m in metrics:
        if m not in allowed:
            raise SweepError(
                f"{where}: metrics: unknown metric {m!r}; expected {', '.join(allowed)}"
            )
    sweep = {
        "name": name,
        "description": raw.get("description", ""),
        "kind": kind,
        "job": job,
        "axes": axes,
        "metrics": list(metrics),
        "retries": retries,
        "seed": seed,
        "plots": plots,
    }
    for trial in expand_trials(sweep):
        _check_job(kind, trial["job"], f"{where}: trial {trial['id']} ({_describe(trial)})")
    return sweep


def _absolute(path: Any) -> Any:
    return str(pathlib.Path(path).resolve()) if isinstance(path, str) else path


def _describe(trial: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in trial["point"].items()) or "the base job"


def _check_job(kind: str, job: Mapping[str, Any], where: str) -> None:
    try:
        if kind == "evaluate":
            from ..evaluate import check_controller, check_evaluation

            check_evaluation(
                job["env_id"],
                job["policies"],
                episodes=job["episodes"],
                seed=job["seed"],
                env_kwargs=job["env_kwargs"],
                gains=job["gains"],
            )
            check_controller(job["controller"])
            check_number("converge_tol", job["converge_tol"], low=0, low_open=True)
        else:
            from softrigid.controllers.sb3_agent import ALGORITHMS

            from ..checks import check_env_id
            from ..train import TrainError, load_hyperparams

            check_env_id(job["env_id"], command="sweep")
            algo = str(job["algo"]).lower().replace("-", "").replace("_", "")
            if algo not in ALGORITHMS:
                raise UsageError(
                    f"algo={job['algo']!r} is not an algorithm; choose one of: "
                    + ", ".join(ALGORITHMS)
                )
            try:
                load_hyperparams(algo, job["env_id"], job["hyperparams"])
            except TrainError as err:
                raise UsageError(f"hyperparams: {err}") from None
            check_number("seed", job["seed"], low=0, integer=True)
            for key in ("timesteps", "n_envs", "torch_threads", "eval_episodes", "eval_freq"):
                if job.get(key) is not None:
                    check_number(key, job[key], low=1, integer=True)
            if job["device"] not in ("cpu", "cuda", "auto"):
                raise UsageError(f"device={job['device']!r}: expected cpu, cuda or auto")
    except UsageError as err:
        raise SweepError(f"{where}: {err}") from None


def expand_trials(sweep: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The trials of ``sweep``: ``{"id", "point" (axis name -> value), "job"}`` in grid order."""
    axes = sweep["axes"]
    trials = []
    combos = itertools.product(*[a["values"] for a in axes]) if axes else [()]
    for i, combo in enumerate(combos):
        job = copy.deepcopy(sweep["job"])
        point = {}
        for axis, value in zip(axes, combo):
            _set(job, axis["field"], value)
            point[axis["name"]] = value
        trials.append({"id": f"t{i:04d}", "point": point, "job": job})
    return trials


# --------------------------------------------------------------------------------- one trial
def _final_error(traj: Any) -> float:
    e = traj.q[-1, list(traj.actuated)] - traj.qbar_a[-1]
    value = float(np.linalg.norm(e))
    return value if math.isfinite(value) else math.inf


def _certify(job: Mapping[str, Any]) -> dict[str, Any]:
    import gymnasium as gym
    from softrigid.controllers.stability import check_stability

    from ..evaluate import policy_gains

    env = gym.make(job["env_id"], **job["env_kwargs"])
    try:
        sim = env.unwrapped.simulation
        g = policy_gains("pd:feedforward", job["env_id"], job["gains"])
        rest = np.array(sim.params.joint_rest)
        targets = np.vstack([sim.target_low, sim.target_high, sim.default_target])
        report = check_stability(
            sim.model,
            g["K_P"],
            g["K_D"],
            q_low=rest - math.pi,
            q_high=rest + math.pi,
            targets=targets,
            samples=4000,
            seed=0,
            basin_samples=16,
        )
    finally:
        env.close()
    out = {
        "certified": float(bool(report.satisfied)),
        "kp_lower_bound": float(report.kp_lower_bound),
        "lambda_min_KP_Kaa": float(report.lambda_min_KP_Kaa),
    }
    num = report.numerical
    if num is not None:
        out["max_real_eig"] = float(max(num.max_real_eig))
    return out


def _evaluate_trial(job: Mapping[str, Any], out: pathlib.Path, argv: list[str]) -> dict:
    from ..evaluate import evaluate

    results, trajectories = evaluate(
        job["env_id"],
        job["policies"],
        episodes=job["episodes"],
        seed=job["seed"],
        env_kwargs=job["env_kwargs"],
        gains=job["gains"] or None,
        out=out if job["trial_plots"] else None,
        force=True,
        progress=False,
        argv=argv,
        vectorized=job["vectorized"],
        controller=job["controller"],
    )
    if not job["trial_plots"]:  # the metrics and the record only
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "metrics.json", json.dumps(json_safe(results), indent=2) + "\n")
        write_run_record(
            out,
            "evaluate",
            argv=argv,
            env_id=job["env_id"],
            env_kwargs=job["env_kwargs"],
            gains=job["gains"] or None,
            seed=job["seed"],
            seeds=[job["seed"] + i for i in range(job["episodes"])],
            args=dict(job),
            outputs=[out / "metrics.json"],
        )
    extra = _certify(job) if job["certify"] else {}
    metrics: dict[str, dict[str, Any]] = {}
    for spec, m in results.items():
        m = dict(m)
        m.setdefault("terminated_episodes", 0)
        trajs = trajectories[spec]
        if trajs and trajs[0].contact_force is None:
            tol = job["converge_tol"]
            m["converged"] = float(np.mean([_final_error(t) < tol for t in trajs]))
        metrics[spec] = m | extra
    return metrics


def _train_trial(job: Mapping[str, Any], out: pathlib.Path, argv: list[str]) -> dict:
    from ..evaluate import evaluate
    from ..train import EVAL_SEED, train

    t0 = time.perf_counter()
    train(
        job["env_id"],
        job["algo"],
        out=out,
        seed=job["seed"],
        timesteps=job["timesteps"],
        n_envs=job["n_envs"],
        hyperparams=job["hyperparams"],
        overrides=job["overrides"] or None,
        env_kwargs=job["env_kwargs"] or None,
        device=job["device"],
        eval_freq=job.get("eval_freq"),
        progress=False,
        argv=argv,
    )
    train_time = time.perf_counter() - t0
    # the final model (the run folder would give best_model.zip); its vecnormalize.pkl beside it
    spec = f"sb3:{job['algo']}:{out / 'model.zip'}"
    eval_kwargs = job["eval_env_kwargs"]
    if eval_kwargs is None:
        eval_kwargs = {"random_target": True} | dict(job["env_kwargs"] or {})
    results, _ = evaluate(
        job["env_id"],
        [spec],
        episodes=job["eval_episodes"],
        seed=EVAL_SEED,
        env_kwargs=eval_kwargs,
        progress=False,
        vectorized=True,
    )
    m = dict(results[spec])
    m.setdefault("terminated_episodes", 0)
    m["train_time_s"] = train_time
    record = yaml.safe_load((out / "run.yml").read_text(encoding="utf-8")) or {}
    m["trained_steps"] = int(record["args"]["trained_timesteps"])
    atomic_write_text(out / "eval-metrics.json", json.dumps(json_safe(results), indent=2) + "\n")
    return {job["algo"]: m}


def _attempt() -> int | None:
    """Which start of its Ray task this is (1, then 2, ... after a dying worker's retries): Ray's
    own count, which Ray gives the task's worker but no public API (the core worker's
    ``get_current_task_attempt_number``, kept for its task logs); None when it is not there."""
    try:
        from ray._private.worker import global_worker

        return int(global_worker.core_worker.get_current_task_attempt_number()) + 1
    except Exception:  # noqa: BLE001 - another Ray version: the count is unknown, not an error
        return None


def _set_threads(n: int) -> dict[str, int]:
    """Run torch's intra-op pool and numba's kernels on ``n`` threads (numba: at most the worker's
    ``NUMBA_NUM_THREADS``, which the sweep sets per task); the counts in effect."""
    import numba
    import torch

    # numba first: starting its OpenMP threading layer resets torch's count (sb3_vec_env)
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    torch.set_num_threads(n)
    return {"torch": torch.get_num_threads(), "numba": numba.get_num_threads()}


def run_trial(
    kind: str, trial: Mapping[str, Any], sweep_name: str, on_ray: bool = False
) -> dict[str, Any]:
    """Run one trial in a temporary folder; return ``{"id", "status", "metrics" ({policy:
    {metric: value}}), "error", "wall_time_s", "files" ({relative path: bytes}), "host",
    "pid", "attempts", "resources", "threads", "start_unix", "end_unix"}``. An error of the
    trial itself is caught and returned as ``status: failed`` (it would fail again: it is not
    retried); a dying worker is Ray's to retry. ``on_ray``: run as a Ray task, whose
    ``attempts`` (:func:`_attempt`) and ``resources`` (what Ray assigned it) are recorded; else
    ``attempts`` is 1. ``threads``: torch's and numba's thread counts of a training trial."""
    import platform

    started = time.perf_counter()
    result: dict[str, Any] = {"id": trial["id"], "host": platform.node(), "pid": os.getpid()}
    result["start_unix"] = time.time()
    result["attempts"] = 1
    if on_ray:
        import ray

        result["attempts"] = _attempt()
        result["resources"] = ray.get_runtime_context().get_assigned_resources()
    pid_dir = os.environ.get(_PID_DIR_ENV)
    if pid_dir:
        pathlib.Path(pid_dir, f"{trial['id']}.{os.getpid()}.pid").write_text(str(os.getpid()))
    delay = float(os.environ.get(_DELAY_ENV, "0") or 0)
    if delay > 0:
        time.sleep(delay)
    argv = ["softrigid", "sweep", sweep_name, "--trial", trial["id"]]
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f"softrigid-sweep-{trial['id']}-"))
    out = tmp / trial["id"]
    try:
        if kind == "evaluate":
            metrics = _evaluate_trial(trial["job"], out, argv)
        else:
            result["threads"] = _set_threads(_trial_cpus(kind, trial["job"]))
            metrics = _train_trial(trial["job"], out, argv)
        result |= {"status": "ok", "metrics": json_safe(metrics), "error": ""}
    except Exception as err:  # the trial's own failure: recorded, the sweep goes on
        text = " ".join(f"{type(err).__name__}: {err}".split())
        result |= {"status": "failed", "metrics": {}, "error": text}
    files = {}
    if out.is_dir():
        for p in sorted(out.rglob("*")):
            if p.is_file():
                files[p.relative_to(out).as_posix()] = p.read_bytes()
    shutil.rmtree(tmp, ignore_errors=True)
    result["files"] = files
    result["wall_time_s"] = time.perf_counter() - started
    result["end_unix"] = time.time()
    return result


# --------------------------------------------------------------------------------- results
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


# --------------------------------------------------------------------------------- plots
def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _label(v: Any) -> str:
    if isinstance(v, list) and len(v) == 1:
        v = v[0]
    return f"{v:g}" if isinstance(v, float) else str(v)


def plot_sweep(
    out: str | os.PathLike[str], sweep: Mapping[str, Any] | None = None
) -> list[pathlib.Path]:
    """Plots of ``results.csv`` chosen from the axes, one figure per metric
    (``plot-<metric>.png``): one axis (besides a ``seed`` axis): the metric against it, the mean
    over seeds with a band (min to max), or for a categorical axis (``algo``) every trial a dot
    and the mean with a min-max bar; two: a heatmap of the mean; three: a row of heatmaps, one
    per value of the third. More axes: no plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = pathlib.Path(out)
    if sweep is None:
        sweep = yaml.safe_load((out / "sweep.yml").read_text())["sweep"]
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    axes = [a for a in sweep["axes"] if a["field"] != "seed" and not a["field"].endswith(".seed")]
    if not rows or not 1 <= len(axes) <= 3:
        return []
    not_metrics = {"trial", "status", "attempts", "wall_time_s", "error"}
    metric_cols = [c for c in rows[0] if c not in not_metrics]
    metric_cols = [c for c in metric_cols if c not in {a["name"] for a in sweep["axes"]}]
    labels = [[_label(v) for v in a["values"]] for a in axes]

    def value(row: dict, col: str) -> float:
        try:
            return float(row[col]) if row["status"] == "ok" else math.nan
        except (TypeError, ValueError):
            return math.nan

    def key(row: dict, axis: dict) -> str:
        raw = row[axis["name"]]
        try:
            v = json.loads(raw)
        except (json.JSONDecodeError, TypeError):
            v = raw
        return _label(v)

    written = []
    for col in metric_cols:
        if col.endswith("_per_joint"):
            continue
        cells: dict[tuple[str, ...], list[float]] = {}
        for row in rows:
            cells.setdefault(tuple(key(row, a) for a in axes), []).append(value(row, col))
        safe = col.replace("/", "_").replace(":", "-")
        if len(axes) == 1:
            fig, ax = plt.subplots(figsize=(5.5, 3.6))
            xs = labels[0]
            vals = [cells.get((x,), [math.nan]) for x in xs]
            mean = np.array([np.nanmean(v) if np.isfinite(v).any() else np.nan for v in vals])
            lo = np.array([np.nanmin(v) if np.isfinite(v).any() else np.nan for v in vals])
            hi = np.array([np.nanmax(v) if np.isfinite(v).any() else np.nan for v in vals])
            pos = (
                np.array(axes[0]["values"], float)
                if _numeric(axes[0]["values"])
                else np.arange(len(xs))
            )
            if _numeric(axes[0]["values"]):
                ax.plot(pos, mean, "o-")
                ax.fill_between(pos, lo, hi, alpha=0.25, label="min-max over seeds")
            else:  # categories: no line between them; every trial a dot, the mean a bar
                for p, v in zip(pos, vals):
                    ax.plot(np.full(len(v), p), v, "o", color="C0", alpha=0.5, ms=5)
                ax.plot([], [], "o", color="C0", alpha=0.5, label="a trial (seed)")
                ax.errorbar(
                    pos,
                    mean,
                    yerr=[mean - lo, hi - mean],
                    fmt="_",
                    ms=24,
                    mew=2,
                    color="C1",
                    capsize=5,
                    label="mean, min-max over seeds",
                )
                ax.set_xticks(pos, xs)
                ax.set_xlim(pos[0] - 0.5, pos[-1] + 0.5)
            ax.set_xlabel(axes[0]["name"])
            ax.set_ylabel(col)
            ax.legend(fontsize=8)
        else:
            panels = labels[2] if len(axes) == 3 else [None]
            fig, axs = plt.subplots(
                1, len(panels), figsize=(3.2 * len(panels) + 1.5, 3.4), squeeze=False
            )
            allv = [v for vs in cells.values() for v in vs if math.isfinite(v)]
            vmin, vmax = (min(allv), max(allv)) if allv else (0.0, 1.0)
            log = bool(allv) and vmin > 0 and vmax / vmin > 100
            norm = matplotlib.colors.LogNorm(vmin, vmax) if log else None
            im = None
            for p, panel in enumerate(panels):
                ax = axs[0, p]
                grid = np.full((len(labels[0]), len(labels[1])), np.nan)
                for i, a in enumerate(labels[0]):
                    for j, b in enumerate(labels[1]):
                        k = (a, b) if panel is None else (a, b, panel)
                        v = np.array(cells.get(k, [math.nan]))
                        grid[i, j] = np.nanmean(v) if np.isfinite(v).any() else np.nan
                kw = {"norm": norm} if log else {"vmin": vmin, "vmax": vmax}
                im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", **kw)
                for i in range(grid.shape[0]):
                    for j in range(grid.shape[1]):
                        text = "-" if not np.isfinite(grid[i, j]) else f"{grid[i, j]:.2g}"
                        ax.text(j, i, text, ha="center", va="center", fontsize=7, color="w")
                ax.set_xticks(range(len(labels[1])), labels[1], fontsize=7)
                ax.set_yticks(range(len(labels[0])), labels[0], fontsize=7)
                ax.set_xlabel(axes[1]["name"])
                if p == 0:
                    ax.set_ylabel(axes[0]["name"])
                if panel is not None:
                    ax.set_title(f"{axes[2]['name']} = {panel}", fontsize=8)
            fig.colorbar(im, ax=axs[0, :].tolist(), label=col)
        fig.suptitle(f"sweep {sweep['name']}: {col}", fontsize=9)
        path = out / f"plot-{safe}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(path)
    return written


# --------------------------------------------------------------------------------- the engine
def _trial_cpus(kind: str, job: Mapping[str, Any]) -> int:
    """The CPUs one trial keeps busy (module docstring): 1 for an evaluation, ``torch_threads``
    for training."""
    return 1 if kind == "evaluate" else max(1, int(job.get("torch_threads") or 1))


def trial_resources(kind: str, job: Mapping[str, Any], gpus_available: float) -> dict[str, Any]:
    """What the trial of ``job`` asks Ray for on a cluster with ``gpus_available`` GPUs:
    ``{"num_cpus"}`` (:func:`_trial_cpus`), and ``"num_gpus": 1`` for training with ``device:
    cuda``, or ``auto`` when the cluster has a GPU. A :class:`SweepError` for ``cuda`` on a
    cluster without one."""
    res: dict[str, Any] = {"num_cpus": _trial_cpus(kind, job)}
    if kind == "evaluate":
        return res
    if job["device"] == "cuda":
        if gpus_available < 1:
            raise SweepError(
                f"job.train.device=cuda, but the Ray cluster has {gpus_available:g} GPUs; use "
                "device: cpu (or auto: a GPU when there is one), or run on a cluster with a GPU "
                "(--address)"
            )
        res["num_gpus"] = 1
    elif job["device"] == "auto" and gpus_available >= 1:
        res["num_gpus"] = 1
    return res


def _plan_resources(
    sweep: Mapping[str, Any], todo: Sequence[Mapping[str, Any]], ray: Any, local: bool
) -> dict[str, dict[str, Any]]:
    """Each trial's Ray options (:func:`trial_resources`), checked against the cluster before
    anything runs. A training trial whose CPUs differ from the workers' numba thread count gets
    its own ``NUMBA_NUM_THREADS`` (a task-level ``runtime_env``, merged with the sweep's)."""
    total = ray.cluster_resources()
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    biggest = max((n["Resources"].get("CPU", 0) for n in nodes), default=total.get("CPU", 0))
    job_env = (ray.get_runtime_context().runtime_env or {}).get("env_vars") or {}
    numba_threads = job_env.get("NUMBA_NUM_THREADS")  # None: the workers' own default
    plan = {}
    for trial in todo:
        where = f"trial {trial['id']} ({_describe(trial)})"
        try:
            res = trial_resources(sweep["kind"], trial["job"], total.get("GPU", 0))
        except SweepError as err:
            raise SweepError(f"{where}: {err}") from None
        if res["num_cpus"] > biggest:
            text = (
                f"{where}: job.train.torch_threads={res['num_cpus']} asks Ray for "
                f"{res['num_cpus']} CPUs a trial, but the largest node of the cluster has "
                f"{biggest:g}"
            )
            if local:  # a local instance does not grow: the trial would wait forever
                raise SweepError(f"{text}; lower torch_threads or raise --num-cpus")
            warnings.warn(f"{text}: it waits until a node that big joins", stacklevel=2)
        if sweep["kind"] == "train" and str(res["num_cpus"]) != numba_threads:
            res["runtime_env"] = {"env_vars": {"NUMBA_NUM_THREADS": str(res["num_cpus"])}}
        plan[trial["id"]] = res
    return plan


def run_sweep(
    sweep_file: str | os.PathLike[str] | None = None,
    *,
    out: str | os.PathLike[str] | None = None,
    resume: str | os.PathLike[str] | None = None,
    address: str | None = None,
    num_cpus: int | None = None,
    force: bool = False,
    argv: Sequence[str] | None = None,
    quiet: bool = False,
) -> pathlib.Path:
    """Run a sweep (module docstring); returns its folder. ``address``: a Ray cluster
    (``auto``, ``HOST:PORT``); none: a local Ray instance on ``num_cpus`` (default all) cores,
    started and stopped here (an instance this process already holds is used as it is).
    ``resume``: a sweep folder to continue. Ctrl-C: the finished trials stay, the running ones
    are cancelled, ``sweep.yml`` says ``interrupted``, and ``KeyboardInterrupt`` is raised again."""
    started = datetime.now(timezone.utc)
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    if resume is not None:
        folder = pathlib.Path(resume)
        if not (folder / "sweep.yml").is_file():
            raise UsageError(f"--resume {folder}: no sweep.yml there; expected a sweep folder")
        recorded = yaml.safe_load((folder / "sweep.yml").read_text())["sweep"]
        if sweep_file is not None:
            given = load_sweep(sweep_file)
            if json.dumps(json_safe(given), sort_keys=True) != json.dumps(
                json_safe(recorded), sort_keys=True
            ):
                raise UsageError(
                    f"--resume {folder}: {sweep_file} differs from the sweep recorded there "
                    "(sweep.yml); resume without the file, or start a new sweep"
                )
        sweep = recorded
        out_dir = folder
    else:
        if sweep_file is None:
            raise UsageError("give a sweep file, or --resume DIR")
        sweep = load_sweep(sweep_file)
        if out is None:
            out_dir = check_output_dir(
                pathlib.Path("runs") / f"sweep-{sweep['name']}", numbered=True, force=force
            )
        else:
            out_dir = check_output_dir(out, force=force)
    if num_cpus is not None:
        check_number("--num-cpus", num_cpus, low=1, integer=True)
    trials = expand_trials(sweep)
    done = {k: v for k, v in read_results(out_dir).items() if v["status"] == "ok"}
    todo = [t for t in trials if t["id"] not in done]
    if resume is not None:
        say(f"sweep {sweep['name']}: resuming {out_dir}: {len(done)} done, {len(todo)} to run")
        # rows of failed trials are dropped: they run again
        all_rows = read_results(out_dir)
        done = {k: v for k, v in all_rows.items() if v["status"] == "ok"}
    try:
        import ray
    except ImportError:
        raise UsageError(
            "softrigid sweep needs Ray: pip install 'softrigid[cluster]' (ray[default])"
        ) from None
    ours = False
    t_init = time.perf_counter()
    if not ray.is_initialized():
        env_vars = {k: os.environ[k] for k in (_PID_DIR_ENV, _DELAY_ENV) if k in os.environ}
        # one numba thread per worker: a trial asks Ray for one CPU, and numba's threaded kernels
        # in every worker at once would fight over the cores (measured: 3x slower trials)
        env_vars.setdefault("NUMBA_NUM_THREADS", os.environ.get("NUMBA_NUM_THREADS", "1"))
        kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
        kwargs["runtime_env"] = {"env_vars": env_vars}
        if address is None:
            # "local": a new instance even when RAY_ADDRESS is set or a `ray start` cluster runs
            # on this machine (ray.init() would join it, and refuse num_cpus)
            kwargs |= {"address": "local", "include_dashboard": False}
            kwargs["num_cpus"] = num_cpus or os.cpu_count() or 1
        else:
            kwargs["address"] = address
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise UsageError(
                f"--address {address}: cannot join the Ray cluster: {' '.join(str(err).split())}"
            ) from None
        ours = True
    init_s = time.perf_counter() - t_init
    info = {
        "address": address or "local",
        "init_s": round(init_s, 3),
        "cluster_cpus": ray.cluster_resources().get("CPU", 0),
        "cluster_gpus": ray.cluster_resources().get("GPU", 0),
        "ray_version": ray.__version__,
    }
    try:  # before the folder is made: a trial the cluster cannot run stops the sweep here
        plan = _plan_resources(sweep, todo, ray, local=address is None)
    except SweepError:
        if ours:
            ray.shutdown()
        raise
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "trials").mkdir(exist_ok=True)
    status = "running"
    _record(
        out_dir,
        sweep,
        trials,
        done,
        argv=argv,
        started=started,
        status=status,
        address=address,
        extra=info,
    )
    say(
        f"sweep {sweep['name']}: {len(todo)} of {len(trials)} trials on Ray "
        f"({info['address']}, {info['cluster_cpus']:g} CPUs) -> {out_dir}"
    )
    try:
        task = ray.remote(max_retries=sweep["retries"], retry_exceptions=False)(run_trial)
        pending = {
            task.options(**plan[t["id"]]).remote(sweep["kind"], t, sweep["name"], True): t
            for t in todo
        }
        t0 = time.perf_counter()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                trial = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as err:
                    text = " ".join(f"{type(err).__name__}: {err}".split())[:2000]
                    # a worker that died on every attempt: Ray gave up after its retries;
                    # another error (a runtime env that failed to set up, ...): not known
                    crashed = isinstance(err, ray.exceptions.WorkerCrashedError)
                    result = {
                        "id": trial["id"],
                        "status": "failed",
                        "metrics": {},
                        "error": text,
                        "attempts": sweep["retries"] + 1 if crashed else None,
                        "wall_time_s": time.perf_counter() - t0,
                    }
                line = _write_result(out_dir, result)
                done[trial["id"]] = line
                _write_csv(out_dir, sweep, trials, done)
                say(
                    f"  {trial['id']} {_describe(trial)}: {line['status']} "
                    f"({line['wall_time_s']:.1f} s){' ' + line['error'] if line['error'] else ''}"
                )
        info["trials_s"] = round(time.perf_counter() - t0, 3)
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        # the running trials end with the job: ray.shutdown() below disconnects the driver and
        # Ray kills the job's workers (ray.cancel(force=True) races a finishing task there)
        raise
    finally:
        _write_csv(out_dir, sweep, trials, done)
        plots: list[pathlib.Path] = []
        if status == "finished" and sweep.get("plots", True):
            try:
                plots = plot_sweep(out_dir, sweep)
            except Exception as err:  # noqa: BLE001 - a plot must not lose the results
                say(f"sweep {sweep['name']}: no plots: {err}")
        if status != "finished" and status != "interrupted":
            status = "failed"
        _record(
            out_dir,
            sweep,
            trials,
            done,
            argv=argv,
            started=started,
            status=status,
            address=address,
            outputs=[out_dir / "results.csv", out_dir / "results.jsonl", *plots],
            extra=info,
        )
        if ours:
            ray.shutdown()
        if status == "interrupted":
            say(f"sweep {sweep['name']}: interrupted; continue with --resume {out_dir}")
    return out_dir
