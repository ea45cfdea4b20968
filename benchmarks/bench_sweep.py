"""Benchmarks of ``softrigid sweep``: vectorized against sequential evaluate, a local Ray sweep
against the same trials in one process, and Ray's start-up and per-trial overhead.

    python benchmarks/bench_sweep.py [--quick] [--no-sweep]

Prints each figure, the ratio, its target, and MISSED where a target is missed. The evaluate
figure is followed by where the time of one batched step goes (an instrumented run of the same
episodes): the compiled env step (the kernel), the env's Python around it, the policy, the
rollout's bookkeeping, the metrics; and the same split of one sequential step. ``kernel-only
bound`` is the ratio the vectorized path would reach if nothing but its kernel took time: what
is left to win outside the env. ``--quick`` runs 64 episodes instead of 256; ``--no-sweep``
skips the Ray sweep. The sweep figure: 16 trials of 256 episodes (32 with ``--quick``) against
the same trials one by one in this process on one core (what each worker has), and on all cores.
Exit status 1 when a target is missed."""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numba
import numpy as np
import yaml
from softrigid.controllers import ObservationLayout
from softrigid.experiments.evaluate import (
    EvaluationJob,
    _mean_metrics,
    episode_metrics,
    evaluate,
    make_policy,
    rollout,
    rollout_vector,
)
from softrigid.experiments.sweep import expand_trials, load_sweep, read_results, run_sweep
from softrigid.experiments.sweep.spec import evaluation_job

ENV_ID, SPEC, ENV_KW = "softrigid/Finger-v0", "pd:feedforward", {"random_target": True}


def report(name: str, value: float, target: float) -> bool:
    ok = value >= target
    print(f"{name}: {value:.2f}x (target >= {target:g}){'' if ok else '  MISSED'}", flush=True)
    return ok


def equal(a: dict, b: dict) -> float:
    worst = 0.0
    for spec in a:
        for k, v in a[spec].items():
            if k == "action_time_us":
                continue
            x, y = np.array(v, float), np.array(b[spec][k], float)
            d = np.abs(x - y)[np.isfinite(x) & np.isfinite(y)]
            worst = max(worst, float(d.max()) if d.size else 0.0)
    return worst


def _threading_layer() -> str:
    try:
        return numba.threading_layer()
    except ValueError:  # no threaded kernel has run
        return "none yet"


# ------------------------------------------------------------------ where the time goes
class _Clock:
    """Seconds spent in named callables, summed over calls."""

    def __init__(self) -> None:
        self.s: dict[str, float] = {}

    def wrap(self, name: str, fn: Callable) -> Callable:
        self.s.setdefault(name, 0.0)

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.s[name] += time.perf_counter() - t0

        return timed

    def __getitem__(self, name: str) -> float:
        return self.s.get(name, 0.0)


class _TimedPolicy:
    """A policy whose calls are timed; everything else is the policy's."""

    def __init__(self, policy: Any, clock: _Clock) -> None:
        self._policy, self._call = policy, clock.wrap("policy", policy)

    def __call__(self, obs: Any) -> Any:
        return self._call(obs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._policy, name)


def _time_kernel(env: Any, clock: _Clock) -> bool:
    """Time the env's compiled step (``Simulation._step``, an env internal: False when the env
    has none, and the kernel's share is then not split out of the env's)."""
    sim = getattr(env.unwrapped, "_sim", None)
    step = getattr(sim, "_step", None)
    if step is None:
        return False
    sim._step = clock.wrap("kernel", step)
    return True


def _print_split(what: str, clock: _Clock, steps: int, batch: int, kernel: bool) -> None:
    """Print each part's time per step (per batched step, and per episode step: / ``batch``) and
    its share of the whole."""
    parts = [("kernel (compiled env step)", clock["kernel"])] if kernel else []
    parts += [
        (
            "env Python (step minus kernel)" if kernel else "env step (kernel not split)",
            clock["env"] - clock["kernel"],
        ),
        ("env resets", clock["reset"]),
        ("policy", clock["policy"]),
        ("rollout bookkeeping", clock["bookkeeping"]),
        ("metrics", clock["metrics"]),
        ("setup (envs, policy)", clock["setup"]),
    ]
    total = sum(s for _, s in parts)
    print(f"  {what}: {total:.2f} s, {steps} steps")
    for name, s in parts:
        per = 1e6 * s / steps
        extra = f" {per / batch:8.2f} us/episode step" if batch > 1 else ""
        print(f"    {name:32s} {per:9.1f} us/step{extra}  {100 * s / total:5.1f} %")


