"""Evaluation of policies on an env: rollouts, the named metrics, a table, ``metrics.json``, plots.

Every policy runs the same episodes: episode ``i`` is reset with seed ``seed + i`` for each of them.
Metrics (per episode, then the mean over episodes), with ``e = q_a - qbar_a(t)`` in rad:

- ``steady_state_error``: ``|e|`` averaged over the last 10% of the episode (rad);
  ``steady_state_error_per_joint``: the same per actuated joint;
- ``settling_time``: the first time after which ``|e|`` stays within 2% of ``|e(0)|`` (s; null when
  it never settles within the episode);
- ``overshoot``: the largest excursion past the target, as a fraction of the initial error, worst
  joint (regulation);
- ``rms_tracking_error``: ``sqrt(mean |e|^2)`` over the episode (rad);
- ``control_effort``: ``sum |tau|^2 dt`` (N^2 m^2 s); ``max_torque`` (N m); ``return``;
- force task: ``force_error_rel`` ``|F - F_d| / F_d`` and ``force_estimate_error_rel``
  ``|F_est - F| / F`` over the last 10% (``F`` the simulated sensor, ``F_est`` the policy's own
  estimate where it has one).
"""

from __future__ import annotations

import copy
import functools
import importlib.resources
import importlib.util
import json
import math
import pathlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

import gymnasium as gym
import numpy as np
import softrigid.envs  # noqa: F401  (registers the ids)
import yaml
from numpy.typing import NDArray
from softrigid.controllers import (
    CollocatedPD,
    ObservationLayout,
    Policy,
    RandomPolicy,
    SensorlessForcePID,
    ZeroPolicy,
)

from .checks import (
    UsageError,
    check_env_id,
    check_number,
    check_output_dir,
    check_policy_for_env,
    number_problem,
)
from .run_record import json_safe, write_run_record

__all__ = [
    "Trajectory",
    "make_policy",
    "rollout",
    "rollout_vector",
    "episode_metrics",
    "evaluate",
    "POLICY_SPECS",
    "default_gains",
    "policy_gains",
    "EvaluationJob",
    "MAX_EPISODES",
    "GAIN_NAMES",
    "check_evaluation",
    "check_controller",
    "check_policy_gains",
    "gains_used",
    "actuated_count",
    "GAIN_OPTIONS",
    "OUTPUT_NAMES",
    "write_evaluation",
]

POLICY_SPECS = (
    "pd:feedforward",
    "pd:feedback",
    "pd:none",
    "pd:no_kau",
    "force-pid",
    "zero",
    "random",
)

#: the files evaluate writes into its folder (the plots: those of the task)
OUTPUT_NAMES = ("metrics.json", "trajectories.png", "torques.png", "force.png", "run.yml")

GAINS_FILE = "config/gains.yml"  # inside softrigid.experiments, shipped as package data
_FALLBACK_KEY = "default"
_FORCE_ENV = "softrigid/TestbedForce-v0"  # whose gains `force-pid` uses on any env


@functools.lru_cache(maxsize=1)
def _gains_table() -> dict[str, dict[str, Any]]:
    source = importlib.resources.files("softrigid.experiments").joinpath(GAINS_FILE)
    table = yaml.safe_load(source.read_text())
    where = f"softrigid.experiments {GAINS_FILE}"
    if not isinstance(table, dict) or _FALLBACK_KEY not in table:
        raise RuntimeError(
            f"{where}: expected a mapping of env id -> gains with a {_FALLBACK_KEY!r} entry"
        )
    for env_id, gains in table.items():
        if not isinstance(gains, dict) or not all(
            isinstance(v, (int, float, list)) and not isinstance(v, bool) for v in gains.values()
        ):
            raise RuntimeError(
                f"{where}, {env_id}: expected a mapping of gain name -> number or list, got {gains!r}"
            )
    return table


def default_gains(env_id: str) -> dict[str, Any]:
    """The default gains of ``env_id`` from ``config/gains.yml`` (the ``default`` entry, ``K_P =
    1``, ``K_D = 0.5``, for an id it does not list): ``{"K_P": ..., "K_D": ...}`` for the PD
    regulator (N m/rad, N m s/rad; a number or a list, a diagonal), plus ``"K_I"`` for the force
    controller. A fresh copy: change it freely."""
    table = _gains_table()
    return copy.deepcopy(table.get(env_id, table[_FALLBACK_KEY]))


def policy_gains(
    spec: str, env_id: str, gains: dict[str, Any] | None = None
) -> dict[str, Any] | None:
    """The gains policy ``spec`` uses on ``env_id``: the defaults (:func:`default_gains`; the
    force env's for ``force-pid``) overlaid with the ``gains`` that are not None. ``None`` for a
    policy without gains (``zero``, ``random``) or a spec that is not known."""
    if gains is not None and not isinstance(gains, Mapping):  # was "'list' has no attribute"
        raise ValueError(f"gains={gains!r}: expected a mapping such as {{K_P: 1, K_D: 0.1}}")
    given = {k: v for k, v in (gains or {}).items() if v is not None}
    own = ("K_P", "K_D") if spec.startswith("pd:") else ("K_P", "K_I", "K_D")
    unknown = [k for k in given if k not in ("K_P", "K_I", "K_D")]
    if unknown and (spec.startswith("pd:") or spec == "force-pid"):
        # a misspelt KP was dropped without a word, and the default K_P used
        raise ValueError(
            f"gains: unknown name {unknown[0]!r} for {spec}; expected {', '.join(own)}"
        )
    if spec.startswith("pd:"):
        g = default_gains(env_id) | given
        return {"K_P": g["K_P"], "K_D": g["K_D"]}
    if spec == "force-pid":
        g = default_gains(_FORCE_ENV) | given
        return {"K_P": g["K_P"], "K_I": g["K_I"], "K_D": g["K_D"]}
    return None


