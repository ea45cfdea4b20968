"""The ``softrigid`` command line: one subcommand per job.

softrigid reproduce [--out DIR] [--quick] [--only NAME[,NAME...]] [--jobs N]
softrigid sweep SWEEP.yml [--address auto|HOST:PORT] [--out DIR] [--resume DIR]
softrigid list
softrigid train ENV_ID [--algo ALGO] [--timesteps N] [--seed S] [--out DIR] [--resume DIR] ...
softrigid evaluate ENV_ID --policy SPEC [--policy SPEC ...] [--episodes N] [--seed S]
                   [--env-kwargs k=v ...] [--kp ...] [--kd ...] [--ki ...] [--out DIR] [--force]
softrigid certify ENV_ID [--kp ...] [--kd ...] [--env-kwargs k=v ...] [--q-range RAD] [--out FILE]
softrigid collect ENV_ID [--trials N] [--out trials.csv] [--force] [--env-kwargs k=v ...] ...
softrigid identify TRIALS_CSV [--models ...] [--out DIR] [--force] ...
softrigid emulate [--motor-ids 1,3] [--encoder-id 2|none] [--calibration FILE] | calibrate ...
softrigid --version

Also ``python -m softrigid.experiments``. Every run that writes results also writes its run record
(``experiments.run_record``): ``DIR/run.yml`` in the output folder (evaluate, identify),
``NAME.run.yml`` beside a single output file ``NAME.ext`` (collect, certify).

Every option is checked before any work (``experiments.checks``), and so is every output: nothing
is overwritten without ``--force``, and a default output folder that is taken is numbered
(``runs/evaluate-Finger-v0-2``). A refusal, or an error of the run, is one line on stderr,
``softrigid COMMAND: error: ...``, and exit status 2 (130 after Ctrl-C); no traceback.
"""

from __future__ import annotations

import argparse
import ast
import json
import math
import pathlib
import sys
import warnings
from collections.abc import Sequence
from datetime import datetime, timezone
from typing import Any, NoReturn

from .checks import (
    UsageError,
    atomic_write_text,
    check_env_id,
    check_output_dir,
    check_output_file,
    number_type,
)

#: the envs `certify` serves: the PD regulator's conditions on a simulated model
CERTIFY_ENV_IDS = ("softrigid/Finger-v0", "softrigid/Flipper-v0", "softrigid/Testbed-v0")

_LITERAL_STARTS = ("{", "[", "(", "'", '"')


