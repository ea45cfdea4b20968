"""RL training speed on the native SB3 adapter (``softrigid.experiments.sb3_vec_env``), each
figure a ratio against a reference measured in the same run.

    python benchmarks/bench_rl.py [--quick] [--torch-threads N] [--numba-threads N]

Prints one line per figure: both rates, their ratio and the target; ``MISSED`` beside a missed
target. The exit status is non-zero only on a real error (an exception), never on a missed target.
torch runs with ``torch.set_num_threads(--torch-threads)`` (default 1: SB3's small MLPs gain
nothing from more threads, and idle torch threads compete with the kernel's); the numba kernel
with ``--numba-threads`` (default: numba's own, one per core). Both are printed, with the load.
Every measurement is repeated, interleaved with the one it is compared to, and the best rate of
each kept.

- PPO training: steps/s of ``PPO("MlpPolicy", n_steps=64, batch_size=1024)`` (SB3's other
  defaults, CPU) on ``make_native_vec_env("softrigid/Finger-v0", 64)`` divided by the same PPO on
  SB3's ``DummyVecEnv`` of 64 ``RescaleAction(gymnasium.make("softrigid/Finger-v0"), -1, 1)``
  (the same actions and observations; no ``Monitor`` on either). Target >= 1.8. Checked before
  timing: both models start with the same policy net and weights, and torch runs on the same
  thread count on both sides (recorded at every policy forward and update).
- rollout collection: ``model.collect_rollouts`` alone (env steps, policy inference, buffer;
  no update) on the same two envs. Target >= 3.
- the split, per rollout of the fastest training round of each side: collection (between
  ``on_rollout_start`` and ``on_rollout_end``) as env step (``VecEnv.step``, the adapter
  included), policy forward, buffer add and the rest of SB3's loop (terminal values, GAE,
  callbacks); the update (``model.train``); and the bound this update puts on the PPO ratio,
  ``(collection_dummy + update) / update``, reached only by a free native env. The parts are
  timed by wrapping those calls on the model's own objects (SB3 unchanged), in every run and on
  both sides alike: a Python call per part and step, well under 1% of a rollout.
- the vector env's step of 64 copies alone on numba's threads and on one: on this shared machine
  the threaded kernel loses most when another process holds a core.
- SAC training: steps/s of ``SAC("MlpPolicy")`` (SB3's defaults, CPU) on the native adapter with
  one copy of ``Finger-v0`` divided by the same SAC on Gymnasium's ``Pendulum-v1``
  (``DummyVecEnv`` of ``gymnasium.make``), after ``learning_starts`` steps. Target >= 0.9.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numba
import numpy as np
import softrigid.envs  # noqa: F401  (registers the ids)
import torch
from softrigid.experiments.sb3_vec_env import make_native_vec_env
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

FINGER = "softrigid/Finger-v0"
N_ENVS = 64


def _has(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def _verdict(ok: bool, target: str) -> str:
    return f"(target {target})" + ("" if ok else "  MISSED")


def _dummy(env_id: str, n: int, rescale: bool = True) -> DummyVecEnv:
    def make() -> gym.Env:
        env = gym.make(env_id)
        return gym.wrappers.RescaleAction(env, -1, 1) if rescale else env

    venv = DummyVecEnv([make for _ in range(n)])
    venv.seed(0)
    return venv


class _RolloutTimer(BaseCallback):
    """Sums the wall time between ``on_rollout_start`` and ``on_rollout_end``."""

    def __init__(self) -> None:
        super().__init__()
        self.collect = 0.0
        self._t0 = 0.0

    def _on_rollout_start(self) -> None:
        self._t0 = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.collect += time.perf_counter() - self._t0

    def _on_step(self) -> bool:
        return True


PARTS = ("env step", "policy forward", "buffer add", "update")


class _PartTimers:
    """Wall time of ``model.env.step``, ``model.policy.forward``, ``model.rollout_buffer.add``
    and ``model.train``, summed, through wrappers set as instance attributes (SB3's code is not
    changed); also torch's thread count at every forward and update."""

    def __init__(self, model: PPO) -> None:
        self.total = dict.fromkeys(PARTS, 0.0)
        self.threads: set[int] = set()
        self._wrap(model.env, "step", "env step", threads=False)
        self._wrap(model.policy, "forward", "policy forward", threads=True)
        self._wrap(model.rollout_buffer, "add", "buffer add", threads=False)
        self._wrap(model, "train", "update", threads=True)

    def _wrap(self, obj: object, name: str, part: str, *, threads: bool) -> None:
        call = getattr(obj, name)
        total, seen, clock = self.total, self.threads, time.perf_counter

        def timed(*args, **kwargs):
            if threads:
                seen.add(torch.get_num_threads())
            start = clock()
            try:
                return call(*args, **kwargs)
            finally:
                total[part] += clock() - start

        object.__setattr__(obj, name, timed)  # nn.Module's __setattr__ would do the same

    def snapshot(self) -> dict[str, float]:
        return dict(self.total)


