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
DIR`` continues from the last checkpoint with the run's own config.
"""

from __future__ import annotations

import csv
import datetime
import importlib
import math
import pathlib
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import yaml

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
_VECTOR_WRAPPERS = {
    "gymnasium.wrappers.RescaleAction",
    "softrigid.experiments.rl_wrappers.ResidualAction",
}
_ZOO_KEYS = ("n_envs", "n_timesteps", "normalize", "env_kwargs", "env_wrapper", "frame_stack")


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
        table = yaml.safe_load(file.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise TrainError(f"{file} is not valid YAML: {err}") from err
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
    """``--set key=value`` items, each value read as YAML (``lin_1e-3``, ``0.99``, ``[64, 64]``)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise TrainError(f"--set {item!r}: expected KEY=VALUE")
        try:
            out[key] = yaml.safe_load(value)
        except yaml.YAMLError as err:
            raise TrainError(f"--set {item!r}: the value is not valid YAML: {err}") from err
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
        else:
            raise TrainError(
                f"env_wrapper entry {item!r}: expected module.Class or {{module.Class: kwargs}}"
            )
    return out


def _import(name: str) -> Any:
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as err:
        raise TrainError(f"env_wrapper {name!r} cannot be imported: {err}") from err


def resolve_hyperparams(
    entry: Mapping[str, Any],
    *,
    overrides: Mapping[str, Any] | None = None,
    timesteps: int | None = None,
    n_envs: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    residual: str | None = None,
    randomize: Mapping[str, Any] | None = None,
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
    out: dict[str, Any] = {
        "n_envs": int(n_envs if n_envs is not None else h.get("n_envs", 1)),
        "n_timesteps": int(
            float(timesteps if timesteps is not None else h.get("n_timesteps", 1e5))
        ),
        "normalize": h.get("normalize", False),
        "env_kwargs": {**dict(h.get("env_kwargs") or {}), **dict(env_kwargs or {})},
        "env_wrapper": _wrapper_entries(h.get("env_wrapper")),
    }
    if out["n_envs"] < 1 or out["n_timesteps"] < 1:
        raise TrainError(f"n_envs={out['n_envs']}, n_timesteps={out['n_timesteps']}: expected >= 1")
    wrappers = out["env_wrapper"]
    names = [n for n, _ in wrappers]
    if residual is not None:
        entry_ = ("softrigid.experiments.rl_wrappers.ResidualAction", {"base": residual})
        wrappers = [w for w in wrappers if w[0] != entry_[0]]
        wrappers.insert(0, entry_)  # under the rescaling: the agent's [-1, 1] is a residual torque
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
        from .rl_wrappers import VectorResidualAction
        from .sb3_vec_env import make_native_vec_env

        vector = []
        for name, wkw in wrappers:
            if name.endswith("ResidualAction"):
                vector.append(lambda venv, wkw=wkw: VectorResidualAction(venv, **wkw))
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
        """Every ``every`` steps: deterministic episodes on the fixed seeds, a row in
        ``evaluations.csv``, ``best_model.zip`` (and its statistics) when the return improves."""

        def __init__(self) -> None:
            super().__init__()
            self.best = -math.inf
            self.next_at = every
            self.last_step = -1
            self.path = out / "evaluations.csv"

        def _on_training_start(self) -> None:
            self.next_at = self.num_timesteps + every
            if not self.path.exists():
                self.path.write_text("timesteps,mean_return,final_error,wall_time_s\n")
            else:
                rows = list(csv.DictReader(self.path.open()))
                if rows:
                    self.best = max(float(r["mean_return"]) for r in rows)
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at += every
                self.evaluate()
            return True

        def evaluate(self) -> None:
            if vecnorm is not None:  # the eval env sees the training statistics, frozen
                eval_env.obs_rms = vecnorm.obs_rms
            mean_return, error = evaluate_agent(self.model, eval_env, n_episodes, w_error)
            self.last_step = self.num_timesteps
            with self.path.open("a") as f:
                f.write(
                    f"{self.num_timesteps},{mean_return:.6g},{error:.6g},"
                    f"{time.perf_counter() - self.t0:.3f}\n"
                )
            self.logger.record("eval/mean_return", mean_return)
            self.logger.record("eval/final_error", error)
            if mean_return > self.best:
                self.best = mean_return
                self.model.save(out / "best_model.zip")
                if vecnorm is not None:
                    vecnorm.save(str(out / "best_vecnormalize.pkl"))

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
        """``checkpoints/step-N.zip`` (and ``step-N-vecnormalize.pkl``) every ``every`` steps."""

        def _on_training_start(self) -> None:
            self.next_at = self.num_timesteps + every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at += every
                save_checkpoint(out, self.model, vecnorm)
            return True

    return Checkpoint()


def save_checkpoint(out: pathlib.Path, model: Any, vecnorm: Any) -> pathlib.Path:
    """Save ``checkpoints/step-N.zip`` (and the statistics beside it); returns its path."""
    folder = out / "checkpoints"
    folder.mkdir(exist_ok=True)
    path = folder / f"step-{model.num_timesteps}.zip"
    model.save(path)
    if vecnorm is not None:
        vecnorm.save(str(folder / f"step-{model.num_timesteps}-vecnormalize.pkl"))
    return path


def latest_checkpoint(out: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path | None] | None:
    """The newest checkpoint of a run (``model.zip`` counts when it is newer), or None."""
    candidates = []
    for p in (out / "checkpoints").glob("step-*.zip"):
        try:
            step = int(p.stem.split("-")[1])
        except (IndexError, ValueError):
            continue
        stats = p.with_name(f"{p.stem}-vecnormalize.pkl")
        candidates.append((step, p, stats if stats.exists() else None))
    if not candidates:
        return None
    _, p, stats = max(candidates)
    return p, stats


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
    device: str = "cpu",
    resume: bool = False,
    eval_freq: int | None = None,
    eval_episodes: int = 5,
    checkpoint_freq: int | None = None,
    progress: bool = True,
    argv: Sequence[str] | None = None,
) -> pathlib.Path:
    """Train ``algo`` on ``env_id`` into the run folder ``out`` (module docstring); returns it.

    With ``resume=True`` the run in ``out`` continues from its last checkpoint with its own
    ``config.yml`` (the other options must then be left at their defaults)."""
    import gymnasium as gym
    import softrigid.envs  # noqa: F401  (registers the ids)
    from softrigid.controllers.sb3_agent import algorithm_class
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    from .run_record import package_versions, write_run_record

    started_wall = time.perf_counter()
    started_at = datetime.datetime.now(datetime.timezone.utc)
    out = pathlib.Path(out)
    algo = algo.lower()
    if device not in ("cpu", "cuda", "auto"):
        raise TrainError(f"--device {device!r}: expected cpu, cuda or auto")
    if env_id not in gym.registry:
        raise TrainError(f"{env_id!r} is not a registered env id; see `softrigid list`")
    cls = algorithm_class(algo)
    if resume:
        config = yaml.safe_load((out / "config.yml").read_text(encoding="utf-8"))
        env_id, algo, seed = config["env_id"], config["algo"], int(config["seed"])
        resolved = config["resolved"]
        resolved["env_wrapper"] = [tuple(w) for w in resolved["env_wrapper"]]
        if timesteps is not None:
            resolved["n_timesteps"] = int(timesteps)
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
        )
        _algo_kwargs(resolved["algo_kwargs"])  # refuse a bad expression before the first file
        out.mkdir(parents=True, exist_ok=True)
        config = {
            "env_id": env_id,
            "algo": algo,
            "seed": int(seed),
            "device": device,
            "hyperparams_file": str(hyperparams or CONFIG_DIR / f"{algo}.yml"),
            "hyperparams": entry,
            "overrides": dict(overrides or {}),
            "resolved": {**resolved, "env_wrapper": [list(w) for w in resolved["env_wrapper"]]},
            "versions": package_versions(),
        }
        (out / "config.yml").write_text(
            "# softrigid train: the resolved configuration of this run\n"
            + yaml.safe_dump(_plain(config), sort_keys=False)
        )
    n_timesteps = int(resolved["n_timesteps"])
    train_env = make_train_env(env_id, resolved, seed, monitor_dir=out)
    normalize = resolved["normalize"]
    vecnorm = None
    algo_kwargs = _algo_kwargs(resolved["algo_kwargs"])
    if normalize:
        norm_kwargs = dict(normalize) if isinstance(normalize, dict) else {}
        if "gamma" in algo_kwargs:
            norm_kwargs.setdefault("gamma", algo_kwargs["gamma"])
        train_env = vecnorm = VecNormalize(train_env, **norm_kwargs)
    # evaluation on the nominal plant: the same wrappers but the randomization
    nominal = {
        **resolved,
        "env_wrapper": [
            w for w in resolved["env_wrapper"] if not w[0].endswith("DomainRandomization")
        ],
    }
    eval_env = make_train_env(env_id, nominal, EVAL_SEED, n_envs=eval_episodes)
    if normalize:
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    w_error = float(resolved["env_kwargs"].get("reward_weights", {}).get("error", 1.0))
    tensorboard = importlib.util.find_spec("tensorboard") is not None
    formats = ["csv"] + (["tensorboard"] if tensorboard else [])
    initial = 0
    if resume:
        found = latest_checkpoint(out)
        final = out / "model.zip"
        if found is None and not final.exists():
            raise TrainError(f"--resume {out}: no checkpoint and no model.zip to continue from")
        path, stats = found if found is not None else (final, None)
        if final.exists() and (found is None or final.stat().st_mtime > path.stat().st_mtime):
            path = final
            stats = out / "vecnormalize.pkl" if (out / "vecnormalize.pkl").exists() else stats
        model = cls.load(str(path), env=train_env, device=device)
        if vecnorm is not None and stats is not None:
            loaded = VecNormalize.load(str(stats), train_env.venv)
            vecnorm.obs_rms, vecnorm.ret_rms = loaded.obs_rms, loaded.ret_rms
        initial = int(model.num_timesteps)
    else:
        model = cls(env=train_env, seed=seed, device=device, verbose=0, **algo_kwargs)
    model.set_logger(configure(str(out), formats))
    every = int(eval_freq or max(n_timesteps // 10, 1))
    callbacks = [
        _eval_callback(out, eval_env, every, eval_episodes, vecnorm, w_error),
        _checkpoint_callback(out, int(checkpoint_freq or max(n_timesteps // 4, 1)), vecnorm),
    ]
    if progress:
        callbacks.append(_progress_callback(n_timesteps, initial))
    interrupted = False
    remaining = max(n_timesteps - initial, 0)
    try:
        if remaining:
            model.learn(remaining, callback=callbacks, reset_num_timesteps=not resume)
    except KeyboardInterrupt:  # Ctrl-C: keep what was learned
        interrupted = True
    finally:
        model.save(out / "model.zip")
        if vecnorm is not None:
            vecnorm.save(str(out / "vecnormalize.pkl"))
    if not interrupted and remaining and callbacks[0].last_step != model.num_timesteps:
        callbacks[0].evaluate()  # the curve ends at the final model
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
            "device": device,
            "residual": residual,
            "randomize": dict(randomize or {}),
            "resume": resume,
            "interrupted": interrupted,
            "trained_timesteps": int(model.num_timesteps),
            "wall_time_s": round(time.perf_counter() - started_wall, 3),
        },
        outputs=sorted(p for p in out.iterdir() if p.is_file()),
        started=started_at,
    )
    train_env.close()
    eval_env.close()
    if interrupted:
        raise KeyboardInterrupt(f"training interrupted at {model.num_timesteps} steps; saved {out}")
    return out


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
