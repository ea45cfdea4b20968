"""``softrigid train``: stable-baselines3 agents on the softrigid envs, as the paper's comparison point.

    softrigid train softrigid/Finger-v0 --algo ppo --seed 0 --out runs/train-finger-ppo

Hyperparameters come from rl-baselines3-zoo's YAML format (``config/<algo>.yml``, keyed by env id,
with a ``default`` entry; ``--hyperparams FILE`` for another, ``--set key=value`` on top). The keys the
zoo reads are read the same way: ``n_envs``, ``n_timesteps``, ``policy``, ``normalize`` (bool or a
dict of ``VecNormalize`` arguments), ``policy_kwargs`` (a ``dict(...)`` string), schedules ``lin_X``,
``env_kwargs`` and ``env_wrapper`` (a list of ``module.Class`` or ``{module.Class: kwargs}``); every
other key goes to the algorithm. What the zoo format cannot say (the residual base, the
randomization) lives in ``env_wrapper`` entries of :mod:`~softrigid.experiments.rl_wrappers`, which the
zoo applies too; ``--residual SPEC`` and ``--randomize ...`` add them.

Training env: the native batched env through :mod:`~softrigid.experiments.sb3_vec_env` (one kernel
call steps every copy) when the wrappers have batched forms (``RescaleAction``, ``ResidualAction``),
else SB3's ``DummyVecEnv`` of single envs with the wrappers applied as the zoo does
(``DomainRandomization`` needs single envs: each has its own plant).

The run folder describes itself: ``config.yml`` (the resolved hyperparameters, env id and kwargs,
seed, algorithm, versions, git commit), ``run.yml`` (the project's run record), ``progress.csv`` and
``monitor.csv`` (SB3's logs), TensorBoard logs when TensorBoard is installed, ``evaluations.csv``
(periodic deterministic evaluation on a fixed seed set: mean return and final tracking error),
``best_model.zip``, ``checkpoints/``, the final ``model.zip``, ``vecnormalize.pkl`` when normalizing,
and ``training.png``. Ctrl-C (SIGINT) saves the model and the statistics before exiting; ``--resume
DIR`` continues from the last checkpoint with the run's own config (appending to its logs), and
leaves a run that is complete as it is. How long a run is: docs/rl.md.
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import importlib
import inspect
import json
import math
import os
import pathlib
import signal
import sys
import threading
import time
import zipfile
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import yaml
from softrigid.envs.step_contract import MAX_WEIGHT
from softrigid.envs.validation import check_number, number_problem

from .evaluate import MAX_EPISODES
from .strict_yaml import load_unique, yaml_float
from .zoo_expressions import ExpressionError, parse_expression

__all__ = [
    "TrainError",
    "load_hyperparams",
    "resolve_hyperparams",
    "train",
    "EVAL_SEED",
    "CONFIG_DIR",
]

CONFIG_DIR = pathlib.Path(__file__).parent / "config"
#: The first seed of the fixed evaluation episodes (episode i: EVAL_SEED + i).
EVAL_SEED = 10_000
_W = "softrigid.experiments.rl_wrappers."
_VECTOR_WRAPPERS = {
    "gymnasium.wrappers.RescaleAction",
    _W + "ResidualAction",
    _W + "AgentObservation",
    _W + "ErrorReward",
}
#: Wrappers that shape training only: evaluations run without them (the env's plant and reward).
_TRAINING_ONLY = (_W + "DomainRandomization", _W + "ErrorReward")
_ZOO_KEYS = ("n_envs", "n_timesteps", "normalize", "env_kwargs", "env_wrapper", "frame_stack")


def _options_given(
    *,
    hyperparams: Any,
    env_kwargs: Mapping[str, Any] | None,
    randomize: Mapping[str, Any] | None,
    residual: str | None,
    residual_scale: float | None,
    observation: Sequence[str] | None,
    error_reward: float | None,
) -> str:
    """The env-shaping options of a run as the command line spells them (``--residual pd:none
    --residual-scale 3``), '' when none was given."""

    def value(v: Any) -> str:
        if isinstance(v, (tuple, list)) and len(v) == 2 and not isinstance(v[0], str):
            return f"{v[0]:g}:{v[1]:g}"
        if isinstance(v, (tuple, list)):
            return ",".join(str(x) for x in v)
        return f"{v:g}" if isinstance(v, float) else str(v)

    parts = []
    if hyperparams is not None:
        parts.append(f"--hyperparams {hyperparams}")
    if env_kwargs:
        parts.append("--env-kwargs " + " ".join(f"{k}={v}" for k, v in env_kwargs.items()))
    if randomize:
        parts.append("--randomize " + " ".join(f"{k}={value(v)}" for k, v in randomize.items()))
    if residual is not None:
        parts.append(f"--residual {residual}")
    if residual_scale is not None:
        parts.append(f"--residual-scale {value(float(residual_scale))}")
    if observation:
        parts.append("--observation " + " ".join(observation))
    if error_reward is not None:
        parts.append(f"--error-reward {value(float(error_reward))}")
    return " ".join(parts)


class TrainError(ValueError):
    """A training run that cannot start (bad hyperparameters, options or folder)."""


# --------------------------------------------------------------------------- hyperparameters
def load_hyperparams(algo: str, env_id: str, path: str | pathlib.Path | None = None) -> dict:
    """The entry of ``env_id`` (else ``default``) in a zoo-format YAML file (default
    ``config/<algo>.yml``), read with ``yaml.safe_load``."""
    file = pathlib.Path(path) if path is not None else CONFIG_DIR / f"{algo}.yml"
    if not file.is_file():
        raise TrainError(
            f"no hyperparameter file {file}"
            + (
                ""
                if path
                else f"; shipped: {', '.join(sorted(p.stem for p in CONFIG_DIR.glob('*.yml')))}"
            )
        )
    try:
        table = load_unique(file.read_text(encoding="utf-8"))  # a key twice: refused
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise TrainError(f"{file} is not valid YAML: {' '.join(str(err).split())}") from None
    if not isinstance(table, dict):
        raise TrainError(f"{file}: expected a mapping of env ids to hyperparameters")
    if env_id in table:
        entry = table[env_id]
    elif "default" in table:
        entry = table["default"]
    else:
        raise TrainError(f"{file} has no entry for {env_id} and no 'default' entry")
    if not isinstance(entry, dict):
        raise TrainError(f"{file}: the entry of {env_id} is not a mapping")
    return dict(entry)


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """``--set key=value`` items, each value read as YAML (``lin_1e-3``, ``0.99``, ``[64, 64]``);
    a value that YAML 1.1 keeps as text but Python reads as a number (``1e-3``, ``3E5``) is that
    number, as a user typing it on a command line means it."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise TrainError(f"--set {item!r}: expected KEY=VALUE")
        try:
            parsed = load_unique(value)
        except yaml.YAMLError as err:
            raise TrainError(f"--set {item!r}: the value is not valid YAML: {err}") from err
        if isinstance(parsed, str) and yaml_float(parsed) is not None:
            parsed = float(parsed)
        if key in out:  # the last would win without a word, as YAML keeps a key's last value
            raise TrainError(
                f"--set {key} given twice ({key}={out[key]!r}, {key}={parsed!r}); give each "
                "hyperparameter once"
            )
        out[key] = parsed
    return out


def _schedule(key: str, value: Any) -> Any:
    if isinstance(value, str):
        kind, _, initial = value.partition("_")
        try:
            start = float(initial)
        except ValueError:
            start = math.nan
        if kind != "lin" or not math.isfinite(start):
            raise TrainError(
                f"{key}={value!r}: expected a number or a schedule lin_<initial value>"
            )

        def linear(progress_remaining: float, start: float = start) -> float:
            return progress_remaining * start

        return linear
    return value


