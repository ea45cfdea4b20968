"""The evaluation protocol of the RL comparison: every agent number over several training seeds, as
rliable's interquartile mean (IQM) with a 95 % stratified-bootstrap interval, on the same seeded
episodes as the controllers; learning curves against env steps and wall time with a band over
seeds. docs/rl.md, "How agents are evaluated".

    python -m softrigid.experiments.rl_eval RUN_DIR [RUN_DIR ...] [--episodes 20] [--curves FIG.png]

Scores are a matrix ``(runs, episodes)``: one row per training seed, one column per seeded
episode (rliable's "tasks"), so the IQM is over every run-episode score and the bootstrap
resamples runs within each episode (rliable's ``StratifiedBootstrap``). A deterministic
controller is one run: its interval over runs is a point. Needs ``rliable`` (the rl extra).
"""

from __future__ import annotations

import argparse
import csv
import math
import pathlib
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "METRICS",
    "episode_scores",
    "iqm_interval",
    "learning_curves",
    "time_to_beat",
    "plot_learning_curves",
]

#: The named metrics of the comparison: key of ``evaluate.episode_metrics`` (or ``return``),
#: its label, and whether larger is better.
METRICS = {
    "steady_state_error": ("steady-state error (rad)", False),
    "return": ("return", True),
    "settling_time": ("settling time (s)", False),
    "control_effort": ("effort (N^2 m^2 s)", False),
    "action_time_us": ("one action (us)", False),
}