def vector_split(n: int) -> float:
    """Run the benchmark's ``n`` episodes vectorized, instrumented; print the split of one batched
    step. Returns the kernel's seconds (0 when it could not be timed)."""
    clock = _Clock()
    t0 = time.perf_counter()
    env = gym.make(ENV_ID, **ENV_KW)
    policy = _TimedPolicy(make_policy(SPEC, env), clock)
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **ENV_KW)
    layout = ObservationLayout.from_env(env)
    clock.s["setup"] = time.perf_counter() - t0
    kernel = _time_kernel(venv, clock)
    venv.step, venv.reset = clock.wrap("env", venv.step), clock.wrap("reset", venv.reset)
    t0 = time.perf_counter()
    trajs = rollout_vector(venv, policy, 0)
    t_roll = time.perf_counter() - t0
    t0 = time.perf_counter()
    _mean_metrics([episode_metrics(t, layout.actuated, layout.task, layout.dt) for t in trajs])
    clock.s["metrics"] = time.perf_counter() - t0
    clock.s["bookkeeping"] = t_roll - clock["env"] - clock["reset"] - clock["policy"]
    steps = max(len(t.tau) for t in trajs)
    venv.close()
    env.close()
    _print_split(f"vectorized, batched steps of B = {n}", clock, steps, n, kernel)
    return clock["kernel"]


def sequential_split(episodes: int) -> None:
    """The same split for ``episodes`` sequential episodes (per single-env step)."""
    clock = _Clock()
    t0 = time.perf_counter()
    env = gym.make(ENV_ID, **ENV_KW)
    policy = _TimedPolicy(make_policy(SPEC, env), clock)
    layout = ObservationLayout.from_env(env)
    clock.s["setup"] = time.perf_counter() - t0
    kernel = _time_kernel(env, clock)
    env.step, env.reset = clock.wrap("env", env.step), clock.wrap("reset", env.reset)
    t_roll = steps = 0
    per_episode = []
    for i in range(episodes):
        t0 = time.perf_counter()
        traj = rollout(env, policy, i)
        t_roll += time.perf_counter() - t0
        t0 = time.perf_counter()
        per_episode.append(episode_metrics(traj, layout.actuated, layout.task, layout.dt))
        clock.s["metrics"] = clock["metrics"] + time.perf_counter() - t0
        steps += len(traj.tau)
    _mean_metrics(per_episode)
    clock.s["bookkeeping"] = t_roll - clock["env"] - clock["reset"] - clock["policy"]
    env.close()
    _print_split(f"sequential, {episodes} episodes one by one", clock, steps, 1, kernel)