def _policy_kwargs(value: Any, key: str = "policy_kwargs") -> dict[str, Any]:
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    if isinstance(value, str):  # the zoo writes "dict(net_arch=[64, 64], ...)": read as data
        try:
            out = parse_expression(value, key)
        except ExpressionError as err:
            raise TrainError(str(err)) from None
        if isinstance(out, dict):
            return out
    raise TrainError(f"{key}={value!r}: expected a mapping or a 'dict(...)' string")


def _wrapper_entries(value: Any) -> list[tuple[str, dict[str, Any]]]:
    """The zoo's ``env_wrapper`` as ``[(dotted name, kwargs), ...]``."""
    if value is None:
        return []
    items = value if isinstance(value, list) else [value]
    out = []
    for item in items:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1:
            ((name, kwargs),) = item.items()
            out.append((str(name), dict(kwargs or {})))
            if name == "gymnasium.wrappers.RescaleAction":
                _check_rescale(out[-1][1])
        else:
            raise TrainError(
                f"env_wrapper entry {item!r}: expected module.Class or {{module.Class: kwargs}}"
            )
    return out


def _check_rescale(kwargs: Mapping[str, Any]) -> None:
    """``RescaleAction``'s bounds: finite, ``min_action < max_action`` (gymnasium took a reversed
    pair and mirrored every action without a word)."""
    lo, hi = kwargs.get("min_action", -1.0), kwargs.get("max_action", 1.0)
    try:
        lo_, hi_ = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        ok = bool(np.all(np.isfinite(lo_)) and np.all(np.isfinite(hi_)) and np.all(lo_ < hi_))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise TrainError(
            f"env_wrapper gymnasium.wrappers.RescaleAction: min_action={lo!r}, max_action={hi!r}; "
            "expected finite numbers with min_action < max_action (e.g. -1.0 and 1.0)"
        )


#: The packages whose wrappers an ``env_wrapper`` entry may name: a hyperparameter file is data, and
#: naming ``os.system`` (or any module, which importing runs) must not run it.
WRAPPER_PACKAGES = (
    "gymnasium.wrappers.",
    "softrigid.",
    "stable_baselines3.common.",
    "sb3_contrib.common.wrappers.",
    "rl_zoo3.wrappers.",
)


def _import(name: str) -> Any:
    if not name.startswith(WRAPPER_PACKAGES):
        raise TrainError(
            f"env_wrapper {name!r} is not allowed: a hyperparameter file names wrappers of "
            f"{', '.join(p + '*' for p in WRAPPER_PACKAGES)} (nothing else is imported)"
        )
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as err:
        raise TrainError(f"env_wrapper {name!r} cannot be imported: {err}") from err


def _normalize(value: Any) -> bool | dict[str, Any]:
    """The zoo's ``normalize``: a bool, a mapping of ``VecNormalize`` arguments, or the zoo's
    string of one (``"dict(norm_obs=True, norm_reward=False)"``, read as data; ``"true"`` and
    ``"false"`` as bools); anything else refused (a non-empty string is not ``True``)."""
    if isinstance(value, str):
        text = value.strip()
        if text.lower() in ("true", "false"):
            return text.lower() == "true"
        try:
            value = parse_expression(text, "normalize")
        except ExpressionError as err:
            raise TrainError(str(err)) from None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, dict):
        return dict(value)
    raise TrainError(
        f"normalize={value!r}: expected true/false or VecNormalize's arguments (a mapping or "
        "'dict(norm_obs=..., norm_reward=...)')"
    )


def resolve_hyperparams(
    entry: Mapping[str, Any],
    *,
    overrides: Mapping[str, Any] | None = None,
    timesteps: int | None = None,
    n_envs: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    residual: str | None = None,
    randomize: Mapping[str, Any] | None = None,
    residual_scale: float | None = None,
    observation: Sequence[str] | None = None,
    error_reward: float | None = None,
) -> dict[str, Any]:
    """One resolved configuration from a zoo entry and the command's options: ``{"n_envs",
    "n_timesteps", "normalize", "env_kwargs", "env_wrapper", "algo_kwargs"}`` (``algo_kwargs``: what
    goes to the algorithm, still as written: schedules and policy_kwargs are turned into objects
    only when the model is made)."""
    h = dict(entry)
    h.update(overrides or {})
    for key in ("frame_stack",):
        if h.get(key):
            raise TrainError(f"{key} is not supported for the softrigid envs")
    n_envs_ = n_envs if n_envs is not None else h.get("n_envs", 1)
    steps_ = timesteps if timesteps is not None else h.get("n_timesteps", 1e5)
    if isinstance(steps_, float) and steps_.is_integer():
        steps_ = int(steps_)  # the zoo writes !!float 2e6
    for key, value in (("n_envs", n_envs_), ("n_timesteps", steps_)):
        if number_problem(value, 1, integer=True):
            raise TrainError(f"{key}={value!r}: expected an integer >= 1")
    out: dict[str, Any] = {
        "n_envs": int(n_envs_),
        "n_timesteps": int(steps_),
        "normalize": _normalize(h.get("normalize", False)),
        "env_kwargs": {**dict(h.get("env_kwargs") or {}), **dict(env_kwargs or {})},
        "env_wrapper": _wrapper_entries(h.get("env_wrapper")),
    }
    if "num_envs" in out["env_kwargs"]:  # make_vec's "got multiple values for 'num_envs'"
        raise TrainError(
            f"env_kwargs num_envs={out['env_kwargs']['num_envs']!r}: the copies of the training "
            "env are n_envs (--n-envs); give n_envs instead"
        )
    wrappers = out["env_wrapper"]
    names = [n for n, _ in wrappers]
    if residual is not None:
        entry_ = (_W + "ResidualAction", {"base": residual})
        wrappers = [w for w in wrappers if w[0] != entry_[0]]
        wrappers.insert(0, entry_)  # under the rescaling: the agent's [-1, 1] is a residual torque
    if residual_scale is not None:
        residuals = [w for w in wrappers if w[0] == _W + "ResidualAction"]
        if not residuals:
            raise TrainError("--residual-scale needs a residual base (--residual SPEC)")
        check_number("residual_scale", residual_scale, low=0.0, low_open=True, error=TrainError)
        residuals[0][1]["scale"] = float(residual_scale)
    at = 1 + max([i for i, (n, _) in enumerate(wrappers) if n == _W + "ResidualAction"], default=-1)
    if error_reward is not None:
        # at most the env's largest reward weight: 1e300 trained into NaN weights
        check_number("error_reward", error_reward, low=0.0, high=MAX_WEIGHT, error=TrainError)
        # the option replaces the file's entry, as --residual does (two would shape twice)
        wrappers = [w for w in wrappers if w[0] != _W + "ErrorReward"]
        at = 1 + max(
            [i for i, (n, _) in enumerate(wrappers) if n == _W + "ResidualAction"], default=-1
        )
        wrappers.insert(at, (_W + "ErrorReward", {"weight": float(error_reward)}))
        at += 1
    if observation:
        from .rl_wrappers import OBSERVATIONS

        kinds = list(observation)
        for k in kinds:
            if k not in OBSERVATIONS:
                raise TrainError(
                    f"--observation {k!r} is not known; choose from: {', '.join(OBSERVATIONS)}"
                )
        # the option replaces the file's entry, as --residual does: two transformed the error
        # again (the error of the error)
        wrappers = [w for w in wrappers if w[0] != _W + "AgentObservation"]
        at = min(at, len(wrappers))
        wrappers.insert(at, (_W + "AgentObservation", {"kinds": kinds}))
    if randomize:
        wrappers.insert(
            0, ("softrigid.experiments.rl_wrappers.DomainRandomization", dict(randomize))
        )
    if "gymnasium.wrappers.RescaleAction" not in names:
        wrappers.append(
            ("gymnasium.wrappers.RescaleAction", {"min_action": -1.0, "max_action": 1.0})
        )
    out["env_wrapper"] = wrappers
    out["algo_kwargs"] = {k: v for k, v in h.items() if k not in _ZOO_KEYS}
    out["algo_kwargs"].setdefault("policy", "MlpPolicy")
    return out


