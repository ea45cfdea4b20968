"""Speed and accuracy of the simulation core, each figure against a reference in the same run.

    python benchmarks/bench_envs.py [--quick]

Prints:
- single env: Finger-v0 steps/s through gymnasium.make (10 ms step, 10 RK4 sub-steps) divided by
  Gymnasium's Acrobot-v1 steps/s (one RK4 step of 2 DOF per env step). Target >= 2.
- batched: make_vec(Finger-v0, 1024, vector_entry_point) env steps/s divided by MuJoCo's
  ``rollout`` (one thread per core) on the same finger written as MJCF, RK4 at the same 1 ms
  physics step, 10 sub-steps per env step. Target >= 5.
- cold start: seconds from ``import softrigid.envs`` to the first finished step in a fresh
  process, compile time included, with a warm numba cache. Target < 3 s.
- accuracy: largest deviation (rad) from scipy's DOP853 (rtol 1e-10) over 10 s of Finger-v0 at
  the default step. Target < 1e-7 rad.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import softrigid.envs as se


def _single_rate(env: gym.Env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    for a in actions[:200]:  # warm up (compilation, caches)
        env.step(a)
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def bench_single(steps: int) -> float:
    rng = np.random.default_rng(0)
    acrobot = _single_rate(gym.make("Acrobot-v1"), rng.integers(0, 3, steps))
    finger = _single_rate(gym.make("softrigid/Finger-v0"), rng.uniform(-1, 1, (steps, 2)))
    ratio = finger / acrobot
    print(
        f"single env   Finger-v0 {finger:9.0f} steps/s   Acrobot-v1 {acrobot:9.0f} steps/s   ratio {ratio:5.2f}  (target >= 2)"
    )
    return ratio


def bench_batched(num_envs: int, env_steps: int) -> float | None:
    venv = gym.make_vec(
        "softrigid/Finger-v0", num_envs=num_envs, vectorization_mode="vector_entry_point"
    )
    actions = np.random.default_rng(0).uniform(-1, 1, (env_steps, num_envs, 2))
    venv.reset(seed=0)
    venv.step(actions[0])
    start = time.perf_counter()
    for a in actions:
        venv.step(a)
    ours = num_envs * env_steps / (time.perf_counter() - start)
    try:
        import mujoco
        from mujoco import rollout
    except ImportError:
        print(
            f"batched      Finger-v0 x{num_envs} {ours:9.0f} env steps/s   (mujoco not installed: no reference)"
        )
        return None
    from softrigid.envs.mjcf import to_mjcf

    model = se.FingerParams().build("linear")
    m = mujoco.MjModel.from_xml_string(to_mjcf(model, timestep=0.001))
    threads = os.cpu_count() or 1
    datas = [mujoco.MjData(m) for _ in range(threads)]
    state = np.zeros((num_envs, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    # Zero-order hold of each env step's action over its 10 physics steps.
    ctrl = np.repeat(actions.transpose(1, 0, 2), 10, axis=1)
    with rollout.Rollout(nthread=threads) as r:
        r.rollout([m] * num_envs, datas, state, ctrl[:, :10])
        start = time.perf_counter()
        r.rollout([m] * num_envs, datas, state, ctrl)
        ref = num_envs * env_steps / (time.perf_counter() - start)
    ratio = ours / ref
    print(
        f"batched      Finger-v0 x{num_envs} {ours:9.0f} env steps/s   mujoco.rollout ({threads} threads) {ref:9.0f}   ratio {ratio:5.2f}  (target >= 5)"
    )
    return ratio


def bench_cold_start() -> float:
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import numpy as np, gymnasium as gym, softrigid.envs\n"
        "env = gym.make('softrigid/Finger-v0'); env.reset(seed=0); env.step(np.zeros(2))\n"
        "print(time.perf_counter() - t0)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # warm the cache
    times = [
        float(
            subprocess.run(
                [sys.executable, "-c", code], check=True, capture_output=True, text=True
            ).stdout
        )
        for _ in range(3)
    ]
    best = min(times)
    print(
        f"cold start   import -> first step {best:6.2f} s (best of 3, warm numba cache)  (target < 3 s)"
    )
    return best


def bench_accuracy() -> float:
    from scipy.integrate import solve_ivp

    env = gym.make("softrigid/Finger-v0")
    env.reset(seed=0)
    model = env.unwrapped.model
    tau = lambda tt: np.array([0.3 * np.sin(tt), -0.2])  # noqa: E731
    traj = []
    for k in range(1000):
        # the env holds each action over its 10 ms step: use the same held torque in the reference
        env.step(tau(k * 0.01))
        traj.append(env.unwrapped.state[0])

    def rhs(tt, x):
        u = np.zeros(3)
        u[:2] = tau(np.floor(tt / 0.01 + 1e-9) * 0.01)
        return np.concatenate([x[3:], model.forward_dynamics(x[:3], x[3:], u)])

    x, dev = np.zeros(6), 0.0
    for k in range(1000):  # integrate step by step so the held torque switches exactly
        sol = solve_ivp(rhs, (k * 0.01, (k + 1) * 0.01), x, method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        dev = max(dev, float(np.abs(x[:3] - traj[k]).max()))
    print(f"accuracy     max |q - q_DOP853| over 10 s {dev:.2e} rad  (target < 1e-7)")
    return dev


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="fewer steps (a rough figure)")
    args = parser.parse_args()
    bench_single(3000 if args.quick else 20000)
    bench_batched(1024, 20 if args.quick else 100)
    bench_cold_start()
    bench_accuracy()


if __name__ == "__main__":
    main()
