"""A new user's first minutes: a fresh venv, the wheel, no numba cache anywhere, then the first step.

Builds the wheel (or takes ``--wheel``), makes a venv in a temporary folder (torch==2.13.0 first,
the CPU build this project's machines carry, then the wheel with its ``rl`` extra), points
``NUMBA_CACHE_DIR`` at an empty folder for every process, and prints:

- the first ``gymnasium.make`` + ``reset`` + ``step`` of Finger-v0, Testbed-v0 and Flipper-v0,
  each in a new process, as a ratio to ``python -c "import gymnasium, numba, scipy"`` in the same
  venv (target <= 5), with the number of kernels numba had to compile there (0 when the wheel's
  kernels were used);
- steady state: env steps/s (per second of CPU time) on the wheel's generic-CPU kernels over the
  same steps on kernels numba compiled for this CPU (target >= 0.9), and whether both gave the
  same numbers bit for bit;
- ``softrigid reproduce --quick`` (target under 30 s on 2 idle cores) and, with ``--full``, the
  full run (under 90 s), wall and CPU time;
- the machine's load (``os.getloadavg``) before and after: the wall times mean little without it.

    python benchmarks/bench_install.py [--wheel dist/softrigid-0.1.0-py3-none-any.whl] [--full]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ENV_IDS = ("softrigid/Finger-v0", "softrigid/Testbed-v0", "softrigid/Flipper-v0")
FIRST_STEP = """
import json, sys, time
t0 = time.perf_counter()
import gymnasium as gym, numpy as np
import softrigid
env = gym.make(sys.argv[1])
env.reset(seed=0)
env.step(np.zeros(env.action_space.shape))
elapsed = time.perf_counter() - t0
from softrigid.envs import kernel_cache
compiled = sum(sum(d.stats.cache_misses.values()) for d in kernel_cache.kernel_dispatchers())
print(json.dumps({"seconds": elapsed, "compiled": compiled}))
"""
# Steps/s of the single Finger-v0 and of 256 copies (threaded kernel), per CPU second, and the
# final observations (to compare the two kernels' numbers exactly).
STEADY = """
import json, sys, time
import gymnasium as gym, numpy as np
import softrigid
out = {}
for label, make in (("single", lambda: gym.make("softrigid/Finger-v0")),
                    ("x256", lambda: gym.make_vec("softrigid/Finger-v0", num_envs=256))):
    env = make()
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.5, 0.5, (64,) + env.action_space.shape)
    env.step(actions[0])
    n = 3000 if label == "single" else 100
    best = float("inf")
    for _ in range(3):
        env.reset(seed=0)
        t = time.process_time()
        for i in range(n):
            obs = env.step(actions[i % 64])[0]
        best = min(best, (time.process_time() - t) / n)
    out[label] = {"steps_per_cpu_s": (1 if label == "single" else 256) / best,
                  "obs": np.asarray(obs).ravel().tolist()}
from softrigid.envs import kernel_cache
out["compiled"] = sum(sum(d.stats.cache_misses.values()) for d in kernel_cache.kernel_dispatchers())
print(json.dumps(out))
"""


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def _run(
    cmd: list[str], env: dict, cwd: Path, ok: tuple[int, ...] = (0,)
) -> tuple[subprocess.CompletedProcess, float, float]:
    """Run ``cmd``; returns it, its wall time and the CPU time (user + sys) of its process tree.
    An exit status not in ``ok`` ends the benchmark."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode not in ok:
        raise SystemExit(
            f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
        )
    return done, wall, cpu