#: ``n_epochs``: at most this many gradient passes over one rollout (the zoo uses 1 to 20)
MAX_EPOCHS = 1000

#: Ranges of the algorithms' numeric hyperparameters: (low, high, low_open, integer). A value out
#: of range (a NaN gamma, a negative learning rate) trains into NaN weights or nonsense silently.
_RANGES: dict[str, tuple[float | None, float | None, bool, bool]] = {
    "gamma": (0.0, 1.0, True, False),
    "gae_lambda": (0.0, 1.0, False, False),
    "learning_rate": (0.0, None, True, False),
    "batch_size": (1, None, False, True),
    "n_steps": (1, None, False, True),
    # gradient passes over each rollout: 1e9 hung in the first update without a word
    "n_epochs": (1, MAX_EPOCHS, False, True),
    "clip_range": (0.0, None, True, False),
    "clip_range_vf": (0.0, None, True, False),
    "vf_coef": (0.0, None, False, False),
    "max_grad_norm": (0.0, None, True, False),
    "target_kl": (0.0, None, True, False),
    "tau": (0.0, 1.0, True, False),
    "buffer_size": (1, None, False, True),
    "learning_starts": (0, None, False, True),
    "policy_delay": (1, None, False, True),
    "target_policy_noise": (0.0, None, False, False),
    "target_noise_clip": (0.0, None, False, False),
    "target_update_interval": (1, None, False, True),
    "top_quantiles_to_drop_per_net": (0, None, False, True),
    "sde_sample_freq": (-1, None, False, True),
    "stats_window_size": (1, None, False, True),
}
_NULLABLE = {"clip_range_vf", "target_kl"}
#: Arguments that must be Python objects (an ActionNoise, a buffer class): from a file, only null.
_OBJECT_KEYS = ("action_noise", "replay_buffer_class", "rollout_buffer_class")


def _finite_everywhere(key: str, value: Any) -> None:
    """Refuse a NaN or an infinity anywhere in ``value`` (nested lists and dicts too)."""
    if isinstance(value, dict):
        for k, v in value.items():
            _finite_everywhere(f"{key}.{k}", v)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _finite_everywhere(f"{key}[{i}]", v)
    elif isinstance(value, float) and not math.isfinite(value):
        raise TrainError(f"{key}={value!r} is not finite; expected a finite number")


#: The most gradient steps an off-policy algorithm takes per rollout (as ``n_epochs`` is bounded;
#: the zoo's are 1 to 64, or -1: as many as env steps)
MAX_GRADIENT_STEPS = 1000


def check_algo_kwargs(cls: Any, raw: Mapping[str, Any]) -> None:
    """Refuse, before anything is written, what the algorithm ``cls`` would take silently: an
    unknown key, a non-finite number anywhere, a value out of its range (:data:`_RANGES`),
    a bad ``ent_coef``, ``train_freq`` or ``gradient_steps``. ``raw``: the algorithm's
    arguments as written (schedules ``lin_X`` and ``policy_kwargs`` strings included)."""
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "env"}
    fixed = {"verbose", "seed", "device", "_init_setup_model", "tensorboard_log"}
    for key in raw:
        if key in fixed:
            raise TrainError(f"{key!r} is set by softrigid train itself; remove it from the file")
        if key not in accepted:
            raise TrainError(
                f"{key!r} is not a hyperparameter of {cls.__name__}; accepted: "
                f"{', '.join(sorted(accepted - fixed))}, and the zoo's {', '.join(_ZOO_KEYS)}"
            )
    for key in _OBJECT_KEYS:
        if raw.get(key) is not None:  # a string here fails in learn(), after the folder is made
            raise TrainError(
                f"{key}={raw[key]!r}: {cls.__name__} takes a Python object there, which a "
                "hyperparameter file (data) cannot give; leave it out (null: the default)"
            )
    kw = _algo_kwargs(raw)
    for key, value in kw.items():
        _finite_everywhere(key, value)
    for key, (low, high, low_open, integer) in _RANGES.items():
        if key not in kw or (key in _NULLABLE and kw[key] is None):
            continue
        value = kw[key]
        if callable(value):  # a lin_X schedule: its initial value
            value = value(1.0)
        check_number(
            key, value, low=low, high=high, low_open=low_open, integer=integer, error=TrainError
        )
    ent = kw.get("ent_coef")
    if isinstance(ent, str) and "target_entropy" not in accepted:
        # PPO and A2C take the string and fail in their first update, after the run folder
        # was written: a learned coefficient is SAC's and TQC's
        raise TrainError(
            f"ent_coef={ent!r} is for SAC and TQC (they learn the coefficient); "
            f"{cls.__name__} needs a number >= 0"
        )
    if isinstance(ent, str):
        kind, _, start = ent.partition("_")
        bad = kind != "auto" or (start and number_problem(_float(start), 0.0, low_open=True))
        if bad:
            raise TrainError(f"ent_coef={ent!r}: expected a number >= 0, 'auto' or 'auto_<init>'")
    elif ent is not None:
        check_number("ent_coef", ent, low=0.0, error=TrainError)
    freq = kw.get("train_freq")
    if freq is not None:
        n, unit = (freq, "step") if not isinstance(freq, tuple) else (freq + ("step",))[:2]
        check_number("train_freq", n, low=1, integer=True, error=TrainError)
        if unit not in ("step", "episode"):
            raise TrainError(f"train_freq={freq!r}: the unit must be 'step' or 'episode'")
    steps = kw.get("gradient_steps")
    if steps is not None and steps != -1:
        # per rollout, as n_epochs is bounded: 1e9 ran without end after the folder was written
        check_number(
            "gradient_steps", steps, low=1, high=MAX_GRADIENT_STEPS, integer=True, error=TrainError
        )
    target = kw.get("target_entropy")
    if target is not None and target != "auto":  # SAC's float() failed in setup, after writing
        if isinstance(target, str) or isinstance(target, bool):
            raise TrainError(f"target_entropy={target!r}: expected 'auto' or a finite number")
        check_number("target_entropy", target, error=TrainError)
    log_std = kw["policy_kwargs"].get("log_std_init")
    if log_std is not None:
        check_number("policy_kwargs.log_std_init", log_std, error=TrainError)
    if "net_arch" in kw["policy_kwargs"]:
        check_net_arch(cls, kw["policy_kwargs"]["net_arch"])


#: ``policy_kwargs.net_arch``: the widest hidden layer (the zoo's are 64 to 400; a 10,000-wide
#: layer is 400 MB of weights a pair) and the most hidden layers of one network
MAX_LAYER_WIDTH = 10_000
MAX_LAYERS = 100