def parse_env_kwargs(items: Sequence[str] | None) -> dict[str, Any]:
    """``["coupling=neo_hookean", "random_target=True", "model={'link_mass': 0.2}"]`` -> dict;
    each value is a Python literal if it parses as one, else a string.

    A value that starts like a literal (``{``, ``[``, ``(``, a quote) but does not parse is a
    :class:`~.checks.UsageError` (never passed on as a string, where it would become a file
    path); so are an item without ``=`` and a key given twice."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            raise UsageError(
                f"--env-kwargs {item!r}: expected key=value, e.g. coupling=neo_hookean"
            )
        if key in out:
            raise UsageError(f"--env-kwargs {key}= is given twice; give each keyword once")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError) as err:
            if value.lstrip().startswith(_LITERAL_STARTS):
                why = err.msg if isinstance(err, SyntaxError) and err.msg else type(err).__name__
                raise UsageError(
                    f"--env-kwargs {key}={value}: the value is a malformed Python literal "
                    f"({why}); write a dict, list, number, string, True/False or None, e.g. "
                    f"\"{key}={{'link_mass': 0.2}}\""
                ) from None
            out[key] = value
    return out


def _gain(text: str) -> Any:
    """A gain from the command line: a number >= 0 or a comma-separated diagonal of them."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected a number >= 0 or numbers separated by commas"
        ) from None
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected finite numbers >= 0 (a gain, or a comma-separated diagonal)"
        )
    return values[0] if len(values) == 1 else values


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("softrigid")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _cmd_list(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from softrigid.envs import ENV_IDS, HARDWARE_ENV_ID, coupling_names

    print(f"{'id':30s} {'obs':>5s} {'act':>5s}  max_episode_steps")
    for env_id in ENV_IDS:
        env = gym.make(env_id)
        print(
            f"{env_id:30s} {env.observation_space.shape[0]:5d} {env.action_space.shape[0]:5d}  "
            f"{env.spec.max_episode_steps}"
        )
        env.close()
    # the hardware env is not made (it opens its port): its spaces are Testbed-v0's
    testbed = gym.make("softrigid/Testbed-v0")
    print(
        f"{HARDWARE_ENV_ID:30s} {testbed.observation_space.shape[0]:5d} "
        f"{testbed.action_space.shape[0]:5d}  {gym.spec(HARDWARE_ENV_ID).max_episode_steps}"
        "  (the real testbed: --env-kwargs port=/dev/ttyUSB0; task=force for the force task)"
    )
    testbed.close()
    print("coupling models:", ", ".join(coupling_names()))
    return 0


def _argv(args: argparse.Namespace) -> list[str]:
    """The command line of this run, as the run record keeps it."""
    return ["softrigid", *getattr(args, "_argv", sys.argv[1:])]


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed options (the run record's ``args`` where a command has no function of its own)."""
    return {k: v for k, v in vars(args).items() if k != "func" and not k.startswith("_")}


def _default_out(command: str, name: str) -> pathlib.Path:
    return pathlib.Path("runs") / f"{command}-{name}"


def _out_dir(args: argparse.Namespace, default: pathlib.Path) -> pathlib.Path:
    """The output folder: ``--out`` (new, empty, or any with ``--force``), or the default, numbered
    when it is taken (``experiments.checks.check_output_dir``)."""
    if args.out:
        return check_output_dir(args.out, force=args.force)
    return check_output_dir(default, force=args.force, numbered=True)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .evaluate import check_evaluation, evaluate, format_table, write_evaluation

    started = datetime.now(timezone.utc)
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    gains = {"K_P": args.kp, "K_D": args.kd, "K_I": args.ki}
    check_evaluation(
        args.env_id,
        args.policy,
        episodes=args.episodes,
        seed=args.seed,
        env_kwargs=env_kwargs,
        gains=gains,
    )
    out = _out_dir(args, _default_out("evaluate", args.env_id.split("/")[-1]))
    results, trajectories = evaluate(
        args.env_id,
        args.policy,
        episodes=args.episodes,
        seed=args.seed,
        env_kwargs=env_kwargs,
        gains=gains,
    )
    print(format_table(results), flush=True)  # printed before anything is written
    write_evaluation(
        out,
        args.env_id,
        args.policy,
        results,
        trajectories,
        episodes=args.episodes,
        seed=args.seed,
        env_kwargs=env_kwargs,
        gains=gains,
        force=args.force,
        argv=_argv(args),
        started=started,
    )
    print(f"\nwrote {out / 'metrics.json'}, the plots and the run record run.yml in {out}/")
    return 0


def _cmd_certify(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import numpy as np
    import softrigid.envs  # noqa: F401
    from softrigid.controllers.stability import check_stability

    from .evaluate import default_gains
    from .run_record import write_run_record

    started = datetime.now(timezone.utc)
    check_env_id(
        args.env_id,
        serves=CERTIFY_ENV_IDS,
        command="certify",
        why="it checks the PD regulator's conditions on a simulated model; for the real testbed "
        "certify softrigid/Testbed-v0 with --env-kwargs model=<its parameter file>",
    )
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    path = None
    if args.out:
        path = check_output_file(args.out, force=args.force, suffixes=(".json",))
    env = gym.make(args.env_id, **env_kwargs)
    try:
        sim = env.unwrapped.simulation
        gains = default_gains(args.env_id)
        K_P = gains["K_P"] if args.kp is None else args.kp
        K_D = gains["K_D"] if args.kd is None else args.kd
        rest = np.array(sim.params.joint_rest)
        targets = np.vstack([sim.target_low, sim.target_high, sim.default_target])
        seed = 0  # check_stability's default: the sampled configurations are reproducible
        report = check_stability(
            sim.model,
            K_P,
            K_D,
            q_low=rest - args.q_range,
            q_high=rest + args.q_range,
            targets=targets,
            samples=args.samples,
            seed=seed,
        )
    finally:
        env.close()
    print(f"{args.env_id}: K_P={K_P}, K_D={K_D}, configuration range rest +- {args.q_range} rad")
    print(report.summary(), flush=True)
    if path is not None:
        atomic_write_text(path, json.dumps(report.to_dict(), indent=2) + "\n")
        record = write_run_record(
            path,
            "certify",
            argv=_argv(args),
            env_id=args.env_id,
            env_kwargs=env_kwargs,
            gains={"K_P": K_P, "K_D": K_D},
            seed=seed,
            seeds=[],
            args=_options(args),
            outputs=[path],
            started=started,
        )
        print(f"wrote {path} and its run record {record}")
    return 0


def _cmd_emulate(args: argparse.Namespace) -> int:
    from softrigid.hardware.emulator import run

    return run(args)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from softrigid.hardware.calibration_procedure import calibrate

    out = check_output_file(args.out, force=args.force, suffixes=(".toml",), record=False)
    calibrate(
        args.port,
        out=out,
        baudrate=args.baudrate,
        motor_id=args.motor_id,
        encoder_id=args.encoder_id,
    )
    return 0


def _cmd_collect(args: argparse.Namespace) -> int:
    from .collect import collect

    report = collect(
        args.env_id,
        trials=args.trials,
        out=args.out,
        force=args.force,
        env_kwargs=parse_env_kwargs(args.env_kwargs),
        angle_range=tuple(args.range),
        held_angle=args.held_angle,
        noise_q=args.noise_q,
        noise_tau=args.noise_tau,
        seed=args.seed,
        argv=_argv(args),
    )
    print(report.summary())
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    import importlib.util

    if importlib.util.find_spec("stable_baselines3") is None:
        raise UsageError("train needs stable-baselines3 and torch: pip install 'softrigid[rl]'")
    from softrigid.controllers.sb3_agent import algorithm_class

    from .rl_wrappers import parse_randomize
    from .train import parse_set, train

    if args.resume:
        folder = pathlib.Path(args.resume)
        if not (folder / "config.yml").is_file():
            raise UsageError(f"--resume {folder}: not a softrigid train run folder (no config.yml)")
        out = folder
        env_id = args.env_id
    else:
        env_id = args.env_id
        check_env_id(env_id, command="train")
        algorithm_class(args.algo)  # an unknown name, or sb3-contrib missing: say so now
        overrides = parse_set(args.set or [])
        randomize = parse_randomize(args.randomize or [])
        if args.residual is not None and not (
            args.residual.startswith("pd:") or args.residual in ("zero", "force-pid")
        ):
            raise UsageError(
                f"--residual {args.residual!r}: expected a controller spec (pd:none, "
                "pd:feedforward, pd:feedback, force-pid)"
            )
        out = _out_dir(args, _default_out("train", f"{env_id.split('/')[-1]}-{args.algo}"))
    train(
        env_id,
        args.algo,
        out=out,
        seed=args.seed,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        hyperparams=args.hyperparams,
        overrides=None if args.resume else overrides,
        env_kwargs=None if args.resume else parse_env_kwargs(args.env_kwargs),
        residual=None if args.resume else args.residual,
        randomize=None if args.resume else randomize,
        device=args.device,
        resume=bool(args.resume),
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        progress=not args.no_progress,
        argv=_argv(args),
    )
    print(f"wrote the run to {out}/ (model.zip, config.yml, evaluations.csv, training.png)")
    print(f"evaluate it: softrigid evaluate {env_id} --policy sb3:{out} --policy pd:feedforward")
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    from .identify import IdentificationWarning, format_fits, identify

    out = _out_dir(args, _default_out("identify", pathlib.Path(args.trials).stem))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentificationWarning)  # printed below, one line each
        fits, summary = identify(
            args.trials,
            args.models,
            joint_stiffness=args.joint_stiffness,
            static_velocity=args.static_velocity,
            link_lengths=tuple(args.link_lengths),
            folds=args.folds,
            delta_max=args.delta_max,
            out=out,
            force=args.force,
            argv=_argv(args),
        )
    print(format_fits(fits, summary))
    for text in [*summary["warnings"], *(w for f in fits.values() for w in f.warnings)]:
        print(f"softrigid identify: warning: {text}", file=sys.stderr)
    written = [f for f in fits.values() if not f.problems]
    best = max(written, key=lambda f: f.r2)
    print(
        f"\nwrote {out / 'identify.json'}, {out / 'identify.png'}, fitted-<model>.toml parameter files and the run record run.yml;"
    )
    print(
        f'use one with gym.make("softrigid/Testbed-v0", coupling="{best.model}", model="{out / f"fitted-{best.model}.toml"}")'
    )
    return 0


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, unless the help already says it (a default
    of None is explained in words, never printed as "None")."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """argparse, with its refusals on one line: ``softrigid evaluate: error: ... (see ...)``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _emulator_ids(text: str) -> list[int]:
    from softrigid.hardware.emulator import parse_ids

    try:
        return parse_ids(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _encoder_id(text: str) -> int | None:
    from softrigid.hardware.emulator import _id_or_none

    try:
        return _id_or_none(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def build_parser() -> argparse.ArgumentParser:
    from .evaluate import POLICY_SPECS

    parser = _Parser(
        prog="softrigid",
        description="Soft-rigid robots with intrinsic elastic coupling (Patterson, Della Santina, "
        "Rus, ICRA 2024): simulation, control, identification and hardware.",
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"softrigid {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def command(name: str, **kwargs: Any) -> argparse.ArgumentParser:
        return sub.add_parser(name, formatter_class=_Formatter, **kwargs)

    def env_kwargs(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--env-kwargs",
            nargs="*",
            metavar="K=V",
            help="gymnasium.make keyword arguments, values Python literals, e.g. "
            "coupling=neo_hookean \"model={'link_mass': 0.2}\" (default: none)",
        )

    def force(p: argparse.ArgumentParser, what: str) -> None:
        p.add_argument(
            "--force",
            action="store_true",
            help=f"{what} (without it an existing output is refused)",
        )

    p = command("list", help="list the registered environments and coupling models")
    p.set_defaults(func=_cmd_list)

    p = command(
        "evaluate",
        help="run policies on an env; print a metrics table, write metrics.json and plots",
        description="Run each --policy on the same episodes of ENV_ID (episode i: seed S + i) and "
        "report steady-state error, settling time, overshoot, tracking error, effort, torque and "
        "return (force errors for the force task).",
    )
    p.add_argument("env_id", metavar="ENV_ID", help="an id of `softrigid list`")
    p.add_argument(
        "--policy",
        action="append",
        required=True,
        metavar="SPEC",
        help=f"one of {', '.join(POLICY_SPECS)}, or sb3:PATH / sb3:ALGO:PATH (a `softrigid "
        "train` run folder or an SB3 .zip; loading runs pickle: only files you trust); repeat "
        "to compare (force-pid: the force task, TestbedForce-v0 or TestbedHardware-v0 with "
        "task=force; pd:*: the others). Required, no default",
    )
    p.add_argument(
        "--episodes", type=number_type(1, integer=True), default=1, help="episodes per policy"
    )
    p.add_argument(
        "--seed",
        type=number_type(0, integer=True),
        default=0,
        help="episode i is reset with seed S + i",
    )
    env_kwargs(p)
    p.add_argument(
        "--kp",
        type=_gain,
        help="K_P, a number or a comma-separated diagonal (default: the env's, config/gains.yml)",
    )
    p.add_argument("--kd", type=_gain, help="K_D (default: the env's, config/gains.yml)")
    p.add_argument(
        "--ki",
        type=number_type(0),
        help="K_I of force-pid (default: TestbedForce-v0's, config/gains.yml)",
    )
    p.add_argument(
        "--out",
        help="output folder, new or empty (default: runs/evaluate-ENV, numbered -2, -3, ... when "
        "taken)",
    )
    force(p, "write into an --out folder that holds files, replacing those of the same names")
    p.set_defaults(func=_cmd_evaluate)

    p = command(
        "train",
        help="train a stable-baselines3 agent (PPO, SAC, TD3, A2C; TQC, RecurrentPPO with "
        "sb3-contrib) on an env",
        description="Train ALGO on ENV_ID with rl-baselines3-zoo-format hyperparameters "
        "(config/ALGO.yml keyed by env id) on the native batched env; the run folder holds the "
        "model, its config, logs, evaluations and training.png. See docs/rl.md.",
    )
    p.add_argument("env_id", metavar="ENV_ID", nargs="?", default="softrigid/Finger-v0",
                   help="an id of `softrigid list`")  # fmt: skip
    p.add_argument("--algo", default="ppo", help="ppo, sac, td3, a2c, ddpg, tqc, recurrentppo")
    p.add_argument(
        "--timesteps",
        type=number_type(1, integer=True),
        help="training steps (default: the file's n_timesteps)",
    )
    p.add_argument(
        "--n-envs",
        type=number_type(1, integer=True),
        help="copies stepped together (default: the file's n_envs)",
    )
    p.add_argument("--seed", type=number_type(0, integer=True), default=0, help="the run's seed")
    p.add_argument(
        "--hyperparams",
        metavar="FILE",
        help="a zoo-format YAML file keyed by env id (default: the shipped config/ALGO.yml)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override one hyperparameter, the value read as YAML (e.g. learning_rate=lin_1e-3); "
        "repeatable (default: none)",
    )
    env_kwargs(p)
    p.add_argument(
        "--residual",
        metavar="SPEC",
        help="learn a residual on top of this controller's torque, e.g. pd:none (default: none)",
    )
    p.add_argument(
        "--randomize",
        nargs="*",
        metavar="NAME=RANGE",
        help="domain randomization per episode: coupling_stiffness=LOW:HIGH (N m/rad), "
        "link_mass=LOW:HIGH (factors), coupling=linear,neo_hookean, seed=N (default: none)",
    )
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda or auto")
    p.add_argument(
        "--out",
        help="run folder, new or empty (default: runs/train-ENV-ALGO, numbered when taken)",
    )
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the run in DIR from its last checkpoint with its own config (default: "
        "a new run)",
    )
    p.add_argument(
        "--eval-freq",
        type=number_type(1, integer=True),
        help="steps between evaluations (default: a tenth of the run)",
    )
    p.add_argument(
        "--eval-episodes",
        type=number_type(1, integer=True),
        default=5,
        help="deterministic evaluation episodes on the fixed seeds 10000, 10001, ...",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    force(p, "write into an --out folder that holds files")
    p.set_defaults(func=_cmd_train)

    p = command(
        "certify",
        help="check the paper's sufficient gain conditions for the PD regulator",
        description="Compute the bounds of the paper's stability proof over the configuration "
        "range, the lower bounds on gamma_1 and lambda_min(K_P + K_aa), and whether the gains meet "
        "them (the paper's sufficient condition; where K_au != 0 its proof does not establish convergence, so a numerical check of the closed loop is reported too); also the elastic-dominance test. Serves "
        + ", ".join(CERTIFY_ENV_IDS)
        + ".",
    )
    p.add_argument("env_id", metavar="ENV_ID", help=" or ".join(CERTIFY_ENV_IDS))
    p.add_argument("--kp", type=_gain, help="K_P (default: the env's, config/gains.yml)")
    p.add_argument("--kd", type=_gain, help="K_D (default: the env's, config/gains.yml)")
    env_kwargs(p)
    p.add_argument(
        "--q-range",
        type=number_type(0, low_open=True),
        default=math.pi,
        help="half-width of the configuration range around the rest pose, rad (default: pi)",
    )
    p.add_argument(
        "--samples",
        type=number_type(1, integer=True),
        default=20000,
        help="configurations sampled for the bounds",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="write the report as JSON to this .json file, and its run record beside it "
        "(r.json -> r.run.yml) (default: print only)",
    )
    force(p, "replace an existing --out and its run record")
    p.set_defaults(func=_cmd_certify)

    p = command(
        "emulate",
        help="serve an emulated XM430-W350 and encoder board on a pty (prints the device path)",
        description="A software testbed on a pseudo-terminal: Protocol 2.0, the two devices' control "
        "tables and the testbed's physics. Connect to the printed path as to /dev/ttyUSB0.",
    )
    p.add_argument(
        "--mode",
        choices=["lockstep", "realtime"],
        default="lockstep",
        help="physics advanced per goal write, or with the wall clock",
    )
    p.add_argument(
        "--lockstep-dt",
        type=number_type(0, low_open=True),
        default=0.005,
        help="s of physics per goal write (lockstep)",
    )
    p.add_argument(
        "--baudrate", type=number_type(1, integer=True), default=1_000_000, help="bit/s of the bus"
    )
    p.add_argument("--coupling", default="linear", help="the emulated silicone's coupling model")
    p.add_argument(
        "--motor-id", type=number_type(0, 252, integer=True), default=1, help="the XM430's bus ID"
    )
    p.add_argument(
        "--motor-ids",
        type=_emulator_ids,
        default=None,
        help="several servos' bus IDs, e.g. 1,3 (overrides --motor-id; default: --motor-id)",
    )
    p.add_argument(
        "--encoder-id",
        type=_encoder_id,
        default=2,
        help="the encoder board's bus ID, or none for a bus without one",
    )
    p.add_argument(
        "--calibration",
        default=None,
        help="a calibration TOML file the emulator reports its physics through (default: the "
        "datasheet defaults)",
    )
    p.add_argument(
        "--no-encoder-velocity", action="store_true", help="the encoder board reports velocity 0"
    )
    p.add_argument(
        "--delay", type=number_type(0), default=0.0, help="s before every reply (a fault)"
    )
    p.add_argument(
        "--drop",
        type=number_type(0, integer=True),
        default=0,
        help="drop this many replies first (a fault)",
    )
    p.set_defaults(func=_cmd_emulate)

    p = command(
        "collect",
        help="run the paper's model-validation protocol and write a trial log",
        description="Set points across the angle range with link 2 free or held (clamp in "
        "simulation, a hand on hardware), each held until static; every sample logged. Serves "
        "softrigid/Testbed-v0 and softrigid/TestbedHardware-v0. The log is written to a "
        "temporary file beside --out and renamed when every trial has run.",
    )
    p.add_argument(
        "env_id", metavar="ENV_ID", help="softrigid/Testbed-v0 or softrigid/TestbedHardware-v0"
    )
    p.add_argument(
        "--trials",
        type=number_type(2, integer=True),
        default=90,
        help="trials, half with link 2 free and half held",
    )
    p.add_argument(
        "--out",
        default="trials.csv",
        help="the trial log, a .csv name; its run record goes beside it (trials.run.yml)",
    )
    force(p, "replace an existing --out and its run record")
    env_kwargs(p)
    p.add_argument(
        "--range",
        type=number_type(),
        nargs=2,
        default=(-1.2, 1.2),
        metavar=("LOW", "HIGH"),
        help="set points, rad, LOW < HIGH",
    )
    p.add_argument(
        "--held-angle",
        type=number_type(),
        default=0.0,
        help="where link 2 is held (simulation), rad",
    )
    p.add_argument(
        "--noise-q",
        type=number_type(0),
        default=0.0,
        help="measurement noise on q1, q2 (simulation), rad",
    )
    p.add_argument(
        "--noise-tau",
        type=number_type(0),
        default=0.0,
        help="measurement noise on tau (simulation), N m",
    )
    p.add_argument(
        "--seed",
        type=number_type(0, integer=True),
        default=0,
        help="trial order and noise; trial i is reset with S + i",
    )
    p.set_defaults(func=_cmd_collect)

    p = command(
        "identify",
        help="fit the coupling models to a trial log by least squares (table, JSON, plot)",
        description="OLS of the static torque balance of link 1, tau = k_d1 q1 + k phi'(q1 - q2), for "
        "every coupling model; k, its standard error, coupling_stiffness, R^2, cross-validated R^2. "
        "Data that cannot determine a fit (one trial, link 2 never held, or held at one angle in "
        "every trial) is refused, and nothing is written.",
    )
    p.add_argument("trials", metavar="TRIALS_CSV", help="a trial log (softrigid collect)")
    p.add_argument(
        "--models",
        nargs="+",
        default=None,
        help="coupling models to fit (default: linear distance rejection neo_hookean)",
    )
    p.add_argument(
        "--joint-stiffness",
        type=number_type(0),
        default=None,
        help="fix k_d1 (N m/rad, >= 0) instead of fitting it (default: fitted)",
    )
    p.add_argument(
        "--static-velocity",
        type=number_type(0, low_open=True),
        default=0.01,
        help="rad/s below which a sample is static",
    )
    p.add_argument(
        "--link-lengths",
        type=number_type(0, low_open=True),
        nargs=2,
        default=(0.08, 0.08),
        metavar=("L1", "L2"),
        help="m, for the geometric models",
    )
    p.add_argument(
        "--folds",
        type=number_type(2, integer=True),
        default=5,
        help="cross-validation folds (by trial), >= 2",
    )
    p.add_argument(
        "--delta-max",
        type=number_type(0, low_open=True),
        default=None,
        help="fit only |q1 - q2| <= this, rad (default: every static sample)",
    )
    p.add_argument(
        "--out",
        help="output folder, new or empty (default: runs/identify-<name>, numbered -2, -3, ... "
        "when taken)",
    )
    force(p, "write into an --out folder that holds files, replacing those of the same names")
    p.set_defaults(func=_cmd_identify)

    p = command("calibrate", help="walk through the testbed's calibration and write the TOML file")
    p.add_argument("--port", required=True, help="e.g. /dev/ttyUSB0 (required, no default)")
    p.add_argument("--out", default="calibration.toml", help="the calibration file, a .toml name")
    force(p, "replace an existing --out")
    p.add_argument(
        "--baudrate", type=number_type(1, integer=True), default=1_000_000, help="bit/s of the bus"
    )
    p.add_argument(
        "--motor-id", type=number_type(0, 252, integer=True), default=1, help="the XM430's bus ID"
    )
    p.add_argument(
        "--encoder-id",
        type=number_type(0, 252, integer=True),
        default=2,
        help="the encoder board's bus ID",
    )
    p.set_defaults(func=_cmd_calibrate)
    from .reproduce import add_parser as add_reproduce

    add_reproduce(sub, formatter_class=_Formatter)
    from .sweep import add_parser as add_sweep

    add_sweep(sub, formatter_class=_Formatter)
    return parser


def _one_line(err: BaseException) -> str:
    if isinstance(err, OSError) and err.strerror:
        where = err.filename if err.filename is not None else ""
        text = f"{where}: {err.strerror}" if where else err.strerror
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split("\n"))


def _reported(err: BaseException) -> bool:
    """Errors that are the input's or the world's (shown in one line), not a bug (a traceback)."""
    return isinstance(
        err, (ValueError, TypeError, RuntimeError, OSError, EOFError, argparse.ArgumentTypeError)
    ) or type(err).__module__.startswith("gymnasium")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args._argv = argv  # the run records keep the command line as given
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as err:
        detail = f": {_one_line(err)}" if str(err) else ""
        print(f"softrigid {args.command}: interrupted{detail}", file=sys.stderr)
        return 130
    except Exception as err:
        if not _reported(err):
            raise
        print(f"softrigid {args.command}: error: {_one_line(err)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
