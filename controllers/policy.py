"""The policy interface every controller here (and, later, every RL agent) shares.

A policy maps an observation to an action: ``policy(obs) -> action``, ``policy.reset()``, and
stable-baselines3's ``policy.predict(obs, state=None, episode_start=None, deterministic=True) ->
(action, state)``. Observations may be one ``(d,)`` vector or a batch ``(B, d)``; the action has the
same leading shape. A subclass writes one method, :meth:`Policy._act` on a batch (template method,
as in double_pendulum's ``AbstractController``); the base class handles shapes, per-row resets and
the SB3 form, so classical and learned policies share one evaluation path.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from softrigid.envs.observation_layout import ObservationLayout
from softrigid.envs.validation import real_array

__all__ = ["MAX_GAIN", "Policy", "ObservationLayout", "as_gain_matrix"]

#: The largest gain any controller, the command line and the stability check take (a matrix
#: gain's largest eigenvalue): beyond it a torque limit of 10 N m is reached at an error of 1e-8
#: rad, a bang-bang law rather than a PD, and the closed loop's eigenvalues overflow double
#: precision long before a robot could use it. Re-exported as ``controllers.gains.MAX_GAIN``.
MAX_GAIN = 1e9


def as_gain_matrix(name: str, value: ArrayLike, m: int, *, allow_zero: bool = False) -> NDArray:
    """A gain as an (m, m) symmetric positive (semi)definite matrix from a scalar, a diagonal (m,)
    or a matrix (m, m); a clear ``ValueError`` otherwise."""
    if isinstance(value, np.ndarray):  # say it as the user would write it, not as array([...])
        value = value.tolist()
    what = (
        f"a number, {m} numbers (a diagonal) or a symmetric {m}x{m} matrix, "
        f"{'positive semidefinite' if allow_zero else 'positive definite'}"
    )
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} is invalid: expected {what}") from None
    if raw.dtype.kind not in "iuf":  # strings, bools, objects: never read as a gain
        raise ValueError(f"{name}={value!r} is not numeric (dtype {raw.dtype}): expected {what}")
    arr = raw.astype(np.float64)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.ndim == 1:
        if arr.shape != (m,):
            raise ValueError(f"{name}={value!r} has {arr.shape[0]} entries: expected {what}")
        arr = np.diag(arr)
    if arr.shape != (m, m) or not np.all(np.isfinite(arr)) or not np.allclose(arr, arr.T):
        raise ValueError(f"{name}={value!r} (shape {arr.shape}) is invalid: expected {what}")
    eigenvalues = np.linalg.eigvalsh(arr)
    low = eigenvalues.min()
    if low < 0 or (low == 0 and not allow_zero):
        raise ValueError(
            f"{name}={value!r} is invalid: expected {what} (smallest eigenvalue {low:g})"
        )
    if eigenvalues.max() > MAX_GAIN:
        raise ValueError(
            f"{name}={value!r} is out of range (largest eigenvalue {eigenvalues.max():g}): "
            f"expected {what}, at most {MAX_GAIN:g} (a larger gain is a bang-bang law, not a PD)"
        )
    return arr


class Policy(ABC):
    """Base of every policy: shapes, resets and the stable-baselines3 ``predict`` form.

    Subclasses implement :meth:`_act` (a batch of observations to a batch of actions) and, if
    they keep state per episode (an integrator, a clock), :meth:`_reset_rows`.
    """

    #: Observation dimension the policy expects (None: any).
    obs_dim: int | None = None

    def __call__(self, obs: ArrayLike) -> NDArray[np.float64]:
        batch, single = self._as_batch(obs)
        action = self._act(batch)
        return action[0] if single else action

    def predict(
        self,
        observation: ArrayLike,
        state: Any = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float64], Any]:
        """stable-baselines3's form: ``(action, state)``; ``episode_start`` (B,) resets rows."""
        batch, single = self._as_batch(observation)
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape != (batch.shape[0],):
                raise ValueError(
                    f"episode_start has {starts.size} entries for a batch of {batch.shape[0]} "
                    "observations; expected one flag per observation"
                )
            if starts.any():
                self._reset_rows(np.flatnonzero(starts), batch.shape[0])
        action = self._act(batch)
        return (action[0] if single else action), state

    def reset(self) -> None:
        """Forget everything about the current episode (all rows)."""
        self._reset_rows(None, 0)

    def _reset_rows(self, rows: NDArray | None, batch_size: int) -> None:
        """Reset the state of ``rows`` (None: all). Stateless policies do nothing."""
        return None

    @abstractmethod
    def _act(self, obs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Actions (B, m) for observations (B, d)."""

    def _as_batch(self, obs: ArrayLike) -> tuple[NDArray[np.float64], bool]:
        d = "d" if self.obs_dim is None else self.obs_dim
        name = type(self).__name__
        raw = real_array(
            obs,
            lambda: (
                f"{name} got an observation that is not a ({d},) or (B, {d}) array of "
                f"numbers ({obs!r:.60}): its rows differ in length"
            ),
            lambda dtype: (
                f"{name} got an observation of dtype {dtype} ({obs!r:.60}); expected "
                f"real numbers, shape ({d},) or (B, {d})"
            ),
        )
        arr = raw.astype(np.float64, copy=False)
        single = arr.ndim == 1
        batch = arr[None] if single else arr
        if batch.ndim != 2 or (self.obs_dim is not None and batch.shape[1] != self.obs_dim):
            raise ValueError(
                f"{type(self).__name__} got an observation of shape {arr.shape}; expected "
                f"({self.obs_dim},) or (B, {self.obs_dim})"
            )
        if not np.isfinite(batch).all():  # refused before any state (an integrator) sees it
            row, col = np.argwhere(~np.isfinite(batch))[0]
            raise ValueError(
                f"{type(self).__name__} got a non-finite observation ({float(batch[row, col])!r} at "
                f"row {row}, element {col}); a softrigid env never returns one (it ends the "
                "episode): check the sensor or the wrapper that made it"
            )
        return batch, single
