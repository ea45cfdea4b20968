"""The sweep file: finding it (a path, or a shipped sweep's name: :func:`find_sweep`), reading
and checking it (:func:`load_sweep`, :func:`validate_sweep`: every trial's job checked as
``evaluate`` / ``train`` check theirs and its env made with its values, before anything runs) and
expanding its axes into trials (:func:`expand_trials`). The file's keys, fields and metrics:
``docs/sweeps.md``."""

from __future__ import annotations

import copy
import importlib.resources
import itertools
import json
import math
import os
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import yaml

from ..checks import UsageError, check_number
from ..strict_yaml import load_unique, text_number_hint

SWEEP_KEYS = ("name", "description", "job", "axes", "metrics", "retries", "seed", "plots")
JOB_KINDS = ("evaluate", "train")
EVALUATE_FIELDS = {
    "env_id": str,
    "policies": list,
    "episodes": int,
    "seed": int,
    "env_kwargs": dict,
    "gains": dict,
    "controller": dict,
    "vectorized": bool,
    "certify": bool,
    "converge_tol": float,
    "trial_plots": bool,
}
TRAIN_FIELDS = {
    "env_id": str,
    "algo": str,
    "seed": int,
    "timesteps": int,
    "n_envs": int,
    "hyperparams": str,
    "overrides": dict,
    "env_kwargs": dict,
    "device": str,
    "torch_threads": int,
    "eval_episodes": int,
    "eval_env_kwargs": dict,
    "eval_freq": int,
}
EVALUATE_DEFAULTS: dict[str, Any] = {
    "policies": ["pd:feedforward"],
    "episodes": 8,
    "seed": 0,
    "env_kwargs": {},
    "gains": {},
    "controller": None,
    "vectorized": True,
    "certify": False,
    "converge_tol": 1e-2,
    "trial_plots": True,
}
TRAIN_DEFAULTS: dict[str, Any] = {
    "algo": "ppo",
    "seed": 0,
    "timesteps": None,
    "n_envs": None,
    "hyperparams": None,
    "overrides": {},
    "env_kwargs": {},
    "device": "cpu",
    "torch_threads": 1,
    "eval_episodes": 8,
    "eval_env_kwargs": None,
    "eval_freq": None,  # train's default: a tenth of the run
}
# fields whose values may be reached into with a dotted path (env_kwargs.model.coupling_stiffness)
_NESTED = ("env_kwargs", "gains", "controller", "overrides", "eval_env_kwargs")
EPISODE_METRICS = (
    "steady_state_error",
    "settling_time",
    "overshoot",
    "rms_tracking_error",
    "control_effort",
    "max_torque",
    "return",
    "action_time_us",
    "force_error_rel",
    "force_estimate_error_rel",
    "terminated_episodes",
    "steady_state_error_per_joint",
)
DERIVED_METRICS = (
    "converged",  # fraction of episodes whose final error is within converge_tol (rad)
    "certified",  # 1 when check_stability's sufficient condition holds, else 0 (certify: true)
    "kp_lower_bound",
    "lambda_min_KP_Kaa",
    "max_real_eig",  # largest real part of the closed loop's Jacobian eigenvalues (certify: true)
)
TRAIN_METRICS = ("train_time_s", "trained_steps")
STATUSES = ("ok", "failed")


#: The most trials one sweep may hold: each is checked (its env made) before Ray starts, and a grid
#: past this is more likely a typo (n: 100000000) than a plan.
MAX_TRIALS = 10_000


#: ``retries``: reruns of a trial whose worker process died (Ray's ``max_retries``); a trial
#: that kills its worker this often will not finish on the next try either
MAX_RETRIES = 100
#: ``converge_tol`` (rad): the ``converged`` metric's final-error tolerance, at most half a turn
MAX_CONVERGE_TOL = math.pi


class SweepError(UsageError):
    """A sweep file that cannot be run: the message names the key."""


