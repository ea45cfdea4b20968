"""Whether a robot's physics step (``dt / substeps``, fixed-step RK4) resolves its fastest mode.

The env integrates with RK4 at ``h = dt / substeps``; a linear mode ``lambda`` of the plant grows
by ``|R(h lambda)|`` per step, ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``, so a step with ``|R| >
1`` for a mode of the rest pose diverges within a few steps (``model={"dt": 1.0}`` on Finger-v0
did, blamed afterwards on "reduce dt or raise substeps"). :func:`check_physics_step` refuses it at
construction, naming the substeps and the dt that would do (docs/models.md, "Units and signs").
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .multibody import MultibodyModel

__all__ = ["check_physics_step", "rest_modes"]


def rest_modes(model: MultibodyModel) -> NDArray[np.complex128]:
    """Eigenvalues (2k,) in 1/s of the plant linearized at its rest pose (``joint_rest``, still,
    no torque), over its ``k`` joints that are not locked: ``M q'' + (K + dG/dq + K_wall) q +
    (D + D_wall) q' = 0``. The walls count as pressed (their stiffness and damping at the
    contact radius), as the force task presses them every episode. The twin's effects (gear
    backlash, viscoelastic branches) are not included: their data are chosen to be resolved by
    the default step (docs/models.md)."""
    q = np.asarray(model.joint_rest, dtype=np.float64)
    n = model.n
    M = model.mass_matrix(q)
    K = model.stiffness_hessian(q) + model.gravity_hessian(q)
    D = np.array(model.damping, dtype=np.float64).reshape(n, n)
    for wall in model.walls:
        t = model.T[wall.link]  # the wall's link angle as a combination of the joints
        K = K + wall.stiffness * wall.radius**2 * np.outer(t, t)
        D = D + wall.damping * wall.radius**2 * np.outer(t, t)
    free = [i for i in range(n) if not (model.locked and model.locked[i])]
    M, K, D = (X[np.ix_(free, free)] for X in (M, K, D))
    k = len(free)
    if k == 0:
        return np.zeros(0, dtype=np.complex128)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((k, k)), np.eye(k)], [-Minv @ K, -Minv @ D]])
    return np.linalg.eigvals(A)


def _growth(h: float, modes: NDArray[np.complex128]) -> float:
    """The largest ``|R(h lambda)|`` over ``modes``: RK4's growth per step of ``h`` s."""
    z = h * modes
    return float(np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24).max(initial=0.0))


def _longest_step(modes: NDArray[np.complex128]) -> float:
    """The longest physics step (s) at which no mode grows (bisection; RK4's region ends below
    ``3 / |lambda|``)."""
    fastest = float(np.abs(modes).max(initial=0.0))
    if fastest == 0.0:
        return math.inf
    lo, hi = 0.0, 3.0 / fastest
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _growth(mid, modes) <= 1.0 else (lo, mid)
    return lo


def _down(x: float) -> float:
    """``x`` rounded down to 3 significant digits (a bound the user may copy and be accepted)."""
    unit = 10.0 ** (math.floor(math.log10(x)) - 2)
    return math.floor(x / unit) * unit


def check_physics_step(model: MultibodyModel, dt: float, substeps: int, owner: str) -> None:
    """Refuse (``ValueError``) a control step ``dt`` s with ``substeps`` RK4 steps whose physics
    step makes a mode of ``model``'s rest pose grow (:func:`rest_modes`). ``owner`` names the
    parameters in the message (``FingerParams``)."""
    modes = rest_modes(model)
    # a conservative mode (no damping) sits on the imaginary axis, where |R| < 1 up to h|lambda|
    # = 2.83; the tolerance keeps round-off at |R| = 1 (a free joint, lambda = 0) accepted
    if _growth(dt / substeps, modes) <= 1.0 + 1e-9:
        return
    longest = _longest_step(modes)
    needed = math.ceil(dt / longest)
    fastest = float(np.abs(modes).max())
    raise ValueError(
        f"{owner}.dt={dt:g} s with substeps={substeps} is a physics step of {dt / substeps:.3g} "
        f"s, too long for this robot: its fastest mode at the rest pose ({fastest:.4g} 1/s, the "
        "couplings, joint springs and walls against the link inertias) grows by "
        f"{_growth(dt / substeps, modes):.3g} per RK4 step, so the integration would diverge; "
        f"give substeps >= {needed} (at most 10000) or dt <= {_down(longest * substeps):.3g} s"
    )
