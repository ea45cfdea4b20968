"""``softrigid collect``: the paper's model-validation protocol on the testbed, simulated or real.

Set points over ``angle_range``, half the trials with link 2 free and half held (the simulator's
``clamp``, or a person's hand after a prompt), each run with the collocated PD (feedback
compensation) until both links are static, every sample logged to a trial log
(``softrigid.hardware.trial_log``) written to a partial file beside ``out`` and renamed when every
trial has run; everything is checked before any work, set points included (what the testbed
can reach, the coupling model's valid range), and a run that fails names the file that keeps
its samples. See docs/identification.md.
"""

from __future__ import annotations

import os
import pathlib
import secrets
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

import gymnasium as gym
import numpy as np
import softrigid.envs
from softrigid.controllers import CollocatedPD
from softrigid.envs.episode import ANGLE_LIMIT
from softrigid.hardware.trial_log import TrialLog

from .checks import COLLECT_MAX_NOISE_Q as MAX_NOISE_Q
from .checks import COLLECT_MAX_NOISE_TAU as MAX_NOISE_TAU
from .checks import COLLECT_MAX_TRIALS as MAX_TRIALS
from .checks import (
    UsageError,
    check_env_id,
    check_number,
    check_output_file,
)
from .run_record import record_path, write_run_record

__all__ = ["collect", "CollectReport", "CollectError", "COLLECT_ENV_IDS"]

#: the envs the protocol runs on: link 2 held by the simulator's clamp or by a person
COLLECT_ENV_IDS = ("softrigid/Testbed-v0", softrigid.envs.HARDWARE_ENV_ID)
#: env keywords the protocol sets itself for every trial (refused rather than recorded as if
#: they had applied): its set points are the trials' targets
PROTOCOL_KEYS = {
    "target": "each trial's target is its set point (--range)",
    "random_target": "each trial's target is its set point (--range)",
    "target_range": "each trial's target is its set point (--range)",
}


class CollectError(RuntimeError):
    """A collection that started and failed; the message says what was kept where."""


@dataclass(frozen=True)
class CollectReport:
    path: pathlib.Path
    trials: int
    samples: int
    settled: int
    settle_times: tuple[float, ...]
    record: pathlib.Path | None = None  # the run record beside the log
    #: (trial, reason) of the trials the env ended (a coupling outside its valid range, ...)
    ended_early: tuple[tuple[int, str], ...] = ()

    def summary(self) -> str:
        unsettled = self.trials - self.settled - len(self.ended_early)
        times = np.array(self.settle_times)
        described = f" (described in {self.record})" if self.record is not None else ""
        text = (
            f"wrote {self.samples} samples of {self.trials} trials to {self.path}{described}; "
            f"{self.settled} settled (median {np.median(times):.2f} s, max {times.max():.2f} s)"
        )
        if unsettled:
            text += f"; {unsettled} did not settle within the time limit (their samples are logged, identify leaves the non-static ones out)"
        if self.ended_early:
            reasons = sorted({reason for _, reason in self.ended_early})
            text += (
                f"; {len(self.ended_early)} ended early, the env terminated them "
                f"({'; '.join(reasons)}): trial(s) "
                + ", ".join(str(t + 1) for t, _ in self.ended_early)
            )
        return text