def check_net_arch(cls: Any, net_arch: Any) -> None:
    """A :class:`TrainError` unless ``net_arch`` is what ``cls`` builds its networks from: a list
    of layer sizes (integers 1 to :data:`MAX_LAYER_WIDTH`, at most :data:`MAX_LAYERS`), or a
    mapping of such lists, ``pi`` and ``vf`` for the on-policy algorithms (either may be left
    out: a linear head), ``pi`` and ``qf`` (both) for the off-policy ones. A negative size was
    torch's "negative dimension", a 0 trained a network of empty layers without a word."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    on_policy = issubclass(cls, OnPolicyAlgorithm)
    keys = ("pi", "vf") if on_policy else ("pi", "qf")
    forms = (
        f"a list of layer sizes (integers 1 to {MAX_LAYER_WIDTH:,}), e.g. [64, 64], or "
        f"dict({keys[0]}=[...], {keys[1]}=[...])"
    )

    def layers(name: str, value: Any) -> None:
        if not isinstance(value, (list, tuple)):
            raise TrainError(f"{name}={value!r}: expected {forms}")
        if len(value) > MAX_LAYERS:
            raise TrainError(
                f"{name} has {len(value)} layers; at most {MAX_LAYERS} (expected {forms})"
            )
        for size in value:
            if number_problem(size, 1, MAX_LAYER_WIDTH, integer=True):
                raise TrainError(
                    f"{name}={list(value)!r}: the layer size {size!r} is not an integer 1 to "
                    f"{MAX_LAYER_WIDTH:,}; expected {forms}"
                )

    name = "policy_kwargs net_arch"
    if not isinstance(net_arch, dict):
        layers(name, net_arch)
        return
    for key in net_arch:
        if key not in keys:
            raise TrainError(
                f"{name}: unknown network {key!r}; {cls.__name__} takes {keys[0]} (the actor) and "
                f"{keys[1]} (the {'value function' if on_policy else 'Q-functions'}): {forms}"
            )
    if not on_policy:
        missing = [k for k in keys if k not in net_arch]
        if missing:
            raise TrainError(
                f"{name}: {cls.__name__} needs both {keys[0]} and {keys[1]}; {missing[0]} is "
                f"missing (expected {forms})"
            )
    for key, value in net_arch.items():
        layers(f"{name} {key}", value)


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _algo_kwargs(raw: Mapping[str, Any]) -> dict[str, Any]:
    kw = dict(raw)
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in kw:
            kw[key] = _schedule(key, kw[key])
    kw["policy_kwargs"] = _policy_kwargs(kw.get("policy_kwargs"))
    if "replay_buffer_kwargs" in kw:
        kw["replay_buffer_kwargs"] = _policy_kwargs(
            kw["replay_buffer_kwargs"], "replay_buffer_kwargs"
        )
    if "train_freq" in kw and isinstance(kw["train_freq"], list):
        kw["train_freq"] = tuple(kw["train_freq"])
    return kw


# --------------------------------------------------------------------------- environments
def make_train_env(
    env_id: str,
    config: Mapping[str, Any],
    seed: int,
    *,
    n_envs: int | None = None,
    monitor_dir: pathlib.Path | None = None,
) -> Any:
    """The training (or evaluation) VecEnv of a resolved ``config``: the native batched env
    when every wrapper has a batched form, else a ``DummyVecEnv`` of single envs."""
    from stable_baselines3.common.vec_env import VecMonitor

    n = int(n_envs or config["n_envs"])
    wrappers = list(config["env_wrapper"])
    kwargs = dict(config["env_kwargs"])
    if all(name in _VECTOR_WRAPPERS for name, _ in wrappers):
        from .rl_wrappers import VectorAgentObservation, VectorErrorReward, VectorResidualAction
        from .sb3_vec_env import make_native_vec_env

        batched = {
            _W + "ResidualAction": VectorResidualAction,
            _W + "AgentObservation": VectorAgentObservation,
            _W + "ErrorReward": VectorErrorReward,
        }
        vector = [
            (lambda venv, cls=batched[name], wkw=wkw: cls(venv, **wkw))
            for name, wkw in wrappers
            if name in batched
        ]
        venv = make_native_vec_env(
            env_id, n, seed=seed, env_kwargs=kwargs, rescale_action=True, wrappers=vector
        )
    else:
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv

        classes = [(_import(name), wkw) for name, wkw in wrappers]

        def make(i: int) -> Any:
            def thunk() -> Any:
                env = gym.make(env_id, **kwargs)
                for cls, wkw in classes:
                    env = cls(env, **wkw)
                return env

            return thunk

        venv = DummyVecEnv([make(i) for i in range(n)])
        venv.seed(seed)
    filename = None if monitor_dir is None else str(monitor_dir / "monitor.csv")
    return VecMonitor(venv, filename=filename, info_keywords=())


# --------------------------------------------------------------------------- evaluation
def evaluate_agent(
    model: Any, eval_env: Any, n_episodes: int, weights_error: float = 1.0
) -> tuple[float, float]:
    """Deterministic episodes on ``eval_env`` (a VecEnv of ``n_episodes`` copies, reset with
    seeds ``EVAL_SEED + i``): ``(mean return, mean final tracking error)``; the error is
    ``sqrt(-reward_error / w_error)`` of each episode's last step (rad, or N for the force task)."""
    eval_env.seed(EVAL_SEED)
    obs = eval_env.reset()
    n = eval_env.num_envs
    returns = np.zeros(n)
    finished = np.zeros(n, dtype=bool)
    final_error = np.full(n, np.nan)
    while not finished.all():
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, done, infos = eval_env.step(action)
        returns += np.where(finished, 0.0, reward)
        for i in np.flatnonzero(done & ~finished):
            final_error[i] = math.sqrt(max(0.0, -infos[i].get("reward_error", 0.0) / weights_error))
        finished |= done
    return float(returns.mean()), float(np.nanmean(final_error))


def _eval_callback(
    out: pathlib.Path, eval_env: Any, every: int, n_episodes: int, vecnorm: Any, w_error: float
) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class PeriodicEvaluation(BaseCallback):
        """Every ``every`` env steps (of the whole vector env): deterministic episodes on the fixed
        seeds, a row in ``evaluations.csv``, ``best_model.zip`` (and its statistics) when the
        return improves. At most one evaluation per crossing of a multiple of ``every``, so a
        run never evaluates more often than its length allows."""

        def __init__(self) -> None:
            super().__init__()
            self.best = -math.inf
            self.next_at = every
            self.last_step = -1
            self.count = 0
            self.path = out / "evaluations.csv"

        def _on_training_start(self) -> None:
            self.next_at = (self.num_timesteps // every + 1) * every
            if not self.path.exists():
                self.path.write_text("timesteps,mean_return,final_error,wall_time_s\n")
            else:
                rows = list(csv.DictReader(self.path.open()))
                if rows:
                    self.best = max(float(r["mean_return"]) for r in rows)
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at = (self.num_timesteps // every + 1) * every
                self.evaluate()
            return True

        def evaluate(self) -> None:
            if vecnorm is not None:  # the eval env sees the training statistics, frozen
                eval_env.obs_rms = vecnorm.obs_rms
            mean_return, error = evaluate_agent(self.model, eval_env, n_episodes, w_error)
            self.last_step = self.num_timesteps
            self.count += 1
            with self.path.open("a") as f:
                f.write(
                    f"{self.num_timesteps},{mean_return:.6g},{error:.6g},"
                    f"{time.perf_counter() - self.t0:.3f}\n"
                )
            self.logger.record("eval/mean_return", mean_return)
            self.logger.record("eval/final_error", error)
            if mean_return > self.best:
                self.best = mean_return
                save_model(self.model, out / "best_model.zip")
                if vecnorm is not None:
                    save_stats(vecnorm, out / "best_vecnormalize.pkl")

    return PeriodicEvaluation()


def _progress_callback(total: int, initial: int) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, initial=initial, unit="step", desc="train", smoothing=0.1)
            self.last = self.num_timesteps

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.last)
            self.last = self.num_timesteps
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return Progress()


