"""Speed and accuracy of the simulation core, each figure a ratio against a reference measured in
the same run, on references that move with the machine (compiled against compiled, a Gymnasium env
through ``gymnasium.make`` against a Gymnasium env through ``gymnasium.make``).

    python benchmarks/bench_envs.py [--quick]

Prints one line per figure: both rates, their ratio and the target; ``MISSED`` beside a missed
target. Single-threaded rates are per second of the calling thread's CPU time (robust to other
load on a shared machine); the threaded ones (batched) are per second of wall time. The exit status is non-zero only on a real error (an exception, or a reference that does
not reproduce the project's dynamics), never on a missed target.

- single env: ``Finger-v0`` steps/s divided by Gymnasium's ``Pendulum-v1`` steps/s, both through
  ``gymnasium.make`` with its default wrappers, actions drawn beforehand, after a warm-up.
  Target >= 0.75.
- kernel: RK4 sub-steps/s of the project's compiled finger, ``FingerParams().build("linear")``
  stepped by ``model.step(x, u, 0.001 * K, K)`` on one state with K = 10,000 (the Python call cost
  amortized: the cost inside the compiled loop), divided by the sub-steps/s of a hand-specialized
  numba RK4 of the same 3-link finger written here (closed-form 3x3 mass matrix, Cramer's rule,
  no allocation). Before timing, the reference must reproduce the project's trajectory over 1 s
  from a non-trivial state to 1e-9 rad (else the script fails). Target >= 0.5. Also printed, no
  target: the same ratio per Python call of 10 sub-steps (one env step's worth).
- batched: ``make_vec(Finger-v0, 1024, vector_entry_point)`` env steps/s divided by MuJoCo's
  ``rollout`` (one thread per core) on the same finger written as MJCF, RK4 at the same 1 ms
  physics step, 10 sub-steps per env step. Target >= 5.
- flipper tracking: ``Flipper-v0`` with ``task="track"`` steps/s divided by ``Flipper-v0``
  regulation (the default task) steps/s; single env through ``gymnasium.make``, and batched
  through ``make_vec(..., 256, vectorization_mode="vector_entry_point")``. Target >= 0.5 for both.
- testbed effects: ``Testbed-v0`` with ``effects="testbed"`` (the twin's unmodeled effects: motor
  curve, friction, backlash, viscoelastic coupling, encoder quantization, latency) steps/s divided
  by the ideal ``Testbed-v0`` steps/s; single env through ``gymnasium.make``, and batched through
  ``make_vec(..., 256, vectorization_mode="vector_entry_point")``. Target >= 0.5 for both.
- cold start: seconds from ``import softrigid.envs`` to the first finished step in a fresh
  process, compile time included, with a warm numba cache. Target < 3 s.
- accuracy: largest deviation (rad) from scipy's DOP853 (rtol 1e-10) over 10 s of Finger-v0 at
  the default step. Target < 1e-7 rad.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
import softrigid.envs as se
from numba import njit

# Single-threaded figures are timed in CPU time of the calling thread (the serial kernels run in
# it): on a shared machine, wall time also counts the time other processes held the core, which
# moves a ratio by tens of per cent between runs. The threaded figures (batched, MuJoCo's rollout)
# need wall time and are the ones to re-run on a quiet machine.
_cpu_clock = time.thread_time


def _verdict(ok: bool, target: str) -> str:
    return f"(target {target})" + ("" if ok else "  MISSED")


def _best_rates(measures: dict, rounds: int) -> dict:
    """Run each measurement ``rounds`` times, interleaved so that a change of clock speed hits
    every one alike, and keep each one's best rate."""
    best = dict.fromkeys(measures, 0.0)
    for _ in range(rounds):
        for name, measure in measures.items():
            best[name] = max(best[name], measure())
    return best


# ----------------------------------------------------------------------------- single env
def _single_rate(env: gym.Env, actions: np.ndarray) -> float:
    start = _cpu_clock()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return len(actions) / (_cpu_clock() - start)


