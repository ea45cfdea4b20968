"""A trained stable-baselines3 agent as a :class:`~softrigid.controllers.policy.Policy`.

:class:`SB3Agent` wraps a loaded SB3 model so that it runs wherever a controller runs (``evaluate``,
batched or single): it applies the saved ``VecNormalize`` observation statistics, asks the model for a
deterministic action, and maps it from the model's action space (usually ``[-1, 1]``, Gymnasium's
``RescaleAction``) back to the env's torques in N m; with a residual ``base`` policy the agent's torque
is added to the base controller's, as in training.

Loading an SB3 ``.zip`` runs pickle (SB3 stores its objects that way), and so does loading
``vecnormalize.pkl``: load only files you trust. Nothing here reads a path the user did not give.
stable-baselines3 is imported only when an agent is loaded (the ``rl`` extra).
"""

from __future__ import annotations

import json
import pathlib
import pickle
import zipfile
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .policy import ObservationLayout, Policy

__all__ = [
    "SB3Agent",
    "ALGORITHMS",
    "algorithm_of",
    "algorithm_class",
    "agent_path",
    "committed_agents",
    "split_agent_spec",
    "AgentNotFoundError",
    "MissingAgentPathError",
    "AgentSpecError",
    "UnknownAlgorithmError",
]

#: Algorithm names accepted, and where their class lives.
ALGORITHMS = {
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "a2c": "stable_baselines3:A2C",
    "ddpg": "stable_baselines3:DDPG",
    "tqc": "sb3_contrib:TQC",
    "recurrentppo": "sb3_contrib:RecurrentPPO",
}


#: The class names, as messages give them.
_NAMES = {k: v.split(":")[1] for k, v in ALGORITHMS.items()}


def _algorithm_key(algo: str) -> str:
    """``algo`` as a key of :data:`ALGORITHMS` (``PPO``, ``recurrent-ppo`` too); a ValueError
    naming the accepted ones otherwise."""
    key = str(algo).lower().replace("-", "").replace("_", "")
    if key not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of: {', '.join(ALGORITHMS)}")
    return key


def algorithm_class(algo: str) -> Any:
    """The SB3 (or sb3-contrib) class of ``algo`` (a name of :data:`ALGORITHMS`)."""
    import importlib

    try:
        key = _algorithm_key(algo)
    except ValueError:
        raise ValueError(
            f"algorithm {algo!r} is not known; choose one of: {', '.join(ALGORITHMS)}"
        ) from None
    module, name = ALGORITHMS[key].split(":")
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError as err:
        extra = "sb3-contrib" if module == "sb3_contrib" else "stable-baselines3 (the rl extra)"
        raise ImportError(f"algorithm {algo!r} needs {extra}: pip install {extra}") from err


