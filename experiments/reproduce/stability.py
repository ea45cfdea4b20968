"""The ``stability`` part of ``softrigid reproduce`` (Theorem 2): ``check_stability`` for the paper's
finger gains, the printed and re-derived bounds, the counterexample to the proof's ``Vdot <= 0`` and
the numerical check of the closed loop. See ``docs/reproduce.md`` and ``docs/stability.md``."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np
from softrigid.controllers.stability import StabilityReport

from ..checks import atomic_write_text
from .common import Progress, pyplot, save_figure, write_json
from .settings import (
    FINGER,
    PAPER_REFERENCE,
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
    result = {"settings": kw, "report": report.to_dict(), "summary": text}
    write_json(out / "stability.json", result)
    bar.update("plots")
    return result
