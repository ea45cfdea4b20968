"""What one controller action costs, and the share of it spent refusing a non-finite observation.

    python benchmarks/bench_policy.py [--repeat N]

Every :class:`softrigid.controllers.Policy` refuses a NaN or infinite observation before any state
(an integrator) sees it (``Policy._as_batch``). This prints, for the collocated PD and the force PID
at batch sizes 1, 20 (the evaluation protocol's episodes) and 256 (a sweep's batch), the time of a
call and of that check alone in the same run, and the check's share of the call. There is no target:
the figure says what the guard costs beside the 10 ms control period and the env's own step.
"""

from __future__ import annotations

import argparse
import os
import timeit

import gymnasium as gym
import numpy as np
import softrigid.envs  # noqa: F401  (registers the ids)
from softrigid.controllers import CollocatedPD, SensorlessForcePID


def best_of(fn, number: int, repeat: int = 5) -> float:
    """The fastest of ``repeat`` runs of ``number`` calls, per call (s)."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=2000, help="calls per timing (default 2000)")
    args = parser.parse_args()
    print(
        f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores"
    )
    cases = {
        "pd:feedforward, Finger-v0": (
            "softrigid/Finger-v0",
            lambda env: CollocatedPD.for_env(env),
        ),
        "force-pid, TestbedForce-v0": (
            "softrigid/TestbedForce-v0",
            lambda env: SensorlessForcePID.for_env(env),
        ),
    }
    print(f"{'policy':28s} {'batch':>5s} {'call (us)':>10s} {'check (us)':>11s} {'share':>6s}")
    for name, (env_id, make) in cases.items():
        env = gym.make(env_id)
        obs0, _ = env.reset(seed=0)
        for batch in (1, 20, 256):
            policy = make(env)
            obs = obs0 if batch == 1 else np.tile(obs0, (batch, 1))
            policy(obs)  # the first call builds per-target caches
            call = best_of(lambda p=policy, o=obs: p(o), args.repeat)
            arr = np.asarray(obs, dtype=np.float64)
            check = best_of(lambda a=arr: np.isfinite(a).all(), args.repeat)
            print(
                f"{name:28s} {batch:5d} {call * 1e6:10.1f} {check * 1e6:11.2f} {check / call:6.1%}"
            )
        env.close()


if __name__ == "__main__":
    main()
