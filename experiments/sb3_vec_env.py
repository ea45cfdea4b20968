"""A native stable-baselines3 ``VecEnv`` over the project's batched Gymnasium vector envs.

SB3 takes only its own :class:`~stable_baselines3.common.vec_env.VecEnv`, not a Gymnasium
``VectorEnv``. :class:`NativeVecEnv` adapts one: every SB3 step is one ``step`` of the vector env
(one compiled kernel call for all copies), with no ``DummyVecEnv`` of single envs in between.

    from softrigid.experiments.sb3_vec_env import make_native_vec_env

    venv = make_native_vec_env("softrigid/Finger-v0", 64, seed=0)
    model = PPO("MlpPolicy", venv)

What SB3 sees is what ``DummyVecEnv([lambda: RescaleAction(gymnasium.make(id), -1, 1), ...])``
gives with the same seeds (``tests/experiments/test_sb3_vec_env.py`` checks it step by step):

- ``reset()`` returns the observations ``(n_envs, d)`` in the observation space's dtype (float64
  for the project's envs) and applies, once, the seeds of :meth:`seed` (copy ``i`` gets
  ``seed + i``) and the options of :meth:`set_options`.
- ``step`` auto-resets in the same step: the observation of a copy whose episode ended is the
  first one of its next episode; ``infos[i]["terminal_observation"]`` is the last one of the
  finished episode, ``infos[i]["TimeLimit.truncated"]`` is ``truncated and not terminated``,
  ``dones = terminated | truncated``. The finished copies are reset through the vector env's
  ``reset(options={"reset_mask": dones})``, which also clears its NEXT_STEP autoreset flag for
  them, so the vector env does not reset them a second time on the next step. As in
  ``DummyVecEnv`` an auto-reset uses no seed and no options, and ``reset_infos[i]`` gets its info.
- ``infos[i]`` holds the vector env's info of copy ``i`` (the keys its mask ``"_key"`` marks for
  that copy): reward terms, ``t``, ``energy``, ... and ``termination_reason`` on a terminated step.
  Numbers are Python floats as the single env gives them; rewards are float32 like
  ``DummyVecEnv``'s (the info's reward terms stay float64).
- ``rescale_action=True`` presents actions in ``[-1, 1]``, mapped onto the wrapped vector env's
  action bounds by the very function of Gymnasium's single-env ``RescaleAction`` (applied to the
  whole ``(n_envs, m)`` batch at once; ``gymnasium.wrappers.vector.RescaleAction`` does the same
  but loops over the copies in Python, several times the cost of a kernel step).

The copies share one vector env, so the per-env calls mean (``indices`` selects copies, as in
SB3):

- ``get_attr``: ``observation_space`` and ``action_space`` are one copy's (what SB3 sees),
  ``state`` is copy ``i``'s ``(q, q')`` and ``np_random`` its generator, like the single env's;
  any other attribute is looked up along the vector-wrapper chain (outermost first, as
  ``get_wrapper_attr`` does) and the one shared value is returned for every index, e.g.
  ``get_attr("simulation")`` gives the batched ``Simulation`` (row ``i`` is copy ``i``).
- ``set_attr`` sets the attribute once on the shared vector env (on the outermost wrapper that
  has it, else on the outermost); it affects every copy, so ``indices`` must select them all.
- ``env_method`` calls the method once on the shared vector env, whatever ``indices`` says, and
  returns its result for every index; except ``render`` (copy ``i``'s frame) and ``reset`` (resets
  only the selected copies through ``reset_mask`` and returns their ``(obs, info)``).
- ``env_is_wrapped`` says whether the vector-wrapper chain holds ``wrapper_class`` (Gymnasium
  vector wrappers; a single-env ``Monitor`` is never there: put SB3's ``VecMonitor`` on top for
  episode statistics).

numba's OpenMP threading layer, started when the first vector env of a process is built (its
parallel kernels), resets torch's intra-op thread count to numba's (2 threads for a
``torch.set_num_threads(1)`` made before); the adapter puts the caller's count back after building,
resetting and stepping the vector env.

Vector wrappers given to :func:`make_native_vec_env` that keep per-copy state must honour
``options["reset_mask"]`` at reset and must not pop it from the caller's ``options`` (Gymnasium
1.4's ``RecordEpisodeStatistics`` honours it; SB3's ``VecMonitor`` on top works as well).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import softrigid.envs  # noqa: F401  (registers the softrigid/... ids for make_vec)
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.wrappers import RescaleAction
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

__all__ = ["NativeVecEnv", "make_native_vec_env"]

VectorWrapperFn = Callable[[VectorEnv], VectorEnv]


class _SpaceOnly(gym.Env):
    """A stand-in single env that only has an action space (for the single-env RescaleAction)."""

    def __init__(self, action_space: spaces.Box) -> None:
        self.action_space = action_space


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` over one Gymnasium ``VectorEnv`` with NEXT_STEP autoreset and ``reset_mask``.

    ``env`` is an env id (built with ``gymnasium.make_vec(env, n_envs,
    vectorization_mode="vector_entry_point", **env_kwargs)``) or a ready vector env (then
    ``n_envs`` is None or its ``num_envs``, and ``env_kwargs`` None). ``wrappers`` (callables
    ``venv -> venv``, Gymnasium vector wrappers) are applied in order, before the adapter;
    ``rescale_action`` then presents the outermost action space as ``[-1, 1]``. ``seed`` seeds
    the first reset (copy ``i`` gets ``seed + i``) and the action space. See the module docstring
    for the semantics.
    """

    def __init__(
        self,
        env: str | VectorEnv,
        n_envs: int | None = None,
        *,
        seed: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        rescale_action: bool = True,
        wrappers: Iterable[VectorWrapperFn] = (),
    ) -> None:
        threads = torch.get_num_threads()
        if isinstance(env, str):
            if n_envs is None:
                n_envs = 1
            if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
                raise ValueError(f"n_envs={n_envs!r}: expected an integer >= 1")
            venv = gym.make_vec(
                env,
                num_envs=int(n_envs),
                vectorization_mode="vector_entry_point",
                **dict(env_kwargs or {}),
            )
        elif isinstance(env, VectorEnv):
            if env_kwargs:
                raise ValueError("env_kwargs apply to an env id, not to a ready vector env")
            if n_envs is not None and n_envs != env.num_envs:
                raise ValueError(f"n_envs={n_envs!r} but the vector env has {env.num_envs}")
            venv = env
        else:
            raise TypeError(f"env={env!r}: expected an env id or a gymnasium.vector.VectorEnv")
        for wrap in wrappers:
            venv = wrap(venv)
            if not isinstance(venv, VectorEnv):
                raise TypeError(f"wrapper {wrap!r} returned {venv!r}, not a VectorEnv")
        _restore_torch_threads(threads)
        mode = venv.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if AutoresetMode(mode) is not AutoresetMode.NEXT_STEP:
            raise ValueError(
                f"the vector env's autoreset_mode is {mode}; NativeVecEnv needs NEXT_STEP (it "
                "resets finished copies itself through options['reset_mask'])"
            )
        obs_space = venv.single_observation_space
        if not isinstance(obs_space, spaces.Box):
            raise TypeError(f"observation space {obs_space}: NativeVecEnv supports Box only")
        act_space = venv.single_action_space
        self._rescale: Callable[[NDArray], NDArray] | None = None
        if rescale_action:
            if not isinstance(act_space, spaces.Box):
                raise TypeError(f"rescale_action needs a Box action space, not {act_space}")
            # The single-env wrapper's own function; it broadcasts over the (n_envs, m) batch.
            # Bounds in the space's dtype (no precision warning for float32 spaces; same values).
            one = np.ones(act_space.shape, dtype=act_space.dtype)
            rescaler = RescaleAction(_SpaceOnly(act_space), -one, one)
            self._rescale = rescaler.func
            act_space = rescaler.action_space
        self.vector_env: VectorEnv = venv
        self._actions: Any = None
        super().__init__(venv.num_envs, obs_space, act_space)
        self.metadata = {
            **{k: v for k, v in venv.metadata.items() if k != "autoreset_mode"},
            "render_modes": self.metadata["render_modes"],  # SB3's: rgb_array shown as human
        }
        if seed is not None:
            self.seed(seed)
            self.action_space.seed(seed)

    # ---------------------------------------------------------------------------- reset / step
    def reset(self) -> VecEnvObs:
        """Reset every copy with the seeds and options set since the last reset (then cleared)."""
        n = self.num_envs
        threads = torch.get_num_threads()
        seeds = list(self._seeds)
        # A list of Nones would reseed the project's vector env at random: keep its generators.
        seed = None if all(s is None for s in seeds) else seeds
        groups = _option_groups(self._options, n)
        if len(groups) == 1:
            opts = groups[0][0]
            obs, info = self.vector_env.reset(seed=seed, options=dict(opts) if opts else None)
            obs = np.array(obs, dtype=self.observation_space.dtype)
            self.reset_infos = _split_info(info, n)
        else:
            # Copies with different options: one masked reset per group; the first one applies
            # the seeds (the project's vector env reseeds every copy when given seeds).
            obs = np.empty((n, *self.observation_space.shape), self.observation_space.dtype)
            for k, (opts, mask) in enumerate(groups):
                o, info = self.vector_env.reset(
                    seed=seed if k == 0 else None, options={**opts, "reset_mask": mask}
                )
                obs[mask] = np.asarray(o)[mask]
                rows = np.flatnonzero(mask)
                for i, part in zip(rows, _split_info(info, n, rows)):
                    self.reset_infos[i] = part
        self._reset_seeds()
        self._reset_options()
        _restore_torch_threads(threads)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions ``(n_envs, m)`` (in ``[-1, 1]`` with ``rescale_action``)."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every copy at once; auto-reset the finished ones in the same step."""
        actions = self._actions
        if self._rescale is not None:
            actions = self._rescale(np.asarray(actions))
        threads = torch.get_num_threads()
        obs, rewards, terminated, truncated, info = self.vector_env.step(actions)
        # A copy: SB3 keeps the array as the next step's observation, and the finished copies'
        # rows are overwritten below (a vector env may also reuse its output buffer).
        obs = np.array(obs, dtype=self.observation_space.dtype)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        infos = _split_info(
            info, self.num_envs, extra=("TimeLimit.truncated", (truncated & ~terminated).tolist())
        )
        if dones.any():
            rows = np.flatnonzero(dones)
            for i in rows:
                infos[i]["terminal_observation"] = obs[i].copy()
            reset_obs, reset_info = self.vector_env.reset(options={"reset_mask": dones})
            obs[rows] = np.asarray(reset_obs)[rows]
            for i, part in zip(rows, _split_info(reset_info, self.num_envs, rows)):
                self.reset_infos[i] = part
        _restore_torch_threads(threads)
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    # ---------------------------------------------------------------------------- per-env calls
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute per selected copy (see the module docstring for a shared vector env)."""
        idx = list(self._get_indices(indices))
        if attr_name == "observation_space":
            return [self.observation_space for _ in idx]
        if attr_name == "action_space":
            return [self.action_space for _ in idx]
        base = self.vector_env.unwrapped
        if attr_name == "state" and hasattr(base, "simulation"):
            sim = base.simulation
            return [(sim.X[i, : sim.n].copy(), sim.X[i, sim.n : 2 * sim.n].copy()) for i in idx]
        if attr_name == "np_random":
            rngs = getattr(base, "_rngs", None)  # the project's per-copy generators
            if rngs is not None:
                return [rngs[i] for i in idx]
        value = _lookup(self.vector_env, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the shared vector env (``indices`` must select every copy)."""
        idx = sorted(set(self._get_indices(indices)))
        if idx != list(range(self.num_envs)):
            raise ValueError(
                f"set_attr({attr_name!r}) for copies {idx}: the {self.num_envs} copies share one "
                "vector env, so an attribute can only be set for all of them (indices=None)"
            )
        env: Any = self.vector_env
        while True:
            if hasattr(env, attr_name):
                setattr(env, attr_name, value)
                return
            if not isinstance(env, VectorWrapper):
                setattr(self.vector_env, attr_name, value)
                return
            env = env.env

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a method of the shared vector env once; its result is returned for every
        selected copy. ``render`` returns each copy's frame, ``reset`` resets only the selected
        copies (``options`` allowed, ``seed`` not) and returns their ``(obs, info)``."""
        idx = list(self._get_indices(indices))
        if method_name == "render":
            frames = self.vector_env.render(*method_args, **method_kwargs)
            return [None if frames is None else frames[i] for i in idx]
        if method_name == "reset":
            if method_args or method_kwargs.get("seed") is not None:
                raise ValueError(
                    "env_method('reset') takes options only; seed copies through seed(), which "
                    "applies at the next reset()"
                )
            unknown = set(method_kwargs) - {"seed", "options"}
            if unknown:
                raise TypeError(f"reset() got unexpected arguments {sorted(unknown)}")
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[idx] = True
            options = {**(method_kwargs.get("options") or {}), "reset_mask": mask}
            obs, info = self.vector_env.reset(options=options)
            parts = _split_info(info, self.num_envs, np.array(idx, dtype=np.intp))
            dtype = self.observation_space.dtype
            return [(np.array(obs[i], dtype=dtype), part) for i, part in zip(idx, parts)]
        result = _lookup(self.vector_env, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """Whether the shared vector-wrapper chain holds ``wrapper_class``, per selected copy."""
        env: Any = self.vector_env
        found = False
        while True:
            if isinstance(env, wrapper_class):
                found = True
                break
            if not isinstance(env, VectorWrapper):
                break
            env = env.env
        return [found for _ in self._get_indices(indices)]

    # ---------------------------------------------------------------------------- render / close
    def get_images(self) -> Sequence[np.ndarray | None]:
        """Every copy's RGB frame (the vector env renders a tuple of them in ``rgb_array``)."""
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but this method assumes it is "
                "`rgb_array` to obtain images.",
                stacklevel=2,
            )
            return [None for _ in range(self.num_envs)]
        frames = self.vector_env.render()
        if frames is None:
            return [None for _ in range(self.num_envs)]
        return list(frames)

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The copies' frames tiled into one image (SB3's ``VecEnv.render``)."""
        return super().render(mode=mode)

    def close(self) -> None:
        """Close the vector env."""
        self.vector_env.close()


def make_native_vec_env(
    env_id: str,
    n_envs: int,
    *,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    rescale_action: bool = True,
    wrappers: Sequence[VectorWrapperFn] = (),
) -> NativeVecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` copies of ``env_id`` stepped by its native vector env.

    ``env_kwargs`` go to the vector env's constructor (the single env's arguments plus
    ``max_episode_steps``); ``wrappers`` (Gymnasium vector wrappers, callables ``venv -> venv``)
    are applied in order before the adapter; ``rescale_action`` presents actions in ``[-1, 1]``;
    ``seed`` seeds the first reset (copy ``i`` gets ``seed + i``) and the action space.
    """
    return NativeVecEnv(
        env_id,
        n_envs,
        seed=seed,
        env_kwargs=env_kwargs,
        rescale_action=rescale_action,
        wrappers=wrappers,
    )