def collect(
    env_id: str,
    *,
    trials: int = 90,
    out: str | pathlib.Path = "trials.csv",
    force: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    angle_range: tuple[float, float] = (-1.2, 1.2),
    held_angle: float | None = None,
    noise_q: float | None = None,
    noise_tau: float | None = None,
    seed: int = 0,
    settle_velocity: float = 0.03,
    settle_time: float = 0.3,
    max_time: float = 6.0,
    K_P: float = 1.0,
    K_D: float = 0.05,
    prompt: Callable[[str], Any] | None = None,
    progress: bool = True,
    argv: Sequence[str] | None = None,
    on_start: Callable[[], Any] | None = None,
) -> CollectReport:
    """Run the protocol and write the trial log ``out`` (a ``.csv`` name).

    Each trial starts from ``reset()`` and runs the PD (``K_P``, ``K_D``) towards its set point
    until ``|q'| < settle_velocity`` (rad/s; the default 0.03 is about one unit of the XM430's
    velocity reading, below which a servo's quantization dithers) for ``settle_time`` s, or
    ``max_time`` s; simulated measurements get Gaussian noise ``noise_q`` (rad) and
    ``noise_tau`` (N m), and the held trials hold link 2 at ``held_angle`` (rad); each defaults
    to 0 in simulation and is refused on the hardware env, where the log holds what the sensors
    measured and a hand holds link 2 wherever it is.

    ``prompt(message)`` is called before each trial on a hardware env (default: ``input``); it is
    where a person holds or releases link 2. Beside the log goes its run record (``k.csv`` ->
    ``k.run.yml``, ``experiments.run_record``; ``argv`` is the command line it records, default
    ``sys.argv``). An existing ``out`` or ``k.run.yml`` is a :class:`~.checks.UsageError` unless
    ``force``; bad input is one before any work; a run that fails once started is a
    :class:`CollectError` whose message says which file keeps the samples (the partial log
    ``k.partial-<hex>.csv``, whole rows, and its record ``k.partial-<hex>.run.yml``; none when
    no sample was logged). ``on_start()`` is called once the envs are made and the set points
    checked, before the first trial (the command shows the setup's warnings then).

    The protocol ends each trial itself (static, or ``max_time``), so ``env_kwargs`` must not
    set ``max_episode_steps``: it is refused rather than recorded as if it had applied.
    """
    started = datetime.now(timezone.utc)
    check_env_id(
        env_id,
        serves=COLLECT_ENV_IDS,
        command="collect",
        why="the protocol holds link 2 of the testbed: the simulator's clamp, or a hand",
    )
    hardware = env_id == softrigid.envs.HARDWARE_ENV_ID
    if hardware:
        _refuse_simulation_options(held_angle=held_angle, noise_q=noise_q, noise_tau=noise_tau)
    trials = check_number("trials", trials, low=2, high=MAX_TRIALS, integer=True)
    try:
        lo, hi = angle_range
    except (TypeError, ValueError):
        raise UsageError(
            f"angle_range={angle_range!r}: expected (low, high) in rad with low < high"
        ) from None
    lo, hi = check_number("range low", lo), check_number("range high", hi)
    if not lo < hi:
        raise UsageError(
            f"angle_range={angle_range!r}: expected (low, high) in rad with low < high"
        )
    held_angle = check_number(  # the simulator's clamp range, said as held_angle (not clamp)
        "held_angle",
        0.0 if held_angle is None else held_angle,
        low=-ANGLE_LIMIT,
        high=ANGLE_LIMIT,
    )
    noise_q = check_number("noise_q", 0.0 if noise_q is None else noise_q, low=0, high=MAX_NOISE_Q)
    noise_tau = check_number(
        "noise_tau", 0.0 if noise_tau is None else noise_tau, low=0, high=MAX_NOISE_TAU
    )
    seed = check_number("seed", seed, low=0, integer=True)
    settle_velocity = check_number("settle_velocity", settle_velocity, low=0, low_open=True)
    settle_time = check_number("settle_time", settle_time, low=0, low_open=True)
    max_time = check_number("max_time", max_time, low=0, low_open=True)
    K_P = check_number("K_P", K_P, low=0, low_open=True)
    K_D = check_number("K_D", K_D, low=0, low_open=True)  # the PD needs damping > 0
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise UsageError(f"env_kwargs={env_kwargs!r}: expected a dict of gymnasium.make arguments")
    env_kwargs = dict(env_kwargs or {})
    if not hardware and "clamp" in env_kwargs:
        raise UsageError(
            "env_kwargs clamp=...: collect clamps link 2 itself in the held trials; "
            "set where with --held-angle"
        )
    for key in sorted(set(env_kwargs) & set(PROTOCOL_KEYS)):
        raise UsageError(
            f"--env-kwargs {key}={env_kwargs[key]!r}: collect sets it itself ({PROTOCOL_KEYS[key]}); "
            "leave it out"
        )
    if env_kwargs.get("max_episode_steps") is not None:
        # the loop below never reads truncation: a limit would be recorded, not applied
        raise UsageError(
            f"--env-kwargs max_episode_steps={env_kwargs['max_episode_steps']!r}: collect runs "
            f"each trial until both links are static, or for {max_time:g} s at most (its own "
            "limit), not for an episode length; leave max_episode_steps out"
        )
    if hardware and env_kwargs.get("task", "regulate") != "regulate":
        raise UsageError(
            f"env_kwargs task={env_kwargs['task']!r}: collect runs the hardware env's "
            "regulation task (task='regulate', the default)"
        )
    out = check_output_file(out, force=force, suffixes=(".csv",))
    record_out = record_path(out)

    rng = np.random.default_rng(seed)
    n_held = trials // 2
    n_free = trials - n_held
    plan = [(False, sp) for sp in np.linspace(lo, hi, n_free)] + [
        (True, sp) for sp in np.linspace(lo, hi, n_held)
    ]
    order = rng.permutation(len(plan))
    plan = [plan[i] for i in order]

    # the envs first: a bad env_kwargs (or a port that does not answer) changes no file
    envs: dict[bool, Any] = {}
    try:
        try:
            envs[False] = gym.make(env_id, **env_kwargs)
            if not hardware:
                envs[True] = gym.make(env_id, **env_kwargs, clamp=held_angle)
        except (TypeError, ValueError) as err:
            if isinstance(err, UsageError) or not env_kwargs:
                raise
            # gymnasium's suffix ("... was raised from the environment creator for ... with
            # kwargs (...)") repeats the kwargs, which the message names already
            text = " ".join(str(err).split()).split(" was raised from the environment creator")[0]
            given = " ".join(f"{k}={v!r}" for k, v in env_kwargs.items())
            raise UsageError(f"--env-kwargs {given}: {text}") from err
        _check_reach(envs[False].unwrapped, hardware, lo, hi, held_angle)
        if on_start is not None:
            on_start()
    except BaseException:
        for env in envs.values():
            env.close()
        raise

    call_args = {
        "trials": trials,
        "out": str(out),
        "force": bool(force),
        "env_kwargs": env_kwargs,
        "angle_range": [lo, hi],
        "held_angle": held_angle,
        "noise_q": noise_q,
        "noise_tau": noise_tau,
        "seed": seed,
        "settle_velocity": settle_velocity,
        "settle_time": settle_time,
        "max_time": max_time,
        "K_P": K_P,
        "K_D": K_D,
    }

    def record(target: pathlib.Path, output: pathlib.Path, finished: bool, **extra) -> pathlib.Path:
        return write_run_record(
            target,
            "collect",
            argv=argv,
            env_id=env_id,
            env_kwargs=env_kwargs,
            gains={"K_P": K_P, "K_D": K_D},
            seed=seed,
            seeds=[seed + trial for trial in range(trials)],
            args=call_args,
            outputs=[output],
            started=started,
            finished=finished,
            **extra,
        )

    ask = prompt or input
    settled = 0
    settle_times: list[float] = []
    ended: list[tuple[int, str]] = []  # trials the env terminated, and why
    bar = None
    created = _make_parents(out.parent)
    partial = _partial_name(out)
    log: TrialLog | None = None
    trial = 0
    ran = False  # every trial ran (a failure after it is the final record's or the renames')
    try:
        log = TrialLog(partial, extra_columns=("set_point",))
        partial_record = record(partial, partial, finished=False)
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=trials, desc=f"collect {env_id}", unit="trial")
        for trial, (held, set_point) in enumerate(plan):
            env = envs[held and not hardware]
            if hardware:
                ask(
                    f"trial {trial + 1}/{trials}: {'HOLD link 2 still' if held else 'let link 2 FREE'}, then press Enter"
                )
                env.unwrapped.held = held
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                policy = CollocatedPD.for_env(env, K_P=K_P, K_D=K_D, compensation="feedback")
            obs, _ = env.reset(seed=seed + trial, options={"target": [set_point]})
            dt = policy.layout.dt
            quiet, t = 0, 0.0
            done = False
            while t < max_time - 1e-12:
                action = policy(obs)
                obs, _, terminated, _, info = env.step(action)
                t += dt
                q1, q2, dq1, dq2 = obs[:4]
                tau = float(info["tau"][0])
                noisy = (
                    rng.normal(0.0, 1.0, 3) * (noise_q, noise_q, noise_tau)
                    if (noise_q or noise_tau)
                    else (0.0, 0.0, 0.0)
                )
                log.write(
                    t=t, q1=q1 + noisy[0], q2=q2 + noisy[1], dq1=dq1, dq2=dq2, tau=tau + noisy[2],
                    held=int(held), trial=trial, set_point=set_point,
                )  # fmt: skip
                if terminated:
                    ended.append((trial, str(info.get("termination_reason", "")) or "terminated"))
                    break
                if abs(dq1) < settle_velocity and abs(dq2) < settle_velocity:
                    quiet += 1
                    if quiet * dt >= settle_time:
                        done = True
                        break
                else:
                    quiet = 0
            settled += int(done)
            settle_times.append(t)
            if bar is not None:
                bar.update(1)
        log.close()
        ran = True
        # every trial ran: the final record beside the partial log, then the two renames
        record(partial, out, finished=True)
        os.replace(partial, out)
        os.replace(partial_record, record_out)
    except (Exception, KeyboardInterrupt) as err:
        if log is not None:
            log.close()
        if bar is not None:
            bar.close()
            bar = None
        rows = log.rows if log is not None else 0
        raise _failed(err, trial, trials, out, partial, rows, created, record, ran) from err
    finally:
        if bar is not None:
            bar.close()
        for env in envs.values():
            env.close()
    return CollectReport(
        path=out,
        trials=trials,
        samples=log.rows,
        settled=settled,
        settle_times=tuple(settle_times),
        record=record_out,
        ended_early=tuple(ended),
    )


