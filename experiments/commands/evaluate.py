"""``softrigid evaluate``: the command's options and its run."""

from __future__ import annotations

import argparse
from datetime import datetime, timezone

from ..checks import check_env_id
from ..evaluate import POLICY_SPECS
from .common import (
    FOLDER_FORCE,
    MAX_GAIN,
    WarningLines,
    add_env_kwargs,
    add_force,
    add_number,
    add_out_folder,
    add_seed,
    any_gain,
    argv_of,
    default_out,
    out_dir,
    parse_env_kwargs,
)

#: the most episodes per policy the command runs (1e9 ran without end, every trajectory kept):
#: evaluate.MAX_EPISODES, written here so that parsing the options imports no env (tested equal)
MAX_EPISODES = 10_000

HELP = "run policies on an env; print a metrics table, write metrics.json and plots"
DESCRIPTION = (
    "Run each --policy on the same episodes of ENV_ID (episode i: seed S + i) and "
    "report steady-state error, settling time, overshoot, tracking error, effort, torque and "
    "return (force errors for the force task)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid evaluate``."""
    parser.add_argument("env_id", metavar="ENV_ID", help="an id of `softrigid list`")
    parser.add_argument(
        "--policy",
        action="append",
        required=True,
        metavar="SPEC",
        help=f"one of {', '.join(POLICY_SPECS)}, or sb3:PATH / sb3:ALGO:PATH (a `softrigid "
        "train` run folder or an SB3 .zip; loading runs pickle: only files you trust); repeat "
        "to compare (force-pid: the force task, TestbedForce-v0 or TestbedHardware-v0 with "
        "task=force; pd:*: the others). Required, no default",
    )
    add_number(
        parser,
        "--episodes",
        1,
        MAX_EPISODES,
        integer=True,
        default=1,
        help=f"episodes per policy, at most {MAX_EPISODES:,} (each is kept in memory for the plots)",
    )
    add_seed(parser, "episode i is reset with seed S + i")
    add_env_kwargs(parser)
    parser.add_argument(
        "--kp",
        type=any_gain,
        help="K_P of pd:* and force-pid: a number, or for pd:* a comma-separated diagonal, > 0 "
        "for pd:* (>= 0 for force-pid) (default: the env's, config/gains.yml)",
    )
    parser.add_argument(
        "--kd",
        type=any_gain,
        help="K_D of pd:* and force-pid, as --kp (default: the env's, config/gains.yml)",
    )
    add_number(
        parser,
        "--ki",
        0,
        MAX_GAIN,
        help="K_I of force-pid, >= 0 (default: TestbedForce-v0's, config/gains.yml)",
    )
    add_out_folder(parser, "runs/evaluate-ENV")
    add_force(parser, FOLDER_FORCE)


def run(args: argparse.Namespace) -> int:
    from ..evaluate import (
        GAIN_OPTIONS,
        OUTPUT_NAMES,
        EvaluationJob,
        check_episode_steps,
        check_policy_gains,
        evaluate,
        format_table,
        write_evaluation,
    )

    started = datetime.now(timezone.utc)
    gains = {"K_P": args.kp, "K_D": args.kd, "K_I": args.ki}
    # warnings of the setup (an env without calibration, ...) one line each, shown when the
    # first episode starts; a setup that fails shows its one-line error only
    with WarningLines("evaluate") as shown:
        env_kwargs = parse_env_kwargs(args.env_kwargs)
        # the gains first, named by option; one that no chosen policy uses is refused (run.yml
        # would list it as if it had run)
        check_env_id(args.env_id, command="evaluate")
        # named as given here (the job names its field, env_kwargs.max_episode_steps)
        check_episode_steps(
            env_kwargs.get("max_episode_steps"),
            args.episodes,
            name="--env-kwargs max_episode_steps",
        )
        check_policy_gains(args.env_id, args.policy, gains, options=GAIN_OPTIONS, unused=True)
        job = EvaluationJob(
            args.env_id,
            tuple(args.policy),
            episodes=args.episodes,
            seed=args.seed,
            env_kwargs=env_kwargs,
            gains=gains,
        )
        out = out_dir(args, default_out("evaluate", args.env_id.split("/")[-1]), OUTPUT_NAMES)
        results, trajectories = evaluate(job, on_start=shown.flush)
        print(format_table(results), flush=True)  # printed before anything is written
        write_evaluation(
            out,
            job,
            results,
            trajectories,
            force=args.force,
            argv=argv_of(args),
            started=started,
        )
    print(f"\nwrote {out / 'metrics.json'}, the plots and the run record run.yml in {out}/")
    return 0
