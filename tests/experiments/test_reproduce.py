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
from softrigid.experiments import reproduce as rp
from softrigid.experiments.checks import UsageError
from softrigid.experiments.claims import CLAIMS
from softrigid.experiments.evaluate import evaluate, rollout

QUICK = rp.Settings(quick=True, seed=0)

EXPECTED_FILES = {
    "finger": ["finger.png", "finger.json"],
    "flipper": [
        "flipper-regulate.png",
        "flipper-track.png",
        "flipper-snapshots.png",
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
        assert set(c) >= {"id", "claim", "paper", "ours", "agrees", "note"}
        assert isinstance(c["agrees"], bool) and isinstance(c["ours"], dict), c
    assert {"versions", "seed", "wall_time_s", "parts"} <= set(on_disk)
    for part in rp.PARTS:
        assert {"ok", "wall_time_s", "files"} <= set(on_disk["parts"][part])
    md = (out / "summary.md").read_text()
    assert "## Where we differ from the paper" in md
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
    kw = rp.finger_settings(QUICK)
    results, _ = evaluate(**kw, progress=False)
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

    env = gym.make("softrigid/Finger-v0", **kw["env_kwargs"])
    policy = CollocatedPD.for_env(env, **kw["gains"], compensation="no_kau")
    base = CollocatedPD.for_env(env, **kw["gains"], compensation="feedforward")
    obs, info = env.reset(seed=0)
    delta = policy(obs) - base(obs)
    np.testing.assert_allclose(delta, [0.0, 2.0 * info["q_u_eq"][0]], atol=1e-12)
    traj = rollout(env, policy, kw["seed"])
    env.close()
    kau = _claim(summary, "finger_pd_error_q2_kau_only")["ours"]
    assert kau["q_a2_error_rad"] == pytest.approx(
        np.mean(np.abs(traj.q[-201:, 1] - traj.qbar_a[-201:, 1])), rel=1e-9
    )


def test_flipper_numbers_are_evaluates(quick_run):
    _, summary = quick_run
    track, _ = evaluate(**rp.flipper_settings(QUICK, "track"), progress=False)
    for spec in ("pd:feedforward", "pd:feedback"):
        row = _claim(summary, f"flipper_tracking_{spec[3:]}")["ours"]
        assert row["rms_tracking_error_rad"] == pytest.approx(
            track[spec]["rms_tracking_error"], rel=1e-12
        )
    regulate, _ = evaluate(**rp.flipper_settings(QUICK, "regulate"), progress=False)
    row = _claim(summary, "flipper_regulation_naive_worse")["ours"]
    assert row["pd:none_steady_state_error_rad"] == pytest.approx(
        regulate["pd:none"]["steady_state_error"], rel=1e-12
    )


def test_identification_numbers_are_identifys(quick_run, tmp_path):
    from softrigid.experiments.collect import collect
    from softrigid.experiments.identify import identify

    _, summary = quick_run
    kw = rp.identification_settings(QUICK)
    c = kw["collect"]
    path = tmp_path / "trials.csv"
    collect(
        c["env_id"],
        trials=c["trials"],
        out=path,
        env_kwargs=c["env_kwargs"],
        noise_q=c["noise_q"],
        noise_tau=c["noise_tau"],
        seed=c["seed"],
        progress=False,
    )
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


def test_force_numbers_are_evaluates(quick_run):
    import gymnasium as gym
    from softrigid.controllers import SensorlessForcePID
    from softrigid.experiments.evaluate import episode_metrics, policy_gains

    _, summary = quick_run
    kw = rp.force_settings(QUICK)
    F = 1.0
    same, _ = evaluate(
        kw["env_id"],
        ["force-pid"],
        seed=kw["seed"],
        env_kwargs={"coupling": kw["plant"], "target": F},
        progress=False,
    )
    row = _claim(summary, "force_same_model")["ours"]
    assert row["error_at_1N"] == pytest.approx(same["force-pid"]["force_error_rel"], rel=1e-9)
    env = gym.make(kw["env_id"], coupling=kw["plant"], target=F)
    gains = policy_gains("force-pid", kw["env_id"])
    traj = rollout(env, SensorlessForcePID.for_env(env, **gains, coupling="linear"), kw["seed"])
    layout = rp.common.layout_of(env)
    env.close()
    m = episode_metrics(traj, layout.actuated, layout.task, layout.dt)
    row = _claim(summary, "force_linear_on_neo_hookean")["ours"]
    assert row["error_at_1N"] == pytest.approx(m["force_error_rel"], rel=1e-9)


def test_disturbance_numbers_are_evaluates(quick_run):
    _, summary = quick_run
    kw = rp.disturbance_settings(QUICK)
    results, trajs = evaluate(**kw, progress=False)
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
    sim, _ = evaluate(
        "softrigid/Testbed-v0",
        [kw["spec"]],
        seed=kw["seed"],
        env_kwargs={"model": {"dt": kw["dt"], "substeps": 5}, "max_episode_steps": kw["steps"]},
        progress=False,
    )
    part = summary["parts"]["hil"]["results"]
    assert part["simulation_metrics"]["rms_tracking_error"] == pytest.approx(
        sim[kw["spec"]]["rms_tracking_error"], rel=1e-12
    )
    assert part["hardware_metrics"]["steady_state_error"] < 5e-3  # a few encoder ticks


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
        ["reproduce", "--out", str(out), "--quick", "--only", "finger,disturbance"]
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
    assert (args.out, args.quick, args.only, args.jobs, args.seed) == (None, False, None, 1, 0)
    from softrigid.experiments.commands import reproduce as command

    assert args.func is command.run


def test_rl_part_skips_cleanly_without_agents(tmp_path, monkeypatch):
    monkeypatch.setattr(rp.rl, "AGENTS_DIR", tmp_path / "no-agents")
    result = rp.part_rl(tmp_path, QUICK, rp.Progress("rl", 1, None, False))
    assert result["skipped"].startswith("skipped: no committed agent under experiments/agents/")
    assert (tmp_path / "rl.txt").read_text().startswith("skipped")