SHIPPED_PACKAGE = "softrigid.experiments"  # its sweeps/*.yml: package data, in the wheel too
SWEEP_SUFFIXES = (".yml", ".yaml")


def shipped_sweeps() -> dict[str, importlib.resources.abc.Traversable]:
    """The sweeps shipped with softrigid, ``{name: its file}`` (``sweeps/<name>.yml`` of the
    installed package, found through ``importlib.resources``: a source tree and a wheel alike)."""
    folder = importlib.resources.files(SHIPPED_PACKAGE) / "sweeps"
    if not folder.is_dir():
        return {}
    files = [f for f in folder.iterdir() if f.is_file() and f.name.endswith(SWEEP_SUFFIXES)]
    return {f.name.rsplit(".", 1)[0]: f for f in sorted(files, key=lambda f: f.name)}


def find_sweep(sweep: str | os.PathLike[str]) -> tuple[str, str]:
    """The text of the sweep ``sweep`` and where it was found: a file, or else the name of a
    shipped sweep (``finger-mismatch``, with or without ``.yml``; :func:`shipped_sweeps`). A
    :class:`SweepError` naming the shipped sweeps when it is neither."""
    path = pathlib.Path(sweep)
    if path.is_file():
        try:
            return path.read_text(encoding="utf-8"), str(path)
        except UnicodeDecodeError as err:
            raise SweepError(
                f"sweep file {path} is not a text file (UTF-8 YAML): byte {err.start} is "
                f"{err.object[err.start : err.start + 1]!r}; expected a sweep file (docs/sweeps.md)"
            ) from None
    shipped = shipped_sweeps()
    name = str(sweep)
    for suffix in SWEEP_SUFFIXES:
        name = name.removesuffix(suffix)
    if name in shipped:
        return shipped[name].read_text(encoding="utf-8"), f"{name} (shipped sweep)"
    what = (
        "no such file" if path.suffix or os.sep in str(sweep) else "no such file or shipped sweep"
    )
    raise SweepError(
        f"sweep file {sweep}: {what}; expected a sweep file (YAML) or the name of a shipped "
        f"sweep: {', '.join(shipped) or 'none installed'} (softrigid sweep --list)"
    )