def bench_evaluate(n: int) -> bool:
    load = os.getloadavg()[0]

    def job(episodes: int) -> EvaluationJob:
        return EvaluationJob(ENV_ID, [SPEC], episodes=episodes, env_kwargs=ENV_KW)

    evaluate(job(2), progress=False, vectorized=True)  # compiled and warm before the clocks
    evaluate(job(1), progress=False)
    t0 = time.perf_counter()
    vec, _ = evaluate(job(n), progress=False, vectorized=True)
    t_vec = time.perf_counter() - t0
    t0 = time.perf_counter()
    seq, _ = evaluate(job(n), progress=False)
    t_seq = time.perf_counter() - t0
    diff = equal(seq, vec)
    print(
        f"evaluate {n} {ENV_ID} episodes, {SPEC}: sequential {t_seq:.2f} s, "
        f"vectorized {t_vec:.2f} s; largest metric difference {diff:.1e} (load average "
        f"{load:.1f} -> {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs, numba threads "
        f"{numba.get_num_threads()}, layer {_threading_layer()})"
    )
    ok = report("vectorized / sequential evaluate", t_seq / t_vec, 10)
    if diff > 1e-9:
        print("metrics differ by more than 1e-9  MISSED")
        ok = False
    print("where the time goes (instrumented runs; each timed call adds about 0.4 us):")
    t_kernel = vector_split(n)
    sequential_split(max(4, n // 16))
    if t_kernel > 0:
        print(
            f"  kernel-only bound (sequential evaluate / the vectorized kernel's time): "
            f"{t_seq / t_kernel:.2f}x"
        )
    return ok


def _in_process(trials: list[dict], threads: int) -> float:
    """Seconds to run ``trials`` one after another in this process, numba on ``threads``."""
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        t0 = time.perf_counter()
        for t in trials:  # as a trial runs them (the sweep's EvaluationJob of the trial)
            evaluate(evaluation_job(t["job"]), progress=False, vectorized=True)
        return time.perf_counter() - t0
    finally:
        numba.set_num_threads(before)


def bench_sweep(episodes: int) -> bool:
    """16 trials (4 policies x 4 K_P) of ``episodes`` episodes each. The reference runs them in
    this process on one numba thread, as each of the sweep's workers does (an evaluation trial
    asks Ray for 1 CPU and its worker runs numba on 1 thread): the ratio is what Ray's workers
    gain over one core, start-up included. The same trials in this process on numba's threads
    (every core, through the threaded kernel) are printed too: on one machine a large vectorized
    evaluate already uses its cores, and a local sweep adds Ray's overhead to that."""
    sweep = {
        "name": "bench",
        "job": {
            "evaluate": {
                "env_id": ENV_ID,
                "episodes": episodes,
                "env_kwargs": dict(ENV_KW),
                "trial_plots": False,
            }
        },
        "axes": [
            {"field": "policy", "values": ["pd:feedforward", "pd:feedback", "pd:none", "zero"]},
            {"field": "gains.K_P", "values": [0.5, 1.0, 2.0, 4.0]},
        ],
        "metrics": ["steady_state_error"],
        "plots": False,
    }
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp, "bench.yml")
        path.write_text(yaml.safe_dump(sweep))
        trials = expand_trials(load_sweep(path))
        t_one = _in_process(trials, 1)
        t_threads = _in_process(trials, numba.get_num_threads())
        t0 = time.perf_counter()
        folder = run_sweep(path, out=pathlib.Path(tmp, "out"), num_cpus=2, quiet=True)
        t_ray = time.perf_counter() - t0
        state = yaml.safe_load((folder / "sweep.yml").read_text())["ray"]
        rows = read_results(folder)
        per_trial = np.mean([r["wall_time_s"] for r in rows.values()])
    n = len(trials)
    print(
        f"{n} evaluation trials of {episodes} episodes: one process on 1 numba thread "
        f"{t_one:.2f} s, on {numba.get_num_threads()} threads {t_threads:.2f} s; local Ray sweep "
        f"on 2 cores {t_ray:.2f} s (Ray start {state['init_s']:.2f} s, trials "
        f"{state['trials_s']:.2f} s)"
    )
    ok = report("local sweep (2 cores) / the trials one by one on one core", t_one / t_ray, 1.6)
    print(
        f"local sweep (2 cores) / the trials one by one on numba's {numba.get_num_threads()} "
        f"threads: {t_threads / t_ray:.2f}x (no target)"
    )
    overhead = state["trials_s"] * 2 / n - t_one / n
    print(
        f"Ray start-up {state['init_s']:.2f} s; mean trial wall time in a worker "
        f"{per_trial:.3f} s against {t_one / n:.3f} s in this process on one thread; per-trial "
        f"overhead (2 x trials time / n - in-process time) {overhead:.3f} s"
    )
    return ok


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument(
        "--quick", action="store_true", help="64 episodes instead of 256 (and 32 a trial)"
    )
    parser.add_argument("--no-sweep", action="store_true", help="skip the Ray sweep figures")
    args = parser.parse_args()
    ok = bench_evaluate(64 if args.quick else 256)
    if not args.no_sweep:
        ok &= bench_sweep(32 if args.quick else 256)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
