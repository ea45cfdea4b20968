"""``softrigid reproduce``: every file, every claim, the numbers of the project's own functions, and a
part that fails reported without stopping the others."""

from __future__ import annotations

import argparse
import json
import math
import warnings

import numpy as np
import pytest
from softrigid.controllers import CollocatedPD
from softrigid.experiments import claims as cl
from softrigid.experiments import reproduce as rp
from softrigid.experiments.checks import UsageError
from softrigid.experiments.claims import CLAIMS
from softrigid.experiments.evaluate import EvaluationJob, evaluate, rollout

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("reproduce")

QUICK = rp.Settings(quick=True, seed=0)

EXPECTED_FILES = {
    "finger": ["finger.png", "finger.json"],
    "flipper": [
        "flipper-regulate.png",
        "flipper-track.png",
        "flipper-snapshots.png",
        "flipper-grid.png",
        "flipper.json",
    ],
    "identification": [
        "trials.csv",
        "trials.run.yml",
        "identify/identify.json",
        "identify/identify.png",
        "identify/run.yml",
        "identification-r2.png",
        "identification.json",
    ],
    "force": ["force.png", "force-errors.png", "force.json"],
    "disturbance": ["disturbance.png", "disturbance.json"],
    "stability": ["stability.png", "stability.json", "stability.txt"],
    "hil": ["hil.png", "hil.json", "hil-trial-log.csv"],
}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One quick reproduce of every part, two processes (as `--quick --jobs 2`)."""
    out = tmp_path_factory.mktemp("reproduce") / "out"
    summary = rp.reproduce(out, quick=True, jobs=2, progress=False, argv=["test"])
    return out, summary


def _claim(summary, claim_id):
    (row,) = [c for c in summary["claims"] if c["id"] == claim_id]
    return row


def command_jobs() -> int:
    from softrigid.experiments.commands.reproduce import default_jobs

    return default_jobs()


def test_quick_run_writes_every_file_and_every_claim(quick_run):
    out, summary = quick_run
    for part in rp.PARTS:
        assert summary["parts"][part]["ok"], (part, summary["parts"][part]["traceback"])
    for part, names in EXPECTED_FILES.items():
        for name in names:
            assert (out / part / name).is_file(), f"{part}/{name}"
            assert f"{part}/{name}" in summary["parts"][part]["files"]
    rl = summary["parts"]["rl"]["results"]
    assert (out / "rl" / ("rl.txt" if rl["skipped"] else "rl.json")).is_file()
    for name in ("summary.json", "summary.md", "run.yml"):
        assert (out / name).is_file()
    on_disk = json.loads((out / "summary.json").read_text())
    assert {c["id"] for c in on_disk["claims"]} == {c.id for c in CLAIMS}
    for c in on_disk["claims"]:
        assert set(c) >= {"id", "kind", "claim", "paper", "ours", "agrees", "note"}
        assert c["kind"] in ("paper", "consistency"), c
        assert isinstance(c["agrees"], bool) and isinstance(c["ours"], dict), c
    assert {"versions", "seed", "wall_time_s", "parts"} <= set(on_disk)
    for part in rp.PARTS:
        assert {"ok", "wall_time_s", "files"} <= set(on_disk["parts"][part])
    md = (out / "summary.md").read_text()
    assert "## Where we differ from the paper" in md
    paper_table = md.index("## Claims of the paper")
    own_table = md.index("## Checks of our own code")
    assert md.index("| force_same_model |") > own_table > md.index("| force_calibrated |")
    assert md.index("| finger_feedforward_converges |") > paper_table
    assert "## Flipper tracking over frequency and K_P" in md
    for title in (
        "neo-Hookean force law",
        "What R^2 measures",
        "uncompensated baseline",
        "Theorem 2",
    ):
        assert title in md


def test_every_png_is_a_valid_image_of_sensible_size(quick_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    out, _ = quick_run
    pngs = sorted(out.rglob("*.png"))
    assert len(pngs) >= 11
    for path in pngs:
        img = mpimg.imread(path)
        h, w = img.shape[:2]
        assert img.ndim == 3 and img.shape[2] in (3, 4), path
        assert 250 <= h <= 4000 and 400 <= w <= 4000, (path, img.shape)
        assert float(np.std(img[..., :3])) > 0.01, f"{path} is blank"


def test_finger_numbers_are_evaluates(quick_run):
    _, summary = quick_run
    job = rp.finger_settings(QUICK)
    results, _ = evaluate(job, progress=False)
    ff = _claim(summary, "finger_feedforward_converges")["ours"]
    assert ff["steady_state_error_rad"] == pytest.approx(
        results["pd:feedforward"]["steady_state_error"], rel=1e-12
    )
    none = _claim(summary, "finger_pd_error_q2")["ours"]
    assert [none["q_a1_error_rad"], none["q_a2_error_rad"]] == pytest.approx(
        results["pd:none"]["steady_state_error_per_joint"], rel=1e-12
    )
    # the other reading: the feedforward law minus K_au qbar_u (K_au = -k_c on q2, the paper's 2)
    import gymnasium as gym

    env = gym.make("softrigid/Finger-v0", **job.env_kwargs)
    policy = CollocatedPD.for_env(env, **job.gains, compensation="no_kau")
    base = CollocatedPD.for_env(env, **job.gains, compensation="feedforward")
    obs, info = env.reset(seed=0)
    delta = policy(obs) - base(obs)
    np.testing.assert_allclose(delta, [0.0, 2.0 * info["q_u_eq"][0]], atol=1e-12)
    traj = rollout(env, policy, job.seed)
    env.close()
    kau = _claim(summary, "finger_pd_error_q2_kau_only")["ours"]
    assert kau["q_a2_error_rad"] == pytest.approx(
        np.mean(np.abs(traj.q[-201:, 1] - traj.qbar_a[-201:, 1])), rel=1e-9
    )


def test_flipper_numbers_are_evaluates(quick_run):
    _, summary = quick_run
    regulate, _ = evaluate(rp.flipper_settings(QUICK, "regulate"), progress=False)
    row = _claim(summary, "flipper_regulation_naive_worse")["ours"]
    assert row["pd:none_steady_state_error_rad"] == pytest.approx(
        regulate["pd:none"]["steady_state_error"], rel=1e-12
    )
    grid = summary["parts"]["flipper"]["results"]["grid"]
    kw = rp.flipper_grid_settings(QUICK)
    assert grid["frequencies_hz"] == kw["frequencies_hz"] and 0.5 in kw["frequencies_hz"]
    i, j = kw["K_P"].index(2.0), kw["frequencies_hz"].index(0.5)
    track, _ = evaluate(rp.flipper_settings(QUICK, "track"), progress=False)  # 0.5 Hz, K_P 2
    for spec in rp.PD_SPECS:
        assert grid["rms_tracking_error"][spec][i][j] == pytest.approx(
            track[spec]["rms_tracking_error"], rel=1e-9
        )


def test_identification_numbers_are_identifys(quick_run, tmp_path):
    from softrigid.experiments.identify import identify
    from softrigid.experiments.reproduce.identification import collect_trials

    _, summary = quick_run
    kw = rp.identification_settings(QUICK)
    c = kw["collect"]
    path = tmp_path / "trials.csv"
    collect_trials(c, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fits, _ = identify(path, **kw["identify"])
        small, _ = identify(path, delta_max=kw["delta_max"], **kw["identify"])
    for model, fit in fits.items():
        assert _claim(summary, f"identification_r2_{model}")["ours"]["r2"] == pytest.approx(
            fit.r2, rel=1e-12
        )
    row = _claim(summary, "identification_rejection_small_angle")["ours"]
    assert row["r2_rejection"] == pytest.approx(small["rejection"].r2, rel=1e-12)
    assert c["trials"] == 90  # the paper's N, in the quick run too
    assert c["env_kwargs"]["effects"] == "testbed"


def test_identification_range_ends_at_the_motor_curve():
    """The held trial at the range's end needs the torque at the end of the XM430's graph."""
    from softrigid.envs.coupling import NeoHookean

    reach = rp.settings.identification_range()
    q = reach["angle_max"]
    assert 0.05 * q + 0.25 * float(NeoHookean().dphi(q)) == pytest.approx(reach["torque_limit"])
    assert reach["torque_limit"] == pytest.approx((1.8 - 0.13) / 0.56)  # e-Manual reading


def test_force_numbers_are_evaluates(quick_run):
    import gymnasium as gym
    from softrigid.experiments.evaluate import episode_metrics, policy_gains

    _, summary = quick_run
    kw = rp.force_settings(QUICK)
    F = 1.0
    job = EvaluationJob(
        kw["env_id"], ["force-pid"], seed=kw["seed"], env_kwargs={**kw["ideal"], "target": F}
    )
    same, _ = evaluate(job, progress=False)
    row = _claim(summary, "force_same_model")["ours"]
    assert row["error_at_1N"] == pytest.approx(same["force-pid"]["force_error_rel"], rel=1e-9)
    part = summary["parts"]["force"]["results"]
    cal = part["calibration"]
    gains = policy_gains("force-pid", kw["env_id"])
    env = gym.make(kw["env_id"], **kw["twin"], target=F)
    policy = rp.force.linear_controller(env, gains, (cal["gain"], cal["offset_N"]))
    traj = rollout(env, policy, kw["seed"])
    layout = rp.common.layout_of(env)
    env.close()
    m = episode_metrics(traj, layout.actuated, layout.task, layout.dt)
    row = _claim(summary, "force_calibrated")["ours"]
    assert row["error_at_1N"] == pytest.approx(m["force_error_rel"], rel=1e-9)
    # the calibration: a line through the sensor readings of the trials in the operating range
    used = np.array(cal["used"])
    x, y = np.array(cal["estimate_N"])[used], np.array(cal["sensor_N"])[used]
    assert np.polyfit(x, y, 1) == pytest.approx([cal["gain"], cal["offset_N"]], rel=1e-9)


def test_disturbance_numbers_are_evaluates(quick_run):
    _, summary = quick_run
    results, trajs = evaluate(rp.disturbance_settings(QUICK), progress=False)
    (tr,) = trajs["pd:feedforward"]
    e = np.abs(tr.q[:, 0] - tr.qbar_a[:, 0])
    during = (tr.t >= 3.0 - 1e-9) & (tr.t < 4.5 - 1e-9) | (tr.t >= 6.0 - 1e-9) & (tr.t < 7.5 - 1e-9)
    row = _claim(summary, "disturbance_feedforward_moved")["ours"]
    assert row["max_deviation_rad"] == pytest.approx(e[during].max(), rel=1e-12)
    part = summary["parts"]["disturbance"]["results"]["metrics"]
    for spec in rp.PD_SPECS:
        assert part[spec]["steady_state_error"] == pytest.approx(
            results[spec]["steady_state_error"], rel=1e-12
        )


def test_stability_numbers_are_check_stabilitys(quick_run):
    import softrigid.envs as se
    from softrigid.controllers.stability import check_stability

    _, summary = quick_run
    kw = rp.stability_settings(QUICK)
    report = check_stability(
        se.FingerParams().build(),
        kw["K_P"],
        kw["K_D"],
        q_low=np.full(3, -kw["q_range"]),
        q_high=np.full(3, kw["q_range"]),
        targets=[[-1.5, -0.5], [0.0, 1.2], [-1.1, 0.7]],  # the finger's target range, the reference
        samples=kw["samples"],
        seed=kw["seed"],
        basin_samples=kw["basin_samples"],
    )
    row = _claim(summary, "theorem2_vdot_bound")
    assert row["ours"]["Vdot_J_per_s"] == pytest.approx(report.counterexample.Vdot, rel=1e-12)
    assert row["agrees"] is False  # the proof's bound fails: reported, not tuned away
    conv = _claim(summary, "theorem2_convergence")["ours"]
    assert conv["max_real_eig_per_s"] == pytest.approx(max(report.numerical.max_real_eig))
    assert conv["basin_fraction"] == report.numerical.basin_fraction
    (theorem,) = [d for d in summary["differences"] if d["id"] == "theorem2"]
    for key, value in (
        ("kp_lower_bound_printed_kp", report.kp_lower_bound),
        ("kp_lower_bound_printed_Q12", report.kp_lower_bound_printed_Q12),
        ("kp_lower_bound_rederived", report.kp_lower_bound_rederived),
    ):
        assert theorem["numbers"][key] == pytest.approx(value, rel=1e-12)


def test_hil_simulation_side_is_evaluates(quick_run):
    _, summary = quick_run
    kw = rp.hil_settings(QUICK)
    job = EvaluationJob(
        "softrigid/Testbed-v0",
        [kw["spec"]],
        seed=kw["seed"],
        env_kwargs={
            "model": {"dt": kw["dt"], "substeps": 5},
            "max_episode_steps": kw["steps"],
            "effects": kw["effects"],
        },
    )
    sim, _ = evaluate(job, progress=False)
    part = summary["parts"]["hil"]["results"]
    assert kw["effects"] == part["effects"] == "testbed"  # the emulator runs the same twin
    assert part["simulation_metrics"]["rms_tracking_error"] == pytest.approx(
        sim[kw["spec"]]["rms_tracking_error"], rel=1e-12
    )
    # the twin over the bus (the Goal Current's rounding, the encoder's ticks, the motor curve)
    # is the twin in simulation: the same steady-state error (the motor curve's offset leaves
    # ~0.29 rad for a law that does not know it)
    assert part["hardware_metrics"]["steady_state_error"] == pytest.approx(
        part["simulation_metrics"]["steady_state_error"], abs=2e-3
    )


@pytest.mark.slow
def test_hil_hardware_side_is_reproducible(quick_run, tmp_path):
    """The emulator in lock step: the same run again gives the same hardware trajectory."""
    _, summary = quick_run
    again = rp.part_hil(tmp_path, QUICK, rp.Progress("hil", 3, None, False))
    first = summary["parts"]["hil"]["results"]
    assert again["max_abs_diff"] == pytest.approx(first["max_abs_diff"], abs=1e-12)


def test_differences_carry_the_numbers(quick_run):
    _, summary = quick_run
    by_id = {d["id"]: d for d in summary["differences"]}
    nh = by_id["neo_hookean_force_law"]["numbers"]
    # at 0.5 rad: lambda = 1.3098, paper's k (lambda - lambda^-3) = 0.8647 k, code 2 k tan sec^2
    assert nh["paper_F_per_k"] == pytest.approx(0.86475, rel=1e-4)
    assert nh["code_torque_per_k"] == pytest.approx(2 * math.tan(0.5) / math.cos(0.5) ** 2)
    assert nh["ratio_code_to_paper"] == pytest.approx(1.6406, rel=1e-4)
    ident = by_id["identification_r2"]["numbers"]
    assert set(ident) == {"linear", "distance", "rejection", "neo_hookean"}
    base = by_id["uncompensated_baseline"]["numbers"]
    assert base["whole_coupling_q_a2_error_rad"] > base["K_au_only_q_a2_error_rad"] > 0.01


# --------------------------------------------------------------------------------- failures, CLI
def _parser() -> argparse.ArgumentParser:
    from softrigid.experiments.cli import build_parser

    return build_parser()


def test_a_part_that_raises_is_reported_and_the_others_run(tmp_path, monkeypatch, capsys):
    def broken(out, settings, bar):
        raise RuntimeError("injected failure")

    monkeypatch.setitem(rp.PART_FUNCTIONS, "finger", broken)
    out = tmp_path / "out"
    args = _parser().parse_args(
        # one process: the monkeypatched part lives in this one (spawned workers import afresh)
        ["reproduce", "--out", str(out), "--quick", "--only", "finger,disturbance", "--jobs", "1"]
    )
    assert args.func(args) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["parts"]) == {"finger", "disturbance"}
    finger, dist = summary["parts"]["finger"], summary["parts"]["disturbance"]
    assert finger["ok"] is False and "injected failure" in finger["error"]
    assert "RuntimeError" in finger["traceback"]
    assert dist["ok"] is True and (out / "disturbance" / "disturbance.png").is_file()
    rows = {c["id"]: c for c in summary["claims"]}
    assert rows["finger_feedforward_converges"]["agrees"] is False
    assert "not evaluated" in rows["finger_feedforward_converges"]["note"]
    assert rows["disturbance_feedback_rejects"]["agrees"] is True
    assert not any(c["id"].startswith("flipper") for c in summary["claims"])
    assert "part finger failed: RuntimeError: injected failure" in capsys.readouterr().err
    assert "parts that failed: finger" in (out / "summary.md").read_text()


def test_same_seed_same_numbers(tmp_path):
    a = rp.reproduce(tmp_path / "a", quick=True, only="disturbance", progress=False)
    b = rp.reproduce(tmp_path / "b", quick=True, only=["disturbance"], progress=False)
    assert a["claims"] == b["claims"]


def test_options_are_refused_before_any_work(tmp_path):
    with pytest.raises(UsageError, match="'nope' is not a part; choose from: finger"):
        rp.reproduce(tmp_path / "x", only="finger,nope", progress=False)
    with pytest.raises(UsageError, match="jobs=0"):
        rp.reproduce(tmp_path / "x", jobs=0, progress=False)
    assert not (tmp_path / "x").exists()
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "keep.txt").write_text("mine")
    with pytest.raises(UsageError, match="force"):
        rp.reproduce(taken, only="rl", progress=False)
    assert sorted(p.name for p in taken.iterdir()) == ["keep.txt"]
    with pytest.raises(SystemExit):
        _parser().parse_args(["reproduce", "--jobs", "0"])


def test_the_command_line_has_help_and_defaults():
    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    p = sub.choices["reproduce"]
    options = [a for a in p._actions if a.option_strings and a.dest != "help"]
    assert {a.option_strings[0] for a in options} == {
        "--out",
        "--quick",
        "--only",
        "--jobs",
        "--seed",
        "--force",
    }
    for action in options:
        assert "default" in action.help, action.option_strings
    args = parser.parse_args(["reproduce"])
    assert (args.out, args.quick, args.only, args.jobs, args.seed) == (None, False, None, None, 0)
    assert command_jobs() >= 1  # None: the cores this process may use
    from softrigid.experiments.commands import reproduce as command

    assert args.func is command.run


def test_rl_part_skips_cleanly_without_agents(tmp_path, monkeypatch):
    monkeypatch.setattr(rp.rl, "AGENTS_DIR", tmp_path / "no-agents")
    result = rp.part_rl(tmp_path, QUICK, rp.Progress("rl", 1, None, False))
    assert result["skipped"].startswith("skipped: no committed agent under experiments/agents/")
    assert (tmp_path / "rl.txt").read_text().startswith("skipped")


# --------------------------------------------------------------------------------- each judge
# Synthetic results either side of each claim's tolerance. The numbers are the paper's (15%, the
# R^2 it prints) or the tolerance's documented value written here, not read from claims.py: a
# changed tolerance fails these tests.
def _finger(ours_e2=3e-5, none=(1e-5, 0.25), kau=(1e-5, 0.15), ff=3e-5, fb=3e-5):
    m = {
        "pd:feedforward": {
            "steady_state_error": ff,
            "steady_state_error_per_joint": [1e-5, ours_e2],
        },
        "pd:feedback": {"steady_state_error": fb, "steady_state_error_per_joint": [1e-5, 1e-5]},
        "pd:none": {"steady_state_error_per_joint": list(none)},
        "pd:no-K_au": {"steady_state_error_per_joint": list(kau)},
    }
    return {"metrics": m, "episode_s": 20.0}


def _flipper(ff=1e-15, fb=1e-15, none=0.06, track_none=0.2, track_ff=0.15, track_fb=0.09):
    reg = {"pd:feedforward": ff, "pd:feedback": fb, "pd:none": none}
    table = {"pd:feedforward": track_ff, "pd:feedback": track_fb, "pd:none": track_none}
    return {
        "regulate": {
            "metrics": {s: {"steady_state_error": e} for s, e in reg.items()},
            "target": 0.6,
        },
        "episode_s": 10.0,
        "grid": {
            "frequencies_hz": [0.5, 1.0],
            "K_P": [2.0],
            "K_D": 0.3,
            "amplitude": 0.5,
            "rms_tracking_error": {s: [[v, v]] for s, v in table.items()},
        },
    }


def _ident(nh=0.90, lin=0.89, dist=0.89, rej=0.75, small_rej=0.95, ideal_nh=0.9997):
    r2 = {"neo_hookean": nh, "linear": lin, "distance": dist, "rejection": rej}
    return {
        "fits": {m: {"r2": v, "r2_coupling": v} for m, v in r2.items()},
        "trials": 90,
        "plant": "neo_hookean",
        "effects": "testbed",
        "small_angle": {"delta_max": 0.3, "r2": {**{m: 0.97 for m in r2}, "rejection": small_rej}},
        "ideal": {"plant": "neo_hookean", "r2": {**r2, "neo_hookean": ideal_nh}},
    }


def _force(cal=0.10, raw=0.40, same=1e-9, est=0.05, demo=0.10):
    def case(e, est_e=0.05):
        return {"plant": "p", "controller": "c", "errors": [e] * 4, "estimate_errors": [est_e] * 4}

    return {
        "forces": [0.5, 1.0, 1.5, 2.0],
        "calibrated": case(cal, est),
        "uncalibrated": case(raw),
        "same_model": case(same),
        "calibration": {"gain": 1.5, "offset_N": -0.2, "trials": 8},
        "demo": {"F_d": 2.7, "force": 2.7 * (1 + demo), "error": demo, "plant": "p"},
    }


def _dist(ff=1e-15, fb=1e-15, none=0.03, ff_pulse=0.07, fb_pulse=0.004):
    m = {
        "pd:feedforward": {"error_before_pulses": ff, "max_error_during_pulses": ff_pulse},
        "pd:feedback": {"error_before_pulses": fb, "max_error_during_pulses": fb_pulse},
        "pd:none": {"error_before_pulses": none, "max_error_during_pulses": 0.1},
    }
    return {"metrics": m, "pulse_torque": 0.05}


def _stab(frac=1.0, final=1e-5, eig=-3.0, rise=1e-12, vdot=0.1, basin=1.0, eig2=-0.4):
    z = {
        "converged_fraction": frac,
        "worst_final_error": final,
        "max_real_eig": eig,
        "max_energy_rise": rise,
        "converged": int(32 * frac),
        "samples": 32,
        "horizon_s": 2.0,
    }
    return {
        "zero_dynamics": {"finger": z},
        "report": {
            "counterexample": {"Vdot": vdot, "e_a": [0, 0.1], "e_u": [0.5], "eps_range": 0.2},
            "numerical": {
                "max_real_eig": [eig2],
                "locally_stable": eig2 < 0,
                "basin_fraction": basin,
                "basin_samples": 32,
                "basin_converged": int(32 * basin),
                "targets": [[0, 0]],
                "horizon_s": 10.0,
            },
        },
    }


def _hil(whole=0.002, tail=0.0015):
    return {
        "max_abs_diff": [whole, 0.0],
        "max_abs_diff_tail": [tail, 0.0],
        "spec": "pd:feedback",
        "steps": 400,
        "dt": 0.005,
        "quantization_rad": 1.5e-3,
    }


JUDGE_CASES = {  # claim id: (results that agree, results that do not)
    "finger_feedforward_converges": (_finger(ff=0.0099), _finger(ff=0.0101)),
    "finger_feedback_converges": (_finger(fb=0.0099), _finger(fb=0.0101)),
    # 10x ours, ours floored at 1e-3 rad: 0.011 rad against ours at 1e-15 agrees, 0.0099 does not
    "finger_pd_error_q2": (_finger(ours_e2=1e-15, none=(0, 0.011)), _finger(none=(0, 0.0099))),
    "finger_pd_error_q2_kau_only": (
        _finger(ours_e2=0.002, kau=(0, 0.021)),
        _finger(ours_e2=0.002, kau=(0, 0.019)),
    ),
    "flipper_regulation": (_flipper(fb=0.0099), _flipper(fb=0.0101)),
    # 2x ours floored at 1e-3: against an exact regulator 0.0021 agrees and 0.0019 does not
    "flipper_regulation_naive_worse": (_flipper(none=0.0021), _flipper(none=0.0019)),
    "flipper_tracking_naive_worse": (_flipper(track_none=0.151), _flipper(track_none=0.149)),
    "identification_r2_neo_hookean": (_ident(nh=0.949), _ident(nh=0.951)),
    "identification_r2_linear": (_ident(lin=0.841), _ident(lin=0.839)),
    "identification_r2_distance": (_ident(dist=0.939), _ident(dist=0.941)),
    "identification_r2_rejection": (_ident(rej=0.701), _ident(rej=0.699)),
    "identification_neo_hookean_best": (_ident(), _ident(lin=0.91)),
    "identification_rejection_worst": (_ident(), _ident(dist=0.70)),
    "identification_linear_marginal": (_ident(lin=0.851), _ident(lin=0.849)),
    "identification_rejection_small_angle": (_ident(small_rej=0.921), _ident(small_rej=0.919)),
    "identification_no_model_exact": (_ident(nh=0.994), _ident(nh=0.996)),
    "identification_ideal_recovers_law": (_ident(ideal_nh=0.991), _ident(ideal_nh=0.989)),
    "force_estimate_follows_force": (_force(est=0.149), _force(est=0.151)),
    "force_calibrated": (_force(cal=0.149), _force(cal=0.151)),
    "force_demo_2_7N": (_force(demo=0.149), _force(demo=0.151)),
    "force_same_model": (_force(same=0.149), _force(same=0.151)),
    "force_calibration_matters": (_force(cal=0.10, raw=0.11), _force(cal=0.10, raw=0.09)),
    "disturbance_both_reach": (_dist(fb=0.0099), _dist(fb=0.0101)),
    "disturbance_none_fails": (_dist(none=0.0101), _dist(none=0.0099)),
    "disturbance_feedforward_moved": (_dist(ff_pulse=0.0101), _dist(ff_pulse=0.0099)),
    "disturbance_feedback_rejects": (_dist(fb_pulse=0.0099), _dist(fb_pulse=0.0101)),
    "theorem1_zero_dynamics_converge": (_stab(final=0.00099), _stab(final=0.00101)),
    "theorem1_vdot_nonpositive": (_stab(rise=0.99e-6), _stab(rise=1.01e-6)),
    "theorem2_vdot_bound": (_stab(vdot=-1e-9), _stab(vdot=1e-9)),
    "theorem2_convergence": (_stab(), _stab(basin=31 / 32)),
    "hil_matches_simulation": (_hil(tail=0.0049), _hil(tail=0.0051)),
}


def test_every_claim_has_a_judge_case():
    assert set(JUDGE_CASES) == {c.id for c in CLAIMS}


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.id)
def test_each_judge_either_side_of_its_tolerance(claim):
    agree, disagree = JUDGE_CASES[claim.id]
    ours, agrees, note = claim.judge(agree)
    assert agrees is True or agrees == True, (ours, note)  # noqa: E712 (numpy bools)
    ours, agrees, note = claim.judge(disagree)
    assert not agrees, (ours, note)


def test_the_more_subtle_judges_see_their_second_condition():
    judge = {c.id: c.judge for c in CLAIMS}
    # the zero dynamics: every start converged and a stable Jacobian, not only a small final error
    assert not judge["theorem1_zero_dynamics_converge"](_stab(frac=31 / 32))[1]
    assert not judge["theorem1_zero_dynamics_converge"](_stab(eig=0.01))[1]
    assert not judge["theorem2_convergence"](_stab(eig2=0.01))[1]
    # every start simulated converged, but 4 blew up: not every start converged
    blown = _stab()
    blown["report"]["numerical"]["basin_non_finite"] = 4
    ours, agrees, note = judge["theorem2_convergence"](blown)
    assert not agrees and "4 simulation(s) blew up" in note
    # the finger's uncompensated PD must still regulate q_a,1
    assert not judge["finger_pd_error_q2"](_finger(none=(0.0101, 0.25)))[1]
    # the flipper's ours must regulate for "naive worse" to be judged
    assert not judge["flipper_regulation_naive_worse"](_flipper(ff=0.0101, none=0.5))[1]
    # the hil transient bound, not only the tail's
    assert not judge["hil_matches_simulation"](_hil(whole=0.0301))[1]
    # the tracking grid: worse at one point is enough to disagree
    r = _flipper()
    r["grid"]["rms_tracking_error"]["pd:none"] = [[0.2, 0.14]]
    assert not judge["flipper_tracking_naive_worse"](r)[1]


def test_claim_kinds():
    kinds = {c.id: c.kind for c in CLAIMS}
    assert set(kinds.values()) == {"paper", "consistency"}
    assert kinds["force_same_model"] == kinds["hil_matches_simulation"] == "consistency"
    assert kinds["identification_ideal_recovers_law"] == "consistency"
    assert kinds["force_calibrated"] == kinds["theorem1_zero_dynamics_converge"] == "paper"
    with pytest.raises(ValueError, match="kind='papr'"):
        cl.Claim("x", "finger", "c", "p", "t", lambda r: ({}, True, ""), kind="papr")


# --------------------------------------------------------------------------------- broken things
# Each paper claim judged on the quick run's own results with the thing it checks broken (a
# compensation dropped, the calibration dropped, the twin's effects dropped, ...): it disagrees.
def _broken(results):
    import copy

    r = copy.deepcopy(results)
    fi, fl, fo, di = r["finger"], r["flipper"], r["force"], r["disturbance"]
    m = fi["metrics"]
    dm = di["metrics"]
    grid = fl["grid"]["rms_tracking_error"]
    reg = fl["regulate"]["metrics"]
    ideal = r["identification"]
    ideal["fits"] = {k: {"r2": v, "r2_coupling": v} for k, v in ideal["ideal"]["r2"].items()}
    return {
        # the regulator without its compensation (pd:none's numbers as ours)
        "finger_feedforward_converges": (
            "finger",
            fi | {"metrics": m | {"pd:feedforward": m["pd:none"]}},
        ),
        "finger_feedback_converges": (
            "finger",
            fi | {"metrics": m | {"pd:feedback": m["pd:none"]}},
        ),
        # the baseline given the compensation (ours as the baseline)
        "finger_pd_error_q2": ("finger", fi | {"metrics": m | {"pd:none": m["pd:feedforward"]}}),
        "finger_pd_error_q2_kau_only": (
            "finger",
            fi | {"metrics": m | {"pd:no-K_au": m["pd:feedforward"]}},
        ),
        "flipper_regulation": (
            "flipper",
            fl | {"regulate": fl["regulate"] | {"metrics": reg | {"pd:feedback": reg["pd:none"]}}},
        ),
        "flipper_regulation_naive_worse": (
            "flipper",
            fl | {"regulate": fl["regulate"] | {"metrics": reg | {"pd:none": reg["pd:feedback"]}}},
        ),
        "flipper_tracking_naive_worse": (
            "flipper",
            fl
            | {
                "grid": fl["grid"] | {"rms_tracking_error": grid | {"pd:none": grid["pd:feedback"]}}
            },
        ),
        # the calibration dropped: the uncalibrated controller's numbers
        "force_calibrated": ("force", fo | {"calibrated": fo["uncalibrated"]}),
        "force_estimate_follows_force": ("force", fo | {"calibrated": fo["uncalibrated"]}),
        # the twin's effects dropped: the ideal plant's R^2
        "identification_no_model_exact": ("identification", ideal),
        "identification_linear_marginal": ("identification", ideal),
        "identification_r2_neo_hookean": ("identification", ideal),
        "identification_r2_linear": ("identification", ideal),
        "identification_r2_distance": ("identification", ideal),
        "identification_r2_rejection": ("identification", ideal),
        # feedback compensation without the measured q_u (feedforward's numbers)
        "disturbance_feedback_rejects": (
            "disturbance",
            di | {"metrics": dm | {"pd:feedback": dm["pd:feedforward"]}},
        ),
        # the uncompensated case compensated
        "disturbance_none_fails": (
            "disturbance",
            di | {"metrics": dm | {"pd:none": dm["pd:feedback"]}},
        ),
        "disturbance_both_reach": (
            "disturbance",
            di | {"metrics": dm | {"pd:feedforward": dm["pd:none"]}},
        ),
        "disturbance_feedforward_moved": (
            "disturbance",
            di | {"metrics": dm | {"pd:feedforward": dm["pd:feedback"]}},
        ),
    }


def test_paper_claims_disagree_when_what_they_check_is_broken(quick_run):
    _, summary = quick_run
    results = {n: e["results"] for n, e in summary["parts"].items()}
    judge = {c.id: c.judge for c in CLAIMS}
    for claim_id, (_part, broken) in _broken(results).items():
        ours, agrees, note = judge[claim_id](broken)
        assert not agrees, (claim_id, ours, note)


def test_theorem1_check_sees_zero_dynamics_that_do_not_converge():
    """Without damping on the unactuated joint the zero dynamics oscillate for ever (Theorem 1
    needs D_uu > 0): the convergence claim disagrees, V is conserved (still never rises)."""
    judge = {c.id: c.judge for c in CLAIMS}
    for damping, converges in (((0.02, 0.002), True), ((0.02, 0.0), False)):
        z = rp.stability.zero_dynamics_check(
            "softrigid/Testbed-v0", samples=8, seed=0, env_kwargs={"model": {"damping": damping}}
        )
        results = {"zero_dynamics": {"testbed": z}}
        assert bool(judge["theorem1_zero_dynamics_converge"](results)[1]) is converges, z
        assert judge["theorem1_vdot_nonpositive"](results)[1], z


def _testbed_zero_dynamics(D_uu: float) -> dict:
    """Theorem 1's check (the part's ``zero_dynamics_of``) on the testbed with the unactuated
    joint's damping ``D_uu`` (N m s/rad; the plant's is 0.002), 8 starts."""
    from dataclasses import replace

    import gymnasium as gym

    env = gym.make("softrigid/Testbed-v0")
    sim = env.unwrapped.simulation
    env.close()
    D = sim.model.damping.copy()
    D[1, 1] = D_uu
    return rp.stability.zero_dynamics_of(
        replace(sim.model, damping=D),
        rest=np.array(sim.params.joint_rest),
        targets=(np.array(sim.target_low), np.array(sim.target_high)),
        default=np.array(sim.default_target),
        samples=8,
        seed=0,
    )


def test_theorem1_energy_claim_sees_zero_dynamics_that_gain_energy():
    """Theorem 1's Vdot = -q_u'^T D_uu q_u' <= 0 needs D_uu >= 0: with a slightly negative D_uu
    (an energy source the env's parameters refuse, so on the model) V rises along the zero
    dynamics and the claim disagrees, on a finite rise (not a NaN); with the plant's it agrees."""
    judge = {c.id: c.judge for c in CLAIMS}["theorem1_vdot_nonpositive"]
    for D_uu, agrees in ((0.002, True), (-1e-5, False)):
        z = _testbed_zero_dynamics(D_uu)
        ours, verdict, _ = judge({"zero_dynamics": {"testbed": z}})
        assert bool(verdict) is agrees, (D_uu, ours)
        assert math.isfinite(ours["max_energy_rise_fraction"])
    assert ours["max_energy_rise_fraction"] > 1e-3  # the broken loop: a rise, not rounding


def _finger_numerical(compensation: str) -> dict:
    """Theorem 2's numerical check (``numerical_check``, as the part's ``certify``) on the finger
    with the paper's gains and targets, 8 basin starts, the regulator's ``compensation``."""
    from dataclasses import asdict

    import softrigid.envs as se
    from softrigid.controllers.stability import numerical_check

    kw = rp.stability_settings(QUICK)
    num = numerical_check(
        se.FingerParams().build(),
        kw["K_P"],
        kw["K_D"],
        [[-1.5, -0.5], [0.0, 1.2], list(rp.settings.PAPER_REFERENCE)],
        q_low=np.full(3, -kw["q_range"]),
        q_high=np.full(3, kw["q_range"]),
        basin_samples=8,
        seed=kw["seed"],
        compensation=compensation,
    )
    return {"report": {"numerical": asdict(num)}}


def test_theorem2_convergence_claim_sees_a_regulator_without_q_u_eq():
    """Theorem 2 is for ``qbar_u = q_u,eq``: the same gains without the compensation (``none``)
    settle away from the target (one target's Jacobian even unstable): the claim disagrees; with
    the compensation it agrees."""
    judge = {c.id: c.judge for c in CLAIMS}["theorem2_convergence"]
    ours, agrees, note = judge(_finger_numerical("feedforward"))
    assert agrees, (ours, note)
    ours, agrees, note = judge(_finger_numerical("none"))
    assert not agrees and ours["basin_fraction"] < 1, (ours, note)


def test_theorem2_bound_claim_is_decided_by_the_closed_loops_vdot():
    """The claim disagrees on the proof's Vdot at the counterexample (e_a = eps d, e_u = 0.5 rad,
    the omitted term -2 e_a^T K_au e_u / s positive there); at the mirrored state (e_u = -0.5 rad,
    the same e_a: the omitted term negative) the same rate is negative and the claim agrees: the
    verdict comes from the closed loop's Vdot, not from how the state was built."""
    from dataclasses import asdict

    import softrigid.envs as se
    from softrigid.controllers.stability import lyapunov_counterexample, paper_lyapunov_rate
    from softrigid.envs.equilibrium import unactuated_equilibrium

    judge = {c.id: c.judge for c in CLAIMS}["theorem2_vdot_bound"]
    kw = rp.stability_settings(QUICK)
    model = se.FingerParams().build()
    qbar_a = np.array(rp.settings.PAPER_REFERENCE)
    ce = asdict(lyapunov_counterexample(model, kw["K_P"], kw["K_D"], qbar_a, gamma_1=1.0))
    assert not judge({"report": {"counterexample": ce}})[1]
    mirrored = np.array(ce["q"])
    mirrored[2] = unactuated_equilibrium(model, qbar_a)[0] - ce["e_u"][0]
    x = np.concatenate([mirrored, np.zeros(3)])[None]
    Vdot = float(paper_lyapunov_rate(model, kw["K_P"], kw["K_D"], qbar_a, x, 1.0)[0])
    ours, agrees, _ = judge({"report": {"counterexample": ce | {"Vdot": Vdot}}})
    assert agrees and ours["Vdot_J_per_s"] < 0, ours


def test_force_demo_claim_disagrees_without_the_calibration():
    """Fig. 8's 2.7 N through the part's own ``demonstration``, with the calibration dropped (the
    linear model at the small-angle stiffness, as it was before calibration): the twin is pressed
    with ~7.9 N and the claim disagrees."""
    from softrigid.experiments.evaluate import policy_gains

    kw = rp.force_settings(QUICK)
    gains = policy_gains("force-pid", kw["env_id"])
    demo = rp.force.demonstration(kw, lambda env: rp.force.linear_controller(env, gains), "twin")
    judge = {c.id: c.judge for c in CLAIMS}["force_demo_2_7N"]
    ours, agrees, _ = judge({"demo": demo})
    assert not agrees and ours["F_N"] > 1.15 * 2.7, ours


def _ideal_fits(tmp_path, coupling: str, delta_max: float | None = None) -> dict:
    """identify's R^2 per model on 20 trials of ``collect`` on the ideal testbed with
    ``coupling`` (the part's ideal protocol: noise 2 mrad, 5 mN m)."""
    from softrigid.experiments.identify import identify
    from softrigid.experiments.reproduce.identification import collect_trials

    kw = rp.identification_settings(QUICK)
    c = kw["ideal"] | {"trials": 20, "env_kwargs": {"coupling": coupling}}
    path = tmp_path / f"{coupling}.csv"
    if not path.exists():
        collect_trials(c, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fits, _ = identify(path, delta_max=delta_max, **kw["identify"])
    return {m: f.r2 for m, f in fits.items()}


def test_rejection_worst_claim_disagrees_on_a_rejection_plant(tmp_path):
    """Trials on a plant whose silicone follows the rejection law: the rejection model fits best,
    so "rejection fits worst" disagrees; on the neo-Hookean plant it agrees."""
    judge = {c.id: c.judge for c in CLAIMS}["identification_rejection_worst"]
    for plant, agrees in (("neo_hookean", True), ("rejection", False)):
        r2 = _ideal_fits(tmp_path, plant)
        ours, verdict, note = judge({"fits": {m: {"r2": v} for m, v in r2.items()}})
        assert bool(verdict) is agrees, (plant, ours, note)
    assert note.startswith("ranking: rejection")


def test_rejection_small_angle_claim_sees_the_restriction(tmp_path):
    """The claim is about small angle differences: the same neo-Hookean trials fitted over every
    angle difference (the restriction dropped) leave the rejection law far behind (R^2 ~0.57
    against ~1.0) and the claim disagrees; restricted to |delta| <= 0.3 rad it agrees."""
    judge = {c.id: c.judge for c in CLAIMS}["identification_rejection_small_angle"]
    delta_max = rp.identification_settings(QUICK)["delta_max"]
    for restriction, agrees in ((delta_max, True), (None, False)):
        r2 = _ideal_fits(tmp_path, "neo_hookean", delta_max=restriction)
        small = {"delta_max": restriction or math.inf, "r2": r2}
        ours, verdict, _ = judge({"small_angle": small})
        assert bool(verdict) is agrees, (restriction, ours)


#: the paper claims whose broken-thing test is one of the functions above, not in ``_broken``
BROKEN_BY_A_RUN = {
    "theorem1_zero_dynamics_converge": "test_theorem1_check_sees_zero_dynamics_that_do_not_converge",
    "theorem1_vdot_nonpositive": "test_theorem1_energy_claim_sees_zero_dynamics_that_gain_energy",
    "theorem2_convergence": "test_theorem2_convergence_claim_sees_a_regulator_without_q_u_eq",
    "theorem2_vdot_bound": "test_theorem2_bound_claim_is_decided_by_the_closed_loops_vdot",
    "force_demo_2_7N": "test_force_demo_claim_disagrees_without_the_calibration",
    "identification_rejection_worst": "test_rejection_worst_claim_disagrees_on_a_rejection_plant",
    "identification_rejection_small_angle": "test_rejection_small_angle_claim_sees_the_restriction",
    "identification_neo_hookean_best": (
        "test_identification_ranking_disagrees_over_a_range_the_motor_curve_does_not_cover"
    ),
}


def test_every_paper_claim_has_a_broken_thing_test():
    """Issue 17: every ``paper`` claim is judged with the thing it checks broken, either on the
    quick run's results (``_broken``) or by a run of the part's functions (``BROKEN_BY_A_RUN``)."""
    paper = {c.id for c in CLAIMS if c.kind == cl.PAPER}
    by_results = set(_broken(_synthetic_results()))
    assert by_results.isdisjoint(BROKEN_BY_A_RUN)
    assert by_results | set(BROKEN_BY_A_RUN) == paper
    for name in BROKEN_BY_A_RUN.values():
        assert callable(globals()[name]), name


def _synthetic_results() -> dict:
    """Every part's results, from the judge cases' builders (``_broken`` only reads their keys)."""
    return {
        "finger": _finger(),
        "flipper": _flipper(),
        "force": _force(),
        "disturbance": _dist(),
        "identification": _ident(),
    }


def test_identification_ranking_disagrees_over_a_range_the_motor_curve_does_not_cover(tmp_path):
    """The ranking claims see the protocol's range: set points within +-0.6 rad (a held trial
    needs at most ~0.5 N m there) leave the twin's motor offset and friction dominant, and the
    neo-Hookean law is no longer best."""
    from softrigid.experiments.identify import identify
    from softrigid.experiments.reproduce.identification import collect_trials

    kw = rp.identification_settings(QUICK)
    c = kw["collect"]
    path = tmp_path / "trials.csv"
    collect_trials(c, path, angle_range=(-0.6, 0.6))  # the noise is 0, collect's default
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fits, _ = identify(path, **kw["identify"])
    results = {"fits": {m: {"r2": f.r2, "r2_coupling": f.r2} for m, f in fits.items()}}
    judge = {c.id: c.judge for c in CLAIMS}
    assert not judge["identification_neo_hookean_best"](results)[1], results


def test_the_ranking_claims_rank_only_physical_fits():
    """identify marks a fit not physical (k <= 0) or not fitted (R^2 NaN) instead of aborting: the
    ranking judges must not sort a NaN, and a best model that is not physical is not best."""
    judge = {c.id: c.judge for c in CLAIMS}
    r = _ident()
    r["fits"]["rejection"] = {"r2": float("nan"), "r2_coupling": float("nan"), "physical": False}
    assert judge["identification_neo_hookean_best"](r)[1]
    ours, agrees, note = judge["identification_rejection_worst"](r)
    assert agrees and "not physical or not fitted: rejection" in note
    r = _ident(nh=0.99)
    r["fits"]["neo_hookean"]["physical"] = False  # the best R^2, but k <= 0
    ours, agrees, note = judge["identification_neo_hookean_best"](r)
    assert not agrees and note.startswith("ranking: linear")