def make_policy(
    spec: str,
    env: Any,
    gains: dict[str, Any] | None = None,
    seed: int = 0,
    *,
    controller: dict[str, Any] | None = None,
    option: str = "--policy",
) -> Policy:
    """A policy from its command-line ``spec`` (one of ``POLICY_SPECS``) for ``env``; gains as
    :func:`policy_gains` resolves them. ``controller``: the model-based controllers' own model
    where it differs from the plant's, ``{"coupling": name, "model": {param: value}}`` (both
    optional; ``model`` overrides the plant's parameters), as ``CollocatedPD.for_env`` takes it.
    ``option``: how a refusal names where ``spec`` was given (:func:`check_policy_for_env`)."""
    env_id = env.spec.id if getattr(env, "spec", None) is not None else ""
    g = policy_gains(spec, env_id, gains)
    own = {k: v for k, v in (controller or {}).items() if v is not None}
    if spec.startswith("pd:"):
        compensation = spec[3:]
        return CollocatedPD.for_env(
            env, K_P=g["K_P"], K_D=g["K_D"], compensation=compensation, **own
        )
    if spec == "force-pid":
        if ObservationLayout.from_env(env).task != "force":
            # the message: which envs it serves
            check_policy_for_env(spec, env_id or "this env", option=option)
        return SensorlessForcePID.for_env(env, K_P=g["K_P"], K_I=g["K_I"], K_D=g["K_D"], **own)
    if spec == "zero":
        return ZeroPolicy.for_env(env)
    if spec == "random":
        return RandomPolicy.for_env(env, seed=seed)
    if spec.startswith("sb3:"):
        return load_agent(spec, env, gains)
    raise ValueError(f"policy {spec!r} is not known; choose one of: {', '.join(POLICY_SPECS)}")


def parse_agent_spec(spec: str) -> tuple[str | None, pathlib.Path]:
    """``sb3:PATH``, ``sb3:ALGO:PATH`` or ``sb3:NAME`` (a committed agent, e.g. ``finger-ppo``,
    found in the installed package) as ``(algo or None, path)``
    (:func:`softrigid.controllers.sb3_agent.split_agent_spec`): a path that is there, or a
    :class:`~.checks.UsageError`, for a malformed spec (an unknown ``ALGO``, no path) and for a
    path that is neither a file, a folder nor a committed agent (each named)."""
    from softrigid.controllers.sb3_agent import (
        AgentNotFoundError,
        AgentSpecError,
        committed_agents,
        split_agent_spec,
    )

    try:
        return split_agent_spec(spec)
    except AgentSpecError as err:  # malformed whatever is on disk
        raise UsageError(str(err)) from None
    except AgentNotFoundError as err:
        names = ", ".join(committed_agents()) or "(none installed)"
        raise UsageError(
            f"policy {spec!r}: {err.path} does not exist; expected a softrigid train run folder, "
            f"a .zip model file (sb3:PATH or sb3:ALGO:PATH) or a committed agent: {names}"
        ) from None


def load_agent(spec: str, env: Any, gains: dict[str, Any] | None = None) -> Policy:
    """The agent of ``sb3:PATH`` / ``sb3:ALGO:PATH`` (a ``softrigid train`` run folder or a
    ``.zip``) as a policy for ``env``; a run trained with a residual base gets that base back,
    and its actions the torque range it was trained in, from the run's ``config.yml`` (beside a
    ``.zip`` too: ``RUN/model.zip`` is the run's final model, ``RUN`` its best). Loading runs
    pickle: only load files you trust."""
    from softrigid.controllers import SB3Agent

    algo, path = parse_agent_spec(spec)
    base = limit = None
    config = path / "config.yml" if path.is_dir() else path.parent / "config.yml"
    run = _train_config(config) if config.is_file() else None
    if run is not None:
        resolved = run["resolved"]
        for name, kwargs in resolved.get("env_wrapper", []):
            if name.endswith("rl_wrappers.ResidualAction"):
                kwargs = kwargs or {}  # the base's own model (mismatch) as it was trained
                base = make_policy(
                    kwargs.get("base", "pd:none"), env, gains, controller=kwargs.get("controller")
                )
        # the torque range its [-1, 1] was rescaled to: that of the env it was trained on
        kwargs = {
            k: v for k, v in resolved.get("env_kwargs", {}).items() if k != "max_episode_steps"
        }
        if run.get("env_id"):
            limit = gym.make(run["env_id"], **kwargs).unwrapped.action_space.high
    return SB3Agent.load(path, env, algo=algo, base=base, torque_limit=limit)


def _train_config(path: pathlib.Path) -> dict[str, Any] | None:
    """A ``softrigid train`` run's ``config.yml``, or None for another program's file of that
    name (rl-baselines3-zoo writes one too, in a format of its own)."""
    import yaml

    try:
        run = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        return None
    if not isinstance(run, dict) or not isinstance(run.get("resolved"), dict):
        return None
    return run