#: the options of the simulated protocol only: (name, option, what it does in simulation)
_SIMULATION_ONLY = (
    ("held_angle", "--held-angle", "where the simulator's clamp holds link 2"),
    ("noise_q", "--noise-q", "noise added to the simulated q1, q2"),
    ("noise_tau", "--noise-tau", "noise added to the simulated tau"),
)


def _refuse_simulation_options(**given: Any) -> None:
    """A :class:`~.checks.UsageError` naming the first of ``given`` (``held_angle``,
    ``noise_q``, ``noise_tau``) that is not None: on the hardware env the log holds what the
    sensors measured (noise added there would be written as if measured) and a hand holds link 2
    wherever it is."""
    for name, option, what in _SIMULATION_ONLY:
        value = given[name]
        if value is not None:
            raise UsageError(
                f"{option} {value!r} ({name}): {what}, is for softrigid/Testbed-v0 only; on "
                f"{softrigid.envs.HARDWARE_ENV_ID} the log holds what the sensors measured and a "
                "hand holds link 2; leave --held-angle, --noise-q and --noise-tau out"
            )


def _check_reach(env: Any, hardware: bool, lo: float, hi: float, held_angle: float) -> None:
    """A :class:`~.checks.UsageError` when the set points ``lo .. hi`` (rad) leave what the
    testbed can reach (the hardware env's ``angle_limits``; in simulation its default, the
    twin's testbed) or, in simulation, put the held trials' ``delta = set point - held_angle``
    (where they settle) outside the coupling model's valid range."""
    from softrigid.hardware.config import HardwareConfig

    if hardware:
        reach = tuple(float(v) for v in env.angle_limits)
        source = f"the hardware env's angle_limits={reach!r}"
    else:
        reach = tuple(float(v) for v in HardwareConfig.angle_limits)
        source = f"the testbed's angle_limits {reach!r} (TestbedHardware-v0's default)"
    if lo < reach[0] or hi > reach[1]:
        raise UsageError(
            f"--range {lo:g} {hi:g} rad: set points outside what link 1 can reach, {source}; "
            f"choose a range inside ({reach[0]:g}, {reach[1]:g})"
        )
    if hardware:
        return  # link 2 is held by a hand, wherever it is: the fit uses the measured angles
    if not reach[0] <= held_angle <= reach[1]:
        raise UsageError(
            f"--held-angle {held_angle:g} rad: outside what link 2 can be held at, {source}"
        )
    law = env.model.couplings[0].model
    vlo, vhi = law.valid_range
    if lo - held_angle <= vlo or hi - held_angle >= vhi:
        raise UsageError(
            f"--range {lo:g} {hi:g} with --held-angle {held_angle:g} rad: the held trials would "
            f"settle at delta = q1 - q2 from {lo - held_angle:.4g} to {hi - held_angle:.4g} rad, "
            f"outside the {law.name} coupling's valid range ({vlo:.4g}, {vhi:.4g}) rad, where "
            f"the model is not defined; choose set points inside ({held_angle + vlo:.4g}, "
            f"{held_angle + vhi:.4g})"
        )