def _checkpoint_callback(out: pathlib.Path, every: int, vecnorm: Any) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoint(BaseCallback):
        """``checkpoints/step-N.zip`` (and ``step-N-vecnormalize.pkl``) every ``every`` env
        steps."""

        def _on_training_start(self) -> None:
            self.next_at = (self.num_timesteps // every + 1) * every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at = (self.num_timesteps // every + 1) * every
                save_checkpoint(out, self.model, vecnorm)
            return True

    return Checkpoint()


def _replace_atomically(path: pathlib.Path, write: Any) -> pathlib.Path:
    """``write(tmp)`` into a temporary file beside ``path``, then rename it onto ``path``: a full
    disk or a kill leaves the previous file (or none), never a truncated one."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def save_model(model: Any, path: pathlib.Path) -> pathlib.Path:
    """``model.save`` to ``path`` (a ``.zip``) atomically."""
    return _replace_atomically(path, lambda tmp: model.save(tmp))


def save_stats(vecnorm: Any, path: pathlib.Path) -> pathlib.Path:
    """``VecNormalize.save`` to ``path`` atomically."""
    return _replace_atomically(path, lambda tmp: vecnorm.save(str(tmp)))


def save_checkpoint(out: pathlib.Path, model: Any, vecnorm: Any) -> pathlib.Path:
    """Save ``checkpoints/step-N.zip`` (and the statistics beside it); returns its path."""
    folder = out / "checkpoints"
    folder.mkdir(exist_ok=True)
    path = folder / f"step-{model.num_timesteps}.zip"
    if vecnorm is not None:  # the statistics first: a model file always has its statistics
        save_stats(vecnorm, folder / f"step-{model.num_timesteps}-vecnormalize.pkl")
    return save_model(model, path)


def saved_steps(path: pathlib.Path) -> int | None:
    """The ``num_timesteps`` recorded in an SB3 model file, or None when the file is not a
    readable model (0 bytes, truncated, not a zip)."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data").decode("utf-8"))
            if zf.testzip() is not None:
                return None
        return int(data["num_timesteps"])
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile, EOFError):
        return None


def resume_candidates(
    out: pathlib.Path,
) -> list[tuple[int, pathlib.Path, pathlib.Path | None]]:
    """The models a run can resume from, newest (most steps) first: ``(steps, model, its
    statistics or None)`` for ``checkpoints/step-N.zip`` and ``model.zip``; files that are not
    readable models are left out (:func:`saved_steps`)."""
    found = []
    for p in sorted((out / "checkpoints").glob("step-*.zip")):
        stats = p.with_name(f"{p.stem}-vecnormalize.pkl")
        found.append((p, stats if stats.exists() else None))
    final_stats = out / "vecnormalize.pkl"
    found.append((out / "model.zip", final_stats if final_stats.exists() else None))
    out_list = []
    for path, stats in found:
        if not path.exists():
            continue
        steps = saved_steps(path)
        if steps is not None:
            out_list.append((steps, path, stats))
    # at equal steps the final model.zip wins (its statistics are the run's last)
    return sorted(out_list, key=lambda c: (c[0], c[1].name == "model.zip"), reverse=True)


def resume_complete(out: pathlib.Path, timesteps: int | None = None) -> tuple[int, int] | None:
    """``(steps trained, steps asked)`` when the run in ``out`` has trained what it was asked
    (its newest readable model, :func:`resume_candidates`, at or past ``timesteps``, default its
    ``config.yml``'s ``n_timesteps``): ``--resume`` then changes nothing. None otherwise, or
    when the config cannot be read (``train`` says why)."""
    try:
        config = yaml.safe_load((pathlib.Path(out) / "config.yml").read_text(encoding="utf-8"))
        asked = int(timesteps if timesteps is not None else config["resolved"]["n_timesteps"])
    except (OSError, yaml.YAMLError, UnicodeDecodeError, KeyError, TypeError, ValueError):
        return None
    found = resume_candidates(pathlib.Path(out))
    if found and found[0][0] >= asked:
        return found[0][0], asked
    return None


def complete_message(out: pathlib.Path, trained: int, asked: int) -> str:
    """What ``--resume`` says of a complete run (:func:`resume_complete`)."""
    return (
        f"--resume {out}: the run is complete ({trained} steps trained, {asked} asked); nothing "
        f"was changed; give --timesteps N (N > {trained}) to train it further"
    )


def latest_checkpoint(out: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path | None] | None:
    """The newest readable model of a run (a checkpoint or ``model.zip``), or None."""
    found = resume_candidates(out)
    return (found[0][1], found[0][2]) if found else None


def rollout_size(cls: Any, algo_kwargs: Mapping[str, Any], n_envs: int) -> int:
    """The env steps SB3 collects between two updates: ``n_steps`` per copy for on-policy
    algorithms, ``train_freq`` steps per copy otherwise (one vector step when it counts
    episodes)."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    defaults = {
        k: p.default
        for k, p in inspect.signature(cls.__init__).parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    if issubclass(cls, OnPolicyAlgorithm):
        return int(algo_kwargs.get("n_steps", defaults.get("n_steps", 1))) * n_envs
    freq = algo_kwargs.get("train_freq", defaults.get("train_freq", 1))
    n, kind = (freq, "step") if not isinstance(freq, (tuple, list)) else tuple(freq)
    return int(n) * n_envs if kind == "step" else n_envs


#: how many rollouts an on-policy batch_size may span before it is refused (:func:`check_batch_size`)
BATCH_OVER_ROLLOUT = 10


def check_batch_size(cls: Any, algo_kwargs: Mapping[str, Any], n_envs: int) -> None:
    """A :class:`TrainError` when an on-policy ``batch_size`` is more than
    :data:`BATCH_OVER_ROLLOUT` rollouts (``n_steps x n_envs``, :func:`rollout_size`). Up to that,
    SB3 warns and trains on the whole rollout as one batch (a shipped entry's batch with fewer
    ``--n-envs`` or a shorter ``n_steps`` than it was written for); far above it the number is a
    mistake (``batch_size=1e9``)."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    if not issubclass(cls, OnPolicyAlgorithm) or algo_kwargs.get("batch_size") is None:
        return
    batch = int(algo_kwargs["batch_size"])
    unit = rollout_size(cls, algo_kwargs, n_envs)
    if batch > BATCH_OVER_ROLLOUT * unit:
        n_steps = unit // n_envs
        raise TrainError(
            f"batch_size={batch:,} is above one {cls.__name__} rollout (n_steps {n_steps:,} x "
            f"n_envs {n_envs} = {unit:,} steps); expected a batch_size <= {unit:,} (SB3 trains "
            f"on the whole rollout when the batch is larger; above {BATCH_OVER_ROLLOUT}x it is refused)"
        )


def check_config(cls: Any, resolved: Mapping[str, Any], *, run_length: bool = True) -> None:
    """Every check of a resolved configuration (:func:`resolve_hyperparams`) that needs no env:
    the algorithm's arguments (:func:`check_algo_kwargs`), the batch against the rollout
    (:func:`check_batch_size`) and, with ``run_length``, the rollout against the steps asked
    (:func:`check_run_length`). ``train`` and a sweep's training trials both check through it,
    so a sweep refuses before Ray what ``train`` refuses before its run folder."""
    check_algo_kwargs(cls, resolved["algo_kwargs"])
    kw = _algo_kwargs(resolved["algo_kwargs"])
    check_batch_size(cls, kw, resolved["n_envs"])
    if run_length:
        check_run_length(cls, kw, resolved["n_envs"], int(resolved["n_timesteps"]))


