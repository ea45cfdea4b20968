"""``softrigid train``: the command's options and its run."""

from __future__ import annotations

import argparse
import pathlib

from softrigid.envs.step_contract import MAX_WEIGHT

from ..checks import UsageError, check_env_id, number_type
from ..evaluate import MAX_EPISODES
from .common import add_env_kwargs, add_force, argv_of, default_out, out_dir, parse_env_kwargs

HELP = (
    "train a stable-baselines3 agent (PPO, SAC, TD3, A2C; TQC, RecurrentPPO with "
    "sb3-contrib) on an env"
)
DESCRIPTION = (
    "Train ALGO on ENV_ID with rl-baselines3-zoo-format hyperparameters "
    "(config/ALGO.yml keyed by env id) on the native batched env; the run folder holds the "
    "model, its config, logs, evaluations and training.png. See docs/rl.md."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid train``."""
    parser.add_argument("env_id", metavar="ENV_ID", nargs="?",
                   help=f"an id of `softrigid list` (default: {DEFAULT_ENV})")  # fmt: skip
    parser.add_argument("--algo", default="ppo", help="ppo, sac, td3, a2c, ddpg, tqc, recurrentppo")
    parser.add_argument(
        "--timesteps",
        type=number_type(1, integer=True),
        help="training steps (default: the file's n_timesteps)",
    )
    parser.add_argument(
        "--n-envs",
        type=number_type(1, integer=True),
        help="copies stepped together (default: the file's n_envs)",
    )
    parser.add_argument(
        "--seed",
        type=number_type(0, MAX_SEED, integer=True),
        default=0,
        help=f"the run's seed, 0 to {MAX_SEED} (SB3 seeds numpy with it)",
    )
    parser.add_argument(
        "--hyperparams",
        metavar="FILE",
        help="a zoo-format YAML file keyed by env id (default: the shipped config/ALGO.yml)",
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override one hyperparameter, the value read as YAML (e.g. learning_rate=lin_1e-3); "
        "repeatable (default: none)",
    )
    add_env_kwargs(parser)
    parser.add_argument(
        "--residual",
        metavar="SPEC",
        help="learn a residual on top of this controller's torque, e.g. pd:none (default: none)",
    )
    parser.add_argument(
        "--residual-scale",
        type=number_type(0, low_open=True),
        metavar="NM",
        help="the residual's own range, +-NM N m (default: the env's whole torque limit)",
    )
    parser.add_argument(
        "--observation",
        nargs="+",
        choices=("error", "integral"),
        help="what the agent sees beside the raw observation: error (qbar_a - q_a instead of "
        "the target), integral (its integral, clipped to +-2 rad s) (default: the raw one)",
    )
    parser.add_argument(
        "--error-reward",
        type=number_type(0, MAX_WEIGHT),
        metavar="W",
        help="add -W * sum|qbar_a - q_a| to the training reward (evaluations keep the env's), "
        f"W at most {MAX_WEIGHT:g} as the env's reward weights (default: none)",
    )
    parser.add_argument(
        "--seeds",
        metavar="A-B|A,B,...",
        help="train one run per seed, one after the other, into OUT/seed-N (default: --seed)",
    )
    parser.add_argument(
        "--randomize",
        nargs="*",
        metavar="NAME=RANGE",
        help="domain randomization per episode: coupling_stiffness=LOW:HIGH (N m/rad), "
        "link_mass=LOW:HIGH (factors), coupling=linear,neo_hookean, seed=N (default: none)",
    )
    parser.add_argument(
        "--device",
        default="cpu",
        choices=("cpu", "cuda", "auto"),
        help="torch device: cpu, cuda (refused without a GPU) or auto (config.yml says which ran)",
    )
    parser.add_argument(
        "--out",
        help="run folder, new or empty (default: runs/train-ENV-ALGO, numbered when taken)",
    )
    parser.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the run in DIR from its last checkpoint with its own config; a run that "
        "is complete is left as it is (exit 0) (default: a new run)",
    )
    parser.add_argument(
        "--eval-freq",
        type=number_type(1, integer=True),
        help="env steps between evaluations, counting every copy of the vector env (default: a "
        "tenth of the run)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=number_type(1, MAX_EPISODES, integer=True),
        default=5,
        help="deterministic evaluation episodes on the fixed seeds 10000, 10001, ..., at most "
        f"{MAX_EPISODES:,} as evaluate's --episodes (they run at once, one copy each)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force(parser, "write into an --out folder that holds files")


#: ENV_ID when none is given
DEFAULT_ENV = "softrigid/Finger-v0"

#: What ``--resume`` takes beside its folder; every other option is the run's own config.yml
RESUME_OPTIONS = (
    "--resume", "--timesteps", "--device", "--eval-freq", "--eval-episodes", "--no-progress",
)  # fmt: skip


def _check_resume_options(args: argparse.Namespace, run_env_id: str) -> None:
    """Refuse, one line, the options ``--resume`` does not take (it continues with the run's
    config.yml): they were ignored without a word (``--set gamma=0.5``, ``--algo sac``). An
    ENV_ID is taken only as the run's own (``run_env_id``)."""
    given = []
    argv = argv_of(args)
    parser = getattr(args, "_parser", None)
    for action in parser._actions if parser is not None else ():
        if not action.option_strings:  # the positional ENV_ID
            if args.env_id is not None and args.env_id != run_env_id:
                given.append(f"ENV_ID {args.env_id} (the run's is {run_env_id})")
            continue
        if action.option_strings[0] in RESUME_OPTIONS or action.dest == "help":
            continue
        value = getattr(args, action.dest, action.default)
        named = any(a == o or a.startswith(o + "=") for a in argv for o in action.option_strings)
        if named or value != action.default:  # `--seed 0` is ignored as well as `--seed 7`
            given.append(action.option_strings[0])
    if given:
        raise UsageError(
            f"--resume continues the run with its own config.yml: {', '.join(given)} "
            f"{'is' if len(given) == 1 else 'are'} not taken; with --resume give only "
            f"{', '.join(RESUME_OPTIONS[1:])}"
        )


#: ``--seed``: numpy's seeds are 32-bit (SB3 refused a larger one as a hyperparameter)
MAX_SEED = 2**32 - 1

#: ``--seeds``: at most this many runs in one command (each is a whole training run)
MAX_SEEDS = 1000


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: ``0-4`` (inclusive) or ``0,3,7``; each seed >= 0, none twice."""
    try:
        if "-" in text and "," not in text:
            lo, hi = (int(v) for v in text.split("-"))
            # refused before a list of that size exists (the message is given below)
            seeds = list(range(lo, hi + 1)) if hi - lo < MAX_SEEDS else range(lo, hi + 1)
        else:
            seeds = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        seeds = []
    if len(seeds) > MAX_SEEDS:
        raise UsageError(
            f"--seeds {text!r} asks for {len(seeds):,} runs; at most {MAX_SEEDS} (each seed is a "
            "whole training run)"
        )
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise UsageError(
            f"--seeds {text!r}: expected A-B (A <= B) or A,B,... of distinct integers >= 0"
        )
    return seeds


def _check_randomize(env_id: str, env_kwargs: dict, randomize: dict, items: list[str]) -> None:
    """Each ``--randomize`` range against the plant the env makes from ``env_kwargs``: a range
    whose end is a plant outside ``robot_params.BOUNDS`` (a mass factor of 1e9) is refused here,
    named as given, rather than at the first reset that draws it, after the run folder is
    written. An env that cannot be made is left to train, which says why."""
    import gymnasium as gym
    import softrigid.envs  # noqa: F401  (registers the ids)

    from ..rl_wrappers import randomize_problem

    ranges = {k: v for k, v in randomize.items() if k in ("coupling_stiffness", "link_mass")}
    if not ranges:
        return
    try:
        env = gym.make(env_id, **env_kwargs)
    except Exception:  # noqa: BLE001 - train refuses these kwargs with its own message
        return
    params = env.unwrapped.params
    env.close()
    for key, lo_hi in ranges.items():
        problem = randomize_problem(params, key, lo_hi)
        if problem is not None:
            item = next(i for i in items if i.partition("=")[0] == key)
            raise UsageError(f"--randomize {item}: {problem}")


def _check_residual_for_env(spec: str, env_id: str, env_kwargs: dict) -> None:
    """A :class:`UsageError` naming ``--residual`` when its base cannot run on the env
    (``force-pid`` serves the force task only, ``pd:*`` every other task): the base's own check
    named ``--policy``, an option train does not have."""
    from ..checks import FORCE_ENV_ID, is_force_task

    force = is_force_task(env_id, env_kwargs)
    if spec == "force-pid" and not force:
        raise UsageError(
            f"--residual force-pid serves the force task ({FORCE_ENV_ID}); {env_id} is not a "
            "force task: use --residual pd:feedforward, pd:feedback or pd:none there"
        )
    if spec.startswith("pd:") and force:
        raise UsageError(
            f"--residual {spec} regulates joint angles; {env_id} is the force task: use "
            "--residual force-pid there"
        )


def _run_env_id(folder: pathlib.Path, default: str) -> str:
    """The env id a run folder's config.yml records (the closing hint names it); ``default``
    when it cannot be read (train then says why)."""
    import yaml

    try:
        env_id = yaml.safe_load((folder / "config.yml").read_text(encoding="utf-8"))["env_id"]
    except Exception:  # noqa: BLE001 - train refuses the folder with its own message
        return default
    return env_id if isinstance(env_id, str) else default


def run(args: argparse.Namespace) -> int:
    import importlib.util

    if importlib.util.find_spec("stable_baselines3") is None:
        raise UsageError("train needs stable-baselines3 and torch: pip install 'softrigid[rl]'")
    from softrigid.controllers.sb3_agent import algorithm_class

    from ..rl_wrappers import parse_randomize
    from ..train import check_train_env_id, parse_set, train

    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    given_seed = any(a == "--seed" or a.startswith("--seed=") for a in argv_of(args))
    if seeds is not None and given_seed:  # one of them would be ignored
        raise UsageError("--seed and --seeds: give one (--seeds runs each seed of its list)")
    if args.randomize is not None and not args.randomize:
        raise UsageError(
            "--randomize without values randomizes nothing; give NAME=RANGE items, e.g. "
            "coupling_stiffness=1:3, or leave --randomize out"
        )
    if seeds and args.resume:
        raise UsageError("--seeds and --resume: resume each seed's folder on its own")
    if args.resume:
        folder = pathlib.Path(args.resume)
        if not (folder / "config.yml").is_file():
            raise UsageError(f"--resume {folder}: not a softrigid train run folder (no config.yml)")
        env_id = _run_env_id(folder, args.env_id or DEFAULT_ENV)
        _check_resume_options(args, env_id)
        out = folder
        from ..train import complete_message, resume_complete

        complete = resume_complete(folder, args.timesteps)
        if complete is not None:  # exit 0: the run is what was asked; nothing is touched
            print(complete_message(folder, *complete))
            return 0
    else:
        env_id = args.env_id or DEFAULT_ENV
        check_env_id(env_id, command="train")
        check_train_env_id(env_id, error=UsageError)
        algorithm_class(args.algo)  # an unknown name, or sb3-contrib missing: say so now
        overrides = parse_set(args.set or [])
        randomize = parse_randomize(args.randomize or [])
        env_kwargs = parse_env_kwargs(args.env_kwargs)
        if "num_envs" in env_kwargs:  # make_vec's "got multiple values for ... 'num_envs'"
            n = env_kwargs["num_envs"]
            raise UsageError(
                f"--env-kwargs num_envs={n!r}: the copies are --n-envs (the training env is a "
                f"vector env of that many); use --n-envs {n} instead"
            )
        _check_randomize(env_id, env_kwargs, randomize, args.randomize or [])
        if args.residual is not None and not (
            args.residual.startswith("pd:") or args.residual in ("zero", "force-pid")
        ):
            raise UsageError(
                f"--residual {args.residual!r}: expected a controller spec (pd:none, "
                "pd:feedforward, pd:feedback, force-pid)"
            )
        if args.residual is not None:
            _check_residual_for_env(args.residual, env_id, env_kwargs)
        out = out_dir(args, default_out("train", f"{env_id.split('/')[-1]}-{args.algo}"))
    runs = [(args.seed, out)] if seeds is None else [(s, out / f"seed-{s}") for s in seeds]
    for seed, folder in runs:
        train(
            env_id,
            args.algo,
            out=folder,
            seed=seed,
            timesteps=args.timesteps,
            n_envs=args.n_envs,
            hyperparams=args.hyperparams,
            overrides=None if args.resume else overrides,
            env_kwargs=None if args.resume else env_kwargs,
            residual=None if args.resume else args.residual,
            randomize=None if args.resume else randomize,
            residual_scale=None if args.resume else args.residual_scale,
            observation=None if args.resume else args.observation,
            error_reward=None if args.resume else args.error_reward,
            device=args.device,
            resume=bool(args.resume),
            eval_freq=args.eval_freq,
            eval_episodes=args.eval_episodes,
            progress=not args.no_progress,
            argv=argv_of(args),
        )
        print(f"wrote the run to {folder}/ (model.zip, config.yml, evaluations.csv, training.png)")
    if seeds is None:
        print(
            f"evaluate it: softrigid evaluate {env_id} --policy sb3:{out} --policy pd:feedforward"
        )
    else:
        print(f"compare the seeds: python -m softrigid.experiments.rl_eval {out}/seed-*")
    return 0