def _single_measure(env_id: str, steps: int, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(0)
    # Box.sample costs about 64 us, so draw the actions before timing.
    actions = np.array([env.action_space.sample() for _ in range(steps)])
    env.reset(seed=0)
    _single_rate(env, actions[:500])  # warm up (compilation, caches)
    env.reset(seed=0)
    return lambda: _single_rate(env, actions)


def bench_single(steps: int, rounds: int) -> float:
    rates = _best_rates(
        {
            "pendulum": _single_measure("Pendulum-v1", steps),
            "finger": _single_measure("softrigid/Finger-v0", steps),
        },
        rounds,
    )
    ratio = rates["finger"] / rates["pendulum"]
    print(
        f"single env   Finger-v0 {rates['finger']:9.0f} steps/s   Pendulum-v1 {rates['pendulum']:9.0f}"
        f" steps/s   ratio {ratio:5.2f}  {_verdict(ratio >= 0.75, '>= 0.75')}"
    )
    return ratio


# ------------------------------------------------------------------ reference finger kernel
# The paper's finger with its defaults (docs/models.md, "The robots"), hand-specialized: three uniform rods,
# joint angles relative (q1 to the +x axis), gravity along -y, joint springs, the linear q2 - q3
# coupling and viscous damping on every joint.
_L, _MASS, _G, _KD, _KC, _D = 1.0, 0.1, 9.81, 1.5, 2.0, 0.5
_C, _I = 0.5 * _L, _MASS * _L**2 / 12.0
# M = T^T H(theta) T with absolute angles theta = T q and H_ij = b_ij cos(theta_i - theta_j).
_A1 = _I + _MASS * _C**2 + 2.0 * _MASS * _L**2
_A2 = _I + _MASS * _C**2 + _MASS * _L**2
_A3 = _I + _MASS * _C**2
_B12 = (_MASS * _C + _MASS * _L) * _L
_B13 = _MASS * _C * _L
_B23 = _MASS * _C * _L
# dV/dtheta_i = g_i cos(theta_i)
_G1 = _G * (_MASS * _C + 2.0 * _MASS * _L)
_G2 = _G * (_MASS * _C + _MASS * _L)
_G3 = _G * _MASS * _C


@njit(cache=True, inline="always")
def _finger_qdd(q1, q2, q3, v1, v2, v3, u1, u2, u3):
    c2, s2 = math.cos(q2), math.sin(q2)
    c3, s3 = math.cos(q3), math.sin(q3)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
    m11 = _A1 + _A2 + _A3 + 2.0 * (_B12 * c2 + _B13 * c23 + _B23 * c3)
    m12 = _A2 + _A3 + _B12 * c2 + _B13 * c23 + 2.0 * _B23 * c3
    m13 = _A3 + _B13 * c23 + _B23 * c3
    m22 = _A2 + _A3 + 2.0 * _B23 * c3
    m23 = _A3 + _B23 * c3
    m33 = _A3
    # Coriolis and centrifugal terms: T^T s with s_i = sum_j b_ij sin(theta_i - theta_j) w_j^2.
    w1 = v1
    w2 = v1 + v2
    w3 = w2 + v3
    w1s, w2s, w3s = w1 * w1, w2 * w2, w3 * w3
    sc1 = -_B12 * s2 * w2s - _B13 * s23 * w3s
    sc2 = _B12 * s2 * w1s - _B23 * s3 * w3s
    sc3 = _B13 * s23 * w1s + _B23 * s3 * w2s
    # Gravity T^T (g_i cos theta_i).
    t1 = q1
    t2 = q1 + q2
    gt1 = _G1 * math.cos(t1)
    gt2 = _G2 * math.cos(t2)
    gt3 = _G3 * math.cos(t2 + q3)
    coupling = _KC * (q2 - q3)
    r1 = u1 - (sc1 + sc2 + sc3) - (gt1 + gt2 + gt3) - _KD * q1 - _D * v1
    r2 = u2 - (sc2 + sc3) - (gt2 + gt3) - _KD * q2 - coupling - _D * v2
    r3 = u3 - sc3 - gt3 - _KD * q3 + coupling - _D * v3
    # Cramer's rule on the symmetric 3x3 system.
    k11 = m22 * m33 - m23 * m23
    k12 = m13 * m23 - m12 * m33
    k13 = m12 * m23 - m13 * m22
    inv_det = 1.0 / (m11 * k11 + m12 * k12 + m13 * k13)
    a1 = (k11 * r1 + k12 * r2 + k13 * r3) * inv_det
    a2 = (k12 * r1 + (m11 * m33 - m13 * m13) * r2 + (m12 * m13 - m11 * m23) * r3) * inv_det
    a3 = (k13 * r1 + (m12 * m13 - m11 * m23) * r2 + (m11 * m22 - m12 * m12) * r3) * inv_det
    return a1, a2, a3


@njit(cache=True)
def reference_finger_step(x, u, dt, substeps):
    """Advance states ``x`` (B, 6) in place over ``dt`` s with ``substeps`` RK4 steps, the
    generalized input ``u`` (B, 3) held constant."""
    h = dt / substeps
    for b in range(x.shape[0]):
        q1, q2, q3, v1, v2, v3 = x[b, 0], x[b, 1], x[b, 2], x[b, 3], x[b, 4], x[b, 5]
        u1, u2, u3 = u[b, 0], u[b, 1], u[b, 2]
        for _ in range(substeps):
            a1, a2, a3 = _finger_qdd(q1, q2, q3, v1, v2, v3, u1, u2, u3)
            hh = 0.5 * h
            b1, b2, b3 = _finger_qdd(
                q1 + hh * v1,
                q2 + hh * v2,
                q3 + hh * v3,
                v1 + hh * a1,
                v2 + hh * a2,
                v3 + hh * a3,
                u1,
                u2,
                u3,
            )
            p1, p2, p3 = v1 + hh * a1, v2 + hh * a2, v3 + hh * a3
            c1, c2, c3 = _finger_qdd(
                q1 + hh * p1,
                q2 + hh * p2,
                q3 + hh * p3,
                v1 + hh * b1,
                v2 + hh * b2,
                v3 + hh * b3,
                u1,
                u2,
                u3,
            )
            r1, r2, r3 = v1 + hh * b1, v2 + hh * b2, v3 + hh * b3
            d1, d2, d3 = _finger_qdd(
                q1 + h * r1,
                q2 + h * r2,
                q3 + h * r3,
                v1 + h * c1,
                v2 + h * c2,
                v3 + h * c3,
                u1,
                u2,
                u3,
            )
            s1, s2, s3 = v1 + h * c1, v2 + h * c2, v3 + h * c3
            h6 = h / 6.0
            q1 += h6 * (v1 + 2.0 * p1 + 2.0 * r1 + s1)
            q2 += h6 * (v2 + 2.0 * p2 + 2.0 * r2 + s2)
            q3 += h6 * (v3 + 2.0 * p3 + 2.0 * r3 + s3)
            v1 += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            v2 += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            v3 += h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        x[b, 0], x[b, 1], x[b, 2], x[b, 3], x[b, 4], x[b, 5] = q1, q2, q3, v1, v2, v3


def _check_reference(model) -> float:
    """Largest deviation of the reference from the project over 1 s (1000 sub-steps of 1 ms, one
    call and 100 calls of 10 ms) from a non-trivial state; raises if it exceeds 1e-9."""
    x0 = np.array([[0.4, -0.7, 1.1, 1.5, -2.0, 3.0]])
    u = np.array([[0.3, -0.2, 0.1]])
    dev = 0.0
    for calls in (1, 100):
        ours, ref = x0.copy(), x0.copy()
        for _ in range(calls):
            model.step(ours, u, 1.0 / calls, 1000 // calls)
            reference_finger_step(ref, u, 1.0 / calls, 1000 // calls)
        moved = float(np.abs(ours - x0).max())
        dev = max(dev, float(np.abs(ours - ref).max()))
        if not moved > 0.1:
            raise RuntimeError(f"kernel check: the finger hardly moved in 1 s ({moved:.2e})")
    if not dev < 1e-9:
        raise RuntimeError(
            f"kernel check: the reference finger differs from FingerParams().build('linear') by "
            f"{dev:.3e} over 1 s (limit 1e-9): it is not the same arm, so its rate means nothing"
        )
    return dev


def _kernel_rate(step, x, u, substeps: int, calls: int) -> float:
    """Sub-steps per second of ``calls`` calls of ``step(x, u, 0.001 * substeps, substeps)``."""
    dt = 0.001 * substeps
    start = _cpu_clock()
    for _ in range(calls):
        step(x, u, dt, substeps)
    return substeps * calls / (_cpu_clock() - start)


def bench_kernel(quick: bool, rounds: int) -> float:
    model = se.FingerParams().build("linear")
    dev = _check_reference(model)
    print(f"kernel check reference vs project over 1 s: max |x - x_ref| {dev:.2e}  (limit 1e-9)")
    x0 = np.array([[0.4, -0.7, 1.1, 0.0, 0.0, 0.0]])
    u = np.array([[0.3, -0.2, 0.1]])

    def measure(step, substeps: int, calls: int):
        x = x0.copy()
        step(x, u, 0.001 * substeps, substeps)  # warm up

        def run() -> float:
            x[:] = x0  # the state stays bounded: the damped finger settles
            return _kernel_rate(step, x, u, substeps, calls)

        return run

    big_calls = 20 if quick else 100
    small_calls = 20000 if quick else 100000
    rates = _best_rates(
        {
            "ref_big": measure(reference_finger_step, 10000, big_calls),
            "ours_big": measure(model.step, 10000, big_calls),
            "ref_small": measure(reference_finger_step, 10, small_calls),
            "ours_small": measure(model.step, 10, small_calls),
        },
        rounds,
    )
    ratio = rates["ours_big"] / rates["ref_big"]
    print(
        f"kernel       project {1e6 / rates['ours_big']:6.3f} us/sub-step ({rates['ours_big']:9.0f}/s)"
        f"   reference {1e6 / rates['ref_big']:6.3f} us/sub-step ({rates['ref_big']:9.0f}/s)"
        f"   ratio {ratio:5.2f}  {_verdict(ratio >= 0.5, '>= 0.5')}"
    )
    small = rates["ours_small"] / rates["ref_small"]
    print(
        f"kernel/call  project {1e7 / rates['ours_small']:6.2f} us/call of 10 ({rates['ours_small']:9.0f}"
        f" sub-steps/s)   reference {1e7 / rates['ref_small']:6.2f} us/call"
        f" ({rates['ref_small']:9.0f}/s)   ratio {small:5.2f}  (no target)"
    )
    return ratio


# --------------------------------------------------------------------------------- batched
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
        f"batched      Finger-v0 x{num_envs} {ours:9.0f} env steps/s   mujoco.rollout ({threads} threads)"
        f" {ref:9.0f}   ratio {ratio:5.2f}  {_verdict(ratio >= 5, '>= 5')}"
    )
    return ratio


# ------------------------------------------------------------------------ flipper tracking
def _vector_measure(env_id: str, num_envs: int, env_steps: int, **kwargs):
    venv = gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )
    venv.action_space.seed(0)
    actions = np.array([venv.action_space.sample() for _ in range(env_steps)])
    venv.reset(seed=0)
    for a in actions[:5]:  # warm up
        venv.step(a)

    def run() -> float:
        start = time.perf_counter()
        for a in actions:
            venv.step(a)  # the vector env resets its finished copies itself
        return num_envs * len(actions) / (time.perf_counter() - start)

    return run


def _variant_ratios(
    robot: str,
    env_id: str,
    base: tuple[str, dict[str, Any]],
    variant: tuple[str, dict[str, Any]],
    sizes: tuple[int, int, int, int],
) -> tuple[float, float]:
    """Steps/s of ``env_id`` made with ``variant``'s keyword arguments over those with ``base``'s,
    one env and ``num_envs`` batched (``sizes``: steps, num_envs, env_steps, rounds); printed as
    ``robot``'s two lines, each with its verdict (>= 0.5)."""
    steps, num_envs, env_steps, rounds = sizes
    (b, b_kwargs), (v, v_kwargs) = base, variant
    single = _best_rates(
        {
            b: _single_measure(env_id, steps, **b_kwargs),
            v: _single_measure(env_id, steps, **v_kwargs),
        },
        rounds,
    )
    ratio_single = single[v] / single[b]
    print(
        f"{robot}      {v} {single[v]:9.0f} steps/s   {b} {single[b]:9.0f}"
        f" steps/s   ratio {ratio_single:5.2f}  {_verdict(ratio_single >= 0.5, '>= 0.5')}"
    )
    batched = _best_rates(
        {
            b: _vector_measure(env_id, num_envs, env_steps, **b_kwargs),
            v: _vector_measure(env_id, num_envs, env_steps, **v_kwargs),
        },
        rounds,
    )
    ratio_batched = batched[v] / batched[b]
    print(
        f"{robot} x{num_envs} {v} {batched[v]:9.0f} env steps/s   {b}"
        f" {batched[b]:9.0f} env steps/s   ratio {ratio_batched:5.2f}"
        f"  {_verdict(ratio_batched >= 0.5, '>= 0.5')}"
    )
    return ratio_single, ratio_batched


def bench_flipper(steps: int, num_envs: int, env_steps: int, rounds: int) -> tuple[float, float]:
    return _variant_ratios(
        "flipper",
        "softrigid/Flipper-v0",
        ("regulate", {}),
        ("track", {"task": "track"}),
        (steps, num_envs, env_steps, rounds),
    )


# ------------------------------------------------------------------------ testbed effects
def bench_effects(steps: int, num_envs: int, env_steps: int, rounds: int) -> tuple[float, float]:
    return _variant_ratios(
        "testbed",
        "softrigid/Testbed-v0",
        ("ideal", {}),
        ("effects", {"effects": "testbed"}),
        (steps, num_envs, env_steps, rounds),
    )


# ------------------------------------------------------------------ cold start, accuracy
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
        f"cold start   import -> first step {best:6.2f} s (best of 3, warm numba cache)"
        f"  {_verdict(best < 3, '< 3 s')}"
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
    print(
        f"accuracy     max |q - q_DOP853| over 10 s {dev:.2e} rad  {_verdict(dev < 1e-7, '< 1e-7')}"
    )
    return dev


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="fewer steps (a rough figure)")
    figures = ("single", "kernel", "batched", "flipper", "effects", "cold", "accuracy")
    parser.add_argument(
        "--only", choices=figures, action="append", help="run only these figures (repeatable)"
    )
    args = parser.parse_args()
    quick = args.quick
    rounds = 2 if quick else 3
    run = set(args.only or figures)
    if "single" in run:
        bench_single(3000 if quick else 20000, rounds)
    if "kernel" in run:
        bench_kernel(quick, rounds)
    if "batched" in run:
        bench_batched(1024, 20 if quick else 100)
    if "flipper" in run:
        bench_flipper(3000 if quick else 20000, 256, 20 if quick else 100, rounds)
    if "effects" in run:
        bench_effects(3000 if quick else 20000, 256, 20 if quick else 100, rounds)
    if "cold" in run:
        bench_cold_start()
    if "accuracy" in run:
        bench_accuracy()


if __name__ == "__main__":
    main()