def load_sweep(sweep: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate the sweep ``sweep``, a file or a shipped sweep's name
    (:func:`find_sweep`, :func:`validate_sweep`); the resolved mapping."""
    text, where = find_sweep(sweep)
    try:
        raw = load_unique(text)  # a key given twice is refused, not the last one kept
    except yaml.YAMLError as err:
        raise SweepError(
            f"sweep file {where}: not valid YAML: {' '.join(str(err).split())}"
        ) from err
    return validate_sweep(raw, where=where, default_name=pathlib.Path(str(sweep)).stem)


def _type_name(t: type) -> str:
    return {
        str: "a string",
        int: "an integer",
        float: "a number",
        bool: "true or false",
        list: "a list",
        dict: "a mapping",
    }[t]


def _check_type(where: str, key: str, value: Any, t: type) -> Any:
    if value is None:
        return value
    ok = isinstance(value, t) and not (t in (int, float) and isinstance(value, bool))
    if t is float and isinstance(value, int) and not isinstance(value, bool):
        ok, value = True, float(value)
    if not ok:
        raise SweepError(
            f"{where}: {key}={value!r} is {type(value).__name__}; expected {_type_name(t)}"
        )
    return value


def _set(job: dict[str, Any], path: str, value: Any) -> None:
    if path == "policy":
        job["policies"] = [value]
        return
    parts = path.split(".")
    cur = job
    for part in parts[:-1]:
        if not isinstance(cur.get(part), dict):
            cur[part] = {}
        cur = cur[part]
    cur[parts[-1]] = copy.deepcopy(value)


def validate_sweep(
    raw: Any, *, where: str = "sweep file", default_name: str = "sweep"
) -> dict[str, Any]:
    """The sweep mapping ``raw`` checked and resolved (defaults filled in, random axes drawn); a
    :class:`SweepError` naming the key otherwise. Every trial's job is checked too, as
    ``evaluate`` / ``train`` would check it, before anything runs. A refusal that names a value
    YAML read as text though it is written as a number (``1e9``) says so and how to write it."""
    try:
        return _validate_sweep(raw, where=where, default_name=default_name)
    except SweepError as err:
        hint = text_number_hint(raw, str(err))
        if hint is None:
            raise
        raise SweepError(f"{err}; {hint}") from None


def _validate_sweep(raw: Any, *, where: str, default_name: str) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise SweepError(f"{where}: expected a mapping with keys {', '.join(SWEEP_KEYS)}")
    for key in raw:
        if key not in SWEEP_KEYS:
            raise SweepError(f"{where}: unknown key {key!r}; expected {', '.join(SWEEP_KEYS)}")
    name = _check_type(where, "name", raw.get("name", default_name), str)
    if not name or any(c in name for c in "/\\ "):
        raise SweepError(f"{where}: name={name!r}: expected a non-empty name without / or spaces")
    seed = _check_type(where, "seed", raw.get("seed", 0), int)
    check_number("seed", seed, low=0, integer=True)
    retries = _check_type(where, "retries", raw.get("retries", 2), int)
    if not 0 <= retries <= MAX_RETRIES:
        raise SweepError(
            f"{where}: retries={retries!r} is out of range; expected an integer >= 0 and <= "
            f"{MAX_RETRIES} (reruns of a trial whose worker process died)"
        )
    plots = _check_type(where, "plots", raw.get("plots", True), bool)
    job_raw = raw.get("job")
    if not isinstance(job_raw, dict) or len(job_raw) != 1 or next(iter(job_raw)) not in JOB_KINDS:
        raise SweepError(
            f"{where}: job: expected a mapping with one key, evaluate or train, got {job_raw!r}"
        )
    kind, fields = next(iter(job_raw.items()))
    fields = fields or {}
    if not isinstance(fields, dict):
        raise SweepError(f"{where}: job.{kind}: expected a mapping of fields, got {fields!r}")
    known = EVALUATE_FIELDS if kind == "evaluate" else TRAIN_FIELDS
    defaults = EVALUATE_DEFAULTS if kind == "evaluate" else TRAIN_DEFAULTS
    for key, value in fields.items():
        if key not in known:
            raise SweepError(
                f"{where}: job.{kind}: unknown field {key!r}; expected {', '.join(known)}"
            )
        _check_type(where, f"job.{kind}.{key}", value, known[key])
    if "env_id" not in fields:
        raise SweepError(f"{where}: job.{kind}: the field 'env_id' is required")
    job = copy.deepcopy(defaults) | copy.deepcopy(fields)
    if job.get("hyperparams") is not None:
        job["hyperparams"] = _absolute(job["hyperparams"])
    for key, t in known.items():
        if key in job:
            job[key] = _check_type(where, f"job.{kind}.{key}", job[key], t)

    axes_raw = raw.get("axes")
    if axes_raw is not None and not isinstance(axes_raw, list):
        raise SweepError(f"{where}: axes: expected a list of {{field, values}} mappings")
    if not axes_raw:  # one trial: a sweep of nothing, most likely a file cut short
        raise SweepError(
            f"{where}: axes: none given; a sweep needs at least one axis ({{field, values}} or "
            f"{{field, random}}); a single run is `softrigid {kind}`"
        )
    rng = np.random.default_rng(seed)
    axes: list[dict[str, Any]] = []
    for i, axis in enumerate(axes_raw):
        at = f"axes[{i}]"
        if not isinstance(axis, dict):
            raise SweepError(f"{where}: {at}: expected a mapping with field and values (or random)")
        for key in axis:
            if key not in ("field", "values", "random", "name"):
                raise SweepError(
                    f"{where}: {at}: unknown key {key!r}; expected field, values, random, name"
                )
        field = axis.get("field")
        if not isinstance(field, str) or not field:
            raise SweepError(f"{where}: {at}.field: expected a dotted path into the job")
        top = field.split(".")[0]
        if field == "policy" and kind == "evaluate":
            pass
        elif top not in known:
            raise SweepError(
                f"{where}: {at}.field={field!r}: unknown field {top!r} of job.{kind}; expected "
                + ", ".join(known)
                + (" or policy" if kind == "evaluate" else "")
            )
        elif "." in field and top not in _NESTED:
            raise SweepError(
                f"{where}: {at}.field={field!r}: {top} has no fields; a dotted path goes into "
                + ", ".join(n for n in _NESTED if n in known)
            )
        if ("values" in axis) == ("random" in axis):
            raise SweepError(f"{where}: {at} ({field}): give either values or random")
        if "values" in axis:
            values = axis["values"]
            if not isinstance(values, list):
                raise SweepError(f"{where}: {at}.values ({field}): expected a list")
            if not values:
                raise SweepError(f"{where}: {at}.values ({field}): the axis is empty")
            if "." not in field and field in known:
                for v in values:
                    _check_type(where, f"{at}.values ({field})", v, known[field])
        else:
            spec = axis["random"]
            if not isinstance(spec, dict):
                raise SweepError(f"{where}: {at}.random ({field}): expected {{low, high, n}}")
            for key in spec:
                if key not in ("low", "high", "n", "log", "integer"):
                    raise SweepError(
                        f"{where}: {at}.random: unknown key {key!r}; expected low, high, n, log, "
                        "integer"
                    )
            low = _check_type(where, f"{at}.random.low", spec.get("low"), float)
            high = _check_type(where, f"{at}.random.high", spec.get("high"), float)
            n = _check_type(where, f"{at}.random.n", spec.get("n"), int)
            if low is None or high is None or n is None:
                raise SweepError(f"{where}: {at}.random ({field}): low, high and n are required")
            for key, end in (("low", low), ("high", high)):
                if not math.isfinite(end):  # was "expected low <= high" for a NaN
                    raise SweepError(
                        f"{where}: {at}.random.{key} ({field}): {end!r} is not finite; expected "
                        "a finite number"
                    )
            if n < 1:
                raise SweepError(f"{where}: {at}.random.n ({field}): the axis is empty (n={n})")
            if n > MAX_TRIALS:  # refused before the draws are made
                raise SweepError(
                    f"{where}: {at}.random.n ({field}): n={n:,} draws; a sweep runs at most "
                    f"{MAX_TRIALS:,} trials"
                )
            if not low <= high or (spec.get("log") and low <= 0):
                raise SweepError(
                    f"{where}: {at}.random ({field}): expected low <= high (> 0 with log)"
                )
            if spec.get("log"):
                draws = np.exp(rng.uniform(math.log(low), math.log(high), n))
            else:
                draws = rng.uniform(low, high, n)
            if spec.get("integer"):
                values = [int(round(v)) for v in draws]
            else:
                values = [float(v) for v in draws]
        name_ = axis.get("name", field)
        if not isinstance(name_, str) or not name_:
            raise SweepError(f"{where}: {at}.name: expected a non-empty string")
        if any(a["name"] == name_ for a in axes):
            raise SweepError(f"{where}: {at}: the axis name {name_!r} is used twice")
        for other in axes:
            if _overlap(field, other["field"]):
                raise SweepError(
                    f"{where}: {at}.field={field!r} overlaps the axis {other['name']!r} "
                    f"(field {other['field']!r}): one would overwrite the other's values; give "
                    "each field one axis"
                )
        if field == "hyperparams":  # read by the worker: a path that does not hang on its cwd
            values = [_absolute(v) for v in values]
        _check_distinct(
            values,
            f"{where}: {at}.{'values' if 'values' in axis else 'random'} ({field})",
            drawn="random" in axis,
            field=field,
        )
        axes.append({"field": field, "name": name_, "values": values})
        total = math.prod(len(a["values"]) for a in axes)
        if total > MAX_TRIALS:  # every trial is checked (an env made) before Ray starts
            raise SweepError(
                f"{where}: the axes make {total:,} trials; a sweep runs at most {MAX_TRIALS:,} "
                "(split it, or use random axes with fewer draws)"
            )

    # converged, certified, ...: computed by evaluation trials only
    allowed = EPISODE_METRICS + (TRAIN_METRICS if kind == "train" else DERIVED_METRICS)
    metrics = raw.get("metrics", ["steady_state_error"])
    if not isinstance(metrics, list) or not metrics:
        raise SweepError(f"{where}: metrics: expected a non-empty list of metric names")
    for m in metrics:
        if m not in allowed:
            raise SweepError(
                f"{where}: metrics: unknown metric {m!r}; expected {', '.join(allowed)}"
            )
    sweep = {
        "name": name,
        "description": raw.get("description", ""),
        "kind": kind,
        "job": job,
        "axes": axes,
        "metrics": list(metrics),
        "retries": retries,
        "seed": seed,
        "plots": plots,
    }
    made: dict[str, Any] = {}
    for trial in expand_trials(sweep):
        _check_job(kind, trial["job"], f"{where}: trial {trial['id']} ({_describe(trial)})", made)
    return sweep


def recheck_sweep(recorded: Any, *, where: str) -> dict[str, Any]:
    """A resolved sweep as ``sweep.yml`` records it (what ``--resume`` reads) checked exactly as
    a new sweep file is (:func:`validate_sweep`: every key, value and trial, the envs made),
    after the file was written, moved to another machine or edited; the resolved sweep again.
    A :class:`SweepError` (``where``: the record) when it is not one."""
    keys = ("name", "kind", "job", "axes", "metrics", "retries", "seed", "plots")
    if not isinstance(recorded, dict) or any(k not in recorded for k in keys):
        raise SweepError(
            f"{where}: expected the resolved sweep softrigid sweep writes (keys "
            f"{', '.join(keys)}), got {type(recorded).__name__}"
        )
    axes = recorded["axes"]
    if not isinstance(axes, list) or not all(isinstance(a, dict) for a in axes):
        raise SweepError(f"{where}: axes: expected a list of {{field, name, values}} mappings")
    raw = {
        "name": recorded["name"],
        "description": recorded.get("description", ""),
        # the random axes were drawn when the sweep started: their draws are its values now
        "job": {recorded["kind"]: recorded["job"]},
        "axes": [{k: a[k] for k in ("field", "name", "values") if k in a} for a in axes],
        "metrics": recorded["metrics"],
        "retries": recorded["retries"],
        "seed": recorded["seed"],
        "plots": recorded["plots"],
    }
    return validate_sweep(raw, where=where, default_name=str(recorded["name"]))


def _overlap(a: str, b: str) -> bool:
    """Whether two axis fields set the same value: equal, one inside the other
    (``env_kwargs`` and ``env_kwargs.coupling``), or ``policy`` and ``policies``."""
    a, b = ("policies" if f == "policy" else f for f in (a, b))
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _as_trial_sees(value: Any) -> Any:
    """``value`` with every number a float, at any depth (1 and 1.0 are one value to a trial)."""
    if isinstance(value, dict):
        return {str(k): _as_trial_sees(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_as_trial_sees(v) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value


def _value_key(value: Any, field: str = "") -> str:
    """A value as the trial sees it: numbers compared as numbers at any depth (``1`` and
    ``1.0``, ``{K_P: 1}`` and ``{K_P: 1.0}``), mappings whatever their key order, and the
    algorithm names of an ``algo`` axis as ``train`` reads them (``PPO`` is ``ppo``)."""
    if field == "algo" and isinstance(value, str):
        value = value.lower().replace("-", "").replace("_", "")
    return json.dumps(_as_trial_sees(value), sort_keys=True, default=str)


def _check_distinct(values: Sequence[Any], where: str, *, drawn: bool, field: str = "") -> None:
    """A :class:`SweepError` when an axis holds a value twice: the same trial twice (seeds are
    an axis of their own: ``{field: seed, values: [0, 1, 2]}``)."""
    seen: dict[str, Any] = {}
    for v in values:
        k = _value_key(v, field)
        if k in seen:
            how = (
                "the draws repeat a value (integer draws over a range narrower than n); "
                "widen low..high or lower n"
                if drawn
                else "each value once; repeats of a trial are a seed axis"
            )
            raise SweepError(f"{where}: {v!r} is there twice (as {seen[k]!r} before); {how}")
        seen[k] = v


def _absolute(path: Any) -> Any:
    return str(pathlib.Path(path).resolve()) if isinstance(path, str) else path


def _describe(trial: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in trial["point"].items()) or "the base job"


def evaluation_job(job: Mapping[str, Any]) -> Any:
    """The :class:`~..evaluate.EvaluationJob` of an evaluation trial's ``job`` (its env id,
    policies, episodes, seed, env kwargs, gains (none: the env's defaults) and controller); a
    :class:`~..checks.UsageError` when it cannot run."""
    from ..evaluate import EvaluationJob

    return EvaluationJob(
        job["env_id"],
        job["policies"],
        episodes=job["episodes"],
        seed=job["seed"],
        env_kwargs=job["env_kwargs"],
        gains=job["gains"] or None,
        controller=job["controller"],
    )


def _check_gains(gains: Mapping[str, Any] | None) -> None:
    """A :class:`UsageError` when a gain (``gains.K_P``, a number or its diagonal) is above
    the bound evaluate's ``--kp``/``--kd``/``--ki`` take: a K_P of 1e300 ran as a bang-bang law
    and reported its error as the PD law's."""
    from softrigid.controllers.gains import MAX_GAIN

    for key, value in (gains or {}).items():
        try:
            values = np.abs(np.asarray(value, dtype=float)).ravel()
        except (TypeError, ValueError):  # not numbers: the policy's own check says so
            continue
        if values.size and np.nanmax(values) > MAX_GAIN:
            raise UsageError(
                f"gains.{key}={value!r} is above {MAX_GAIN:g}; expected gains <= {MAX_GAIN:g} "
                "in magnitude, as evaluate's --kp, --kd and --ki"
            )


def _check_job(
    kind: str, job: Mapping[str, Any], where: str, made: dict[str, Any] | None = None
) -> None:
    """A :class:`SweepError` (``where``: the trial) unless ``job`` is one ``evaluate`` /
    ``train`` would run: its options checked as theirs are, then its env made with the trial's
    kwargs and, for an evaluation, each policy made for it, as the trial will (so an unknown
    kwarg or a negative stiffness is refused here, not by every trial on Ray). ``made``: the
    env configurations checked already, shared over the trials (a make is milliseconds, but a
    grid has many points)."""
    made = {} if made is None else made
    try:
        if kind == "evaluate":
            evaluation_job(job)  # the checks of EvaluationJob, as evaluate makes them
            _check_gains(job["gains"])
            # an angle error (rad): one of half a turn or more counts every episode converged
            check_number(
                "converge_tol", job["converge_tol"], low=0, low_open=True, high=MAX_CONVERGE_TOL
            )
            _check_configuration(job, made)
        else:
            from softrigid.controllers.sb3_agent import ALGORITHMS, algorithm_class

            from ..checks import check_env_id
            from ..evaluate import MAX_EPISODES, EvaluationJob, check_episode_steps
            from ..train import TrainError, check_config, load_hyperparams, resolve_hyperparams

            check_env_id(job["env_id"], command="sweep")
            algo = str(job["algo"]).lower().replace("-", "").replace("_", "")
            if algo not in ALGORITHMS:
                raise UsageError(
                    f"algo={job['algo']!r} is not an algorithm; choose one of: "
                    + ", ".join(ALGORITHMS)
                )
            # numpy's seeds are 32-bit: SB3 refused a larger one as a hyperparameter, on Ray
            check_number("seed", job["seed"], low=0, high=2**32 - 1, integer=True)
            for key in ("timesteps", "n_envs", "torch_threads", "eval_episodes", "eval_freq"):
                if job.get(key) is not None:
                    # the evaluation's copies: as train bounds them (else refused below as an
                    # EvaluationJob's episodes, under the env kwargs' name)
                    high = MAX_EPISODES if key == "eval_episodes" else None
                    check_number(key, job[key], low=1, high=high, integer=True)
            if job["device"] not in ("cpu", "cuda", "auto"):
                raise UsageError(f"device={job['device']!r}: expected cpu, cuda or auto")
            try:
                entry = load_hyperparams(algo, job["env_id"], job["hyperparams"])
                resolved = resolve_hyperparams(
                    entry,
                    overrides=job["overrides"] or None,
                    timesteps=job["timesteps"],
                    n_envs=job["n_envs"],
                    env_kwargs=job["env_kwargs"] or None,
                )
                # what the algorithm would refuse, or take silently (a NaN gamma), a batch or a
                # rollout far past the trial's timesteps: train's own checks
                check_config(algorithm_class(algo), resolved)
            except TrainError as err:
                raise UsageError(f"hyperparams: {err}") from None
            eval_kwargs = job["eval_env_kwargs"]
            if eval_kwargs is None:  # as the trial evaluates its model (trial._train_trial)
                eval_kwargs = {"random_target": True} | dict(job["env_kwargs"] or {})
            # both envs are evaluated (train's periodic evaluation, the trial's final one): an
            # evaluation's checks (an episode must end: max_episode_steps >= 1), with "zero"
            # standing in for the model the trial will train
            for field_, kwargs in (
                ("env_kwargs", resolved["env_kwargs"]),
                ("eval_env_kwargs", eval_kwargs),
            ):
                # the field named as the file has it (EvaluationJob's own words name its
                # env_kwargs, which an eval_env_kwargs is not)
                check_episode_steps(
                    (kwargs or {}).get("max_episode_steps"),
                    job["eval_episodes"],
                    name=f"{field_}.max_episode_steps",
                )
                try:
                    EvaluationJob(
                        job["env_id"], ["zero"], episodes=job["eval_episodes"], env_kwargs=kwargs
                    )
                except UsageError as err:
                    raise UsageError(f"{field_}: {err}") from None
                _make_env(job["env_id"], kwargs, field_, made)
            # last: the env kwargs' own checks above name their field
            _make_train_env(job["env_id"], resolved, job["seed"], made)
    except UsageError as err:
        raise SweepError(f"{where}: {err}") from None


def _make_env(env_id: str, kwargs: Mapping[str, Any], field: str, made: dict[str, Any]) -> Any:
    """The env ``env_id`` made with ``kwargs`` (closed; None when its task cannot be reached,
    below), from ``made`` when this configuration was made already; a
    :class:`~..checks.UsageError` naming ``field`` when the env refuses the kwargs."""
    import gymnasium as gym
    import softrigid.envs  # noqa: F401  (registers the ids)
    from softrigid.envs.equilibrium import EquilibriumError

    key = json.dumps([env_id, kwargs], sort_keys=True, default=str)
    if key in made:
        return made[key]
    try:
        env = gym.make(env_id, **kwargs)
        env.close()
    except EquilibriumError:
        # the plant cannot reach the task (a force its coupling cannot press with): a result of
        # the trial, recorded as failed with this error (docs/sweeps.md), not a bad file
        env = None
    except (TypeError, ValueError, KeyError) as err:
        text = " ".join(str(err).split())
        # gymnasium's suffix repeats the kwargs, which the message below gives already
        text = text.split(" was raised from the environment creator")[0]
        raise UsageError(
            f"{field}={json.dumps(kwargs, sort_keys=True, default=str)}: {env_id} refuses "
            f"them: {text}"
        ) from None
    made[key] = env
    return env


def _make_train_env(
    env_id: str, resolved: Mapping[str, Any], seed: int, made: dict[str, Any]
) -> None:
    """A training trial's env built as ``softrigid train`` builds it (its wrappers, its
    normalization; one copy, once per distinct configuration): a misspelt wrapper class or a
    wrapper argument it refuses is a :class:`~..checks.UsageError` here, not a trial failing on
    Ray after the results folder was written."""
    from softrigid.envs.equilibrium import EquilibriumError

    from ..train import TrainError, make_train_env

    config = {k: resolved[k] for k in ("env_kwargs", "env_wrapper", "normalize")}
    key = json.dumps(["train-env", env_id, config], sort_keys=True, default=str)
    if key in made:
        return
    venv = None
    try:
        venv = make_train_env(env_id, {**resolved, "n_envs": 1}, int(seed), n_envs=1)
        normalize = resolved["normalize"]
        if normalize:  # as train wraps it: an unknown VecNormalize argument refused here
            from stable_baselines3.common.vec_env import VecNormalize

            VecNormalize(venv, **(dict(normalize) if isinstance(normalize, dict) else {}))
    except EquilibriumError:
        pass  # a result of the trial, as _make_env says
    except (TrainError, TypeError, ValueError, KeyError) as err:
        text = " ".join(str(err).split()).split(" was raised from the environment creator")[0]
        wrappers = [name.rsplit(".", 1)[-1] for name, _ in resolved["env_wrapper"]]
        raise UsageError(
            f"the training env (env_wrapper {', '.join(wrappers)}; normalize="
            f"{resolved['normalize']}) cannot be made: {text}"
        ) from None
    finally:
        if venv is not None:
            venv.close()
    made[key] = True


def _check_configuration(job: Mapping[str, Any], made: dict[str, Any]) -> None:
    """An evaluation trial's env and policies made as the trial makes them (the model-based
    controllers read their gains and ``controller`` model then); ``sb3:`` agents are not loaded
    (the job's checks found the file)."""
    from ..evaluate import make_policy

    env = _make_env(job["env_id"], job["env_kwargs"], "env_kwargs", made)
    if env is None:
        return
    for spec in job["policies"]:
        if spec.startswith("sb3:"):
            continue
        key = json.dumps(
            ["policy", job["env_id"], job["env_kwargs"], spec, job["gains"], job["controller"]],
            sort_keys=True,
            default=str,
        )
        if key in made:
            continue
        try:
            make_policy(
                spec, env, job["gains"] or None, seed=job["seed"], controller=job["controller"]
            )
        except (TypeError, ValueError, KeyError) as err:
            raise UsageError(
                f"policy {spec!r} with gains={job['gains']} and controller={job['controller']}: "
                + " ".join(str(err).split())
            ) from None
        made[key] = True


def expand_trials(sweep: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The trials of ``sweep``: ``{"id", "point" (axis name -> value), "job"}`` in grid order."""
    axes = sweep["axes"]
    trials = []
    combos = itertools.product(*[a["values"] for a in axes]) if axes else [()]
    for i, combo in enumerate(combos):
        job = copy.deepcopy(sweep["job"])
        point = {}
        for axis, value in zip(axes, combo):
            _set(job, axis["field"], value)
            point[axis["name"]] = value
        trials.append({"id": f"t{i:04d}", "point": point, "job": job})
    return trials