# ------------------------------------------------------------------------------------ helpers
def _restore_torch_threads(threads: int) -> None:
    """Put torch's intra-op thread count back to ``threads``: numba's OpenMP threading layer,
    started when the process builds its first vector env (its parallel kernels), resets it to
    numba's own count."""
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def _lookup(venv: VectorEnv, name: str) -> Any:
    """``name`` on the outermost vector wrapper that has it (``get_wrapper_attr`` semantics)."""
    env: Any = venv
    while True:
        try:
            return getattr(env, name)
        except AttributeError:
            if not isinstance(env, VectorWrapper):
                raise AttributeError(
                    f"neither the vector env {venv} nor its wrappers have {name!r}"
                ) from None
            env = env.env


def _split_info(
    info: dict[str, Any],
    n: int,
    rows: NDArray[np.intp] | None = None,
    extra: tuple[str, list[Any]] | None = None,
) -> list[dict[str, Any]]:
    """A Gymnasium vector info (arrays with a leading copy axis, masks ``"_key"``) as one dict
    per copy, holding the keys its mask marks for that copy (nested dicts split alike).

    ``rows`` (copy indices) gives the dicts of those copies only, in that order. ``extra``,
    ``(key, values)`` with one value per copy (per row with ``rows``), adds a key to every dict.
    """
    count = n if rows is None else len(rows)
    keys: list[str] = []
    columns: list[Sequence[Any]] = []
    partial: list[tuple[str, Sequence[Any], NDArray[np.bool_]]] = []
    all_set: dict[int, bool] = {}  # by mask object: the vector envs share one mask array
    for key, value in info.items():
        if key.startswith("_") and key[1:] in info:
            continue  # a mask
        if isinstance(value, dict):
            column: Sequence[Any] = _split_info(value, n, rows)
        elif isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
            if rows is not None:
                value = value[rows]
            # Python numbers, as the single env gives them; arrays stay arrays (rows of one).
            column = value.tolist() if value.ndim == 1 else list(value)
        else:
            column = [value] * count
        mask = info.get("_" + key)
        if mask is not None:
            full = all_set.get(id(mask))
            if full is None:
                full = all_set[id(mask)] = bool(np.asarray(mask).all())
            if not full:
                mask = np.asarray(mask, dtype=bool)
                partial.append((key, column, mask if rows is None else mask[rows]))
                continue
        keys.append(key)
        columns.append(column)
    if extra is not None:
        keys.append(extra[0])
        columns.append(extra[1])
    if keys:
        out = [dict(zip(keys, values)) for values in zip(*columns)]
    else:
        out = [{} for _ in range(count)]
    for key, column, mask in partial:
        for j in np.flatnonzero(mask):
            out[j][key] = column[j]
    return out


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a is b:
        return True
    try:
        return bool(a == b)
    except (ValueError, TypeError):  # arrays inside: compare no further, reset them apart
        return False


def _option_groups(
    options: Sequence[dict[str, Any]], n: int
) -> list[tuple[dict[str, Any], NDArray[np.bool_]]]:
    """The copies grouped by equal reset options: ``[(options, mask (n,)), ...]``."""
    groups: list[tuple[dict[str, Any], NDArray[np.bool_]]] = []
    for i, opts in enumerate(options):
        for g_opts, mask in groups:
            if _same(g_opts, opts):
                mask[i] = True
                break
        else:
            mask = np.zeros(n, dtype=bool)
            mask[i] = True
            groups.append((opts, mask))
    return groups