@dataclass
class Trajectory:
    """One episode: arrays over its ``T + 1`` observations (``tau``, ``reward``: ``T`` steps)."""

    t: NDArray
    q: NDArray
    qd: NDArray
    qbar_a: NDArray  # (T+1, m), or F_d (T+1, 1) for the force task
    tau: NDArray
    reward: NDArray
    contact_force: NDArray | None = None
    force_estimate: NDArray | None = None
    termination_reason: str = ""
    actuated: tuple[int, ...] = ()
    action_time: float = math.nan  # mean wall time of one policy call, s


def rollout(env: gym.Env, policy: Policy, seed: int, options: dict | None = None) -> Trajectory:
    """Run one episode of ``policy`` on ``env`` from ``reset(seed=seed, options=options)``."""
    from softrigid.controllers import ObservationLayout

    layout = ObservationLayout.from_env(env)
    n, m, task = layout.n, layout.m, layout.task
    obs, info = env.reset(seed=seed, options=options)
    policy.reset()
    obs_list, taus, rewards, forces, estimates, times = (
        [obs],
        [],
        [],
        [info.get("contact_force")],
        [],
        [info["t"]],
    )
    reason = ""
    policy_time = 0.0
    while True:
        t0 = time.perf_counter()
        action = policy(obs)
        policy_time += time.perf_counter() - t0
        if getattr(policy, "last_force_estimate", None) is not None:
            estimates.append(float(np.asarray(policy.last_force_estimate).reshape(-1)[0]))
        obs, reward, terminated, truncated, info = env.step(action)
        obs_list.append(obs)
        taus.append(info["tau"])
        rewards.append(reward)
        forces.append(info.get("contact_force"))
        times.append(info["t"])
        if terminated or truncated:
            reason = info.get("termination_reason", "")
            break
    O = np.array(obs_list)
    goal = O[:, 2 * n :]
    qbar = goal[:, :1] if task == "force" else goal[:, :m]
    traj = Trajectory(
        t=np.array(times),
        q=O[:, :n],
        qd=O[:, n : 2 * n],
        qbar_a=qbar,
        tau=np.array(taus),
        reward=np.array(rewards),
        termination_reason=reason,
        actuated=layout.actuated,
        action_time=policy_time / max(1, len(taus)),
    )
    if task == "force":
        traj.contact_force = np.array(forces, dtype=float)
        if estimates:
            # estimate k is of observation k; the last observation has none
            traj.force_estimate = np.array(estimates + [np.nan])
    return traj


def rollout_vector(
    venv: Any, policy: Policy, seed: int, options: dict | None = None
) -> list[Trajectory]:
    """Run ``venv.num_envs`` episodes of ``policy`` at once on a native batched env
    (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``), copy ``i`` reset with
    seed ``seed + i``: the same episodes, step for step, as :func:`rollout` with those seeds on
    the single env, with the policy called once a step on the whole batch. A copy whose episode
    has ended keeps being stepped (autoreset) until every copy has ended; its later steps are not
    recorded. ``action_time`` is the wall time of one batched call divided by the batch size.

    Each step is written into arrays of the batch (copies, then steps) sized for the env's
    ``max_episode_steps`` (at most 4096 steps at first, doubled whenever an episode outlasts
    them), and each trajectory's arrays are views of them: a step costs a few array writes,
    whatever the batch size."""
    from softrigid.controllers import ObservationLayout

    layout = ObservationLayout.from_env(venv)
    n, m, task = layout.n, layout.m, layout.task
    B = int(venv.num_envs)
    obs, info = venv.reset(seed=seed, options=options)
    policy.reset()
    limit = getattr(venv, "max_episode_steps", None) or getattr(
        venv.unwrapped, "max_episode_steps", None
    )
    # sized for the episode, but not allocated up front beyond 4096 steps: a large limit
    # (max_episode_steps=10**9) grows the arrays as the episodes run instead of failing at once
    record = _BatchRecord(B, min(limit or 1023, 4095) + 1, obs, info, m)
    length = np.full(B, -1, dtype=np.int64)
    reasons = [""] * B
    open_episodes = B
    policy_time = 0.0
    k = 0  # steps taken
    while open_episodes:
        t0 = time.perf_counter()
        action = policy(obs)
        policy_time += time.perf_counter() - t0
        estimate = getattr(policy, "last_force_estimate", None)
        obs, reward, terminated, truncated, info = venv.step(action)
        k += 1
        record.write(k, obs, reward, info, estimate)
        done = np.logical_or(terminated, truncated)
        if done.any():
            for b in np.flatnonzero(done & (length < 0)):
                length[b] = k
                open_episodes -= 1
                if terminated[b] and "termination_reason" in info:
                    reasons[b] = str(info["termination_reason"][b])
    action_time = policy_time / max(1, k) / B
    O, TT = record.obs, record.t
    out: list[Trajectory] = []
    for b in range(B):
        L = int(length[b])
        Ob = O[b, : L + 1]
        traj = Trajectory(
            t=TT[b, : L + 1],
            q=Ob[:, :n],
            qd=Ob[:, n : 2 * n],
            qbar_a=Ob[:, 2 * n : 2 * n + 1] if task == "force" else Ob[:, 2 * n : 2 * n + m],
            tau=record.tau[b, :L],
            reward=record.reward[b, :L],
            termination_reason=reasons[b],
            actuated=layout.actuated,
            action_time=action_time,
        )
        if task == "force":
            traj.contact_force = record.force[b, : L + 1]
            if record.estimate is not None:
                traj.force_estimate = np.append(record.estimate[b, :L], np.nan)
        out.append(traj)
    return out