# ----------------------------------------------------------------------------- PPO
class _PPORun:
    """One PPO model on one env, warmed up; each call trains ``rollouts`` more rollouts."""

    def __init__(self, env: VecEnv, rollouts: int) -> None:
        self.env = env
        self.model = PPO("MlpPolicy", env, n_steps=64, batch_size=1024, seed=0, device="cpu")
        self.initial = {k: v.clone() for k, v in self.model.policy.state_dict().items()}
        self.per_rollout = self.model.n_steps * env.num_envs
        self.rollouts = rollouts
        self.timers = _PartTimers(self.model)
        self.model.learn(self.per_rollout)  # warm-up: compilation, first reset, torch
        self.timers.threads.clear()  # the thread counts of the timed runs only
        # Per rollout of the last train(): collection and its parts, update, learn's rest (s).
        self.split: dict[str, float] = {}

    def train(self) -> float:
        timer = _RolloutTimer()
        before = self.timers.snapshot()
        start = time.perf_counter()
        self.model.learn(
            self.rollouts * self.per_rollout, callback=timer, reset_num_timesteps=False
        )
        elapsed = time.perf_counter() - start
        n = self.rollouts
        self.split = {k: (v - before[k]) / n for k, v in self.timers.total.items()}
        self.split["collection"] = timer.collect / n
        self.split["rest of collection"] = self.split["collection"] - sum(
            self.split[k] for k in PARTS[:3]
        )
        self.split["rest of learn"] = elapsed / n - self.split["collection"] - self.split["update"]
        return n * self.per_rollout / elapsed

    def collect(self) -> float:
        model = self.model
        _, callback = model._setup_learn(
            self.rollouts * self.per_rollout, callback=None, reset_num_timesteps=False
        )
        callback.on_training_start(locals(), globals())
        start = time.perf_counter()
        for _ in range(self.rollouts):
            model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
        return self.rollouts * self.per_rollout / (time.perf_counter() - start)


