"""The one place that chooses between the compiled kernels and the NumPy equations.

A model runs compiled when every coupling model has a compiled form (a built-in law); a user's
coupling law runs on the NumPy equations of :mod:`~softrigid.envs.multibody`, with the same results
(tested). Integration, diagnostics, the fused env step and the equilibrium Newton all pass through
here, and so does the split of a batch into chunks for the threaded kernels.

The env step's NumPy form (:class:`NumpyEnvStep`) is the twin of ``_kernels.env_step_*``: it
integrates with the model and scores with :mod:`~softrigid.envs.step_contract`, the one home of the
reward and the status.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numpy.typing import NDArray

from . import _kernels, kernel_cache
from .effects import delivered_torque, quantize
from .step_contract import StepLayout, reward_terms, step_status

if TYPE_CHECKING:
    from .multibody import MultibodyModel

# A wheel ships the kernels compiled: file them where numba looks before any kernel is called
# (nothing to do from a source checkout, or once they are there; envs/kernel_cache.py).
kernel_cache.seed()

__all__ = [
    "use_compiled",
    "num_chunks",
    "integrate",
    "diagnostics",
    "equilibrium_newton",
    "refine_equilibrium",
    "make_env_step",
    "CompiledEnvStep",
    "NumpyEnvStep",
    "announce_compiles",
]

Array = NDArray[np.float64]

#: how long a compile of one tree size's kernels takes, as the note says it (docs/models.md, "The
#: first step on a fresh install": 15 s idle, 30 s under load to a first Finger-v0 step)
COMPILE_TIME = "15-30 s on an idle machine, minutes under load"


def announce_compiles(write: Callable[[str], Any]) -> Callable[[], None]:
    """Call ``write(message)`` once, when numba first compiles a kernel of ``_kernels`` in this
    process: a specialization its disk cache does not hold (a fresh checkout, an edited
    ``_kernels.py``, a new tree size), which takes seconds where a cached one loads at once. The
    message names the tree size (the kernel's ``tag``). Returns the function that stops it. The
    command line tools call it; the library never does (a program stays quiet)."""
    from numba.core import event

    class _Note(event.Listener):
        said = False

        def on_start(self, ev: Any) -> None:
            if self.said:
                return
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            if func is None or func.__module__ != _kernels.__name__:
                return
            self.said = True
            write(_compile_message(func, ev.data.get("args", ())))

        def on_end(self, ev: Any) -> None:
            pass

    listener = _Note()
    event.register("numba:compile", listener)
    return lambda: event.unregister("numba:compile", listener)


def _compile_message(func: Callable[..., Any], args: tuple[Any, ...]) -> str:
    """The note of a compile of ``func`` for the numba types ``args``: the tree size is the
    ``ndim`` of its ``tag`` argument (``_kernels.size_tag``; 0 for the trees above
    ``MAX_UNROLLED``)."""
    names = list(inspect.signature(func).parameters)
    size = ""
    if "tag" in names and names.index("tag") < len(args):
        n = getattr(args[names.index("tag")], "ndim", None)
        if n:
            size = f" for a {n}-link tree"
        elif n == 0:
            size = f" for a tree of more than {_kernels.MAX_UNROLLED} links"
    return f"compiling the kernels{size} ({COMPILE_TIME}; once: numba caches them)"


def use_compiled(model: MultibodyModel, compiled: bool | None = None) -> bool:
    """Whether ``model`` runs compiled: ``compiled=None`` when it can, ``False`` never, ``True``
    when it can (a model without a compiled form runs on NumPy whatever is asked)."""
    can = model.compiled
    return can if compiled is None else bool(compiled) and can


def num_chunks(batch: int) -> int:
    """How many chunks the threaded kernels split ``batch`` rows into (a few per thread, so
    uneven rows balance)."""
    return max(1, min(batch, 4 * numba.get_num_threads()))


def integrate(
    model: MultibodyModel,
    x: Array,
    u: Array,
    dt: float,
    substeps: int,
    *,
    parallel: bool = False,
    compiled: bool | None = None,
) -> None:
    """Advance ``x`` (B, 2n) in place over ``dt`` s in ``substeps`` RK4 steps with input ``u``
    (B, n) in N m (``MultibodyModel.step``)."""
    if not use_compiled(model, compiled):
        model.integrate_numpy(x, u, dt, substeps)
        return
    h = dt / substeps
    if model.effects is not None:  # the extended state (effects.py)
        ep = model.effects_params
        if parallel and x.shape[0] > 1:
            nchunks = num_chunks(x.shape[0])
            _kernels.rk4_fx_parallel(x, u, h, substeps, *model.kernel_params, ep, nchunks)
        else:
            _kernels.rk4_fx_serial(x, u, h, substeps, *model.kernel_params, ep)
        return
    if parallel and x.shape[0] > 1:
        _kernels.rk4_parallel(x, u, h, substeps, *model.kernel_params, num_chunks(x.shape[0]))
    else:
        _kernels.rk4_serial(x, u, h, substeps, *model.kernel_params)


def diagnostics(
    model: MultibodyModel, x: Array, *, compiled: bool | None = None
) -> tuple[Array, Array, Array]:
    """``(energy (B,) J, delta (B, E) rad, contact force (B, W) N)`` of states ``x`` (B, 2n)."""
    if not use_compiled(model, compiled):
        return model.diagnostics_numpy(x)
    B = x.shape[0]
    energy = np.empty(B)
    delta = np.empty((B, len(model.couplings)))
    force = np.empty((B, len(model.walls)))
    if model.effects is not None:
        _kernels.diagnostics_fx(
            np.ascontiguousarray(x),
            *model.kernel_params,
            model.effects_params,
            energy,
            delta,
            force,
        )
        return energy, delta, force
    _kernels.diagnostics(np.ascontiguousarray(x), *model.kernel_params, energy, delta, force)
    return energy, delta, force


def equilibrium_newton(
    model: MultibodyModel, q: Array, tol: float, max_iter: int
) -> NDArray[np.bool_] | None:
    """The compiled form of ``equilibrium.unactuated_equilibrium``'s Newton on the rows of ``q``
    (B, n) (actuated entries: ``qbar_a``; unactuated: the start), solved in place. Returns which
    rows converged, or None when the model has no compiled form (the caller runs NumPy)."""
    if not use_compiled(model):
        return None
    converged = np.zeros(q.shape[0], dtype=np.bool_)
    uidx = np.array(model.unactuated, dtype=np.int64)
    _kernels.equilibrium(q, uidx, *model.kernel_params, tol, max_iter, converged)
    return converged


def refine_equilibrium(
    model: MultibodyModel,
    Q: Array,
    qbar: Array,
    q_u_eq: Array,
    aidx: NDArray[np.int64],
    uidx: NDArray[np.int64],
    tol: float,
    max_iter: int,
) -> bool:
    """A tracking step's warm-started ``q_u,eq``, compiled (``_kernels.refine_equilibrium``):
    True when every row of ``q_u_eq`` (B, k) settled from its last value for the new ``qbar``
    (B, m) and took it; False, ``q_u_eq`` untouched, otherwise or when the model has no compiled
    form (the caller then runs the full solver). ``Q`` (B, n) is scratch; ``aidx`` (m,) and
    ``uidx`` (k,) the model's actuated and unactuated joints."""
    if not use_compiled(model):
        return False
    return _kernels.refine_equilibrium(
        Q, qbar, q_u_eq, aidx, uidx, *model.kernel_params, tol, max_iter
    )


class CompiledEnvStep:
    """One fused control step of every copy, compiled (``_kernels.env_step_*``)."""

    def __init__(
        self,
        model: MultibodyModel,
        layout: StepLayout,
        sp: Array,
        batch: int,
        parallel: bool,
        motor: Any = None,
        sensing: Array | None = None,
    ) -> None:
        self.fp, self.ip, self.tag = model.kernel_params
        self.sp, self.cols = sp, layout.offsets
        self.parallel = bool(parallel and batch > 1)
        self.nchunks = num_chunks(batch)
        # The effects' step (extended state, motor curve ``motor``: effects.MotorCurve or None).
        self.effects = model.effects is not None or motor is not None
        self.ep = model.effects_params
        self.mp = np.zeros(0) if motor is None else motor.kernel_params()
        self.sn = np.zeros(0) if sensing is None else np.asarray(sensing, dtype=np.float64)
        self.effects = self.effects or self.sn.size > 0
        self.delivered = np.zeros((batch, model.m))  # N m the motor delivered, last step

    def __call__(
        self, X: Array, act: Array, ext: Array, goal: Array, ref: Array, out: Array
    ) -> bool:
        """Step ``X`` (B, 2n) in place with actions ``act`` (B, m) and external torques ``ext``
        (B, n); write the outcome into ``out`` (B, width). False when an action is not finite
        (then nothing changed)."""
        if self.effects:
            if self.parallel:
                return _kernels.env_step_fx_parallel(
                    X, act, ext, goal, ref, out, self.delivered, self.fp, self.ip, self.tag,
                    self.sp, self.cols, self.ep, self.mp, self.sn, self.nchunks,
                )  # fmt: skip
            return _kernels.env_step_fx_serial(
                X, act, ext, goal, ref, out, self.delivered, self.fp, self.ip, self.tag,
                self.sp, self.cols, self.ep, self.mp, self.sn,
            )  # fmt: skip
        if self.parallel:
            return _kernels.env_step_parallel(
                X,
                act,
                ext,
                goal,
                ref,
                out,
                self.fp,
                self.ip,
                self.tag,
                self.sp,
                self.cols,
                self.nchunks,
            )
        return _kernels.env_step_serial(
            X, act, ext, goal, ref, out, self.fp, self.ip, self.tag, self.sp, self.cols
        )


class NumpyEnvStep:
    """The NumPy twin of :class:`CompiledEnvStep` (same arguments, same outcome)."""

    def __init__(
        self,
        model: MultibodyModel,
        layout: StepLayout,
        dt: float,
        substeps: int,
        force_task: bool,
        weights: Mapping[str, float],
        torque_limit: Array,
        motor: Any = None,
        sensing: Array | None = None,
    ) -> None:
        self.motor = motor  # effects.MotorCurve between the clipped action and the joint, or None
        self.sn = np.zeros(0) if sensing is None else np.asarray(sensing, dtype=np.float64)
        self.delivered: Array | None = None
        self.model, self.layout = model, layout
        self.dt, self.substeps, self.force_task = dt, substeps, force_task
        self.weights, self.torque_limit = dict(weights), np.asarray(torque_limit, dtype=float)
        self.actuated = list(model.actuated)
        self.valid_lo, self.valid_hi = model.valid_range

    def __call__(
        self, X: Array, act: Array, ext: Array, goal: Array, ref: Array, out: Array
    ) -> bool:
        if not np.isfinite(act).all():
            return False
        model, n = self.model, self.model.n
        tau = np.clip(act, -self.torque_limit, self.torque_limit)
        u = ext.copy()
        self.delivered = tau if self.motor is None else delivered_torque(tau, self.motor)
        u[:, self.actuated] += self.delivered
        prev = X.copy()
        model.integrate_numpy(X, u, self.dt, self.substeps)
        energy, delta, force = model.diagnostics_numpy(X)
        finite = np.isfinite(X).all(axis=1) & np.isfinite(energy)
        if not finite.all():
            X[~finite] = prev[~finite]  # the observation is the last finite state
            energy, delta, force = model.diagnostics_numpy(X)
        status = step_status(finite, delta, self.valid_lo, self.valid_hi)
        err = force[:, :1] - ref if self.force_task else X[:, self.actuated] - ref
        terms = reward_terms(err, X[:, n : 2 * n], tau, self.torque_limit, self.weights)
        seen = (prev if self.sn.size and self.sn[0] else X)[:, : 2 * n]
        if self.sn.size and self.sn[1]:  # the same grids as the kernel's (effects.quantize)
            grid = np.concatenate([self.sn[3 : 3 + n], np.full(n, self.sn[2])])
            seen = quantize(seen, grid)
        self.layout.pack(out, seen, goal, tau, energy, terms, status, force, delta)
        return True


def make_env_step(
    model: MultibodyModel,
    layout: StepLayout,
    *,
    dt: float,
    substeps: int,
    force_task: bool,
    weights: Mapping[str, float],
    torque_limit: Any,
    batch: int,
    parallel: bool = False,
    compiled: bool | None = None,
    motor: Any = None,
    sensing: Array | None = None,
) -> CompiledEnvStep | NumpyEnvStep:
    """The env step for ``model``: compiled when it can be (and ``compiled`` is not False),
    else the NumPy twin. ``motor`` (an ``effects.MotorCurve``) turns each clipped action into
    the torque the servo delivers (``effects.delivered_torque``); ``sensing``
    (``effects.sensing_params``) makes the observation the sensed state."""
    if use_compiled(model, compiled):
        sp = _kernels.pack_step(
            dt / substeps, substeps, force_task, dict(weights), torque_limit, model.actuated
        )
        return CompiledEnvStep(model, layout, sp, batch, parallel, motor, sensing)
    return NumpyEnvStep(
        model, layout, dt, substeps, force_task, weights, torque_limit, motor, sensing
    )
