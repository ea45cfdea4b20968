"""The ``stability`` part of ``softrigid reproduce`` (Theorem 2): ``check_stability`` for the paper's
finger gains, the printed and re-derived bounds, the counterexample to the proof's ``Vdot <= 0`` and
the numerical check of the closed loop. See ``docs/reproduce.md`` and ``docs/stability.md``."""

from __future__ import annotations

import math
import pathlib
from typing import Any

import numpy as np
from numpy.typing import NDArray
from softrigid.controllers.stability import StabilityReport

from ..checks import atomic_write_text
from .common import Progress, pyplot, save_figure, write_json
from .settings import (
    FINGER,
    FLIPPER,
    PAPER_REFERENCE,
    TESTBED,
    Settings,
    stability_settings,
)


def finger_stability_report(s: Settings) -> StabilityReport:
    """``softrigid certify softrigid/Finger-v0`` with the paper's gains (``controllers.stability.
    certify``: range rest +- pi, targets the target range's corners and the paper's reference, last),
    with :func:`stability_settings`."""
    import softrigid.envs  # noqa: F401  (registers the env ids)
    from softrigid.controllers.stability import certify

    kw = stability_settings(s)
    return certify(
        FINGER,
        kw["K_P"],
        kw["K_D"],
        q_range=kw["q_range"],
        samples=kw["samples"],
        seed=kw["seed"],
        basin_samples=kw["basin_samples"],
    )


