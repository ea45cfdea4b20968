"""Gymnasium wrappers for training agents on the softrigid envs: residual RL and domain
randomization. Both are plain Gymnasium wrappers, so rl-baselines3-zoo applies them from a
hyperparameter file's ``env_wrapper`` entry as it is::

    env_wrapper:
      - softrigid.experiments.rl_wrappers.ResidualAction:
          base: "pd:none"
      - gymnasium.wrappers.RescaleAction:
          min_action: -1.0
          max_action: 1.0

- :class:`ResidualAction` (and :class:`VectorResidualAction` for the native vector env): the agent's
  torque is added to a base controller's (any policy spec of ``softrigid evaluate``), so the agent
  can learn what the base controller lacks (the coupling compensation the paper derives by hand).
- :class:`AgentObservation` (:class:`VectorAgentObservation`): the tracking error instead of the
  raw target, and its integral (an integral-of-error observation); :class:`ErrorReward`
  (:class:`VectorErrorReward`): an L1 error term added to the training reward. docs/rl.md,
  "What a practitioner adds".
- :class:`DomainRandomization`: per episode, the coupling stiffness, the link masses and the
  coupling model are drawn (seeded) from given ranges, and the env's plant is rebuilt with them; the
  observation and action spaces stay the same. It needs a single env (each copy of a native vector
  env shares one plant), so ``softrigid train --randomize`` trains on single envs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorActionWrapper, VectorEnv
from numpy.typing import NDArray

__all__ = [
    "ResidualAction",
    "VectorResidualAction",
    "DomainRandomization",
    "parse_randomize",
    "randomize_problem",
    "OBSERVATIONS",
    "ObservationTransform",
    "AgentObservation",
    "VectorAgentObservation",
    "ErrorReward",
    "VectorErrorReward",
]


def _base_policy(
    spec: Any, env: Any, gains: dict[str, Any] | None, controller: dict[str, Any] | None
) -> Any:
    from .evaluate import POLICY_SPECS, check_controller, make_policy

    if not isinstance(spec, str):  # 5 or None reached spec.startswith: an AttributeError
        raise ValueError(
            f"base={spec!r} is not a controller spec; expected one of {', '.join(POLICY_SPECS)}"
        )
    if spec.startswith("sb3:"):
        raise ValueError(f"base={spec!r}: a residual base is a controller spec, not an agent")
    check_controller(controller)
    if isinstance(gains, dict) and spec.startswith("pd:") and gains.get("K_I") is not None:
        raise ValueError(f"gains: K_I is not a gain of {spec}; expected K_P, K_D")
    return make_policy(spec, env, gains, controller=controller, option="base=")


def _check_agent_action(env: Any, action: Any) -> NDArray[np.float64]:
    """``action`` checked as the bare env checks its own (a bool, a string, a wrong shape
    refused in the env's words), as a float64 array of the action space's shape. Checked before
    the base torque is added: the sum broadcast a (1,) action to every actuator and read True as
    1 N m."""
    shape = env.action_space.shape
    sim = getattr(env.unwrapped, "simulation", None)
    if sim is not None:  # the simulated envs' own check (Simulation.check_action)
        return sim.check_action(action).reshape(shape)
    from softrigid.envs.validation import check_finite_array

    return check_finite_array("action", action, shape)  # an env without a simulation (hardware)


class _Residual:
    """What the single and the vector residual wrapper share: the base policy and the last
    observation it acts on (``tau = clip(action) + base(obs)``)."""

    env: Any

    def __init__(
        self,
        env: Any,
        base: str = "pd:none",
        gains: dict[str, Any] | None = None,
        scale: float | None = None,
        controller: dict[str, Any] | None = None,
        **unknown: Any,
    ):
        if unknown:  # Python's words named the internal _Residual.__init__
            raise TypeError(
                f"{type(self).__name__} got an unknown argument {next(iter(unknown))!r}; "
                "accepted: base, gains, scale, controller"
            )
        super().__init__(env)  # the Gymnasium wrapper's
        self.base_spec = base
        self.base = _base_policy(base, env, gains, controller)
        self._obs: NDArray[np.float64] | None = None
        if scale is not None:
            self._scale_actions(scale)

    def _scale_actions(self, scale: float) -> None:
        raise NotImplementedError

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.base.reset()
        self._obs = np.asarray(obs, dtype=np.float64)
        return obs, info

    def _with_base(self, action: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(tau, base_tau)``: the agent's action checked, clipped to this wrapper's action
        space (as SB3 clips to it: a ``±scale`` residual holds its range) and added to the
        base's torque."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        a = _check_agent_action(self.env, action)
        a = np.clip(a, self.action_space.low, self.action_space.high)
        base_tau = np.asarray(self.base(self._obs), dtype=np.float64)
        return a + base_tau, base_tau


class ResidualAction(_Residual, gym.Wrapper):
    """``tau = action + base(obs)``: the agent's torque on top of the controller ``base`` (a policy
    spec such as ``"pd:none"``, with optional ``gains``). The action space is the env's, or
    ``±scale`` N m with ``scale`` (a residual whose range is its own: the base does the large
    moves, the agent corrects within ``scale``). The agent's action is checked as the env checks
    its own, then clipped to this action space (what SB3 does), and the env clips the sum to its
    torque limit.
    ``controller``: the base's own model where it differs from the plant's, ``{"coupling": name,
    "model": {param: value}}`` as ``softrigid evaluate``'s jobs take it (coupling-law mismatch:
    a neo-Hookean plant under a law that assumes a linear coupling)."""

    def _scale_actions(self, scale: float) -> None:
        self.action_space = _scaled_space(self.env.action_space, scale)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        tau, base_tau = self._with_base(action)
        obs, reward, terminated, truncated, info = self.env.step(tau)
        self._obs = np.asarray(obs, dtype=np.float64)
        info["base_tau"] = base_tau
        return obs, reward, terminated, truncated, info


class VectorResidualAction(_Residual, VectorActionWrapper):
    """:class:`ResidualAction` for a native vector env: ``tau = actions + base(obs)`` per copy.
    After an autoreset step (NEXT_STEP) the env ignores the action, so the base's state of those
    copies starts afresh."""

    def _scale_actions(self, scale: float) -> None:
        self.single_action_space = _scaled_space(self.env.single_action_space, scale)
        self.action_space = gym.vector.utils.batch_space(
            self.single_action_space, self.env.num_envs
        )

    def actions(self, actions: Any) -> Any:
        return self._with_base(actions)[0]

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(self.actions(actions))
        self._obs = np.asarray(obs, dtype=np.float64)
        done = np.asarray(terminated) | np.asarray(truncated)
        if done.any():
            self.base.predict(self._obs, episode_start=done)  # fresh base state for new episodes
        return obs, reward, terminated, truncated, info


def _scaled_space(space: gym.spaces.Box, scale: float) -> gym.spaces.Box:
    """``±scale`` N m, at most the env's own limits (per actuator); a ``scale`` above every
    limit is refused: most of the agent's range would be clipped away by the env."""
    from softrigid.envs.validation import check_number

    limit = np.asarray(space.high, dtype=np.float64)
    scale = check_number("scale", scale, low=0.0, low_open=True)
    if scale > limit.max():
        raise ValueError(
            f"the residual's scale {scale:g} N m is above the env's torque limit "
            f"({limit.max():g} N m): the env would clip {1 - limit.max() / scale:.0%} of its "
            f"range away; expected 0 < scale <= {limit.max():g}"
        )
    high = np.minimum(limit, scale)
    return gym.spaces.Box(-high, high, dtype=space.dtype)