def _model_data(path: pathlib.Path) -> dict[str, Any]:
    """The ``data`` entry of an SB3 model file (JSON: its class, hyperparameters, spaces); a
    ValueError saying the file is not one (not a zip, truncated, another zip) otherwise."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data").decode("utf-8"))
            broken = zf.testzip()  # a member whose bytes do not match its CRC: cut short
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(
            f"{path} is not a stable-baselines3 model file (.zip): "
            f"{type(err).__name__}: {' '.join(str(err).split())}"
        ) from None
    if broken is not None or not isinstance(data, dict):
        raise ValueError(
            f"{path} is not a stable-baselines3 model file (.zip): "
            + (f"its member {broken!r} is damaged" if broken else "its data is not a mapping")
        )
    return data


def _saved_algorithm(
    zip_path: pathlib.Path, data: dict[str, Any], run: dict[str, Any] | None
) -> tuple[str | None, str]:
    """Which algorithm trained the model and where that is said: the run's ``config.yml``
    (``softrigid train``'s ``algo``), else the zip's own ``data``; ``(None, "")`` when neither
    tells."""
    if run is not None and run.get("algo"):
        try:
            return _algorithm_key(run["algo"]), "config.yml"
        except ValueError:
            pass
    try:
        return _algorithm_from_data(zip_path, data), "the zip's own data"
    except ValueError:
        return None, ""


def algorithm_of(zip_path: str | pathlib.Path) -> str:
    """The algorithm that saved ``zip_path``, read from the file's ``data`` (its policy class and
    the hyperparameters only one algorithm has); raises ValueError when it cannot tell."""
    path = pathlib.Path(zip_path)
    return _algorithm_from_data(path, _model_data(path))


def _algorithm_from_data(path: pathlib.Path, data: dict[str, Any]) -> str:
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if "ppo_recurrent" in module:
        return "recurrentppo"
    if "tqc" in module:
        return "tqc"
    for name in ("sac", "td3", "ddpg"):
        if f".{name}." in module:
            return "td3" if name == "td3" and "policy_delay" in data else name
    if "clip_range" in data or "n_epochs" in data:
        return "ppo"
    if "n_steps" in data:
        return "a2c"
    raise ValueError(
        f"cannot tell which algorithm saved {path}; name it: sb3:ALGO:{path} (ALGO one of "
        f"{', '.join(ALGORITHMS)})"
    )


class SB3Agent(Policy):
    """A stable-baselines3 model as a policy on an env with ``layout``.

    ``model``: a loaded SB3 algorithm; ``normalizer``: a loaded ``VecNormalize`` (or None) whose
    observation statistics are applied; ``base``: a policy whose action is added (residual RL).
    The action is mapped linearly from the model's action space to ``[-torque_limit,
    torque_limit]`` N m, the limits of the env it was trained on (default: this env's), and then
    clipped to this env's limits.
    """

    def __init__(
        self,
        model: Any,
        layout: ObservationLayout,
        *,
        normalizer: Any = None,
        base: Policy | None = None,
        path: str = "",
        torque_limit: Any = None,
        observation: Any = None,
    ) -> None:
        self.model = model
        self.observation = observation
        self.layout = layout
        self.obs_dim = layout.dim
        self.normalizer = normalizer
        self.base = base
        self.path = path
        low = np.asarray(model.action_space.low, dtype=np.float64)
        high = np.asarray(model.action_space.high, dtype=np.float64)
        limit = np.asarray(layout.torque_limit, dtype=np.float64)
        trained = limit if torque_limit is None else np.asarray(torque_limit, dtype=np.float64)
        if low.shape != (layout.m,):
            raise ValueError(
                f"the agent at {path or 'this model'} acts on {low.shape[0] if low.ndim else 1} "
                f"joint(s); this env has {layout.m} actuator(s)"
            )
        self._a_low, self._a_high, self._limit = low, high, limit
        self._trained = np.broadcast_to(trained, limit.shape)
        space = model.observation_space
        seen = layout.dim if observation is None else observation.dim
        if space.shape != (seen,):
            raise ValueError(
                f"the agent at {path or 'this model'} observes {space.shape}; this env gives "
                f"({seen},)" + ("" if observation is None else f" with {observation.kinds}")
            )

    @classmethod
    def load(
        cls,
        path: str | pathlib.Path,
        env: Any,
        *,
        algo: str | None = None,
        base: Policy | None = None,
        device: str = "cpu",
        torque_limit: Any = None,
    ) -> SB3Agent:
        """Load the agent at ``path`` for ``env``: a run folder of ``softrigid train`` (its
        ``best_model.zip`` with ``best_vecnormalize.pkl``, else ``model.zip`` with
        ``vecnormalize.pkl``), a folder in rl-baselines3-zoo's layout (``ENV.zip`` with
        ``ENV/vecnormalize.pkl``), a ``.zip`` (with its own statistics: ``step-N.zip`` takes
        ``step-N-vecnormalize.pkl``, the zoo's ``ENV.zip`` ``ENV/vecnormalize.pkl``), or the name
        of a committed agent (:func:`agent_path`). The run's ``config.yml`` gives the residual
        scale and the agent's observation (the integral of the error, ...).

        Refused, rather than run silently wrong: a ``config.yml`` that cannot be read, a run
        whose config normalizes observations but whose statistics are missing."""
        p = agent_path(path)
        zip_path = _model_file(p)
        data = _model_data(zip_path)  # first: a truncated or foreign file is named as such
        stats = _stats_file(zip_path)
        run = _run_config(p if p.is_dir() else zip_path.parent)
        saved, source = _saved_algorithm(zip_path, data, run)
        if algo is not None:
            algo = _algorithm_key(algo)
            if saved is not None and saved != algo and {saved, algo} != {"td3", "ddpg"}:
                raise ValueError(
                    f"sb3:{algo}:{path}: the run is {_NAMES.get(saved, saved)} ({source}), not "
                    f"{_NAMES.get(algo, algo)}; give sb3:{path} (the algorithm is read from the "
                    f"run) or sb3:{saved}:{path}"
                )
        if run is not None and run.get("normalize") and stats is None:
            raise ValueError(
                f"{zip_path}: its config says normalize: {run['normalize']!r} but no statistics "
                f"file was found (looked for {', '.join(str(c) for c in _stats_candidates(zip_path))}); "
                "the agent would see unnormalized observations"
            )
        algo = algo or saved or algorithm_of(zip_path)
        model = algorithm_class(algo).load(str(zip_path), device=device)
        normalizer = None
        if stats is not None:
            with stats.open("rb") as f:
                normalizer = pickle.load(f)
        layout = ObservationLayout.from_env(env)
        observation = None
        if run is not None:
            wrappers = dict((str(n), dict(k or {})) for n, k in run.get("env_wrapper", []))
            kw = wrappers.get(_W + "AgentObservation")
            if kw is not None:
                from softrigid.experiments.rl_wrappers import ObservationTransform

                observation = ObservationTransform(layout, **kw)
            scale = wrappers.get(_W + "ResidualAction", {}).get("scale")
            if scale is not None:
                torque_limit = float(scale)
        return cls(
            model,
            layout,
            normalizer=normalizer,
            base=base,
            path=str(zip_path),
            torque_limit=torque_limit,
            observation=observation,
        )

    def _act(self, obs: NDArray[np.float64]) -> NDArray[np.float64]:
        x = obs if self.observation is None else self.observation(obs)
        if self.normalizer is not None:
            x = self.normalizer.normalize_obs(x.astype(np.float32)).astype(obs.dtype)
        x = x.astype(self.model.observation_space.dtype, copy=False)
        a, _ = self.model.predict(x, deterministic=True)
        a = np.clip(
            np.asarray(a, dtype=np.float64).reshape(obs.shape[0], -1), self._a_low, self._a_high
        )
        # from the model's space to torques: [low, high] -> [-limit, limit] of the training env
        lim = self._trained
        tau = -lim + (a - self._a_low) * (2 * lim) / (self._a_high - self._a_low)
        if self.base is not None:
            tau = tau + self.base._act(obs)
        return np.clip(tau, -self._limit, self._limit)

    def _reset_rows(self, rows: NDArray | None, batch_size: int) -> None:
        if self.base is not None:
            self.base._reset_rows(rows, batch_size)
        if self.observation is not None:
            self.observation.reset(rows, batch_size if rows is not None else None)


# ------------------------------------------------------------------------------- finding files
_W = "softrigid.experiments.rl_wrappers."
#: The committed agents, shipped as package data (``softrigid/experiments/agents``).
AGENTS_PACKAGE = "softrigid.experiments"


def committed_agents() -> dict[str, pathlib.Path]:
    """The committed agents by name: ``finger-ppo`` style folders, and the rl-baselines3-zoo
    layout ``ALGO/ENV_N`` (named ``ALGO/ENV_N``), found through ``importlib.resources`` so an
    installed wheel finds them too."""
    import importlib.resources

    root = pathlib.Path(str(importlib.resources.files(AGENTS_PACKAGE) / "agents"))
    found: dict[str, pathlib.Path] = {}
    if not root.is_dir():
        return found
    for folder in sorted(root.iterdir()):
        if not folder.is_dir():
            continue
        if any(folder.glob("*.zip")):
            found[folder.name] = folder
        for run in sorted(folder.iterdir()):
            if run.is_dir() and any(run.glob("*.zip")):
                found[f"{folder.name}/{run.name}"] = run
    return found


def agent_path(path: str | pathlib.Path) -> pathlib.Path:
    """``path`` itself when it exists, else the committed agent of that name
    (:func:`committed_agents`: ``finger-ppo``, ``ppo/softrigid-Finger-v0_1``); a clear error
    naming both otherwise."""
    p = pathlib.Path(path)
    if p.exists():
        return p
    agents = committed_agents()
    if str(path) in agents:
        return agents[str(path)]
    raise AgentNotFoundError(
        p,
        f"{p} does not exist and is not a committed agent; expected a run folder, a .zip model "
        f"file or one of: {', '.join(agents) or '(none installed)'}",
    )


class AgentNotFoundError(ValueError):
    """An ``sb3:`` path that is neither a file, a folder nor a committed agent
    (:func:`agent_path`); ``path``: the path as given."""

    def __init__(self, path: pathlib.Path, message: str) -> None:
        super().__init__(message)
        self.path = path


class AgentSpecError(ValueError):
    """An ``sb3:`` spec that is malformed whatever the files on disk (callers turn it into a usage
    error: experiments/evaluate.py ``parse_agent_spec``)."""


class UnknownAlgorithmError(AgentSpecError):
    """``sb3:ALGO:PATH`` names an algorithm that is not one of :data:`ALGORITHMS`."""


class MissingAgentPathError(AgentSpecError):
    """``sb3:`` or ``sb3:ALGO:`` with an empty path (which would load ``./model.zip``)."""


def split_agent_spec(spec: str) -> tuple[str | None, pathlib.Path]:
    """``sb3:PATH``, ``sb3:ALGO:PATH`` or ``sb3:NAME`` as ``(algorithm key or None, path)``
    (:func:`agent_path`: a committed agent's name becomes its folder). A ValueError naming the
    algorithm when ``ALGO`` is not one of :data:`ALGORITHMS` (``sb3:bogus:RUN`` is an unknown
    algorithm, not a missing path ``bogus:RUN``), or the path when it is neither a file, a
    folder nor a committed agent."""
    rest = spec[len("sb3:") :] if spec.startswith("sb3:") else spec
    accepted = "expected sb3:PATH, sb3:ALGO:PATH or sb3:NAME (a committed agent)"
    if not rest.strip():
        # an empty path is "." to pathlib: a model.zip in the working folder would be evaluated
        raise MissingAgentPathError(f"{spec!r}: sb3: needs a path; {accepted}")
    head, sep, tail = rest.partition(":")
    if sep and not pathlib.Path(rest).exists():
        try:
            algo = _algorithm_key(head)
        except ValueError:
            if pathlib.Path(tail).exists() or tail in committed_agents():
                raise UnknownAlgorithmError(
                    f"sb3:{rest}: unknown algorithm {head!r}; choose one of: "
                    f"{', '.join(ALGORITHMS)} (or sb3:{tail}: the algorithm is read from the run)"
                ) from None
        else:
            if not tail.strip():
                raise MissingAgentPathError(f"{spec!r}: sb3:{head}: needs a path; {accepted}")
            return algo, agent_path(tail)
    return None, agent_path(rest)


def _model_file(p: pathlib.Path) -> pathlib.Path:
    if p.is_file():
        return p
    # the best model of the run's periodic evaluation (fixed seeds 10000..), as the zoo's
    # --load-best; name the file (PATH/model.zip) for the final one
    for name in ("best_model.zip", "model.zip"):
        if (p / name).is_file():
            return p / name
    zoo = sorted(z for z in p.glob("*.zip") if (p / z.stem).is_dir())  # the zoo's ENV.zip
    if zoo:
        return zoo[0]
    raise ValueError(
        f"{p} holds no model.zip, best_model.zip or ENV.zip (rl-zoo3's layout); expected a run "
        "folder"
    )


def _stats_candidates(zip_path: pathlib.Path) -> list[pathlib.Path]:
    """Where a model's own ``VecNormalize`` statistics are, its own first: a checkpoint's
    ``step-N-vecnormalize.pkl``, the best model's ``best_vecnormalize.pkl``, the zoo's
    ``rl_model_vecnormalize_N_steps.pkl`` and ``ENV/vecnormalize.pkl``, then
    ``vecnormalize.pkl`` beside a final ``model.zip``."""
    folder, stem = zip_path.parent, zip_path.stem
    out = [folder / f"{stem}-vecnormalize.pkl"]
    if stem == "best_model":
        out.append(folder / "best_vecnormalize.pkl")
    if stem.startswith("rl_model_") and stem.endswith("_steps"):
        out.append(folder / f"rl_model_vecnormalize_{stem[len('rl_model_') :]}.pkl")
    out.append(folder / stem / "vecnormalize.pkl")
    if stem == "model" or not (stem.startswith("step-") or stem == "best_model"):
        out.append(folder / "vecnormalize.pkl")
    return out


def _stats_file(zip_path: pathlib.Path) -> pathlib.Path | None:
    return next((c for c in _stats_candidates(zip_path) if c.is_file()), None)


def _run_config(folder: pathlib.Path) -> dict[str, Any] | None:
    """What loading needs from the config beside a model: ``{"normalize", "env_wrapper"}`` from
    a ``softrigid train`` ``config.yml`` (the run folder, or the parent of ``checkpoints/``) or
    from rl-baselines3-zoo's ``ENV/config.yml``; None when there is none. A ``config.yml`` that
    is not readable YAML is an error: the agent's normalization and wrappers are in it."""
    import yaml

    places = [folder / "config.yml"]
    if folder.name == "checkpoints":
        places.insert(0, folder.parent / "config.yml")
    places += sorted(folder.glob("*/config.yml"))
    for config in places:
        if not config.is_file():
            continue
        try:
            data = yaml.safe_load(config.read_text(encoding="utf-8"))
        except (yaml.YAMLError, UnicodeDecodeError, OSError) as err:
            raise ValueError(
                f"{config} cannot be read ({type(err).__name__}: {' '.join(str(err).split())}); "
                "it says how the agent was trained (normalization, wrappers): fix or remove it"
            ) from None
        if isinstance(data, dict) and isinstance(data.get("resolved"), dict):
            r = data["resolved"]
            return {
                "normalize": r.get("normalize", False),
                "env_wrapper": r.get("env_wrapper", []),
                "algo": data.get("algo"),
            }
        if isinstance(data, dict) and "normalize" in data:  # the zoo's ENV/config.yml
            wrappers = data.get("env_wrapper") or []
            items = []
            for w in wrappers if isinstance(wrappers, list) else [wrappers]:
                items.append(next(iter(w.items())) if isinstance(w, dict) else (w, {}))
            return {"normalize": data.get("normalize"), "env_wrapper": items}
        if data is not None and not isinstance(data, dict):
            raise ValueError(f"{config} is not a mapping; expected a run's config.yml")
    return None
