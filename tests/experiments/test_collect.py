"""experiments/collect.py: the model-validation protocol's trials, on the simulator and on the
hardware env over the emulator; its output is never half-written."""

from __future__ import annotations

import pathlib
import subprocess

import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from softrigid.experiments.collect import CollectError, collect
from softrigid.experiments.identify import identify
from softrigid.experiments.run_record import read_run_record
from softrigid.hardware.trial_log import load_trials


def _on_emulator(emu) -> dict:
    """``collect``'s env_kwargs for the hardware env on ``emu``: ideal calibration, no pacing, no
    log, a generous bus watchdog (a loaded machine may pause the test)."""
    from softrigid.hardware import Calibration

    return {
        "port": emu.port,
        "calibration": Calibration(),
        "control_hz": 0,
        "log": None,
        "watchdog_ms": 1000,
    }


def test_collect_on_the_hardware_env_over_the_emulator(tmp_path, sdk_patience):
    """The same protocol on TestbedHardware-v0: a 'person' holds link 2 when asked."""
    from softrigid.hardware import Emulator

    with Emulator() as emu:

        def prompt(message: str) -> None:
            emu.hold("HOLD" in message)

        report = collect(
            "softrigid/TestbedHardware-v0",
            trials=6,
            out=tmp_path / "hw.csv",
            env_kwargs=_on_emulator(emu),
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


# ------------------------------------------------------------------ collect: nothing overwritten
def test_collect_never_overwrites_and_replaces_atomically_with_force(tmp_path):
    out = tmp_path / "k.csv"
    out.write_text("an old log\n")
    (tmp_path / "k.run.yml").write_text("format: 1\ncommand: collect\n")
    base = ["softrigid", "collect", "softrigid/Testbed-v0", "--trials", "2", "--out", str(out)]
    refused = subprocess.run(base, capture_output=True, text=True)
    assert refused.returncode == 2 and "already exist; pass --force" in refused.stderr
    failed = subprocess.run(
        [*base, "--force", "--env-kwargs", "coupling=nope"], capture_output=True, text=True
    )
    assert failed.returncode == 2 and "'nope' is not a coupling model" in failed.stderr
    assert out.read_text() == "an old log\n"  # a failed run truncates nothing
    assert (tmp_path / "k.run.yml").read_text() == "format: 1\ncommand: collect\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.csv", "k.run.yml"]
    done = subprocess.run([*base, "--force"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert len(load_trials(out)) > 50
    record = read_run_record(out)
    assert record["outputs"] == ["k.csv"] and record["duration_s"] > 0
    assert record["args"]["force"] is True
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.csv", "k.run.yml"]  # no partial left


def test_collect_summary_names_the_trials_the_env_ended_apart_from_the_unsettled():
    from softrigid.experiments.collect import CollectReport

    report = CollectReport(
        path=pathlib.Path("k.csv"),
        trials=5,
        samples=400,
        settled=3,
        settle_times=(0.5, 0.6, 0.7, 6.0, 0.2),
        ended_early=((4, "coupling outside its valid range"),),
    )
    text = report.summary()
    assert "1 did not settle within the time limit" in text  # 5 - 3 settled - 1 ended
    assert (
        "1 ended early, the env terminated them (coupling outside its valid range): trial(s) 5"
        in text
    )


@pytest.mark.parametrize(
    ("stop", "error", "fragment"),
    [
        (EOFError, CollectError, "collect stopped in trial 3/4: stdin was closed at the prompt"),
        (KeyboardInterrupt, KeyboardInterrupt, "collect stopped in trial 3/4: interrupted"),
    ],
)
def test_a_failed_hardware_session_keeps_its_samples_aside(
    tmp_path, sdk_patience, stop, error, fragment
):
    """The prompt of trial 3 fails: k.csv is not written, the samples of trials 1-2 are kept in
    the partial log, whose record names the error."""
    from softrigid.hardware import Emulator

    out = tmp_path / "k.csv"
    with Emulator() as emu:
        calls = []

        def prompt(message: str) -> None:
            calls.append(message)
            if len(calls) == 3:
                raise stop()
            emu.hold("HOLD" in message)

        with pytest.raises(error) as err:
            collect(
                "softrigid/TestbedHardware-v0",
                trials=4,
                out=out,
                env_kwargs=_on_emulator(emu),
                angle_range=(-0.4, 0.4),
                max_time=2.0,
                prompt=prompt,
                progress=False,
            )
    message = str(err.value)
    assert fragment in message and "k.csv was not written" in message
    assert not out.exists() and not (tmp_path / "k.run.yml").exists()
    partial = sorted(tmp_path.glob("k.partial-*.csv"))
    assert len(partial) == 1 and str(partial[0]) in message
    data = load_trials(partial[0])
    assert set(np.unique(data.trial)) == {0.0, 1.0}
    record = read_run_record(partial[0])
    assert record["duration_s"] is None and record["error"]
    assert record["outputs"] == [partial[0].name]
