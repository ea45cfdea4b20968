"""The paper's claims, each with the tolerance that decides whether ours agrees, and where we differ.

Every :class:`Claim` names the part of ``softrigid reproduce`` whose results it reads, its ``kind``,
says the claim in words, what the paper shows or prints, and the tolerance; its ``judge`` turns the
part's results into ``(ours, agrees, note)``: ``ours`` a mapping of named numbers (units in the
names), ``agrees`` a bool. A ``paper`` claim is a statement of the paper that our run can contradict;
a ``consistency`` claim checks our own code (the force controller with an exact model, the
neo-Hookean law best on a neo-Hookean plant, the emulator against the simulation). The tolerances
are the module constants below, each next to the claims that use it; they were fixed from the
paper's wording before any run, and a claim that does not agree is reported as such. An error below
:data:`ERROR_FLOOR` is not divided by: a ratio against an error of ~1e-15 is noise, so such a claim
is judged on absolute thresholds. See ``docs/reproduce.md``.

:func:`judge_claims` evaluates every claim of the parts that ran; :func:`differences` writes the
section "where we differ from the paper" from the same results, with the numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "Claim",
    "CLAIMS",
    "KINDS",
    "judge_claims",
    "differences",
    "neo_hookean_force_ratio",
]

Results = Mapping[str, Mapping[str, Any]]  # part name -> that part's results
Judgement = tuple[dict[str, float | None], bool, str]

# ------------------------------------------------------------------------------------ tolerances
#: rad: a regulator "reaches" its target when its steady-state error (mean |e| over the last 10% of
#: the episode) is below this, about 0.6 degrees, the resolution of the paper's plots
CONVERGED = 1e-2
#: rad: an error below this (a tenth of CONVERGED) is "none" for a ratio; ratios are taken against
#: max(error, ERROR_FLOOR), so a ratio against an exact regulator's ~1e-15 cannot decide a claim
ERROR_FLOOR = 1e-3
#: the uncompensated PD "fails to eliminate" an error: at least this many times the compensated one
FAILS_FACTOR = 10.0
#: "performs much worse": at least this many times the error of each of our regulators
MUCH_WORSE = 2.0
#: an R^2 "as the paper's" when within this of the printed value
R2_TOLERANCE = 0.05
#: "marginally" better, "performs similarly": R^2 within this of the other
R2_SIMILAR = 0.05
#: the paper's force-control result: relative force error under 15% (Fig. 6b, Discussion)
FORCE_ERROR = 0.15
#: Fig. 6a: the estimated force follows the true (sensor) force, within the same 15% of it
FORCE_ESTIMATE = 0.15
#: N: the force of the paper's demonstration (Fig. 8)
DEMO_FORCE = 2.7
#: the identification plant is "no model exactly" (as real silicone): neo-Hookean R^2 below this
NOT_EXACT_R2 = 0.995
#: the ideal neo-Hookean plant: identify recovers its own law, R^2 at least this
EXACT_R2 = 0.99
#: Theorem 1: the zero dynamics reach (q_u,eq, 0) within this (rad, rad/s) from every sampled start
ZERO_DYNAMICS_TOLERANCE = 1e-3
#: Theorem 1's Vdot = -q_u'^T D_uu q_u' <= 0: the energy may rise by at most this fraction of its
#: initial value between samples (the integrator's error, RK4 at a step short against the modes)
ENERGY_RISE = 1e-6
#: rad: the set-point band of the disturbance experiment, 2% of the 0.5 rad set point
DISTURBANCE_BAND = 0.01
#: rad: the hardware-in-the-loop run matches the simulation at steady state within a few encoder
#: ticks (4096 per revolution: 1.5e-3 rad), and within this over the whole transient
HIL_STEADY = 5e-3
HIL_TRANSIENT = 3e-2

PAPER_R2 = {"neo_hookean": 0.90, "linear": 0.89, "distance": 0.89, "rejection": 0.75}

PAPER, CONSISTENCY = "paper", "consistency"
#: the claim kinds, in the order summary.md shows them
KINDS = (PAPER, CONSISTENCY)


@dataclass(frozen=True)
class Claim:
    """One claim of the paper (module docstring)."""

    id: str
    part: str
    claim: str
    paper: str
    tolerance: str
    judge: Callable[[Mapping[str, Any]], Judgement]
    kind: str = PAPER

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"claim {self.id!r}: kind={self.kind!r}; choose one of: {KINDS}")


def _per_joint(metrics: Mapping[str, Any]) -> list[float]:
    return list(metrics["steady_state_error_per_joint"])


def _floored(error: float) -> float:
    """``error`` as a ratio's denominator: never below :data:`ERROR_FLOOR` (module docstring)."""
    return max(error, ERROR_FLOOR)


# ------------------------------------------------------------------------------------ finger
def _finger_converges(spec: str) -> Callable[[Mapping[str, Any]], Judgement]:
    def judge(r: Mapping[str, Any]) -> Judgement:
        e = r["metrics"][spec]["steady_state_error"]
        return {"steady_state_error_rad": e}, e <= CONVERGED, f"{spec}, {r['episode_s']:g} s"

    return judge