def _make_parents(folder: pathlib.Path) -> list[pathlib.Path]:
    """Create ``folder`` and its missing parents; return the ones created, innermost first."""
    missing = [p for p in (folder, *folder.parents) if not p.exists()]
    folder.mkdir(parents=True, exist_ok=True)
    return missing


def _partial_name(out: pathlib.Path) -> pathlib.Path:
    while True:
        candidate = out.with_name(f"{out.stem}.partial-{secrets.token_hex(3)}{out.suffix}")
        if not candidate.exists() and not record_path(candidate).exists():
            return candidate


def _failed(
    err: BaseException,
    trial: int,
    trials: int,
    out: pathlib.Path,
    partial: pathlib.Path,
    samples: int,
    created: list[pathlib.Path],
    record: Callable[..., pathlib.Path],
    ran: bool = False,
) -> BaseException:
    """Clean up after a failed run and return the exception to raise: its
    message says which file holds the samples (whole rows only: ``TrialLog`` cuts a torn one) and
    which is not written; a file that holds no sample is removed."""
    if isinstance(err, EOFError):
        cause = (
            "stdin was closed at the prompt (on the hardware env collect waits for Enter before "
            "each trial: run it at a terminal)"
        )
    elif isinstance(err, KeyboardInterrupt):
        cause = "interrupted"
    elif isinstance(err, OSError) and err.strerror:
        where = f" ({err.filename})" if err.filename else ""
        cause = f"{err.strerror}{where}"
    else:
        cause = f"{type(err).__name__}: {err}"
    partial_record = record_path(partial)
    record_tmp = partial_record.with_name(partial_record.name + ".tmp")  # write_run_record's
    record_tmp.unlink(missing_ok=True)
    if samples == 0:
        for p in (partial, partial_record):
            p.unlink(missing_ok=True)
        for folder in created:
            try:
                folder.rmdir()
            except OSError:
                break
        kept = "no sample was logged and nothing was written"
    else:
        try:
            rec = record(partial, partial, finished=False, error=cause)
            described = f" (described in {rec})"
        except OSError as record_err:
            record_tmp.unlink(missing_ok=True)
            why = record_err.strerror or str(record_err)
            described = (
                f" ({partial_record} is its record as the run started: it could not be updated, "
                f"{why})"
                if partial_record.exists()
                else f" (without a run record: it could not be written, {why})"
            )
        whole = "all" if ran else "the"
        kept = (
            f"{whole} {samples} samples logged so far are kept, whole rows, in {partial}{described}"
        )
    unchanged = f"{out} was not written" + (
        " (the existing one is unchanged)" if out.exists() else ""
    )
    where = f"after all {trials} trials" if ran else f"in trial {trial + 1}/{trials}"
    message = f"collect stopped {where}: {cause}; {unchanged}; {kept}"
    if isinstance(err, KeyboardInterrupt):
        return KeyboardInterrupt(message)
    return CollectError(message)