def episode_scores(
    env_id: str,
    make_policy: Callable[[Any], Any],
    *,
    episodes: int = 20,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Each metric of :data:`METRICS` over ``episodes`` seeded episodes (episode ``i`` reset with
    ``seed + i``, the same for every policy), run as one batch on the native vector env:
    ``{metric: (episodes,)}``. ``make_policy(env)`` builds the policy for the single env of the
    same kwargs (what ``softrigid evaluate`` does); a settling time that never came is inf."""
    import gymnasium as gym
    import softrigid.envs  # noqa: F401
    from softrigid.experiments.evaluate import episode_metrics, rollout_vector

    kwargs = dict(env_kwargs or {})
    env = gym.make(env_id, **kwargs)
    policy = make_policy(env)
    venv = gym.make_vec(
        env_id, num_envs=episodes, vectorization_mode="vector_entry_point", **kwargs
    )
    try:
        trajs = rollout_vector(venv, policy, seed)
    finally:
        venv.close()
        env.close()
    layout = env.unwrapped.observation_layout
    rows = [episode_metrics(t, layout.actuated, layout.task, layout.dt) for t in trajs]
    out = {}
    for key in METRICS:
        values = np.array([r.get(key, np.nan) for r in rows], dtype=np.float64)
        if key == "settling_time":
            values = np.where(np.isnan(values), np.inf, values)
        out[key] = values
    return out


def iqm_interval(
    scores: NDArray[np.float64], reps: int = 1000, seed: int = 0
) -> tuple[float, float, float]:
    """rliable's IQM of ``scores`` ``(runs, episodes)`` and its 95 % stratified-bootstrap interval
    over runs: ``(iqm, low, high)``; one run gives ``(iqm, iqm, iqm)``. Infinite scores (a
    settling time that never came) sort last, as rliable's trimmed mean does."""
    from rliable import library as rly
    from rliable import metrics

    scores = np.atleast_2d(np.asarray(scores, dtype=np.float64))
    point = float(metrics.aggregate_iqm(scores))
    if scores.shape[0] < 2:
        return point, point, point
    if not np.isfinite(scores).all():  # a settling time that never came: no interval
        return point, math.nan, math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch's RandomState notice
        _, ci = rly.get_interval_estimates(
            {"x": scores},
            lambda s: np.array([metrics.aggregate_iqm(s)]),
            reps=reps,
            random_state=np.random.RandomState(seed),
        )
    low, high = (float(v) for v in np.asarray(ci["x"]).reshape(-1)[:2])
    return point, low, high


def learning_curves(
    runs: Sequence[str | pathlib.Path], points: int = 50
) -> dict[str, NDArray[np.float64]]:
    """The runs' ``evaluations.csv`` on a common grid: ``{"steps": (P,), "wall_time_s": (R, P),
    "mean_return": (R, P), "final_error": (R, P)}``; each run's curve is interpolated in its
    steps, NaN past its last evaluation."""
    tables = []
    for run in runs:
        rows = list(csv.DictReader((pathlib.Path(run) / "evaluations.csv").open()))
        if not rows:
            raise ValueError(f"{run}/evaluations.csv has no evaluation yet")
        tables.append({k: np.array([float(r[k]) for r in rows]) for k in rows[0]})
    top = max(t["timesteps"][-1] for t in tables)
    steps = np.linspace(0.0, top, points + 1)[1:]
    out: dict[str, NDArray[np.float64]] = {"steps": steps}
    for key in ("wall_time_s", "mean_return", "final_error"):
        curves = []
        for t in tables:
            y = np.interp(steps, t["timesteps"], t[key], left=np.nan, right=np.nan)
            curves.append(y)
        out[key] = np.array(curves)
    return out


def time_to_beat(run: str | pathlib.Path, threshold: float) -> tuple[int, float] | None:
    """The first periodic evaluation of ``run`` (``evaluations.csv``) whose mean return beats
    ``threshold``: ``(env steps, wall time s since training started)``, or None. Add the run's
    start-up (``run.yml``'s duration minus the last evaluation's wall time) for the time from
    the command."""
    rows = list(csv.DictReader((pathlib.Path(run) / "evaluations.csv").open()))
    for r in rows:
        if float(r["mean_return"]) > threshold:
            return int(r["timesteps"]), float(r["wall_time_s"])
    return None


def plot_learning_curves(
    groups: Mapping[str, Sequence[str | pathlib.Path]],
    path: str | pathlib.Path,
    references: Mapping[str, float] | None = None,
) -> pathlib.Path:
    """A figure of the evaluation return against env steps and against wall time, one line per
    group (the IQM over its runs at each point) with the band between the runs' lowest and
    highest; ``references`` are horizontal lines (a controller's return)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import metrics

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharey=True)
    for i, (name, runs) in enumerate(groups.items()):
        c = learning_curves(runs)
        y = c["mean_return"]
        valid = np.isfinite(y).all(axis=0)
        iqm = np.array([metrics.aggregate_iqm(y[:, j : j + 1]) for j in range(y.shape[1])])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # no seed evaluated yet there
            wall = np.nanmedian(c["wall_time_s"], axis=0)
        for ax, x in ((axes[0], c["steps"]), (axes[1], wall)):
            ax.plot(x[valid], iqm[valid], color=f"C{i}", label=f"{name} ({len(runs)} seeds)")
            ax.fill_between(
                x[valid], y.min(axis=0)[valid], y.max(axis=0)[valid], color=f"C{i}", alpha=0.2
            )
    for j, (name, value) in enumerate((references or {}).items()):
        for ax in axes:
            ax.axhline(value, color="k", ls=("--", ":", "-.")[j % 3], lw=1, label=name)
    axes[0].set_xlabel("env steps")
    axes[1].set_xlabel("wall time (s, median over seeds)")
    axes[0].set_ylabel("evaluation return (5 episodes)")
    axes[0].set_yscale("symlog", linthresh=100)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=3)
    fig.suptitle("IQM over seeds, band: lowest to highest seed")
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    path = pathlib.Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def final_model_spec(run: str | pathlib.Path) -> str:
    """The policy spec of a run's final model, the protocol's model selection (docs/rl.md): a
    ``softrigid train`` folder's ``model.zip`` (``sb3:RUN`` alone would load ``best_model.zip``,
    chosen on 5 evaluation episodes); an exported agent folder or a ``.zip`` as it is."""
    path = pathlib.Path(run)
    final = path / "model.zip"
    return f"sb3:{final}" if path.is_dir() and final.is_file() else f"sb3:{path}"


def main(argv: Sequence[str] | None = None) -> int:
    """Print each metric's IQM and interval for the runs given, as one agent over seeds."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="run folders of one configuration, one per seed")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--env-id", default="softrigid/Finger-v0")
    parser.add_argument("--curves", help="write the learning curves here (a .png)")
    parser.add_argument(
        "--env-kwargs",
        nargs="*",
        metavar="K=V",
        help="the episodes' env: gymnasium.make keyword arguments beside random_target=True, e.g. "
        "coupling=neo_hookean for the leaderboard's mismatch condition (default: none: the "
        "nominal plant, whatever plant the runs were trained on)",
    )
    args = parser.parse_args(argv)
    from softrigid.experiments.commands.common import parse_env_kwargs
    from softrigid.experiments.evaluate import load_agent

    env_kwargs = {"random_target": True, **parse_env_kwargs(args.env_kwargs)}

    per_run = [
        episode_scores(
            args.env_id,
            lambda env, run=run: load_agent(final_model_spec(run), env),
            episodes=args.episodes,
            env_kwargs=env_kwargs,
        )
        for run in args.runs
    ]
    print(f"{args.env_id} {env_kwargs}, {args.episodes} episodes (seeds 0..{args.episodes - 1}):")
    for key, (label, _) in METRICS.items():
        point, low, high = iqm_interval(np.array([r[key] for r in per_run]))
        print(f"{label}: IQM {point:.4g} [{low:.4g}, {high:.4g}] over {len(per_run)} runs")
    if args.curves:
        plot_learning_curves({"runs": args.runs}, args.curves)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