def run_length(cls: Any, algo_kwargs: Mapping[str, Any], n_envs: int, timesteps: int) -> int:
    """The env steps that ``learn(timesteps)`` really runs: whole rollouts
    (:func:`rollout_size`), so the first multiple of a rollout at or past ``timesteps``."""
    unit = rollout_size(cls, algo_kwargs, n_envs)
    return -(-timesteps // unit) * unit


#: How many times the steps asked one rollout may be: whole rollouts run, so ``--timesteps 2048``
#: runs 8192 steps with the shipped PPO entry (16 x 512); past this factor the rollout, not
#: ``--timesteps``, decides the run's length (``n_envs: 100000`` ran 100,000 times the steps asked).
MAX_ROLLOUT_FACTOR = 10


def check_run_length(cls: Any, algo_kwargs: Mapping[str, Any], n_envs: int, asked: int) -> None:
    """A :class:`TrainError` when one rollout (:func:`rollout_size`) is more than
    :data:`MAX_ROLLOUT_FACTOR` times the ``asked`` steps; a note on stderr when an off-policy
    run would end before ``learning_starts`` (it would collect random actions and learn
    nothing)."""
    unit = rollout_size(cls, algo_kwargs, n_envs)
    if unit > MAX_ROLLOUT_FACTOR * asked:
        from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

        name = cls.__name__
        per_copy = "n_steps" if issubclass(cls, OnPolicyAlgorithm) else "train_freq"
        how = f"{per_copy} {unit // n_envs} x n_envs {n_envs}"
        raise TrainError(
            f"{asked:,} steps asked, but one {name} rollout is {how} = {unit:,} steps "
            f"({unit / asked:,.0f}x); whole rollouts run, and at most {MAX_ROLLOUT_FACTOR}x the "
            "steps asked is taken: lower n_steps or n_envs (--set n_steps=N, --n-envs N) or "
            "raise --timesteps"
        )
    starts = algo_kwargs.get("learning_starts")
    if isinstance(starts, int) and starts >= run_length(cls, algo_kwargs, n_envs, asked):
        _note(
            f"learning_starts={starts} >= the {run_length(cls, algo_kwargs, n_envs, asked)} "
            f"steps that run: {cls.__name__} collects random actions until then and learns "
            "nothing in this run"
        )


def _check_device(device: str) -> str:
    """The torch device that will run: ``cuda`` only when torch sees a GPU; ``auto`` resolved."""
    if device not in ("cpu", "cuda", "auto"):
        raise TrainError(f"--device {device!r}: expected cpu, cuda or auto")
    import torch

    has_gpu = torch.cuda.is_available()
    if device == "cuda" and not has_gpu:
        raise TrainError(
            "--device cuda: torch sees no CUDA GPU on this machine (torch "
            f"{torch.__version__}); use --device cpu, or auto to take a GPU when there is one"
        )
    if device == "auto":
        return "cuda" if has_gpu else "cpu"
    return device


@contextlib.contextmanager
def _signals_as_interrupt() -> Any:
    """SIGTERM and SIGHUP raise KeyboardInterrupt as SIGINT does, so a killed run (a batch
    scheduler, a closed terminal) saves its model, statistics and run record too."""
    caught: list[str] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return

    def handler(signum: int, frame: Any) -> None:
        caught.append(signal.Signals(signum).name)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    names = [n for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)]
    previous = {n: signal.signal(getattr(signal, n), handler) for n in names}
    try:
        yield caught
    finally:
        for n, old in previous.items():
            signal.signal(getattr(signal, n), old)


#: What ``--resume`` reads of a run's ``config.yml``
RESUME_KEYS = ("env_id", "algo", "seed", "resolved")


def check_train_env_id(env_id: str, *, error: type[Exception] = ValueError) -> None:
    """``error`` when ``env_id`` is the hardware env: training steps many copies of a simulated
    env at once (gymnasium's "no vector entry point defined" before); its simulated twin is
    ``Testbed-v0``, and the trained agent runs on the hardware through ``sb3:RUN``."""
    import softrigid.envs as se

    if env_id == se.HARDWARE_ENV_ID:
        raise error(
            f"train does not serve {env_id}: it trains on many simulated copies at once; train on "
            "its twin softrigid/Testbed-v0 (--env-kwargs coupling=neo_hookean effects=testbed for "
            f"the testbed's effects), then evaluate the agent on {env_id} with --policy sb3:RUN"
        )


