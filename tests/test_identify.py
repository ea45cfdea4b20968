"""Identification of the coupling models from trial logs (paper section "Model Validation")."""

from __future__ import annotations

import json
import subprocess

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from softrigid.experiments.collect import collect
from softrigid.experiments.identify import IdentificationError, identify, load_trials

MODELS = ("linear", "distance", "rejection", "neo_hookean")


@pytest.fixture(scope="module")
def trial_logs(tmp_path_factory):
    """Simulated trials of every plant model, without and with measurement noise."""
    root = tmp_path_factory.mktemp("trials")
    logs = {}
    for model in MODELS:
        for noise in (0.0, 1.0):
            path = root / f"{model}-{noise}.csv"
            collect(
                "softrigid/Testbed-v0",
                trials=30,
                out=path,
                env_kwargs={"coupling": model},
                noise_q=2e-3 * noise,
                noise_tau=5e-3 * noise,
                seed=1,
                progress=False,
            )
            logs[model, noise] = path
    return logs


@pytest.mark.parametrize("model", MODELS)
def test_each_model_recovers_its_own_stiffness(trial_logs, model):
    fits, summary = identify(trial_logs[model, 0.0])
    params = gym.make("softrigid/Testbed-v0", coupling=model).unwrapped.model.couplings[0]
    fit = fits[model]
    assert fit.k == pytest.approx(params.k, rel=0.01)
    assert fit.coupling_stiffness == pytest.approx(0.25, rel=0.01)
    assert fit.k_d1 == pytest.approx(0.05, rel=0.02)
    # the true model explains the data best (the range, +-1.2 rad with held trials, tells them apart)
    assert max(fits.values(), key=lambda f: f.r2).model == model
    assert fit.r2 > 0.999 and fit.r2_cv > 0.999
    assert summary["excluded_non_static"] > 0  # counted, not silently dropped


@pytest.mark.parametrize("model", MODELS)
def test_with_noise_the_estimate_lies_within_its_standard_error_band(trial_logs, model):
    fits, _ = identify(trial_logs[model, 1.0])
    true_k = gym.make("softrigid/Testbed-v0", coupling=model).unwrapped.model.couplings[0].k
    fit = fits[model]
    assert abs(fit.k - true_k) < 4 * fit.k_se  # 4 sigma: this test must not flake
    assert fit.k_se > 0 and abs(fit.k - true_k) / true_k < 0.05


def test_rejection_fails_at_large_angles_and_agrees_when_restricted(trial_logs):
    wide, _ = identify(trial_logs["linear", 0.0])
    narrow, summary = identify(trial_logs["linear", 0.0], delta_max=0.3)
    assert wide["rejection"].r2 < wide["linear"].r2 - 0.05  # its periodicity shows at large delta
    assert narrow["rejection"].r2 > 0.99  # close to the others within a small range
    assert abs(narrow["rejection"].r2 - narrow["linear"].r2) < 0.01
    assert summary["excluded_delta_range"] > 0


def test_fixed_joint_stiffness_option(trial_logs):
    fits, summary = identify(trial_logs["linear", 0.0], joint_stiffness=0.05, models=["linear"])
    assert fits["linear"].k == pytest.approx(0.25, rel=1e-3) and fits["linear"].k_d1 == 0.05
    assert fits["linear"].k_d1_se is None and summary["joint_stiffness"] == 0.05
    zero, _ = identify(trial_logs["linear", 0.0], joint_stiffness=0.0, models=["linear"])
    assert zero["linear"].r2 < fits["linear"].r2  # the spring's torque now goes unexplained


def test_round_trip_collect_identify_make(trial_logs, tmp_path):
    fits, _ = identify(trial_logs["neo_hookean", 0.0], out=tmp_path)
    data = json.loads((tmp_path / "identify.json").read_text())
    assert set(data) == set(MODELS)
    assert {"k", "k_se", "coupling_stiffness", "r2", "r2_cv", "rmse"} <= set(data["neo_hookean"])
    assert (tmp_path / "identify.png").stat().st_size > 10_000
    env = gym.make(
        "softrigid/Testbed-v0",
        coupling="neo_hookean",
        model=str(tmp_path / "fitted-neo_hookean.toml"),
    )
    element = env.unwrapped.model.couplings[0]
    assert element.k * element.model.ddphi0 == pytest.approx(0.25, rel=0.01)
    assert env.unwrapped.params.joint_stiffness[0] == pytest.approx(0.05, rel=0.02)
    assert env.unwrapped.params.joint_stiffness[1] == pytest.approx(
        0.05, rel=0.05
    )  # from the free trials


def test_collect_on_the_hardware_env_over_the_emulator(tmp_path, sdk_patience):
    """The same protocol on TestbedHardware-v0: a 'person' holds link 2 when asked."""
    from softrigid.hardware import Calibration, Emulator

    with Emulator() as emu:

        def prompt(message: str) -> None:
            emu.hold("HOLD" in message)

        report = collect(
            "softrigid/TestbedHardware-v0",
            trials=6,
            out=tmp_path / "hw.csv",
            env_kwargs={
                "port": emu.port,
                "calibration": Calibration(),
                "control_hz": 0,
                "log": None,
                "watchdog_ms": 1000,
            },
            angle_range=(-0.6, 0.6),
            prompt=prompt,
            progress=False,
        )
    assert report.trials == 6 and report.settled >= 5
    data = load_trials(tmp_path / "hw.csv")
    assert set(np.unique(data.held)) == {0.0, 1.0}
    fits, _ = identify(tmp_path / "hw.csv", models=["linear"])
    assert fits["linear"].coupling_stiffness == pytest.approx(
        0.25, rel=0.05
    )  # the emulator's silicone


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,q1,q2,dq1,dq2,tau,trial\n0,0,0,0,0,0,0\n", r"missing column\(s\) held"),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0,abc,0,0,0,0,0\n",
            r"row 2, column q2: 'abc' is not a number",
        ),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0,0,0,0,nan,0,0\n",
            r"row 2, column tau: nan is not finite",
        ),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0,0,0,0,0,2,0\n",
            r"row 2, column held: expected 0 or 1",
        ),
        (
            "t,q1,q2,dq1,dq2,tau,held,trial\n0,0.1,0,0,0,0.1,0,0\n0,0.2,0,0,0,0.2,0,1\n",
            r"2 static sample\(s\) for 2 parameter",
        ),
        ("", r"is empty"),
    ],
)
def test_bad_input_is_a_clear_error(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(IdentificationError, match=message):
        identify(path)


def test_unknown_model_and_missing_file(tmp_path, trial_logs):
    with pytest.raises(IdentificationError, match="'hookean' is not a coupling model"):
        identify(trial_logs["linear", 0.0], models=["hookean"])
    with pytest.raises(IdentificationError, match="cannot read trial log .*nope.csv"):
        identify(tmp_path / "nope.csv")


def test_commands(tmp_path):
    subprocess.run(
        [
            "softrigid",
            "collect",
            "softrigid/Testbed-v0",
            "--trials",
            "10",
            "--out",
            str(tmp_path / "t.csv"),
            "--env-kwargs",
            "coupling=distance",
        ],
        check=True,
        capture_output=True,
    )
    out = subprocess.run(
        ["softrigid", "identify", str(tmp_path / "t.csv"), "--out", str(tmp_path / "id")],
        check=True,
        capture_output=True,
        text=True,
    )
    assert "excluded as non-static" in out.stdout and "distance" in out.stdout.splitlines()[3]
    bad = subprocess.run(
        ["softrigid", "identify", str(tmp_path / "missing.csv")], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "cannot read trial log" in bad.stderr
