"""The leaderboard and the learning curves of docs/rl.md, regenerated with one command:

    python docs/make_rl_tables.py [--episodes 20] [--out docs] [--curves docs/rl-curves.png]

Every controller and every committed agent (experiments/agents/, rl-baselines3-zoo's layout, grouped
by configuration over their training seeds; and the earlier single-seed folders) on the same 20
seeded episodes (seeds 0..19, random targets), one board per task: Finger-v0 nominal, under model
mismatch (plant neo-Hookean, the controllers' model linear) and under a disturbance (0.5 N m on q3
at 5-5.5 s); Testbed-v0 on the twin with its unmodeled effects (effects="testbed") and on the ideal
plant. rliable's IQM with a 95 % bootstrap interval over seeds (softrigid.experiments.leaderboard).
Writes OUT/leaderboard.json, OUT/leaderboard.md and the packaged copy
experiments/agents/leaderboard.json (what `softrigid reproduce`'s rl part reads), and prints the
tables.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import softrigid.envs  # noqa: F401
from softrigid.experiments.leaderboard import (
    LEADERBOARD_FILE,
    build_leaderboards,
    default_entries,
    format_leaderboard,
    write_leaderboard,
)

ROOT = pathlib.Path(__file__).resolve().parents[1]


def curves(path: pathlib.Path) -> pathlib.Path:
    """The learning curves of the agent groups with several seeds, with pd:none's and
    pd:feedforward's returns on the same evaluation episodes (seeds 10000..10004)."""
    from softrigid.controllers import CollocatedPD
    from softrigid.experiments.rl_eval import episode_scores, plot_learning_curves
    from softrigid.experiments.train import EVAL_SEED

    groups = {e.name: e.runs for e in default_entries() if e.kind == "agent" and len(e.runs) > 1}
    refs = {}
    for comp in ("none", "feedforward"):
        s = episode_scores(
            "softrigid/Finger-v0",
            lambda env, comp=comp: CollocatedPD.for_env(env, compensation=comp),
            episodes=5,
            seed=EVAL_SEED,
            env_kwargs={"random_target": True, "random_start": True},
        )
        refs[f"pd:{comp}"] = float(s["return"].mean())
    return plot_learning_curves(groups, path, refs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", default=str(ROOT / "docs"), help="folder of leaderboard.json/.md")
    parser.add_argument("--curves", help="also draw the learning curves into this .png")
    args = parser.parse_args()
    board = build_leaderboards(
        episodes=args.episodes, progress=lambda text: print(text, file=sys.stderr, flush=True)
    )
    written = write_leaderboard(board, args.out)
    written += write_leaderboard(board, LEADERBOARD_FILE.parent, markdown=False)
    print(format_leaderboard(board))
    print("\nwrote " + ", ".join(str(p) for p in written))
    print(f"\n({board['wall_time_s']:.0f} s)")
    if args.curves:
        print(f"wrote {curves(pathlib.Path(args.curves))}")


if __name__ == "__main__":
    main()