def _fresh_cache(tmp: Path, env: dict, name: str) -> dict:
    cache = tmp / f"numba-cache-{name}"
    cache.mkdir()
    return dict(env, NUMBA_CACHE_DIR=str(cache))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wheel", type=Path, help="a built wheel (default: build one)")
    parser.add_argument("--full", action="store_true", help="also time the full reproduce run")
    parser.add_argument("--no-steady", action="store_true", help="skip the steady-state check")
    args = parser.parse_args()
    print(f"before: {_load()}")
    with tempfile.TemporaryDirectory(prefix="softrigid-bench-install-") as tmp_name:
        tmp = Path(tmp_name)
        base_env = {
            k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "VIRTUAL_ENV"))
        }
        base_env.update(MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
        base_env.pop("PYTHONPATH", None)
        wheel = args.wheel
        if wheel is None:
            _, wall, cpu = _run(
                [
                    sys.executable,
                    "-m",
                    "pip",
                    "wheel",
                    "-q",
                    "--no-deps",
                    "-w",
                    str(tmp),
                    str(ROOT),
                ],
                base_env,
                tmp,
            )
            wheel = next(tmp.glob("softrigid-*.whl"))
            print(f"built {wheel.name}: {wall:.0f} s wall, {cpu:.0f} s CPU (the kernels compiled)")
        venv = tmp / "venv"
        _run(["python3", "-m", "venv", str(venv)], base_env, tmp)
        py, pip = str(venv / "bin" / "python"), [str(venv / "bin" / "python"), "-m", "pip"]
        base_env["PATH"] = f"{venv / 'bin'}{os.pathsep}{base_env.get('PATH', '')}"
        _run([*pip, "install", "-q", "torch==2.13.0"], base_env, tmp)
        _, wall, _ = _run([*pip, "install", "-q", f"{wheel.resolve()}[rl]"], base_env, tmp)
        print(f"installed {wheel.name}[rl] in a fresh venv: {wall:.0f} s")

        ref = []
        for i in range(3):
            _, wall, _ = _run(
                [py, "-c", "import gymnasium, numba, scipy"],
                _fresh_cache(tmp, base_env, f"ref{i}"),
                tmp,
            )
            ref.append(wall)
        reference = statistics.median(ref)
        print(
            f'reference: python -c "import gymnasium, numba, scipy" {reference:.2f} s (median of 3)'
        )
        print("first make + reset + step, a new process, an empty NUMBA_CACHE_DIR (target <= 5x):")
        for env_id in ENV_IDS:
            done, _, _ = _run(
                [py, "-c", FIRST_STEP, env_id], _fresh_cache(tmp, base_env, env_id[10:-3]), tmp
            )
            got = json.loads(done.stdout.strip().splitlines()[-1])
            print(
                f"  {env_id:22s} {got['seconds']:6.2f} s = {got['seconds'] / reference:5.2f}x "
                f"(kernels compiled in the process: {got['compiled']})"
            )

        if not args.no_steady:
            env = _fresh_cache(tmp, base_env, "steady-generic")
            generic = json.loads(_run([py, "-c", STEADY], env, tmp)[0].stdout.splitlines()[-1])
            env = _fresh_cache(tmp, base_env, "steady-host")
            env["SOFTRIGID_SHIPPED_KERNELS"] = "0"  # numba compiles for this CPU, as before
            host = json.loads(_run([py, "-c", STEADY], env, tmp)[0].stdout.splitlines()[-1])
            print("steady state: the wheel's generic-CPU kernels over this CPU's (target >= 0.9):")
            for label in ("single", "x256"):
                g, h = generic[label], host[label]
                same = "identical" if g["obs"] == h["obs"] else "DIFFERENT"
                print(
                    f"  Finger-v0 {label:6s} {g['steps_per_cpu_s'] / h['steps_per_cpu_s']:.2f} "
                    f"({g['steps_per_cpu_s']:,.0f} vs {h['steps_per_cpu_s']:,.0f} steps per CPU s);"
                    f" observations after the run: {same}"
                )
            print(f"  kernels compiled: {generic['compiled']} (wheel's), {host['compiled']} (host)")

        runs = [("--quick", ["--quick"], 30.0)] + ([("full", [], 90.0)] if args.full else [])
        for label, extra, target in runs:
            out = tmp / f"reproduce-{label.strip('-')}"
            done, wall, cpu = _run(
                [str(venv / "bin" / "softrigid"), "reproduce", *extra, "--out", str(out)],
                _fresh_cache(tmp, base_env, f"reproduce-{label.strip('-')}"),
                tmp,
                ok=(0, 1),  # 1: a claim or a part failed, said in its output; the time still counts
            )
            lines = (done.stdout + done.stderr).strip().splitlines()
            print(
                f"  exit {done.returncode}: {' / '.join(ln for ln in lines if 'claims agree' in ln or 'failed' in ln)}"
            )
            summary = json.loads((out / "summary.json").read_text())
            print(
                f"softrigid reproduce {label}: {wall:.1f} s wall, {cpu:.1f} s CPU "
                f"(target under {target:.0f} s on 2 idle cores); its own wall time "
                f"{summary.get('wall_time_s', float('nan')):.1f} s"
            )
    print(f"after: {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