class DomainRandomization(gym.Wrapper):
    """Per episode, rebuild the env's plant with parameters drawn from ranges (seeded).

    - ``coupling_stiffness``: ``(low, high)`` in N m/rad, drawn uniformly (every element);
    - ``link_mass``: ``(low, high)`` factors on the nominal link masses, one factor per episode;
    - ``coupling``: a list of coupling models to choose from uniformly;
    - ``seed``: the draws' seed; without one, the draws follow the env's ``reset(seed=...)``.

    ``info["randomization"]`` (at reset) says what was drawn.
    """

    def __init__(
        self,
        env: gym.Env,
        coupling_stiffness: Sequence[float] | None = None,
        link_mass: Sequence[float] | None = None,
        coupling: Sequence[str] | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not hasattr(base, "robot") or not hasattr(base, "simulation"):
            raise TypeError(
                "DomainRandomization needs a simulated softrigid single env (gymnasium.make(...)); "
                "a vector env shares one plant across its copies"
            )
        self.ranges = {
            "coupling_stiffness": _range("coupling_stiffness", coupling_stiffness, 0.0),
            "link_mass": _range("link_mass", link_mass, 0.0, strict=True),
        }
        for name, lo_hi in self.ranges.items():
            problem = randomize_problem(base.params, name, lo_hi)
            if problem is not None:  # else the first reset drawing it fails, mid-training
                raise ValueError(f"{name}=({lo_hi[0]:g}, {lo_hi[1]:g}): {problem}")
        if coupling is not None:
            from softrigid.envs.coupling import make_coupling

            # a lone name is a one-item list: "linear" was drawn from 'l', 'i', ...
            coupling = [coupling] if isinstance(coupling, str) else [str(c) for c in coupling]
            if not coupling:
                raise ValueError("coupling=[]: give at least one coupling model to draw from")
            for name in coupling:
                make_coupling(name, 1.0, 1.0)  # a clear error for an unknown name, now
        self.couplings = coupling
        if seed is not None:  # numpy's "expected non-negative integer" named no argument
            from softrigid.envs.validation import check_number

            seed = check_number("seed", seed, low=0, integer=True)
        self._rng = np.random.default_rng(seed)
        self._seeded = seed is not None
        spec_kwargs = dict(base.spec.kwargs) if base.spec is not None else {}
        self._kwargs = {k: v for k, v in spec_kwargs.items() if k not in ("coupling", "model")}
        self._nominal = base.params
        self._coupling0 = base.coupling
        self.drawn: dict[str, Any] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and not self._seeded:
            self._rng = np.random.default_rng(seed)
        rng, p = self._rng, self._nominal
        changes: dict[str, Any] = {}
        drawn: dict[str, Any] = {}
        lo_hi = self.ranges["coupling_stiffness"]
        if lo_hi is not None:
            k = float(rng.uniform(*lo_hi))
            changes["coupling_stiffness"] = k
            drawn["coupling_stiffness"] = k
        lo_hi = self.ranges["link_mass"]
        if lo_hi is not None:
            factor = float(rng.uniform(*lo_hi))
            changes["link_mass"] = tuple(m * factor for m in p.link_mass)
            changes["link_inertia"] = tuple(i * factor for i in p.link_inertia)
            drawn["link_mass_factor"] = factor
        coupling = self._coupling0
        if self.couplings is not None:
            coupling = self.couplings[int(rng.integers(len(self.couplings)))]
            drawn["coupling"] = coupling
        base = self.env.unwrapped
        params = dataclasses.replace(p, **changes)
        base._sim = base.robot.simulation(
            1, parallel=False, coupling=coupling, model=params, **self._kwargs
        )
        self.drawn = drawn
        obs, info = self.env.reset(seed=seed, options=options)
        info["randomization"] = dict(drawn)
        return obs, info


def _drawn_params(params: Any, name: str, value: float) -> Any:
    """``params`` with ``name`` drawn as ``value`` (a ``link_mass`` factor scales the masses
    and the inertias), as :meth:`DomainRandomization.reset` rebuilds the plant."""
    if name == "link_mass":
        return dataclasses.replace(
            params,
            link_mass=tuple(m * value for m in params.link_mass),
            link_inertia=tuple(i * value for i in params.link_inertia),
        )
    return dataclasses.replace(params, **{name: value})


def randomize_problem(params: Any, name: str, lo_hi: tuple[float, float] | None) -> str | None:
    """Why a :class:`DomainRandomization` range ``lo_hi`` of ``name`` (``coupling_stiffness``
    in N m/rad, ``link_mass`` as factors) draws plants the parameter checks refuse
    (``softrigid.envs.robot_params.BOUNDS``), or None when every draw is a valid plant. The
    checks are per-field intervals and a draw is linear in the drawn value, so the two ends
    decide for the whole range."""
    if lo_hi is None:
        return None
    unit = "a factor of {:g}" if name == "link_mass" else "{:g} N m/rad"
    for end in dict.fromkeys(lo_hi):
        try:
            _drawn_params(params, name, end)
        except ValueError as err:
            return f"{unit.format(end)} draws a plant the env refuses: {' '.join(str(err).split())}"
    return None


def _range(name: str, value: Any, lower: float, strict: bool = False) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r}: expected (low, high)") from None
    bad = not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi)
    bad = bad or (lo <= lower if strict else lo < lower)
    if bad:
        raise ValueError(
            f"{name}={value!r}: expected finite (low, high), low <= high, low {'>' if strict else '>='} {lower:g}"
        )
    return lo, hi