def _finger_pd_error(spec: str) -> Callable[[Mapping[str, Any]], Judgement]:
    def judge(r: Mapping[str, Any]) -> Judgement:
        e1, e2 = _per_joint(r["metrics"][spec])
        ours_e2 = _per_joint(r["metrics"]["pd:feedforward"])[1]
        agrees = e2 >= max(CONVERGED, FAILS_FACTOR * _floored(ours_e2)) and e1 <= CONVERGED
        note = (
            f"{spec}: q_a,2 keeps {e2:.3g} rad ({e2 / _floored(ours_e2):.3g}x the compensated "
            f"regulator's {ours_e2:.2g} rad, floored at {ERROR_FLOOR:g}), q_a,1 {e1:.2g} rad"
        )
        return {"q_a1_error_rad": e1, "q_a2_error_rad": e2}, agrees, note

    return judge


# ------------------------------------------------------------------------------------ flipper
def _both_compensated_within(
    m: Mapping[str, Any], metric: str, bound: float, note: str
) -> Judgement:
    """Both compensated PDs (``pd:feedforward``, ``pd:feedback``) keep ``metric`` (rad) of their
    metrics ``m`` within ``bound``."""
    ff, fb = m["pd:feedforward"][metric], m["pd:feedback"][metric]
    return {"feedforward_error_rad": ff, "feedback_error_rad": fb}, max(ff, fb) <= bound, note


def _flipper_regulates(r: Mapping[str, Any]) -> Judgement:
    note = f"target {r['regulate']['target']:g} rad, {r['episode_s']:g} s"
    return _both_compensated_within(r["regulate"]["metrics"], "steady_state_error", CONVERGED, note)


def _flipper_regulation_naive(r: Mapping[str, Any]) -> Judgement:
    m = r["regulate"]["metrics"]
    none = m["pd:none"]["steady_state_error"]
    ours = {s: m[s]["steady_state_error"] for s in ("pd:feedforward", "pd:feedback")}
    ratios = {s: none / _floored(e) for s, e in ours.items()}
    agrees = min(ratios.values()) >= MUCH_WORSE and max(ours.values()) <= CONVERGED
    note = (
        ", ".join(f"{s}: {e:.3g} rad" for s, e in ours.items())
        + f"; ratios against max(error, {ERROR_FLOOR:g} rad)"
    )
    return (
        {
            "pd:none_steady_state_error_rad": none,
            "ratio_to_feedforward": ratios["pd:feedforward"],
            "ratio_to_feedback": ratios["pd:feedback"],
        },
        agrees,
        note,
    )


def _flipper_tracking_grid(r: Mapping[str, Any]) -> Judgement:
    """Ours better than the naive PD at every point of the frequency x K_P grid (the paper gives
    no number, frequency or gains for tracking: only that the naive PD does worse)."""
    g = r["grid"]
    none = g["rms_tracking_error"]["pd:none"]
    ratios = {
        s: [n / _floored(e) for n, e in zip(_flat(none), _flat(g["rms_tracking_error"][s]))]
        for s in ("pd:feedforward", "pd:feedback")
    }
    worst = {s: min(v) for s, v in ratios.items()}
    points = len(_flat(none))
    note = (
        f"{len(g['frequencies_hz'])} frequencies ({', '.join(f'{f:g}' for f in g['frequencies_hz'])}"
        f" Hz) x {len(g['K_P'])} K_P ({', '.join(f'{k:g}' for k in g['K_P'])} N m/rad), "
        f"reference amplitude {g['amplitude']:g} rad; rms errors in flipper/flipper-grid.png"
    )
    return (
        {
            "grid_points": points,
            "min_ratio_to_feedforward": worst["pd:feedforward"],
            "min_ratio_to_feedback": worst["pd:feedback"],
        },
        min(worst.values()) > 1.0,
        note,
    )


def _flat(rows: Any) -> list[float]:
    return [float(v) for row in rows for v in row]


# ------------------------------------------------------------------------------------ identification
def _r2(model: str) -> Callable[[Mapping[str, Any]], Judgement]:
    def judge(r: Mapping[str, Any]) -> Judgement:
        fit = r["fits"][model]
        ours = {"r2": fit["r2"], "r2_coupling_torque": fit["r2_coupling"]}
        note = f"R^2 of tau with k_d1 fitted; N = {r['trials']} trials"
        return ours, abs(fit["r2"] - PAPER_R2[model]) <= R2_TOLERANCE, note

    return judge


def _not_exact(r: Mapping[str, Any]) -> Judgement:
    nh = r["fits"]["neo_hookean"]["r2"]
    return (
        {"r2_neo_hookean": nh},
        nh < NOT_EXACT_R2,
        f"plant: {r['plant']} with effects {r.get('effects')!r}; {r.get('range_note', '')}".strip(),
    )