def part_stability(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """Theorem 2: the bounds and verdict for the paper's finger gains, the proof's gap, and the
    numerical check (``check_stability``)."""
    import softrigid.envs as se
    from softrigid.controllers.stability import closed_loop_jacobian, paper_lyapunov_rate
    from softrigid.envs.equilibrium import unactuated_equilibrium

    report = finger_stability_report(s)
    bar.update("check_stability")
    kw = stability_settings(s)
    model = se.FingerParams().build()
    qbar_a = np.array(PAPER_REFERENCE)
    q_u_eq = float(unactuated_equilibrium(model, qbar_a)[0])
    eps = np.linspace(-0.15, 0.35, 201)
    X = np.zeros((len(eps), 6))
    X[:, 0], X[:, 1], X[:, 2] = qbar_a[0], qbar_a[1] + eps, q_u_eq + 0.5
    rate = paper_lyapunov_rate(model, kw["K_P"], kw["K_D"], qbar_a, X, report.gamma_1)
    scale = 1 + 2 * eps**2  # s = 1 + 2 e_a^T e_a
    K_22 = float(model.stiffness_hessian(X[0, :3])[1, 1])  # K_aa's entry of q2 (joint + coupling)
    kept = -2 * (kw["K_P"] + K_22) * eps**2 / scale  # the proof's -2 e_a^T (K_P + K_aa) e_a / s
    text = report.summary()
    atomic_write_text(out / "stability.txt", text + "\n")
    bar.update("counterexample")

    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.plot(eps, rate, lw=1.6, label="Vdot of the proof's V (along the closed loop)")
    a.plot(eps, kept, "--", lw=1.2, label="the term the proof keeps, -2 e_a^T Khat_aa e_a / s")
    a.axhline(0, color="0.3", lw=0.8)
    a.fill_between(eps, 0, rate, where=rate > 0, color="C3", alpha=0.2, label="Vdot > 0")
    a.set_xlabel(r"$\epsilon$ (rad): $e_a = (0, \epsilon)$, $e_u = 0.5$ rad, $\dot q = 0$")
    a.set_ylabel("Vdot (J/s)")
    a.legend(fontsize=7)
    a.grid(alpha=0.3)
    a.set_title("a) the proof's Vdot on the finger, paper gains", fontsize=10)
    num = report.numerical
    for k, target in enumerate(num.targets):
        ev = np.linalg.eigvals(closed_loop_jacobian(model, kw["K_P"], kw["K_D"], target))
        b.scatter(
            ev.real, ev.imag, s=18, label=f"qbar_a = ({target[0]:g}, {target[1]:g})", color=f"C{k}"
        )
    b.axvline(0, color="0.3", lw=0.8)
    b.set_xscale("symlog", linthresh=1.0)
    b.set_xlim(right=0.5)
    b.set_xlabel("Re (1/s)")
    b.set_ylabel("Im (1/s)")
    b.legend(fontsize=7)
    b.grid(alpha=0.3)
    b.set_title(
        f"b) closed-loop eigenvalues; basin {num.basin_converged}/{num.basin_samples} converged",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, out / "stability.png")
    result = {
        "settings": kw,
        "report": report.to_dict(),
        "summary": text,
        "zero_dynamics": {
            robot: zero_dynamics_check(env_id, samples=kw["zero_dynamics_samples"], seed=kw["seed"])
            for robot, env_id in ZERO_DYNAMICS_ROBOTS.items()
        },
    }
    bar.update("theorem 1")
    write_json(out / "stability.json", result)
    bar.update("plots")
    return result


# ----------------------------------------------------------------------------------- Theorem 1
#: the robots whose zero dynamics the Theorem 1 check runs (the paper's theorem is for any)
ZERO_DYNAMICS_ROBOTS = {"finger": FINGER, "flipper": FLIPPER, "testbed": TESTBED}


def _zero_dynamics_jacobian(model: Any, q_star: NDArray, h: float = 1e-6) -> NDArray:
    """The Jacobian (2u, 2u) in 1/s of the zero dynamics (``model`` with its actuated joints
    locked) in ``(q_u, q_u')`` at the rest ``q_star`` (n,)."""
    u = list(model.unactuated)
    n, k = model.n, 2 * len(u)
    X = np.tile(np.concatenate([q_star, np.zeros(n)]), (2 * k, 1))
    for i in range(k):
        col = u[i] if i < len(u) else n + u[i - len(u)]
        X[i, col] += h
        X[k + i, col] -= h
    qdd = model.forward_dynamics(X[:, :n], X[:, n:], np.zeros((2 * k, n)))
    f = np.hstack([X[:, [n + j for j in u]], qdd[:, u]])
    return ((f[:k] - f[k:]) / (2 * h)).T


def zero_dynamics_check(
    env_id: str,
    *,
    samples: int,
    seed: int,
    q_range: float = 1.0,
    qd_range: float = 1.0,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Theorem 1 checked on ``env_id``'s robot (:func:`zero_dynamics_of` its model, rest angles,
    target range and default target). ``env_kwargs``: for ``gymnasium.make`` (e.g. ``model``
    overrides)."""
    import gymnasium as gym

    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        sim = env.unwrapped.simulation
        plant = sim.model
        rest = np.array(sim.params.joint_rest, dtype=np.float64)
        targets = (np.array(sim.target_low), np.array(sim.target_high))
        default = np.array(sim.default_target)
    finally:
        env.close()
    result = zero_dynamics_of(
        plant,
        rest=rest,
        targets=targets,
        default=default,
        samples=samples,
        seed=seed,
        q_range=q_range,
        qd_range=qd_range,
    )
    return {"env_id": env_id, **result}


def zero_dynamics_of(
    plant: Any,
    *,
    rest: NDArray,
    targets: tuple[NDArray, NDArray],
    default: NDArray,
    samples: int,
    seed: int,
    q_range: float = 1.0,
    qd_range: float = 1.0,
) -> dict[str, Any]:
    """Theorem 1 checked on the robot ``plant`` (a ``MultibodyModel``): its actuated joints held at
    ``qbar_a`` (drawn in ``targets = (low, high)``, (m,) each), ``samples`` starts of the
    unactuated joints drawn in ``rest`` (n,) ``+- q_range`` rad (inside the couplings' valid range)
    with velocities in ``+- qd_range`` rad/s, integrated (the model's RK4) for 12 time constants of
    the slowest zero-dynamics mode at the ``default`` target (at most 60 s); each start's final
    distance to ``(q_u,eq(qbar_a), 0)`` and the largest rise of the energy ``V`` between control
    steps (the proof's ``Vdot = -q_u'^T D_uu q_u' <= 0``), as a fraction of ``V``'s initial distance
    from its final value."""
    from dataclasses import replace

    from softrigid.envs.equilibrium import unactuated_equilibrium

    from ..claims import ZERO_DYNAMICS_TOLERANCE

    lo_t, hi_t = targets
    n, a, u = plant.n, list(plant.actuated), list(plant.unactuated)
    model = replace(plant, walls=(), locked=tuple(j in a for j in range(n)))
    q_star = np.zeros(n)
    q_star[a] = default
    q_star[u] = unactuated_equilibrium(model, default)
    eig = np.linalg.eigvals(_zero_dynamics_jacobian(model, q_star))
    max_re = float(eig.real.max())
    dt = 0.01
    horizon = 60.0 if max_re >= 0 else float(min(60.0, max(2.0, 12.0 / -max_re)))
    steps = int(math.ceil(horizon / dt))
    substeps = max(1, int(math.ceil(dt * float(np.abs(eig).max()) / 0.5)))
    rng = np.random.default_rng(seed)
    starts = np.empty((0, n))
    for _ in range(100):  # rejection sampling into the couplings' valid ranges
        q = np.tile(rest, (4 * samples, 1))
        q[:, a] = rng.uniform(lo_t, hi_t, (4 * samples, len(a)))
        q[:, u] = rest[u] + rng.uniform(-q_range, q_range, (4 * samples, len(u)))
        starts = np.vstack([starts, q[model.in_valid_range(q)]])
        if len(starts) >= samples:
            break
    starts = starts[:samples]
    X = np.hstack([starts, np.zeros_like(starts)])
    X[:, [n + j for j in u]] = rng.uniform(-qd_range, qd_range, (len(starts), len(u)))
    goal_u = unactuated_equilibrium(model, starts[:, a])
    zero = np.zeros((len(X), n))
    V = [model.energy(X[:, :n], X[:, n:])]
    for _ in range(steps):
        model.step(X, zero, dt, substeps)
        V.append(model.energy(X[:, :n], X[:, n:]))
    V = np.array(V)  # (steps + 1, B)
    scale = np.maximum(np.abs(V[0] - V[-1]), 1e-12)
    rise = float(np.max(np.maximum(np.diff(V, axis=0), 0.0) / scale))
    err = np.hstack([X[:, u] - goal_u, X[:, [n + j for j in u]]])
    err = np.abs(err).max(axis=1)
    held = np.abs(X[:, a] - starts[:, a]).max()
    ok = np.isfinite(err) & (err <= ZERO_DYNAMICS_TOLERANCE)
    return {
        "samples": int(len(starts)),
        "converged": int(ok.sum()),
        "converged_fraction": float(ok.mean()),
        "worst_final_error": float(np.nanmax(np.where(np.isfinite(err), err, np.inf))),
        "max_real_eig": max_re,
        "eigenvalues": [[float(z.real), float(z.imag)] for z in eig[np.argsort(-eig.real)]],
        "horizon_s": steps * dt,
        "physics_dt": dt / substeps,
        "max_energy_rise": rise,
        "actuated_drift_rad": float(held),
        "q_range": q_range,
        "qd_range": qd_range,
    }
