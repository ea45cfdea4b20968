"""The comparison tables of docs/rl.md: the committed agents beside the paper's controllers on the
same 20 seeded episodes (seeds 0..19), nominal, under model mismatch and under a disturbance.

    python docs/make_rl_tables.py [--episodes 20] > /tmp/rl-tables.md

Mismatch: the plant is neo-Hookean while the controllers' model stays linear (what the paper's
hardware did); the agents were trained on the linear plant. Disturbance: a 0.5 s pulse of 0.5 N m on
the unactuated joint at t = 5 s.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import gymnasium as gym
import numpy as np
import softrigid.envs  # noqa: F401
from softrigid.controllers import CollocatedPD, SensorlessForcePID, ZeroPolicy
from softrigid.envs import Pulse
from softrigid.experiments.evaluate import episode_metrics, load_agent, rollout

ROOT = pathlib.Path(__file__).resolve().parents[1]
AGENTS = ROOT / "experiments" / "agents"
COLUMNS = [
    ("steady_state_error", "steady-state error (rad)"),
    ("settling_time", "settling time (s)"),
    ("overshoot", "overshoot"),
    ("control_effort", "effort (N^2 m^2 s)"),
    ("return", "return"),
    ("action_time_us", "one action (us)"),
]
FORCE_COLUMNS = [
    ("force_error_rel", "force error (rel.)"),
    ("control_effort", "effort (N^2 m^2 s)"),
    ("return", "return"),
    ("action_time_us", "one action (us)"),
]


def _policies(env, controller_coupling=None):
    kw = {} if controller_coupling is None else {"coupling": controller_coupling}
    return {
        "PPO (finger-ppo)": lambda: load_agent(f"sb3:{AGENTS / 'finger-ppo'}", env),
        "residual PPO on pd:none": lambda: load_agent(f"sb3:{AGENTS / 'finger-residual-ppo'}", env),
        "pd:feedforward": lambda: CollocatedPD.for_env(env, compensation="feedforward", **kw),
        "pd:feedback": lambda: CollocatedPD.for_env(env, compensation="feedback", **kw),
        "pd:none": lambda: CollocatedPD.for_env(env, compensation="none", **kw),
        "zero": lambda: ZeroPolicy.for_env(env),
    }


def table(env, policies, episodes, columns):
    layout = env.unwrapped.observation_layout
    head = "| policy | " + " | ".join(c[1] for c in columns) + " |"
    lines = [head, "|" + "---|" * (len(columns) + 1)]
    for name, make in policies.items():
        policy = make()
        rows = []
        for seed in range(episodes):
            traj = rollout(env, policy, seed)
            rows.append(episode_metrics(traj, layout.actuated, layout.task, layout.dt))
        cells = []
        for key, _ in columns:
            values = np.array([r[key] for r in rows], dtype=float)
            ok = values[np.isfinite(values)]
            if ok.size == 0:
                cells.append("never")
            else:
                mean = f"{ok.mean():.3g}"
                cells.append(
                    mean if ok.size == values.size else f"{mean} ({ok.size}/{values.size})"
                )
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    t0 = time.perf_counter()
    kw = {"random_target": True}
    pulse = [Pulse(joint=2, start=5.0, duration=0.5, torque=0.5)]
    cases = [
        ("Finger-v0, random targets", gym.make("softrigid/Finger-v0", **kw), None),
        (
            "Finger-v0, plant neo-Hookean, controllers' model linear",
            gym.make("softrigid/Finger-v0", coupling="neo_hookean", **kw),
            "linear",
        ),
        (
            "Finger-v0, a 0.5 N m pulse on q3 at 5-5.5 s",
            gym.make("softrigid/Finger-v0", disturbance=pulse, **kw),
            None,
        ),
    ]
    for title, env, cc in cases:
        print(f"### {title}\n")
        print(table(env, _policies(env, cc), args.episodes, COLUMNS))
        print()
    force = gym.make("softrigid/TestbedForce-v0", **kw)
    print("### TestbedForce-v0, random F_d in [0.5, 2] N\n")
    print(
        table(
            force,
            {
                "PPO (testbedforce-ppo)": lambda: load_agent(
                    f"sb3:{AGENTS / 'testbedforce-ppo'}", force
                ),
                "force-pid": lambda: SensorlessForcePID.for_env(force),
                "zero": lambda: ZeroPolicy.for_env(force),
            },
            args.episodes,
            FORCE_COLUMNS,
        )
    )
    print(f"\n({args.episodes} episodes per row, seeds 0..{args.episodes - 1}; "
          f"{time.perf_counter() - t0:.0f} s)")  # fmt: skip


if __name__ == "__main__":
    main()