class _BatchRecord:
    """What :func:`rollout_vector` keeps of each step: arrays (B, capacity, ...) with the batch
    first, so that each copy's episode is one contiguous block; observation ``k`` and step
    ``k``'s torque, reward and time are written at ``k`` (and ``k - 1``)."""

    def __init__(self, B: int, capacity: int, obs: NDArray, info: dict, m: int) -> None:
        self.B = B
        self.obs = np.empty((B, capacity, obs.shape[1]))
        self.t = np.empty((B, capacity))
        self.tau = np.empty((B, capacity, m))
        self.reward = np.empty((B, capacity))
        self.force = np.empty((B, capacity)) if "contact_force" in info else None
        self.estimate: NDArray | None = None
        self.obs[:, 0] = obs
        self.t[:, 0] = info["t"]
        if self.force is not None:
            self.force[:, 0] = info["contact_force"]

    def write(self, k: int, obs: NDArray, reward: NDArray, info: dict, estimate: Any) -> None:
        if k >= self.obs.shape[1]:
            self._grow()
        self.obs[:, k] = obs
        self.t[:, k] = info["t"]
        self.tau[:, k - 1] = info["tau"]
        self.reward[:, k - 1] = reward
        if self.force is not None:
            self.force[:, k] = info["contact_force"]
        if estimate is not None:
            if self.estimate is None:
                self.estimate = np.full(self.reward.shape, np.nan)
            # estimate k - 1 is of observation k - 1
            self.estimate[:, k - 1] = np.asarray(estimate, float).reshape(self.B)

    def _grow(self) -> None:
        for name in ("obs", "t", "tau", "reward", "force", "estimate"):
            arr = getattr(self, name)
            if arr is not None:
                setattr(self, name, np.concatenate([arr, np.full_like(arr, np.nan)], axis=1))


def _tail(x: NDArray, fraction: float = 0.1) -> NDArray:
    k = max(1, int(math.ceil(fraction * len(x))))
    return x[-k:]