def parse_randomize(items: Sequence[str]) -> dict[str, Any]:
    """``--randomize`` items (``coupling_stiffness=0.5:4``, ``link_mass=0.8:1.2``,
    ``coupling=linear,neo_hookean``, ``seed=3``) as :class:`DomainRandomization` arguments."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--randomize {item!r}: expected NAME=VALUE")
        if key in out:  # the last would silently win
            raise ValueError(f"--randomize {key}= is given twice; give each name once")
        if key in ("coupling_stiffness", "link_mass"):
            lo, sep, hi = value.partition(":")
            try:
                lo_hi = (float(lo), float(hi if sep else lo))
            except ValueError:
                raise ValueError(f"--randomize {item!r}: expected {key}=LOW:HIGH") from None
            # said here, as given: DomainRandomization's words named the tuple, and train's
            # prefix the internal wrapper classes
            if not all(np.isfinite(lo_hi)):
                raise ValueError(f"--randomize {item}: LOW and HIGH must be finite numbers")
            if lo_hi[0] > lo_hi[1]:
                raise ValueError(f"--randomize {item}: expected LOW <= HIGH")
            if key == "link_mass" and lo_hi[0] <= 0:
                raise ValueError(f"--randomize {item}: expected factors LOW > 0 (LOW <= HIGH)")
            if key == "coupling_stiffness" and lo_hi[0] < 0:
                raise ValueError(f"--randomize {item}: expected N m/rad LOW >= 0 (LOW <= HIGH)")
            out[key] = lo_hi
        elif key == "coupling":
            out[key] = [c for c in value.split(",") if c]
        elif key == "seed":
            try:
                out[key] = int(value)
            except ValueError:
                raise ValueError(f"--randomize {item!r}: expected seed=INTEGER") from None
            if out[key] < 0:  # numpy's "expected non-negative integer" before
                raise ValueError(f"--randomize {item}: expected an integer >= 0")
        else:
            raise ValueError(
                f"--randomize {key!r} is not understood; accepted: coupling_stiffness=LOW:HIGH, "
                "link_mass=LOW:HIGH (factors), coupling=NAME[,NAME...], seed=N"
            )
    return out


# --------------------------------------------------------------------------- the agent's view
#: What :class:`AgentObservation` can give the agent beside (or instead of) the raw observation.
OBSERVATIONS = ("error", "integral")


class ObservationTransform:
    """The agent's observation from a batch of raw ones, with per-copy state (the integral).

    ``kinds``: ``"error"`` replaces the goal ``qbar_a`` by the tracking error ``e = qbar_a -
    q_a`` (rad; the agent then need not learn the subtraction); ``"integral"`` appends ``∫ e dt``
    (rad s, the classical answer to a steady-state error), clipped to ``±integral_limit`` (an
    anti-windup) and restarted at each episode. Raw ``(B, 2n + m)`` -> ``(B, dim)``; the same
    object serves the training wrappers and :class:`~softrigid.controllers.SB3Agent`, so an agent
    sees at evaluation exactly what it saw in training."""

    def __init__(self, layout: Any, kinds: Sequence[str], integral_limit: float = 2.0) -> None:
        from softrigid.envs.validation import check_number

        # a lone name is a one-item list: "error" was read letter by letter
        kinds = [kinds] if isinstance(kinds, str) else [str(k) for k in kinds]
        for k in kinds:
            if k not in OBSERVATIONS:
                raise ValueError(
                    f"observation {k!r} is not known; choose from: {', '.join(OBSERVATIONS)}"
                )
        if len(set(kinds)) != len(kinds):
            raise ValueError(f"observation={kinds}: each kind once")
        if kinds and (layout.task not in ("regulate", "track") or layout.goal_dim != layout.m):
            raise ValueError(
                f"observation={kinds} needs a joint-angle goal (a regulate or track task); this "
                f"env's task is {layout.task!r}"
            )
        self.layout = layout
        self.kinds = tuple(kinds)
        self.integral_limit = check_number("integral_limit", integral_limit, low=0.0, low_open=True)
        self.raw_dim = layout.dim
        self.dim = layout.dim + (layout.m if "integral" in kinds else 0)
        self._integral: NDArray[np.float64] | None = None

    def reset(self, rows: NDArray | None = None, batch_size: int | None = None) -> None:
        """Restart the integral of ``rows`` (a boolean or index array; all when None)."""
        if self._integral is None or rows is None:
            self._integral = None if batch_size is None else np.zeros((batch_size, self.layout.m))
            return
        self._integral[rows] = 0.0

    def __call__(self, obs: NDArray) -> NDArray[np.float64]:
        x = np.asarray(obs, dtype=np.float64)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        n = self.layout.n
        error = x[:, 2 * n :] - x[:, list(self.layout.actuated)]
        out = x.copy()
        if "error" in self.kinds:
            out[:, 2 * n :] = error
        if "integral" in self.kinds:
            if self._integral is None or self._integral.shape[0] != x.shape[0]:
                self._integral = np.zeros((x.shape[0], self.layout.m))
            self._integral = np.clip(
                self._integral + error * self.layout.dt, -self.integral_limit, self.integral_limit
            )
            out = np.concatenate([out, self._integral], axis=1)
        return out[0] if single else out

    def space(self) -> gym.spaces.Box:
        return gym.spaces.Box(-np.inf, np.inf, (self.dim,), np.float64)


class AgentObservation(gym.ObservationWrapper):
    """:class:`ObservationTransform` on a single env (``kinds``: names of
    :data:`OBSERVATIONS`)."""

    def __init__(self, env: gym.Env, kinds: Sequence[str] = (), integral_limit: float = 2.0):
        super().__init__(env)
        from softrigid.envs.observation_layout import ObservationLayout

        self.transform = ObservationTransform(
            ObservationLayout.from_env(env), kinds, integral_limit
        )
        self.observation_space = self.transform.space()

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.transform.reset(batch_size=1)
        return super().reset(**kwargs)

    def observation(self, observation: Any) -> Any:
        return self.transform(observation)


class VectorAgentObservation(gym.vector.VectorWrapper):
    """:class:`AgentObservation` for a native vector env; a reset with ``options["reset_mask"]``
    (how the SB3 adapter restarts finished copies) restarts only those copies' integrals."""

    def __init__(self, env: VectorEnv, kinds: Sequence[str] = (), integral_limit: float = 2.0):
        super().__init__(env)
        from softrigid.envs.observation_layout import ObservationLayout

        self.transform = ObservationTransform(
            ObservationLayout.from_env(env), kinds, integral_limit
        )
        self.single_observation_space = self.transform.space()
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, env.num_envs
        )

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        mask = (kwargs.get("options") or {}).get("reset_mask")
        if mask is None:
            self.transform.reset(batch_size=self.num_envs)
        else:
            self.transform.reset(np.asarray(mask, dtype=bool))
        return self._through(obs, None if mask is None else np.asarray(mask, dtype=bool)), info

    def _through(self, obs: Any, rows: NDArray | None) -> NDArray:
        # On a masked reset only the reset rows are new observations: the others were already
        # seen this step, so their integral must not advance twice.
        if rows is None:
            return self.transform(obs)
        saved = None if self.transform._integral is None else self.transform._integral.copy()
        out = self.transform(obs)
        if saved is not None and "integral" in self.transform.kinds:
            self.transform._integral[~rows] = saved[~rows]
            out[~rows, -self.transform.layout.m :] = saved[~rows]
        return out

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return self.transform(obs), reward, terminated, truncated, info


