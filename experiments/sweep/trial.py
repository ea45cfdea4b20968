"""One trial: an evaluation (``evaluate``, optionally the stability certificate) or a training
run (``train``, then its final model evaluated), run in a temporary folder whose files are returned
to the driver (:func:`run_trial`). It runs as a Ray task or in-process; ``docs/sweeps.md``."""

from __future__ import annotations

import json
import math
import os
import pathlib
import shutil
import tempfile
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import yaml

from ..checks import atomic_write_text
from ..run_record import json_safe, write_run_record
from .spec import evaluation_job

# test hooks (docs/sweeps.md): a trial writes its worker's pid into this folder, and waits
_PID_DIR_ENV = "SOFTRIGID_SWEEP_PID_DIR"
_DELAY_ENV = "SOFTRIGID_SWEEP_TRIAL_DELAY"


def _trial_cpus(kind: str, job: Mapping[str, Any]) -> int:
    """The CPUs one trial keeps busy (docs/sweeps.md, Resources): 1 for an evaluation, ``torch_threads``
    for training."""
    return 1 if kind == "evaluate" else max(1, int(job.get("torch_threads") or 1))


def _final_error(traj: Any) -> float:
    e = traj.q[-1, list(traj.actuated)] - traj.qbar_a[-1]
    value = float(np.linalg.norm(e))
    return value if math.isfinite(value) else math.inf


def _certify(job: Mapping[str, Any]) -> dict[str, Any]:
    """The stability certificate of the job's env and ``pd:feedforward`` gains as metrics
    (``certify: true``): ``controllers.stability.certify`` over rest +- pi, 4000 samples."""
    from softrigid.controllers.stability import certify

    from ..evaluate import policy_gains

    g = policy_gains("pd:feedforward", job["env_id"], job["gains"])
    report = certify(
        job["env_id"],
        g["K_P"],
        g["K_D"],
        env_kwargs=job["env_kwargs"],
        samples=4000,
        seed=0,
        basin_samples=16,
    )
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
        evaluation_job(job),
        out=out if job["trial_plots"] else None,
        force=True,
        progress=False,
        argv=argv,
        vectorized=job["vectorized"],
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
    from ..evaluate import EvaluationJob, evaluate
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
    evaluation = EvaluationJob(
        job["env_id"], [spec], episodes=job["eval_episodes"], seed=EVAL_SEED, env_kwargs=eval_kwargs
    )
    results, _ = evaluate(evaluation, progress=False, vectorized=True)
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