def episode_metrics(
    traj: Trajectory, actuated: Sequence[int], task: str, dt: float
) -> dict[str, Any]:
    """The named metrics of one episode (module docstring)."""
    out: dict[str, Any] = {}
    tau = traj.tau
    out["control_effort"] = float(np.sum(tau**2) * dt)
    out["max_torque"] = float(np.abs(tau).max()) if tau.size else 0.0
    out["return"] = float(np.sum(traj.reward))
    out["action_time_us"] = float(traj.action_time * 1e6)  # wall time of one action
    if task == "force":
        F, F_d = traj.contact_force, traj.qbar_a[:, 0]
        out["force_error_rel"] = float(np.mean(_tail(np.abs(F - F_d) / F_d)))
        if traj.force_estimate is not None:
            est = traj.force_estimate[:-1]
            ok = F[:-1] > 0
            rel = np.abs(est[ok] - F[:-1][ok]) / F[:-1][ok]
            out["force_estimate_error_rel"] = float(np.mean(_tail(rel))) if rel.size else math.nan
        return {
            k: out[k] for k in ("force_error_rel", "force_estimate_error_rel") if k in out
        } | out
    e = traj.q[:, list(actuated)] - traj.qbar_a
    norm = np.linalg.norm(e, axis=1)
    out["steady_state_error"] = float(np.mean(_tail(norm)))
    out["steady_state_error_per_joint"] = [float(v) for v in np.mean(_tail(np.abs(e)), axis=0)]
    band = 0.02 * norm[0]
    outside = np.flatnonzero(norm > band)
    if len(outside) == 0:
        out["settling_time"] = 0.0
    elif outside[-1] == len(norm) - 1:
        out["settling_time"] = math.nan  # never settles within the episode
    else:
        out["settling_time"] = float(traj.t[outside[-1] + 1] - traj.t[0])
    e0 = e[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        past = np.where(np.abs(e0) > 0, np.max(-np.sign(e0) * e, axis=0) / np.abs(e0), 0.0)
    out["overshoot"] = float(max(0.0, np.max(past))) if task == "regulate" else math.nan
    out["rms_tracking_error"] = float(np.sqrt(np.mean(norm**2)))
    order = [
        "steady_state_error",
        "steady_state_error_per_joint",
        "settling_time",
        "overshoot",
        "rms_tracking_error",
    ]
    return {k: out[k] for k in order} | {k: v for k, v in out.items() if k not in order}


def _mean_metrics(per_episode: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in per_episode[0]:
        values = [ep[key] for ep in per_episode]
        if isinstance(values[0], list):
            out[key] = [float(v) for v in np.mean(np.array(values), axis=0)]
        else:
            arr = np.array(values, dtype=float)
            out[key] = float(np.mean(arr))  # NaN when any episode never settled
    return out


#: the gains a job may set (``None``: the env's default, :func:`policy_gains`)
GAIN_NAMES = ("K_P", "K_D", "K_I")
#: the keys of a job's ``controller``: the model-based controllers' own model
CONTROLLER_KEYS = ("coupling", "model")


#: The most episodes per policy an evaluation runs: they run at once in a vector env of that many
#: copies, each trajectory kept (1e9 was refused only by the vector env, as ``num_envs``, after a
#: sweep had started Ray; ``softrigid evaluate --episodes`` has the same bound).
MAX_EPISODES = 10_000


@dataclass(frozen=True)
class EvaluationJob:
    """What an evaluation runs, checked once at construction (a :class:`~.checks.UsageError`
    naming what was wrong, before any env is made) and then passed whole.

    - ``env_id``: an id of ``softrigid list``;
    - ``policies``: the policy specs (``POLICY_SPECS``, ``sb3:PATH``), each serving the env
      (``force-pid``: the force task only), at least one;
    - ``episodes`` (1 to :data:`MAX_EPISODES`) and ``seed`` (>= 0): episode ``i`` is reset
      with ``seed + i``;
    - ``env_kwargs``: the ``gymnasium.make`` arguments (``max_episode_steps``, when given, an
      integer 1 to :data:`MAX_EPISODE_STEPS`, and at most :data:`MAX_EVALUATION_STEPS` over
      the episodes: an evaluation keeps every step, so an episode must end;
      :func:`check_episode_steps`);
    - ``gains``: ``{name: number >= 0 or a list of them (a diagonal), or None}`` with names of
      ``GAIN_NAMES``, over the env's defaults (:func:`policy_gains`); None for the defaults;
    - ``controller``: the model-based controllers' own model where it differs from the plant's,
      ``{"coupling": name, "model": {param: value}}`` (both optional; :func:`make_policy`).

    The mappings are copied at construction, so changing the caller's dict later changes no
    job; ``policies`` becomes a tuple."""

    env_id: str
    policies: tuple[str, ...]
    episodes: int = 1
    seed: int = 0
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    gains: dict[str, Any] | None = None
    controller: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        check_env_id(self.env_id, command="evaluate")
        set_ = functools.partial(object.__setattr__, self)
        set_(
            "episodes",
            check_number("episodes", self.episodes, low=1, high=MAX_EPISODES, integer=True),
        )
        set_("seed", check_number("seed", self.seed, low=0, integer=True))
        set_("policies", _check_policies(self.policies, self.env_id, self.env_kwargs))
        set_("env_kwargs", _check_env_kwargs(self.env_kwargs, self.episodes))
        set_("gains", _check_gains(self.gains))
        check_policy_gains(self.env_id, self.policies, self.gains)
        check_controller(self.controller)
        if self.controller is not None:
            set_("controller", _copied(self.controller))

    @property
    def seeds(self) -> list[int]:
        """The ``reset`` seed of every episode, in order."""
        return [self.seed + i for i in range(self.episodes)]

    def policy_gains(self, spec: str) -> dict[str, Any] | None:
        """The gains policy ``spec`` uses in this job (:func:`policy_gains`)."""
        return policy_gains(spec, self.env_id, self.gains)


def _check_policies(policies: Any, env_id: str, env_kwargs: Any) -> tuple[str, ...]:
    if isinstance(policies, str) or not isinstance(policies, Sequence):
        raise UsageError(f"policies={policies!r}: expected a list of policy specs, e.g. ['zero']")
    if not policies:
        raise UsageError("no policy given; pass at least one --policy")
    kwargs = env_kwargs if isinstance(env_kwargs, dict) else None
    for i, spec in enumerate(policies):
        if not isinstance(spec, str):
            raise UsageError(
                f"policy {spec!r}: expected a spec string; one of {', '.join(POLICY_SPECS)}"
            )
        if spec in policies[:i]:
            # its results would be one row of the table, one key of metrics.json: say so
            raise UsageError(
                f"--policy {spec} is given twice; give each policy once (one row each)"
            )
        if spec.startswith("sb3:"):
            parse_agent_spec(spec)  # a path that is there, or a refusal naming it
            if importlib.util.find_spec("stable_baselines3") is None:
                raise UsageError(
                    f"policy {spec!r} needs stable-baselines3: pip install 'softrigid[rl]'"
                )
            continue
        if spec not in POLICY_SPECS:
            raise UsageError(
                f"policy {spec!r} is not known; choose one of: {', '.join(POLICY_SPECS)}"
            )
        check_policy_for_env(spec, env_id, kwargs)
    return tuple(policies)


#: The longest episode an evaluation runs, in steps (500 times the longest registered limit,
#: 2000 steps; 10**9 ran 30 s and more without a word, its trajectory growing)
MAX_EPISODE_STEPS = 1_000_000
#: The most steps one evaluation keeps, episodes x max_episode_steps (every step of every
#: episode is kept, about 100 bytes each: this is about 2 GB, and MAX_EPISODES episodes of the
#: longest registered limit)
MAX_EVALUATION_STEPS = 20_000_000


def check_episode_steps(
    steps: Any, episodes: int = 1, *, name: str = "env_kwargs.max_episode_steps"
) -> None:
    """A :class:`~.checks.UsageError` unless ``steps`` (an evaluation's ``max_episode_steps``;
    None: the env's own limit) is an integer 1 to :data:`MAX_EPISODE_STEPS` and ``episodes``
    of them are at most :data:`MAX_EVALUATION_STEPS` steps. ``name``: the value as the caller
    names it (``--env-kwargs max_episode_steps`` on evaluate's command line, the field of a
    sweep file)."""
    if steps is None:
        return
    problem = number_problem(steps, 1, MAX_EPISODE_STEPS, integer=True)
    if problem is not None:
        # gymnasium reads a negative limit as none: the episode would never end, and its
        # trajectory (every step is kept) would grow until memory runs out
        raise UsageError(
            f"{name}={steps!r} is {problem}; expected an integer >= 1 and <= "
            f"{MAX_EPISODE_STEPS:,} (steps per episode), or None for the env's own limit: an "
            "evaluation keeps every step, so an episode must end"
        )
    if isinstance(episodes, int) and steps * episodes > MAX_EVALUATION_STEPS:
        raise UsageError(
            f"{name}={steps!r} with {episodes:,} episodes keeps up to {steps * episodes:,} steps; "
            f"an evaluation keeps at most {MAX_EVALUATION_STEPS:,} (every step, about 100 bytes "
            "each): lower the episodes or max_episode_steps"
        )


def _check_env_kwargs(env_kwargs: Any, episodes: int = 1) -> dict[str, Any]:
    if env_kwargs is None:
        return {}
    if not isinstance(env_kwargs, dict):
        raise UsageError(f"env_kwargs={env_kwargs!r}: expected a dict of gymnasium.make arguments")
    check_episode_steps(env_kwargs.get("max_episode_steps"), episodes)
    return _copied(env_kwargs)


def _entries(
    name: str, value: Any, keys: Sequence[str], expected: str, kind: str, hint: str = ""
) -> Iterator[tuple[str, Any]]:
    """The items of the mapping ``value`` (the argument ``name``), each key checked to be one of
    ``keys`` as it comes: a :class:`~.checks.UsageError` for a value that is no mapping
    (``expected`` says what is) or an unknown key (a ``kind``, ``hint`` after the accepted ones)."""
    if not isinstance(value, dict):
        raise UsageError(f"{name}={value!r}: expected {expected}")
    for key, item in value.items():
        if key not in keys:
            raise UsageError(f"{name}: unknown {kind} {key!r}; expected {', '.join(keys)}{hint}")
        yield key, item


def _check_gains(gains: Any) -> dict[str, Any] | None:
    if gains is None:
        return None
    expected = f"a mapping of {', '.join(GAIN_NAMES)}"
    hint = " (None for the env's default)"
    for name, value in _entries("gains", gains, GAIN_NAMES, expected, "gain", hint):
        if value is None:
            continue
        for v in value if isinstance(value, (list, tuple)) else [value]:
            check_number(name, v, low=0)
    return _copied(gains)


#: which gains each policy uses (``sb3:``: any, through a residual base it may have)
_USES = {"pd": ("K_P", "K_D"), "force-pid": ("K_P", "K_I", "K_D")}
#: the command-line options of the gains
GAIN_OPTIONS = {"K_P": "--kp", "K_D": "--kd", "K_I": "--ki"}


def gains_used(spec: str) -> tuple[str, ...]:
    """The names of the gains policy ``spec`` uses: ``K_P``, ``K_D`` for ``pd:*``, and ``K_I``
    too for ``force-pid``; none for ``zero`` and ``random``; all for ``sb3:`` (a residual base
    takes them)."""
    if spec.startswith("pd:"):
        return _USES["pd"]
    if spec == "force-pid":
        return _USES["force-pid"]
    if spec.startswith("sb3:"):
        return GAIN_NAMES
    return ()


def actuated_count(env_id: str) -> int:
    """How many actuated joints the robot of ``env_id`` has (a gain's diagonal has that many
    entries), from its parameter class, without making the env (nor opening a port)."""
    import softrigid.envs as se
    from gymnasium.envs.registration import load_env_creator
    from softrigid.envs.robot_params import TestbedParams

    robot = None
    if env_id != se.HARDWARE_ENV_ID:  # the hardware env drives the testbed
        robot = getattr(load_env_creator(gym.spec(env_id).entry_point), "robot", None)
    params_cls = robot.params_cls if robot is not None else TestbedParams
    return len(params_cls().actuated_joints())


def check_policy_gains(
    env_id: str,
    policies: Sequence[str],
    gains: dict[str, Any] | None,
    *,
    options: dict[str, str] | None = None,
    unused: bool = False,
) -> None:
    """A :class:`~.checks.UsageError`, before any env is made, when a given gain cannot serve a
    chosen policy: the PD law (``pd:*``) needs ``K_P``, ``K_D`` > 0 (positive definite), each a
    number or a diagonal of one entry per actuated joint; ``force-pid`` takes single numbers.
    With ``unused``, a gain that no chosen policy uses is refused too (the command line's rule:
    it would be recorded as if it had run). ``options``: how the message names each gain
    (``{"K_P": "--kp", ...}``; default ``K_P=``)."""
    given = {k: v for k, v in (gains or {}).items() if v is not None}

    def named(name: str, value: Any) -> str:
        text = (
            ",".join(f"{float(v):g}" for v in value)
            if isinstance(value, (list, tuple))
            else (f"{float(value):g}")
        )
        return f"argument {options[name]}: {text!r}" if options else f"{name}={value!r}"

    pd = [s for s in policies if s.startswith("pd:")]
    m = actuated_count(env_id) if pd and given else 1
    for name, value in given.items():
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        users = [s for s in policies if name in gains_used(s)]
        if unused and not users:
            who = "force-pid" if name == "K_I" else "pd:* and force-pid"
            where = f"argument {options[name]}" if options else f"gains {name}={value!r}"
            raise UsageError(
                f"{where}: {name} is a gain of {who} only (or an sb3 agent's residual base), "
                f"and none of the chosen policies ({', '.join(policies)}) uses it; leave it out "
                "(it would be recorded as if it had run)"
            )
        if "force-pid" in users and len(values) != 1:
            raise UsageError(
                f"{named(name, value)}: force-pid takes a single number ({name} of the force "
                "loop, not a diagonal)"
            )
        if name in _USES["pd"] and pd:
            if len(values) not in (1, m):
                raise UsageError(
                    f"{named(name, value)} has {len(values)} entries; {env_id} has {m} actuated "
                    f"joint{'s' if m > 1 else ''}: expected a number > 0"
                    + (f" or {m} numbers > 0 separated by commas (a diagonal)" if m > 1 else "")
                )
            if any(float(v) <= 0 for v in values):
                raise UsageError(
                    f"{named(name, value)} is out of range for {pd[0]}; expected a number > 0 "
                    "(or a diagonal of them): the PD law needs positive definite gains"
                )


def _copied(mapping: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``mapping`` the caller cannot change: deep, or of the top level where a value
    cannot be copied (an open device, a lock: such a value is the caller's, shared)."""
    try:
        return copy.deepcopy(dict(mapping))
    except (TypeError, copy.Error):
        return dict(mapping)


def check_evaluation(
    env_id: str,
    specs: Sequence[str],
    *,
    episodes: int = 1,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    gains: dict[str, Any] | None = None,
    controller: dict[str, Any] | None = None,
) -> EvaluationJob:
    """The job of these fields, checked (:class:`EvaluationJob`): a :class:`~.checks.UsageError`
    when it cannot run. For callers that hold the fields apart; the job is the same check."""
    return EvaluationJob(
        env_id,
        specs,
        episodes=episodes,
        seed=seed,
        env_kwargs=env_kwargs,
        gains=gains,
        controller=controller,
    )


def check_controller(controller: Any) -> None:
    """A :class:`~.checks.UsageError` unless ``controller`` is None or a mapping with keys of
    ``CONTROLLER_KEYS`` (``coupling``: a coupling name; ``model``: a mapping of parameters)."""
    if controller is None:
        return
    expected = "a mapping with keys coupling, model"
    for key, value in _entries("controller", controller, CONTROLLER_KEYS, expected, "key"):
        if key == "coupling" and value is not None:
            from softrigid.envs import coupling_names

            if value not in coupling_names():
                raise UsageError(
                    f"controller.coupling={value!r}: expected one of {', '.join(coupling_names())}"
                )
        if key == "model" and value is not None and not isinstance(value, dict):
            raise UsageError(f"controller.model={value!r}: expected a mapping of parameters")


def _job_of(job: Any, specs: Any, fields: dict[str, Any]) -> EvaluationJob:
    """``evaluate``'s job: ``job`` itself, or (the keyword form, kept while callers switch) the
    job of ``env_id=job``, ``specs`` and the other ``fields`` given."""
    given = {k: v for k, v in fields.items() if v is not None}
    if isinstance(job, EvaluationJob):
        if specs is not None or given:
            raise TypeError(
                "evaluate(job): give an EvaluationJob, or its fields (env_id, specs, episodes, "
                f"...), not both (also given: {', '.join(['specs'] * (specs is not None) + list(given))})"
            )
        return job
    env_id = given.pop("env_id", None) if job is None else job
    if job is not None and "env_id" in given:
        raise TypeError("evaluate: env_id given twice (the first argument and env_id=)")
    if specs is None:
        raise UsageError("no policy given; pass at least one --policy")
    return EvaluationJob(env_id, specs, **given)


def evaluate(
    job: EvaluationJob | str | None = None,
    specs: Sequence[str] | None = None,
    *,
    out: str | pathlib.Path | None = None,
    force: bool = False,
    progress: bool | None = None,
    argv: Sequence[str] | None = None,
    vectorized: bool = False,
    env_id: str | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    gains: dict[str, Any] | None = None,
    controller: dict[str, Any] | None = None,
    on_start: Callable[[], Any] | None = None,
) -> tuple[dict[str, dict[str, Any]], dict[str, list[Trajectory]]]:
    """Run the :class:`EvaluationJob` ``job``: each of its policies over the same episodes.

    ``evaluate(job)`` is the form to use. The keyword form ``evaluate(env_id, specs,
    episodes=..., seed=..., env_kwargs=..., gains=..., controller=...)`` builds the same job (it
    is kept while the sweep and the reproduction switch to the job; give one or the other).

    ``vectorized=True``: all episodes of a policy run at once in one native batched env
    (:func:`rollout_vector`), the policy called on the whole batch; the same episodes and the
    same metrics as the sequential path (to rounding; ``action_time_us`` is a wall time, and
    ``random``'s draws come in another order).

    Returns ``({spec: {metric: value}}, {spec: [Trajectory, ...]})``; with ``out``, writes
    ``metrics.json``, the plots and the run record ``run.yml`` there (:func:`write_evaluation`;
    ``argv`` is the command line it records, default ``sys.argv``). The job is checked when it
    is made, and ``out`` before any episode: a new or empty folder, or with ``force`` any folder
    (``experiments.checks.check_output_dir``). ``on_start()`` is called once the first env and
    policy are made, before the first episode (the command shows the setup's warnings then, and
    none when the setup fails).
    """
    started = datetime.now(timezone.utc)
    job = _job_of(
        job,
        specs,
        {
            "env_id": env_id,
            "episodes": episodes,
            "seed": seed,
            "env_kwargs": env_kwargs,
            "gains": gains,
            "controller": controller,
        },
    )
    if out is not None:
        out = check_output_dir(out, force=force, names=OUTPUT_NAMES)
    results: dict[str, dict[str, Any]] = {}
    trajectories: dict[str, list[Trajectory]] = {}
    total = job.episodes * len(job.policies)
    bar = None
    if progress or (progress is None and total > 3):
        from tqdm import tqdm

        bar = tqdm(total=total, desc=f"evaluate {job.env_id}", unit="episode")
    try:
        for i, spec in enumerate(job.policies):
            results[spec], trajectories[spec] = _evaluate_policy(
                job, spec, vectorized, bar, on_start if i == 0 else None
            )
    finally:
        if bar is not None:
            bar.close()
    if out is not None:
        write_evaluation(
            out,
            job,
            results,
            trajectories,
            force=force,
            argv=argv,
            started=started,
            vectorized=vectorized,
        )
    return results, trajectories


def _evaluate_policy(
    job: EvaluationJob,
    spec: str,
    vectorized: bool,
    bar: Any,
    on_start: Callable[[], Any] | None = None,
) -> tuple[dict[str, Any], list[Trajectory]]:
    """The mean metrics and the trajectories of policy ``spec`` over the job's episodes."""
    env = gym.make(job.env_id, **job.env_kwargs)
    try:
        policy = make_policy(spec, env, job.gains, seed=job.seed, controller=job.controller)
        layout = ObservationLayout.from_env(env)
        if on_start is not None:
            on_start()
        if vectorized:
            venv = gym.make_vec(
                job.env_id,
                num_envs=job.episodes,
                vectorization_mode="vector_entry_point",
                **job.env_kwargs,
            )
            try:
                trajs = rollout_vector(venv, policy, job.seed)
            finally:
                venv.close()
            if bar is not None:
                bar.update(job.episodes)
        else:
            trajs = []
            for episode_seed in job.seeds:
                trajs.append(rollout(env, policy, episode_seed))
                if bar is not None:
                    bar.update(1)
    finally:
        env.close()
    metrics = _mean_metrics(
        [episode_metrics(t, layout.actuated, layout.task, layout.dt) for t in trajs]
    )
    if any(t.termination_reason for t in trajs):
        metrics["terminated_episodes"] = sum(bool(t.termination_reason) for t in trajs)
    return metrics, trajs


def write_evaluation(
    out: str | pathlib.Path,
    job: EvaluationJob,
    results: dict[str, dict[str, Any]],
    trajectories: dict[str, list[Trajectory]],
    *,
    force: bool = False,
    argv: Sequence[str] | None = None,
    started: datetime | None = None,
    vectorized: bool = False,
) -> list[pathlib.Path]:
    """Write what :func:`evaluate` returned for ``job`` to the folder ``out``: ``metrics.json``,
    the plots, and last the run record ``run.yml`` (its own key ``policies`` holds the gains each
    policy used, :func:`policy_gains`). Returns the files written, the record last.

    Each file appears whole or not at all; when a write fails (a full disk) the files already
    complete are kept, what holds nothing is removed, and an
    :class:`~.output_folder.OutputWriteError` names both (no ``run.yml``: not a finished run)."""
    from .output_folder import OutputFolder
    from .plots import plot_evaluation

    if not isinstance(job, EvaluationJob):
        raise TypeError(f"write_evaluation: job={job!r}: expected an EvaluationJob")
    out = pathlib.Path(out)
    # only the given gains some policy used: one that none used did not run (the command line
    # refuses it, check_policy_gains; a sweep over policies and gains may pass one)
    used = {name for spec in job.policies for name in gains_used(spec)}
    given = {k: v for k, v in (job.gains or {}).items() if v is not None and k in used}
    call_args = {
        "specs": list(job.policies),
        "episodes": job.episodes,
        "seed": job.seed,
        "env_kwargs": dict(job.env_kwargs),
        "gains": dict(job.gains) if job.gains is not None else None,
        "out": str(out),
        "force": bool(force),
    }
    if vectorized:  # recorded only when used: records of the sequential path are unchanged
        call_args["vectorized"] = True
    if job.controller:
        call_args["controller"] = dict(job.controller)
    with OutputFolder(out, "evaluate", ["metrics.json", "the plots", "run.yml"]) as folder:
        metrics = folder.text("metrics.json", json.dumps(json_safe(results), indent=2) + "\n")
        plots = folder.files(
            "the plots",
            lambda tmp: plot_evaluation(job.env_id, trajectories, tmp, dict(job.env_kwargs)),
        )
        record = folder.record(
            lambda: write_run_record(
                out,
                "evaluate",
                argv=argv,
                env_id=job.env_id,
                env_kwargs=dict(job.env_kwargs),
                gains=default_gains(job.env_id) | given,
                seed=job.seed,
                seeds=job.seeds,
                args=call_args,
                policies={spec: job.policy_gains(spec) for spec in job.policies},
                outputs=[metrics, *plots],
                started=started,
            )
        )
    return [metrics, *plots, record]


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """A plain-text table: one row per policy, one column per scalar metric."""
    keys: list[str] = []
    for metrics in results.values():
        for k, v in metrics.items():
            if not isinstance(v, list) and k not in keys:
                keys.append(k)
    width = max(len(s) for s in results) + 2
    widths = [max(10, len(k) + 2) for k in keys]
    header = f"{'policy':{width}s}" + "".join(f"{k:>{w}s}" for k, w in zip(keys, widths))
    lines = [header, "-" * len(header)]
    for spec, metrics in results.items():
        cells = []
        for k, w in zip(keys, widths):
            v = metrics.get(k)
            text = "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g}"
            cells.append(f"{text:>{w}s}")
        lines.append(f"{spec:{width}s}" + "".join(cells))
    per_joint = {
        s: m["steady_state_error_per_joint"]
        for s, m in results.items()
        if "steady_state_error_per_joint" in m
    }
    if per_joint:
        lines.append("")
        lines.append(
            "steady_state_error_per_joint (rad): "
            + "; ".join(f"{s}: {', '.join(f'{v:.3g}' for v in js)}" for s, js in per_joint.items())
        )
    return "\n".join(lines)