def _ideal_exact(r: Mapping[str, Any]) -> Judgement:
    ideal = r["ideal"]
    ours = {f"r2_{m}": v for m, v in ideal["r2"].items()}
    best = max(ideal["r2"], key=ideal["r2"].get)
    agrees = best == ideal["plant"] and ideal["r2"][ideal["plant"]] >= EXACT_R2
    return ours, agrees, f"the ideal {ideal['plant']} plant (effects=None), the same trials"


def _ranked(fit: Mapping[str, Any]) -> bool:
    """A fit that takes part in the ranking: fitted, physical, a finite R^2 (identify marks the
    others; a NaN must not sort anywhere)."""
    r2 = fit.get("r2")
    return fit.get("physical", True) and r2 is not None and math.isfinite(r2)


def _ranking(r: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """``(the ranked models, best first; the models identify marked not fitted or not physical)``."""
    fits = r["fits"]
    ranked = sorted((m for m in fits if _ranked(fits[m])), key=lambda m: -fits[m]["r2"])
    return ranked, [m for m in fits if m not in ranked]


def _order_note(ranked: list[str], unranked: list[str]) -> str:
    note = "ranking: " + " > ".join(ranked)
    return note + (f"; not physical or not fitted: {', '.join(unranked)}" if unranked else "")


def _nh_best(r: Mapping[str, Any]) -> Judgement:
    ranked, unranked = _ranking(r)
    ours = {f"r2_{m}": r["fits"][m]["r2"] for m in [*ranked, *unranked]}
    return ours, bool(ranked) and ranked[0] == "neo_hookean", _order_note(ranked, unranked)


def _rejection_worst(r: Mapping[str, Any]) -> Judgement:
    ranked, unranked = _ranking(r)
    ours = {f"r2_{m}": r["fits"][m]["r2"] for m in [*ranked, *unranked]}
    worst = "rejection" in unranked or (bool(ranked) and ranked[-1] == "rejection")
    return ours, worst, _order_note(ranked, unranked)


def _linear_marginal(r: Mapping[str, Any]) -> Judgement:
    nh, lin = r["fits"]["neo_hookean"]["r2"], r["fits"]["linear"]["r2"]
    return (
        {"r2_neo_hookean_minus_linear": nh - lin},
        nh - lin <= R2_SIMILAR,
        "paper: 0.90 - 0.89 = 0.01",
    )


def _rejection_small_angle(r: Mapping[str, Any]) -> Judgement:
    small = r["small_angle"]
    best = max(small["r2"].values())
    rej = small["r2"]["rejection"]
    return (
        {"r2_rejection": rej, "r2_best": best, "delta_max_rad": small["delta_max"]},
        best - rej <= R2_SIMILAR,
        f"fits restricted to |q1 - q2| <= {small['delta_max']:g} rad",
    )


# ------------------------------------------------------------------------------------ force
def _force(case: str) -> Callable[[Mapping[str, Any]], Judgement]:
    def judge(r: Mapping[str, Any]) -> Judgement:
        c = r[case]
        errors = c["errors"]
        ours = {f"error_at_{F:g}N": e for F, e in zip(r["forces"], errors)}
        ours["max_error"] = max(errors)
        note = f"plant {c['plant']}, controller on the {c['controller']} model"
        return ours, max(errors) < FORCE_ERROR, note

    return judge


def _force_estimate(r: Mapping[str, Any]) -> Judgement:
    c = r["calibrated"]
    errors = c["estimate_errors"]
    ours = {f"estimate_error_at_{F:g}N": e for F, e in zip(r["forces"], errors)}
    ours["max_estimate_error"] = max(errors)
    return (
        ours,
        max(errors) < FORCE_ESTIMATE,
        f"|F_k - F| / F over the last 10%; plant {c['plant']}, controller {c['controller']}",
    )


def _force_calibration_matters(r: Mapping[str, Any]) -> Judgement:
    cal, raw = max(r["calibrated"]["errors"]), max(r["uncalibrated"]["errors"])
    return (
        {"max_error_calibrated": cal, "max_error_uncalibrated": raw},
        cal < raw,
        f"calibration: gain {r['calibration']['gain']:.4g}, offset "
        f"{r['calibration']['offset_N']:+.3g} N over {r['calibration']['trials']} trials",
    )


def _force_demo(r: Mapping[str, Any]) -> Judgement:
    d = r["demo"]
    return (
        {"F_d_N": d["F_d"], "F_N": d["force"], "error": d["error"]},
        d["error"] < FORCE_ERROR and d["F_d"] == DEMO_FORCE,
        f"plant {d['plant']}, the calibrated linear controller; the paper shows stills, no error",
    )


# ------------------------------------------------------------------------------------ disturbance
def _dist_reach(r: Mapping[str, Any]) -> Judgement:
    m = r["metrics"]
    note = (
        "mean |e| over the 0.5 s before the first pulse; "
        f"pd:none {m['pd:none']['error_before_pulses']:.3g} rad"
    )
    return _both_compensated_within(m, "error_before_pulses", DISTURBANCE_BAND, note)


def _dist_none_fails(r: Mapping[str, Any]) -> Judgement:
    e = r["metrics"]["pd:none"]["error_before_pulses"]
    return (
        {"error_before_pulses_rad": e},
        e > DISTURBANCE_BAND,
        "mean |e| over the 0.5 s before the first pulse",
    )


def _dist_ff_moved(r: Mapping[str, Any]) -> Judgement:
    e = r["metrics"]["pd:feedforward"]["max_error_during_pulses"]
    return (
        {"max_deviation_rad": e},
        e > DISTURBANCE_BAND,
        f"pulses of {r['pulse_torque']:g} N m on link 2",
    )


def _dist_fb_rejects(r: Mapping[str, Any]) -> Judgement:
    e = r["metrics"]["pd:feedback"]["max_error_during_pulses"]
    ff = r["metrics"]["pd:feedforward"]["max_error_during_pulses"]
    return (
        {"max_deviation_rad": e, "feedforward_max_deviation_rad": ff},
        e <= DISTURBANCE_BAND,
        "the measured q_u in the compensation cancels the change of the coupling torque",
    )


# ------------------------------------------------------------------------------------ stability
def _vdot_bound(r: Mapping[str, Any]) -> Judgement:
    ce = r["report"]["counterexample"]
    if ce is None:
        return {"Vdot_max": None}, True, "K_au = 0: the omitted term vanishes"
    note = (
        f"finger, paper gains: q' = 0, e_a = ({', '.join(f'{v:.3g}' for v in ce['e_a'])}), "
        f"e_u = ({', '.join(f'{v:.3g}' for v in ce['e_u'])}) rad; positive for any gamma_1 and "
        "any K_P (the term -2 e_a^T K_au e_u / s is missing from the proof)"
    )
    return {"Vdot_J_per_s": ce["Vdot"], "eps_range_rad": ce["eps_range"]}, ce["Vdot"] <= 0, note


def _convergence(r: Mapping[str, Any]) -> Judgement:
    num = r["report"]["numerical"]
    ours = {
        "max_real_eig_per_s": max(num["max_real_eig"]),
        "basin_fraction": num["basin_fraction"],
        "basin_samples": num["basin_samples"],
    }
    # a start whose simulation blew up is no basin result, but neither is it a converged one:
    # the claim (every start converges) holds only when every start was simulated to the end
    blown = num.get("basin_non_finite", 0)
    agrees = num["locally_stable"] and num["basin_fraction"] == 1.0 and blown == 0
    note = (
        f"closed-loop Jacobian at {len(num['targets'])} targets; {num['basin_converged']}/"
        f"{num['basin_samples']} starts at rest in rest +- pi rad converged within "
        f"{num['horizon_s']:.3g} s"
    ) + (
        f"; {blown} simulation(s) blew up (non-finite), so not all starts were judged"
        if blown
        else ""
    )
    return ours, agrees, note


def _zero_dynamics_converge(r: Mapping[str, Any]) -> Judgement:
    zd = r["zero_dynamics"]
    ours = {
        "converged_fraction": min(z["converged_fraction"] for z in zd.values()),
        "worst_final_error": max(z["worst_final_error"] for z in zd.values()),
        "max_real_eig_per_s": max(z["max_real_eig"] for z in zd.values()),
    }
    agrees = (
        ours["converged_fraction"] == 1.0
        and ours["worst_final_error"] <= ZERO_DYNAMICS_TOLERANCE
        and ours["max_real_eig_per_s"] < 0
    )
    note = "; ".join(
        f"{robot}: {z['converged']}/{z['samples']} starts within {z['horizon_s']:g} s"
        for robot, z in zd.items()
    )
    return ours, agrees, note


def _zero_dynamics_energy(r: Mapping[str, Any]) -> Judgement:
    zd = r["zero_dynamics"]
    rise = max(z["max_energy_rise"] for z in zd.values())
    return (
        {"max_energy_rise_fraction": rise},
        rise <= ENERGY_RISE,
        "V = kinetic + elastic + gravity energy with q_a held at qbar_a, sampled each 10 ms",
    )


# ------------------------------------------------------------------------------------ hil
def _hil(r: Mapping[str, Any]) -> Judgement:
    whole, tail = max(r["max_abs_diff"]), max(r["max_abs_diff_tail"])
    return (
        {"max_abs_diff_rad": whole, "max_abs_diff_last_20pct_rad": tail},
        whole <= HIL_TRANSIENT and tail <= HIL_STEADY,
        f"{r['spec']} on TestbedHardware-v0 over dynamixel-sdk to the emulator, {r['steps']} steps "
        f"of {r['dt']:g} s; one encoder tick is {r['quantization_rad']:.2g} rad"
        + (
            f"; connected after {len(r['connect_failures'])} failed attempt(s) (a late PING reply)"
            if r.get("connect_failures")
            else ""
        ),
    )


_CONV = f"steady-state error <= {CONVERGED:g} rad"
_FAILS = (
    f"q_a,2 error >= {FAILS_FACTOR:g}x ours (floored at {ERROR_FLOOR:g}) and >= {CONVERGED:g} rad; "
    f"q_a,1 <= {CONVERGED:g} rad"
)
_FORCE = f"|F - F_d| / F_d < {FORCE_ERROR:g} at all four F_d"
CLAIMS: tuple[Claim, ...] = (
    Claim(
        "finger_feedforward_converges",
        "finger",
        "Our regulator (feedforward compensation, qbar_u = q_u,eq) reaches the reference "
        "(-1.1, 0.7) on the finger",
        "Fig. 3, solid lines",
        _CONV,
        _finger_converges("pd:feedforward"),
    ),
    Claim(
        "finger_feedback_converges",
        "finger",
        "The regulator with feedback compensation (qbar_u = q_u measured) reaches it too",
        "Fig. 3 (the compensated regulator); feedback is the paper's hardware variant, Fig. 7",
        _CONV,
        _finger_converges("pd:feedback"),
    ),
    Claim(
        "finger_pd_error_q2",
        "finger",
        "The PD without coupling compensation keeps a steady-state error in the coupled DOF q_a,2 "
        "(reading: the whole coupling dropped from the controller, the code's pd:none)",
        "Fig. 3, dash-dot lines",
        _FAILS,
        _finger_pd_error("pd:none"),
    ),
    Claim(
        "finger_pd_error_q2_kau_only",
        "finger",
        "The same claim, other reading: only the term K_au qbar_u dropped from eq. (controller)",
        "Fig. 3, dash-dot lines",
        _FAILS,
        _finger_pd_error("pd:no-K_au"),
    ),
    Claim(
        "flipper_regulation",
        "flipper",
        "Our regulators (feedforward, feedback) achieve set-point regulation on the flipper",
        "Fig. 4a, regulation",
        _CONV,
        _flipper_regulates,
    ),
    Claim(
        "flipper_regulation_naive_worse",
        "flipper",
        "The naive (coupling-unaware) PD performs much worse at regulation",
        "Fig. 4a",
        f"pd:none's steady-state error >= {MUCH_WORSE:g}x each of ours (floored at "
        f"{ERROR_FLOOR:g} rad), ours <= {CONVERGED:g} rad",
        _flipper_regulation_naive,
    ),
    Claim(
        "flipper_tracking_naive_worse",
        "flipper",
        "The naive PD tracks worse than ours (the paper gives no number, frequency or gains: "
        "judged over a frequency x K_P grid, the errors reported as a table and figure)",
        "Fig. 4a, tracking",
        "pd:none's rms tracking error > each of ours at every grid point",
        _flipper_tracking_grid,
    ),
    *(
        Claim(
            f"identification_r2_{model}",
            "identification",
            f"R^2 of the {model} coupling model (OLS, N = 90), on the twin with effects",
            f"R^2 = {PAPER_R2[model]:.2f}",
            f"|R^2 - {PAPER_R2[model]:.2f}| <= {R2_TOLERANCE:g}",
            _r2(model),
        )
        for model in PAPER_R2
    ),
    Claim(
        "identification_neo_hookean_best",
        "identification",
        "The neo-Hookean model fits best",
        "R^2 ranking 0.90 > 0.89 = 0.89 > 0.75",
        "highest R^2",
        _nh_best,
    ),
    Claim(
        "identification_rejection_worst",
        "identification",
        "The rejection model fits worst (poor at large angle differences)",
        "R^2 = 0.75, Fig. 5",
        "lowest R^2",
        _rejection_worst,
    ),
    Claim(
        "identification_linear_marginal",
        "identification",
        "The neo-Hookean model is only marginally better than the linear one",
        "0.90 against 0.89",
        f"R^2 difference <= {R2_SIMILAR:g}",
        _linear_marginal,
    ),
    Claim(
        "identification_rejection_small_angle",
        "identification",
        "Restricted to small angle differences, the rejection model performs like the others",
        "Discussion",
        f"R^2 within {R2_SIMILAR:g} of the best, |delta| <= 0.3 rad",
        _rejection_small_angle,
    ),
    Claim(
        "identification_no_model_exact",
        "identification",
        "No coupling model is the silicone exactly: the best R^2 stays well below 1",
        "R^2 = 0.90 at best",
        f"neo-Hookean R^2 < {NOT_EXACT_R2:g}",
        _not_exact,
    ),
    Claim(
        "identification_ideal_recovers_law",
        "identification",
        "On the ideal plant (effects=None) identify recovers the plant's own law",
        "not in the paper (a check of collect and identify)",
        f"the plant's law ranks first with R^2 >= {EXACT_R2:g}",
        _ideal_exact,
        kind=CONSISTENCY,
    ),
    Claim(
        "force_estimate_follows_force",
        "force",
        "The coupling-estimated force follows the measured force (after calibration, on the twin)",
        "Fig. 6a: estimated and actual force",
        f"|F_k - F| / F < {FORCE_ESTIMATE:g} at all four F_d",
        _force_estimate,
    ),
    Claim(
        "force_calibrated",
        "force",
        "Sensorless force control with the linear model, after calibration, converges with errors "
        "under 15% (on the twin with effects, neo-Hookean silicone)",
        "Fig. 6b: errors under 15%",
        _FORCE,
        _force("calibrated"),
    ),
    Claim(
        "force_demo_2_7N",
        "force",
        "The controller exerts the demonstration's 2.7 N",
        "Fig. 8: set to exert 2.7 N",
        f"|F - {DEMO_FORCE:g}| / {DEMO_FORCE:g} < {FORCE_ERROR:g}",
        _force_demo,
    ),
    Claim(
        "force_same_model",
        "force",
        "Plant and controller on the same (neo-Hookean) model, no effects: the controller is exact",
        "not in the paper (a check of the controller)",
        _FORCE,
        _force("same_model"),
        kind=CONSISTENCY,
    ),
    Claim(
        "force_calibration_matters",
        "force",
        "Without calibration (the linear law at the plant's small-angle stiffness) the errors are "
        "larger than after it",
        "not in the paper (it reports after calibration only)",
        "max error uncalibrated > max error calibrated",
        _force_calibration_matters,
        kind=CONSISTENCY,
    ),
    Claim(
        "disturbance_both_reach",
        "disturbance",
        "Both compensation cases (feedforward, feedback) reach the set point",
        "Fig. 7a, b",
        f"|e| <= {DISTURBANCE_BAND:g} rad before the first pulse",
        _dist_reach,
    ),
    Claim(
        "disturbance_none_fails",
        "disturbance",
        "Without compensation the set point is not reached",
        "Fig. 7c, f",
        f"|e| > {DISTURBANCE_BAND:g} rad before the first pulse",
        _dist_none_fails,
    ),
    Claim(
        "disturbance_feedforward_moved",
        "disturbance",
        "With feedforward compensation, large disturbances on the unactuated DOF move link 1 off "
        "the set point",
        "Fig. 7a, d",
        f"max |e| during the pulses > {DISTURBANCE_BAND:g} rad",
        _dist_ff_moved,
    ),
    Claim(
        "disturbance_feedback_rejects",
        "disturbance",
        "Feedback compensation fully rejects these disturbances",
        "Fig. 7b, e",
        f"max |e| during the pulses <= {DISTURBANCE_BAND:g} rad",
        _dist_fb_rejects,
    ),
    Claim(
        "theorem1_zero_dynamics_converge",
        "stability",
        "With q_a held at qbar_a, the unactuated states converge to (q_u,eq, 0) from any start "
        "(checked numerically on the finger, flipper and testbed)",
        "Theorem 1",
        f"every sampled start within {ZERO_DYNAMICS_TOLERANCE:g} of (q_u,eq, 0) at the end, and "
        "all eigenvalues of the zero dynamics' Jacobian Re < 0",
        _zero_dynamics_converge,
    ),
    Claim(
        "theorem1_vdot_nonpositive",
        "stability",
        "Along the zero dynamics Vdot = -q_u'^T D_uu q_u' <= 0",
        "Theorem 1, proof",
        f"V never rises by more than {ENERGY_RISE:g} of its initial value",
        _zero_dynamics_energy,
    ),
    Claim(
        "theorem2_vdot_bound",
        "stability",
        "Under eqs. (gamma) and (kp), Vdot <= -z^T Q z <= 0 for the proof's V (eq. bound)",
        "Theorem 2, proof",
        "Vdot <= 0 at every state (checked at the counterexample's state)",
        _vdot_bound,
    ),
    Claim(
        "theorem2_convergence",
        "stability",
        "The regulator with qbar_u = q_u,eq converges to (qbar_a, q_u,eq, 0, 0) (checked on the "
        "finger with the paper's gains, without the proof)",
        "Theorem 2; Fig. 3",
        "all closed-loop eigenvalues Re < 0 at the targets, and every sampled start converges",
        _convergence,
    ),
    Claim(
        "hil_matches_simulation",
        "hil",
        "Beyond the paper: the regulator on TestbedHardware-v0 (real dynamixel-sdk bytes to the "
        "emulator) follows the simulated testbed",
        "not in the paper (its Fig. 7 is on hardware)",
        f"max |q_hw - q_sim| <= {HIL_TRANSIENT:g} rad, <= {HIL_STEADY:g} rad over the last 20%",
        _hil,
        kind=CONSISTENCY,
    ),
)


def judge_claims(results: Results, parts: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The claims table: one row ``{id, kind, claim, paper, ours, agrees, note}`` per claim whose part
    was asked for (a key of ``parts``, each ``{"ok": bool, "error": ...}``); a claim of a part that
    failed has ``ours = None``, ``agrees = False`` and the error in its note."""
    rows = []
    for c in CLAIMS:
        if c.part not in parts:
            continue
        row: dict[str, Any] = {
            "id": c.id,
            "kind": c.kind,
            "claim": c.claim,
            "paper": c.paper,
            "tolerance": c.tolerance,
        }
        if not parts[c.part].get("ok"):
            error = parts[c.part].get("error") or "unknown error"
            row |= {
                "ours": None,
                "agrees": False,
                "note": f"not evaluated: part {c.part!r} failed: {error}",
            }
        else:
            try:
                ours, agrees, note = c.judge(results[c.part])
            except Exception as err:  # a result that lacks what the claim reads
                ours, agrees, note = None, False, f"not evaluated: {type(err).__name__}: {err}"
            row |= {"ours": ours, "agrees": bool(agrees), "note": note}
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------ differences
def neo_hookean_force_ratio(delta: float) -> dict[str, float]:
    """The paper's printed force law against the code's, per unit ``k``, at ``delta`` (rad).

    The paper prints ``F = k (lambda - lambda^-3)``; the code's generalized force is the
    energy-consistent ``dU/d delta = k phi'(delta) = 2 k tan(delta) sec^2(delta)`` (shear ``gamma =
    tan(delta)``, docs/models.md). Both have the slope ``2 k`` at ``delta = 0``, so the ratio is a
    fair comparison at equal small-angle stiffness; the linear law of that stiffness is ``2 k
    delta``."""
    from softrigid.envs.coupling import NeoHookean

    law = NeoHookean()
    lam = float(law.stretch(delta))
    paper = lam - lam**-3
    code = float(law.dphi(delta))
    return {
        "delta_rad": delta,
        "stretch": lam,
        "paper_F_per_k": paper,
        "code_torque_per_k": code,
        "linear_torque_per_k": 2 * delta,
        "ratio_code_to_paper": code / paper,
        "ratio_code_to_linear": code / (2 * delta),
    }


def differences(results: Results) -> list[dict[str, Any]]:
    """The section "where we differ from the paper": ``[{id, title, text, numbers}]``, from the
    results of the parts that ran (an item whose part did not run is left out, but the
    neo-Hookean law, which needs none)."""
    out: list[dict[str, Any]] = []
    nh = neo_hookean_force_ratio(0.5)
    more = {d: neo_hookean_force_ratio(d)["ratio_code_to_paper"] for d in (0.1, 0.3, 0.7)}
    out.append(
        {
            "id": "neo_hookean_force_law",
            "title": "The neo-Hookean force law",
            "text": (
                "The paper prints F = k (lambda - lambda^-3); the code uses the energy-consistent "
                "generalized force dU/d delta = 2 k tan(delta) sec^2(delta) of U = k (lambda^2 + "
                "lambda^-2 - 2) = k tan^2(delta) (shear gamma = tan(delta)). The two have the "
                "same small-angle slope 2k; at delta = 0.5 rad (lambda = "
                f"{nh['stretch']:.4f}) the paper's law gives {nh['paper_F_per_k']:.4f} k, the code "
                f"{nh['code_torque_per_k']:.4f} k: {nh['ratio_code_to_paper']:.3f}x the paper's "
                f"(and {nh['ratio_code_to_linear']:.3f}x the linear law of the same small-angle "
                "stiffness). The ratio grows with the angle: "
                + ", ".join(f"{v:.3f}x at {d:g} rad" for d, v in more.items())
                + ". The paper's F is dU/d lambda / 2, the derivative along the stretch; the "
                "torque on the joints is dU/d delta = 2 F d lambda / d delta (the chain rule), "
                f"and 2 d lambda / d delta = {nh['ratio_code_to_paper']:.3f} at 0.5 rad."
            ),
            "numbers": nh | {f"ratio_code_to_paper_at_{d:g}": v for d, v in more.items()},
        }
    )
    if "identification" in results:
        r = results["identification"]
        fits = r["fits"]
        out.append(
            {
                "id": "identification_r2",
                "title": "What R^2 measures in the identification",
                "text": (
                    "R^2 here is of the measured torque tau on link 1 with the joint spring k_d1 "
                    "fitted beside k (tau = k_d1 q1 + k phi'(delta)); the joint spring explains "
                    "part of the variance whatever the coupling model. R^2 of the coupling torque "
                    "alone, tau - k_d1 q1 against k phi'(delta): "
                    + ", ".join(
                        f"{m} {f['r2_coupling']:.3f} (of tau {f['r2']:.3f})"
                        for m, f in fits.items()
                    )
                    + ". The plant is the twin: neo-Hookean silicone with the testbed's effects "
                    "(the XM430's current-to-torque curve, friction and stiction, gear backlash, "
                    "a viscoelastic branch, encoder ticks), identified from the commanded torque "
                    "as the hardware logs it; "
                    + r.get("range_note", "")
                    + ". On the ideal plant (no effects, noise "
                    + f"{r['ideal']['noise_q']:g} rad, {r['ideal']['noise_tau']:g} N m) the "
                    "neo-Hookean law is right by construction: "
                    + ", ".join(f"{m} {v:.4f}" for m, v in r["ideal"]["r2"].items())
                    + "."
                ),
                "numbers": {
                    m: {"r2": f["r2"], "r2_coupling_torque": f["r2_coupling"]}
                    for m, f in fits.items()
                },
            }
        )
    if "finger" in results:
        m = results["finger"]["metrics"]
        none, kau = _per_joint(m["pd:none"]), _per_joint(m["pd:no-K_au"])
        out.append(
            {
                "id": "uncompensated_baseline",
                "title": "What the uncompensated baseline drops",
                "text": (
                    'The paper compares with "an identical PD regulator without the coupling '
                    "compensation\". The code's pd:none drops the whole coupling from the "
                    "controller's model (its K_aa share on q_a,2 as well as K_au qbar_u); the "
                    "literal reading drops only K_au qbar_u from eq. (controller). On the finger: "
                    f"whole coupling dropped, q_a,2 keeps {none[1]:.4f} rad (q_a,1 {none[0]:.2g}); "
                    f"only K_au qbar_u dropped, q_a,2 keeps {kau[1]:.4f} rad (q_a,1 {kau[0]:.2g}). "
                    "Both keep the error the paper describes."
                ),
                "numbers": {
                    "whole_coupling_q_a2_error_rad": none[1],
                    "K_au_only_q_a2_error_rad": kau[1],
                },
            }
        )
    if "stability" in results:
        rep = results["stability"]["report"]
        ce, num = rep["counterexample"], rep["numerical"]
        text = (
            "The proof of Theorem 2 keeps only -2 e_a^T Khat_a e_a / (1 + 2 e_a^T e_a) of Vdot. "
            "Putting the control law into the actuated rows gives M_a q'' = -(C_a + Dhat_a) q' - "
            "(K_P + K_aa) e_a - K_au (q_u - qbar_u): at q' = 0 the term -2 e_a^T K_au e_u / s "
            "remains, linear in e_a, and the printed conditions do not bound it when K_au != 0 "
            "(the intrinsically coupled case the paper is about)."
        )
        if ce is not None:
            text += (
                f" On the finger with the paper's gains: Vdot = {ce['Vdot']:+.4f} J/s at q' = 0, "
                f"e_a = ({', '.join(f'{v:.4g}' for v in ce['e_a'])}), e_u = "
                f"({', '.join(f'{v:.3g}' for v in ce['e_u'])}) rad (the directional derivative of "
                f"the proof's V along the closed loop; the closed form gives {ce['Vdot_closed_form']:+.4f}), "
                f"positive for every 0 < eps < {ce['eps_range']:.4f} rad along e_a = (0, eps), "
                "for any gamma_1 and any K_P. So the printed conditions alone do not prove "
                'convergence there; certify says "the paper\'s sufficient condition", not '
                '"proven".'
            )
        text += (
            " The closed loop itself does converge: "
            f"max Re(eig) of its Jacobian {max(num['max_real_eig']):.4f} 1/s over "
            f"{len(num['targets'])} targets, {num['basin_converged']}/{num['basin_samples']} "
            "sampled starts converged. The cross term of Q re-derived from the paper's own Vdot is "
            "gamma_1 alpha_GK / 2 + sigma_max(Dhat_a), tighter than both printed forms: the lower "
            f"bound on lambda_min(K_P + K_aa) is {rep['kp_lower_bound']:.5g} N m/rad as printed in "
            f"(kp), {rep['kp_lower_bound_printed_Q12']:.5g} with Q_12 as printed, "
            f"{rep['kp_lower_bound_rederived']:.5g} re-derived, against "
            f"{rep['lambda_min_KP_Kaa']:.3g} for the paper's finger gains. Elastic dominance "
            f"(the paper's other route) does not hold on the finger's range either: min eig of "
            f"K + d2U_G/dq2 = {rep['elastic_dominance_min_eig']:.3g} N m/rad."
        )
        out.append(
            {
                "id": "theorem2",
                "title": "Theorem 2: the proof's gap, and the bounds",
                "text": text,
                "numbers": {
                    "Vdot_counterexample": ce["Vdot"] if ce else None,
                    "kp_lower_bound_printed_kp": rep["kp_lower_bound"],
                    "kp_lower_bound_printed_Q12": rep["kp_lower_bound_printed_Q12"],
                    "kp_lower_bound_rederived": rep["kp_lower_bound_rederived"],
                    "lambda_min_KP_Kaa": rep["lambda_min_KP_Kaa"],
                    "max_real_eig": max(num["max_real_eig"]),
                },
            }
        )
    if "force" in results:
        f = results["force"]
        out.append(
            {
                "id": "force_sign",
                "title": "Sign convention and stiffness of the force controller",
                "text": (
                    "The paper writes e_f = F_k(q) - F_d and leaves the gains' signs implicit; the "
                    "code uses e_f = F_d - F_k(q) with all gains >= 0. The uncalibrated controller "
                    "has the linear law at the plant's small-angle stiffness "
                    f"({f['coupling_stiffness']:g} N m/rad); calibrated, its estimate is "
                    f"{f['calibration']['gain']:.4g} F_k {f['calibration']['offset_N']:+.3g} N "
                    f"(least squares over {f['calibration']['trials']} calibration trials; the "
                    "neo-Hookean twin stiffens, so one line cannot fit the whole range: largest "
                    f"relative residual {f['calibration']['max_relative_residual']:.2g})."
                ),
                "numbers": {"coupling_stiffness": f["coupling_stiffness"]},
            }
        )
    return out