class ErrorReward(gym.Wrapper):
    """Training reward shaping: ``r - weight * sum_j |e_j|`` with ``e = qbar_a - q_a`` (rad) of
    the step's new observation. The env's reward (docs/models.md) penalizes ``|e|^2``, whose
    gradient vanishes near the target, so a small steady-state error costs almost nothing; the
    L1 term keeps pulling. ``info["reward_env"]`` is the env's own reward; evaluations (and
    ``softrigid evaluate``) use the env's reward, never this one."""

    def __init__(self, env: gym.Env, weight: float = 1.0) -> None:
        super().__init__(env)
        from softrigid.envs.observation_layout import ObservationLayout
        from softrigid.envs.validation import check_number

        self.weight = check_number("weight", weight, low=0.0)
        self.layout = ObservationLayout.from_env(env)
        _check_error_task(self.layout, env)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["reward_env"] = reward
        return (
            obs,
            float(reward - self.weight * _abs_error(self.layout, obs).sum()),
            terminated,
            truncated,
            info,
        )


class VectorErrorReward(gym.vector.VectorWrapper):
    """:class:`ErrorReward` for a native vector env."""

    def __init__(self, env: VectorEnv, weight: float = 1.0) -> None:
        super().__init__(env)
        from softrigid.envs.observation_layout import ObservationLayout
        from softrigid.envs.validation import check_number

        self.weight = check_number("weight", weight, low=0.0)
        self.layout = ObservationLayout.from_env(env)
        _check_error_task(self.layout, env)  # else a force goal (N) minus an angle (rad)

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        shaped = np.asarray(reward) - self.weight * _abs_error(self.layout, obs).sum(axis=-1)
        return obs, shaped, terminated, truncated, info


def _check_error_task(layout: Any, env: Any) -> None:
    if layout.task not in ("regulate", "track") or layout.goal_dim != layout.m:
        spec = getattr(env, "spec", None)
        name = spec.id if spec is not None else "this env"
        raise ValueError(
            f"ErrorReward needs a joint-angle goal (a regulate or track task); {name}'s task "
            f"is {layout.task!r}"
        )


def _abs_error(layout: Any, obs: Any) -> NDArray[np.float64]:
    x = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    n = layout.n
    e = np.abs(x[:, 2 * n :] - x[:, list(layout.actuated)])
    return e[0] if np.ndim(obs) == 1 else e