def _kernel_check(threads: int, steps: int = 100, rounds: int = 5) -> tuple[float, float]:
    """Microseconds per step of ``make_vec(Finger-v0, 64)`` on ``threads`` numba threads and on
    one (best of ``rounds`` interleaved runs of ``steps`` steps each)."""
    venv = gym.make_vec(FINGER, N_ENVS, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.zeros((N_ENVS, 2))
    best = dict.fromkeys({threads, 1}, float("inf"))
    for _ in range(rounds):
        for count in best:
            numba.set_num_threads(count)
            start = time.perf_counter()
            for _ in range(steps):
                venv.step(actions)
            best[count] = min(best[count], (time.perf_counter() - start) / steps)
    numba.set_num_threads(threads)
    venv.close()
    return 1e6 * best[threads], 1e6 * best[1]


def _check_same_ppo(native: _PPORun, dummy: _PPORun) -> None:
    """Both sides must train the very same PPO: spaces, policy net and initial weights."""
    a, b = native.model, dummy.model
    if a.observation_space != b.observation_space or a.action_space != b.action_space:
        raise RuntimeError(
            f"the two envs differ: {a.observation_space}, {a.action_space} (native) vs "
            f"{b.observation_space}, {b.action_space} (DummyVecEnv)"
        )
    if repr(a.policy) != repr(b.policy) or any(
        not torch.equal(native.initial[k], dummy.initial[k]) for k in native.initial
    ):
        raise RuntimeError("the two PPO models start with different policy nets or weights")


def _print_split(key: str, split: dict[str, float]) -> None:
    ms = {k: 1e3 * v for k, v in split.items()}
    c, u = ms["collection"], ms["update"]
    print(
        f"  {key}: collection {c:.1f} ms = env step {ms['env step']:.1f} + policy forward "
        f"{ms['policy forward']:.1f} + buffer add {ms['buffer add']:.1f} + rest "
        f"{ms['rest of collection']:.1f}; update {u:.1f} ms; rest of learn "
        f"{ms['rest of learn']:.1f} ms ({100 * c / (c + u):.0f}% collection)"
    )


# ----------------------------------------------------------------------------- SAC
class _SACRun:
    def __init__(self, env: VecEnv, steps: int) -> None:
        self.model = SAC("MlpPolicy", env, learning_starts=100, seed=0, device="cpu")
        self.steps = steps
        self.model.learn(100 + 50)  # the random steps, then a few updates as a warm-up

    def train(self) -> float:
        start = time.perf_counter()
        self.model.learn(self.steps, reset_num_timesteps=False)
        return self.steps / (time.perf_counter() - start)


def _best(measures: dict[str, Callable[[], float]], rounds: int) -> dict[str, float]:
    """Each measurement ``rounds`` times, interleaved; each one's best rate."""
    best = dict.fromkeys(measures, 0.0)
    for _ in range(rounds):
        for name, measure in measures.items():
            best[name] = max(best[name], measure())
    return best


def _line(name: str, native: float, ref: float, ref_name: str, target: float) -> None:
    ratio = native / ref
    print(
        f"{name}: {native:,.0f} steps/s native vs {ref:,.0f} steps/s {ref_name}: "
        f"ratio {ratio:.2f} {_verdict(ratio >= target, f'>= {target}')}"
    )


def _gradient_step_ms(algo: str, net_arch: list[int], steps: int) -> float:
    """The best per-step wall time (ms) of ``steps`` gradient steps (batch 256) of SAC or TQC on
    Finger-v0 with a filled buffer: what a CPU pays per update, by network size."""
    from gymnasium.wrappers import RescaleAction

    if algo == "tqc":
        from sb3_contrib import TQC as cls
    else:
        cls = SAC
    env = RescaleAction(gym.make(FINGER), -1.0, 1.0)
    model = cls(
        "MlpPolicy", env, learning_starts=0, batch_size=256, verbose=0, seed=0,
        policy_kwargs={"net_arch": net_arch},
    )  # fmt: skip
    model.learn(300)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        model.train(gradient_steps=steps, batch_size=256)
        best = min(best, (time.perf_counter() - t0) / steps * 1e3)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="fewer steps and rounds")
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--numba-threads", type=int, default=None)
    args = parser.parse_args()
    # numba's threads first: starting them (numba.get/set_num_threads, or the first parallel
    # kernel) resets torch's thread count to numba's.
    if args.numba_threads is not None:
        numba.set_num_threads(args.numba_threads)
    numba_threads = numba.get_num_threads()
    torch.set_num_threads(args.torch_threads)
    # Many short interleaved rounds: on a shared machine the best of each side is the one that
    # fell in the quietest moment.
    rounds = 3 if args.quick else 6
    ppo_rollouts = 2
    sac_rounds = 2 if args.quick else 3
    sac_steps = 300 if args.quick else 1000
    print(
        f"torch.set_num_threads({torch.get_num_threads()}); numba threads "
        f"{numba_threads}; {os.cpu_count()} CPUs; load average "
        f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )

    # PPO: training and collection alone, native 64 copies vs DummyVecEnv of 64 single envs.
    native = _PPORun(make_native_vec_env(FINGER, N_ENVS, seed=0), ppo_rollouts)
    dummy = _PPORun(_dummy(FINGER, N_ENVS), ppo_rollouts)
    _check_same_ppo(native, dummy)
    # numba's OpenMP layer resets torch's thread count when it starts; the adapter restores it,
    # and so does this script (DummyVecEnv does not know about it).
    torch.set_num_threads(args.torch_threads)
    print(
        f"numba threading layer {numba.threading_layer()}; torch threads "
        f"{torch.get_num_threads()} after building the envs"
    )
    splits: dict[str, dict[str, float]] = {}
    best_train: dict[str, float] = {}

    def train(run: _PPORun, key: str) -> Callable[[], float]:
        def measure() -> float:
            rate = run.train()
            if rate >= best_train.get(key, 0.0):
                splits[key] = run.split
                best_train[key] = rate
            return rate

        return measure

    rates = _best({"native": train(native, "native"), "dummy": train(dummy, "dummy")}, rounds)
    _line(
        f"PPO training, {N_ENVS} x Finger-v0",
        rates["native"],
        rates["dummy"],
        "DummyVecEnv",
        1.8,
    )
    print(f"  per rollout of {native.per_rollout} steps, fastest round of each:")
    for key in ("native", "dummy"):
        _print_split(key, splits[key])
    update = (splits["native"]["update"] + splits["dummy"]["update"]) / 2
    print(
        f"  bound from the update alone (a free native env): (dummy collection + update) / "
        f"update = {(splits['dummy']['collection'] + update) / update:.2f}"
    )
    rates = _best({"native": native.collect, "dummy": dummy.collect}, rounds)
    _line(
        f"rollout collection, {N_ENVS} x Finger-v0",
        rates["native"],
        rates["dummy"],
        "DummyVecEnv",
        3.0,
    )
    seen_native, seen_dummy = sorted(native.timers.threads), sorted(dummy.timers.threads)
    print(f"  torch threads at every forward and update: native {seen_native}, dummy {seen_dummy}")
    if seen_native != seen_dummy:
        print("  MISMATCH: the two sides ran torch on different thread counts")
    native.env.close()
    dummy.env.close()
    threaded, serial = _kernel_check(numba_threads)
    torch.set_num_threads(args.torch_threads)
    on_threads = (
        f"{threaded:.0f} us on {numba_threads} numba threads, " if numba_threads > 1 else ""
    )
    print(
        f"  the vector env's step of {N_ENVS} copies alone: {on_threads}{serial:.0f} us on 1 "
        "(a busy machine slows the threaded kernel most)"
    )

    # SAC: one copy of Finger-v0 on the native adapter vs Pendulum-v1.
    finger = _SACRun(make_native_vec_env(FINGER, 1, seed=0), sac_steps)
    pendulum = _SACRun(_dummy("Pendulum-v1", 1, rescale=False), sac_steps)
    torch.set_num_threads(args.torch_threads)
    rates = _best({"finger": finger.train, "pendulum": pendulum.train}, sac_rounds)
    _line("SAC training, 1 x Finger-v0", rates["finger"], rates["pendulum"], "Pendulum-v1", 0.9)
    # A gradient step by network size: the ratio is what to read on a shared machine.
    steps = 50 if args.quick else 200
    small = _gradient_step_ms("sac", [64, 64], steps)
    large = _gradient_step_ms("sac", [256, 256], steps)
    tqc = _gradient_step_ms("tqc", [64, 64], steps) if _has("sb3_contrib") else math.nan
    print(
        f"gradient step, batch 256: SAC 64x64 {small:.2f} ms, SAC 256x256 {large:.2f} ms "
        f"({small / large:.2f} of it), TQC 64x64 {tqc:.2f} ms"
    )
    print(
        f"torch threads {torch.get_num_threads()} at the end; load average "
        f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )


if __name__ == "__main__":
    try:
        main()
    except Exception:
        import traceback

        traceback.print_exc()
        sys.exit(1)