def _note(text: str) -> None:
    print(f"softrigid train: {text}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- the command
def train(
    env_id: str,
    algo: str = "ppo",
    *,
    out: str | pathlib.Path,
    seed: int = 0,
    timesteps: int | None = None,
    n_envs: int | None = None,
    hyperparams: str | pathlib.Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    residual: str | None = None,
    randomize: Mapping[str, Any] | None = None,
    residual_scale: float | None = None,
    observation: Sequence[str] | None = None,
    error_reward: float | None = None,
    device: str = "cpu",
    resume: bool = False,
    eval_freq: int | None = None,
    eval_episodes: int = 5,
    checkpoint_freq: int | None = None,
    progress: bool = True,
    argv: Sequence[str] | None = None,
) -> pathlib.Path:
    """Train ``algo`` on ``env_id`` into the run folder ``out`` (module docstring); returns it.

    Everything is checked (hyperparameters, env kwargs, wrappers, device, the model built in
    memory) before the first file is written. With ``resume=True`` the run in ``out`` continues
    from its newest model that loads with its own ``config.yml`` (the other options must then be
    left at their defaults). ``eval_freq`` and ``checkpoint_freq`` count env steps of the whole
    vector env. ``residual_scale`` (N m), ``observation`` (``"error"``, ``"integral"``) and
    ``error_reward`` (a weight) are the practitioner's options (docs/rl.md)."""
    import gymnasium as gym
    import softrigid.envs  # noqa: F401  (registers the ids)
    from softrigid.controllers.sb3_agent import algorithm_class
    from stable_baselines3.common.vec_env import VecNormalize

    from .run_record import package_versions, write_run_record

    started_wall = time.perf_counter()
    started_at = datetime.datetime.now(datetime.timezone.utc)
    out = pathlib.Path(out)
    algo = algo.lower()
    ran_on = _check_device(device)
    if env_id not in gym.registry:
        raise TrainError(f"{env_id!r} is not a registered env id; see `softrigid list`")
    check_train_env_id(env_id, error=TrainError)
    # the evaluation env is a vector env of eval_episodes copies: bounded as evaluate's episodes
    check_number(
        "eval_episodes", eval_episodes, low=1, high=MAX_EPISODES, integer=True, error=TrainError
    )
    for key, value in (("eval_freq", eval_freq), ("checkpoint_freq", checkpoint_freq)):
        if value is not None:
            check_number(key, value, low=1, integer=True, error=TrainError)
    cls = algorithm_class(algo)
    if resume:
        try:
            config = yaml.safe_load((out / "config.yml").read_text(encoding="utf-8"))
            missing = [k for k in RESUME_KEYS if not isinstance(config, dict) or k not in config]
            if missing:  # was "(KeyError: 'env_id')"
                raise TrainError(
                    f"--resume {out}: its config.yml lacks {', '.join(missing)}; expected the "
                    f"config.yml softrigid train writes (keys {', '.join(RESUME_KEYS)}, ...)"
                )
            env_id, algo, seed = config["env_id"], config["algo"], int(config["seed"])
            resolved = config["resolved"]
            resolved["env_wrapper"] = [tuple(w) for w in resolved["env_wrapper"]]
        except (OSError, yaml.YAMLError, UnicodeDecodeError, KeyError, TypeError) as err:
            raise TrainError(
                f"--resume {out}: its config.yml cannot be read as a softrigid train "
                f"configuration ({type(err).__name__}: {err})"
            ) from None
        cls = algorithm_class(algo)
        if timesteps is not None:
            resolved["n_timesteps"] = int(timesteps)
        entry = config.get("hyperparams", {})
    else:
        entry = load_hyperparams(algo, env_id, hyperparams)
        resolved = resolve_hyperparams(
            entry,
            overrides=overrides,
            timesteps=timesteps,
            n_envs=n_envs,
            env_kwargs=env_kwargs,
            residual=residual,
            randomize=randomize,
            residual_scale=residual_scale,
            observation=observation,
            error_reward=error_reward,
        )
    n_timesteps = int(resolved["n_timesteps"])
    if resume:
        check_algo_kwargs(cls, resolved["algo_kwargs"])
        complete = resume_complete(out, timesteps)
        if complete is not None:  # nothing to train: every file stays as it is
            _note(complete_message(out, *complete))
            return out
    # before n_envs copies of the env are made; a resumed run's length is checked on what
    # remains, once its model is loaded
    check_config(cls, resolved, run_length=not resume)
    # Everything below builds in memory: an unknown env kwarg, a bad wrapper argument, a
    # hyperparameter the algorithm refuses all fail here, before the run folder holds a file.
    try:
        train_env = make_train_env(env_id, resolved, seed)
    except TrainError:
        raise
    except (TypeError, ValueError, KeyError) as err:
        # no wrapper list: the options add theirs (the randomization, the residual, the
        # rescaling) under class paths the user never wrote, and a wrapper's own error names it
        text = " ".join(str(err).split())
        # gymnasium's suffix repeats the kwargs, which the message gives already
        text = text.split(" was raised from the environment creator")[0]
        given = _options_given(
            hyperparams=hyperparams,
            env_kwargs=env_kwargs,
            randomize=randomize,
            residual=residual,
            residual_scale=residual_scale,
            observation=observation,
            error_reward=error_reward,
        )
        # the options the user gave, not the zoo entry's env_kwargs they never wrote
        where = given or f"from env_kwargs={resolved['env_kwargs']}"
        raise TrainError(f"the training env cannot be made with {where}: {text}") from None
    normalize = resolved["normalize"]
    vecnorm = None
    algo_kwargs = _algo_kwargs(resolved["algo_kwargs"])
    if normalize:
        norm_kwargs = dict(normalize) if isinstance(normalize, dict) else {}
        if "gamma" in algo_kwargs:
            norm_kwargs.setdefault("gamma", algo_kwargs["gamma"])
        try:
            train_env = vecnorm = VecNormalize(train_env, **norm_kwargs)
        except TypeError as err:
            raise TrainError(f"normalize={normalize!r}: {err}") from None
    # evaluation on the nominal plant and the env's reward: without the training-only wrappers
    nominal = {
        **resolved,
        "env_wrapper": [w for w in resolved["env_wrapper"] if w[0] not in _TRAINING_ONLY],
    }
    eval_env = make_train_env(env_id, nominal, EVAL_SEED, n_envs=eval_episodes)
    if normalize:
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    w_error = float(resolved["env_kwargs"].get("reward_weights", {}).get("error", 1.0))
    initial = 0
    if resume:
        model = None
        for steps, path, stats in resume_candidates(out):
            try:
                loaded_model = cls.load(str(path), env=train_env, device=ran_on)
                if vecnorm is not None:
                    if stats is None:
                        raise ValueError("its VecNormalize statistics are missing")
                    loaded = VecNormalize.load(str(stats), train_env.venv)
                    vecnorm.obs_rms, vecnorm.ret_rms = loaded.obs_rms, loaded.ret_rms
            except Exception as err:  # a file that does not load: the next newest
                _note(f"--resume: skipped {path} ({steps} steps): {type(err).__name__}: {err}")
                continue
            model = loaded_model
            _note(f"--resume: continuing from {path} ({steps} steps)")
            break
        if model is None:
            # the files resume reads (best_model.zip is not one: it is the best evaluation's
            # model, not the run's last state), each that is there named as not loading
            tried = [out / "model.zip", *sorted((out / "checkpoints").glob("step-*.zip"))]
            skipped = [str(p.relative_to(out)) for p in tried if p.exists()]
            best = (out / "best_model.zip").is_file()
            raise TrainError(
                f"--resume {out}: no checkpoint and no model.zip that loads"
                + (f" (unreadable: {', '.join(skipped)})" if skipped else "")
                + (
                    "; best_model.zip is there but is not resumed from (the best evaluation's "
                    "model, not the run's last state): copy it to model.zip to continue from it"
                    if best
                    else ""
                )
            )
        initial = int(model.num_timesteps)
    else:
        try:
            model = cls(env=train_env, seed=seed, device=ran_on, verbose=0, **algo_kwargs)
        except (TypeError, ValueError, AssertionError) as err:
            raise TrainError(f"{cls.__name__} refuses these hyperparameters: {err}") from None
    remaining = max(n_timesteps - initial, 0)
    if resume and remaining:
        check_run_length(cls, algo_kwargs, resolved["n_envs"], remaining)
    will_run = run_length(cls, algo_kwargs, resolved["n_envs"], remaining) if remaining else 0
    if will_run != remaining:
        _note(
            f"{remaining} steps asked; {cls.__name__} collects whole rollouts, so {will_run} will "
            "run"
        )
    # ----- the run folder: nothing was written before this line
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        config = {
            "env_id": env_id,
            "algo": algo,
            "seed": int(seed),
            "device": ran_on,
            "device_requested": device,
            "hyperparams_file": _portable(hyperparams or CONFIG_DIR / f"{algo}.yml"),
            "hyperparams": entry,
            "overrides": dict(overrides or {}),
            "resolved": {**resolved, "env_wrapper": [list(w) for w in resolved["env_wrapper"]]},
            "versions": package_versions(),
        }
        (out / "config.yml").write_text(
            "# softrigid train: the resolved configuration of this run\n"
            + yaml.safe_dump(_plain(config), sort_keys=False)
        )
    _attach_monitor(train_env, out / "monitor.csv", append=resume)
    model.set_logger(_logger(out, append=resume))
    unit = rollout_size(cls, algo_kwargs, resolved["n_envs"])
    # by default ten evaluations a run, but none inside a rollout: each costs eval_episodes whole
    # episodes, as much as a short run's training
    every = int(eval_freq or max(will_run // 10, unit))
    callbacks = [
        _eval_callback(out, eval_env, every, eval_episodes, vecnorm, w_error),
        _checkpoint_callback(out, int(checkpoint_freq or max(will_run // 4, unit, 1)), vecnorm),
    ]
    if progress:
        callbacks.append(_progress_callback(initial + will_run, initial))
    interrupted = ""
    with _signals_as_interrupt() as caught:
        try:
            if remaining:
                model.learn(remaining, callback=callbacks, reset_num_timesteps=not resume)
        except KeyboardInterrupt:  # Ctrl-C, SIGTERM, SIGHUP: keep what was learned
            interrupted = caught[-1] if caught else "SIGINT"
        finally:
            if vecnorm is not None:
                save_stats(vecnorm, out / "vecnormalize.pkl")
            save_model(model, out / "model.zip")
        if not interrupted and remaining and callbacks[0].last_step != model.num_timesteps:
            try:
                callbacks[0].evaluate()  # the curve ends at the final model
            except KeyboardInterrupt:
                interrupted = caught[-1] if caught else "SIGINT"
    plot_training(out)
    write_run_record(
        out,
        "train",
        argv=argv,
        env_id=env_id,
        env_kwargs=resolved["env_kwargs"],
        gains=None,
        seed=seed,
        seeds=[EVAL_SEED + i for i in range(eval_episodes)],
        args={
            "algo": algo,
            "timesteps": n_timesteps,
            "n_envs": resolved["n_envs"],
            "device": ran_on,
            "residual": residual,
            "residual_scale": residual_scale,
            "observation": list(observation or []),
            "error_reward": error_reward,
            "randomize": dict(randomize or {}),
            "resume": resume,
            "interrupted": bool(interrupted),
            "signal": interrupted or None,
            "trained_timesteps": int(model.num_timesteps),
            "evaluations": callbacks[0].count,
            "wall_time_s": round(time.perf_counter() - started_wall, 3),
        },
        outputs=sorted(p for p in out.iterdir() if p.is_file()),
        started=started_at,
    )
    train_env.close()
    eval_env.close()
    if interrupted:
        raise KeyboardInterrupt(
            f"training interrupted ({interrupted}) at {model.num_timesteps} steps; saved {out}"
        )
    return out


def _logger(out: pathlib.Path, append: bool = False) -> Any:
    """SB3's logger of the run: ``progress.csv`` (appended to on ``--resume``: SB3's own CSV
    writer truncates the file it opens, which lost a resumed run's history) and TensorBoard's
    event files when TensorBoard is installed."""
    from stable_baselines3.common.logger import CSVOutputFormat, Logger, make_output_format

    class AppendingCSV(CSVOutputFormat):
        """SB3's CSV writer on a file that may hold rows already: its header gives the keys,
        and rows are added after them (a new key rewrites the file with it, as SB3 does)."""

        def __init__(self, filename: pathlib.Path) -> None:
            if not filename.is_file() or filename.stat().st_size == 0:
                super().__init__(str(filename))
                return
            self.file = open(filename, "r+")  # noqa: SIM115 - closed by the logger
            header = self.file.readline().rstrip("\n")
            self.keys = header.split(",") if header else []
            self.separator, self.quotechar = ",", '"'
            self.file.seek(0, os.SEEK_END)

    csv_format = (
        AppendingCSV(out / "progress.csv") if append else CSVOutputFormat(str(out / "progress.csv"))
    )
    formats = [csv_format]
    import importlib.util

    if importlib.util.find_spec("tensorboard") is not None:
        formats.append(make_output_format("tensorboard", str(out)))
    return Logger(str(out), formats)


def _attach_monitor(venv: Any, path: pathlib.Path, append: bool = False) -> None:
    """Give the VecMonitor under ``venv`` its ``monitor.csv`` (made without one, so that nothing
    is written before every check passed)."""
    from stable_baselines3.common.monitor import ResultsWriter
    from stable_baselines3.common.vec_env import VecMonitor

    monitor = venv
    while not isinstance(monitor, VecMonitor):
        monitor = monitor.venv
    header = {"t_start": monitor.t_start, "env_id": "softrigid"}
    monitor.results_writer = ResultsWriter(str(path), header=header, override_existing=not append)


def _portable(path: str | pathlib.Path) -> str:
    """A path as a committed config may hold it: relative to the repository when inside it (a
    shipped file is named ``experiments/config/ppo.yml``, not by this machine's absolute path)."""
    p = pathlib.Path(path).resolve()
    root = CONFIG_DIR.parent.parent.resolve()
    try:
        return str(p.relative_to(root))
    except ValueError:
        return str(path)


def plot_training(out: pathlib.Path) -> pathlib.Path | None:
    """``training.png``: evaluation return and final error against training steps."""
    path = out / "evaluations.csv"
    if not path.exists():
        return None
    rows = list(csv.DictReader(path.open()))
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [int(r["timesteps"]) for r in rows]
    fig, (a, b) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    a.plot(steps, [float(r["mean_return"]) for r in rows], "o-")
    a.set_ylabel("mean return")
    b.plot(steps, [float(r["final_error"]) for r in rows], "o-", color="C1")
    b.set_ylabel("final error")
    b.set_yscale("log")
    b.set_xlabel("training steps")
    fig.suptitle(f"evaluation on seeds {EVAL_SEED}..: deterministic policy")
    fig.tight_layout()
    png = out / "training.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return png


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.generic,)):
        return value.item()
    if isinstance(value, pathlib.Path):
        return str(value)
    return value


# --------------------------------------------------------------------------- committed agents
def export_agent(
    run: str | pathlib.Path,
    root: str | pathlib.Path,
    *,
    model: str = "model.zip",
) -> pathlib.Path:
    """Copy the run ``run`` into rl-baselines3-zoo's layout under ``root``:
    ``root/ALGO/ENV_N/ENV.zip`` (the run's ``model``, by default its final model: the one kept
    without a selection on few episodes), ``ENV/vecnormalize.pkl`` (that model's statistics),
    ``ENV/config.yml`` and ``ENV/args.yml`` as the zoo writes them (so ``python -m
    rl_zoo3.enjoy --gym-packages softrigid.envs -f ROOT`` plays it), and the run's own
    ``config.yml``, ``run.yml``, ``evaluations.csv``, ``training.png`` (``sb3:`` reads them).
    ``N`` is the next free number. Absolute paths of this machine are not copied."""
    import shutil

    run = pathlib.Path(run)
    config = yaml.safe_load((run / "config.yml").read_text(encoding="utf-8"))
    env_name = str(config["env_id"]).replace("/", "-")
    algo_dir = pathlib.Path(root) / config["algo"]
    algo_dir.mkdir(parents=True, exist_ok=True)
    taken = [int(p.name.rsplit("_", 1)[1]) for p in algo_dir.glob(f"{env_name}_*")]
    dest = algo_dir / f"{env_name}_{max(taken, default=0) + 1}"
    (dest / env_name).mkdir(parents=True)
    source = run / model
    if saved_steps(source) is None:
        raise TrainError(f"{source} is not a readable model")
    shutil.copyfile(source, dest / f"{env_name}.zip")
    stats = {
        "model.zip": run / "vecnormalize.pkl",
        "best_model.zip": run / "best_vecnormalize.pkl",
    }.get(model, source.with_name(f"{source.stem}-vecnormalize.pkl"))
    resolved = config["resolved"]
    if resolved.get("normalize"):
        shutil.copyfile(stats, dest / env_name / "vecnormalize.pkl")
    zoo = dict(resolved["algo_kwargs"])
    zoo.update(
        n_envs=resolved["n_envs"],
        n_timesteps=resolved["n_timesteps"],
        normalize=resolved["normalize"],
        env_kwargs=resolved["env_kwargs"],
        env_wrapper=[{name: kwargs} for name, kwargs in resolved["env_wrapper"]],
    )
    (dest / env_name / "config.yml").write_text(yaml.safe_dump(_plain(zoo), sort_keys=True))
    args = {"algo": config["algo"], "env": config["env_id"], "seed": config["seed"]}
    args["env_kwargs"] = resolved["env_kwargs"]
    (dest / env_name / "args.yml").write_text(yaml.safe_dump(_plain(args), sort_keys=True))
    for name in ("config.yml", "evaluations.csv", "training.png"):
        if (run / name).is_file():
            shutil.copyfile(run / name, dest / name)
    record = run / "run.yml"
    if record.is_file():
        import re

        repo = str(CONFIG_DIR.parent.parent.resolve())
        swaps = {
            str(run.resolve()): _portable(dest),
            str(run.resolve().parent): _portable(dest.parent),
            repo + "/": "",
        }
        pattern = re.compile("|".join(re.escape(k) for k in sorted(swaps, key=len, reverse=True)))
        text = record.read_text(encoding="utf-8")
        # the working folder first (the swaps below would make a run's parent folder look like
        # the agents' folder): the repository is ".", anywhere else no path a user has
        text = re.sub(
            r"^cwd: (.*)$",
            lambda m: "cwd: ." if m.group(1) == repo else "cwd: (a folder outside the repository)",
            text,
            flags=re.MULTILINE,
        )
        text = pattern.sub(lambda m: swaps[m.group(0)], text)
        (dest / "run.yml").write_text(text)
    (dest / "selected.txt").write_text(
        f"{env_name}.zip is {model} of the run ({saved_steps(source)} steps): "
        "the final model, no selection on evaluation episodes\n"
        if model == "model.zip"
        else f"{env_name}.zip is {model} of the run ({saved_steps(source)} steps)\n"
    )
    return dest
