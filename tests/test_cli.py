"""The ``softrigid`` console script, run as a user runs it."""

from __future__ import annotations

import subprocess
import sys


def test_help():
    out = subprocess.run(["softrigid", "--help"], capture_output=True, text=True, check=True)
    assert "usage: softrigid" in out.stdout


def test_list_shows_every_env():
    out = subprocess.run(
        [sys.executable, "-m", "softrigid.experiments.cli", "list"],
        capture_output=True,
        text=True,
        check=True,
    )
    for env_id in ("Finger-v0", "Flipper-v0", "Testbed-v0", "TestbedForce-v0"):
        assert env_id in out.stdout
    assert "neo_hookean" in out.stdout


def test_evaluate_command_writes_table_metrics_and_plots(tmp_path):
    import json

    out = subprocess.run(
        [
            "softrigid",
            "evaluate",
            "softrigid/Testbed-v0",
            "--policy",
            "pd:feedback",
            "--policy",
            "pd:none",
            "--episodes",
            "2",
            "--env-kwargs",
            "max_episode_steps=300",
            "random_target=True",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "steady_state_error" in out.stdout and "pd:feedback" in out.stdout
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["pd:feedback"]["steady_state_error"] < metrics["pd:none"]["steady_state_error"]
    assert (tmp_path / "trajectories.png").exists() and (tmp_path / "torques.png").exists()


def test_evaluate_force_task(tmp_path):
    out = subprocess.run(
        [
            "softrigid",
            "evaluate",
            "softrigid/TestbedForce-v0",
            "--policy",
            "force-pid",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "force_error_rel" in out.stdout
    assert (tmp_path / "force.png").exists()


def test_evaluate_bad_policy_is_a_clear_error(tmp_path):
    out = subprocess.run(
        [
            "softrigid",
            "evaluate",
            "softrigid/Finger-v0",
            "--policy",
            "pd:full",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert "compensation='full' is not one of feedforward, feedback, none" in out.stderr


def test_certify_prints_bounds_and_verdict(tmp_path):
    out = subprocess.run(
        [
            "softrigid",
            "certify",
            "softrigid/Testbed-v0",
            "--kp",
            "0.5",
            "--kd",
            "0.02",
            "--samples",
            "2000",
            "--out",
            str(tmp_path / "r.json"),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "gamma_1 > (eq. gamma)" in out.stdout
    assert "NOT SATISFIED" in out.stdout and "sufficient, not necessary" in out.stdout
    assert (tmp_path / "r.json").exists()


def test_emulate_command_serves_the_sdk_and_evaluate_runs_on_it(tmp_path):
    """`softrigid emulate` in its own process; `softrigid evaluate` on TestbedHardware-v0 over it."""
    import json
    import signal

    from dynamixel_sdk import PacketHandler, PortHandler

    emu = subprocess.Popen(["softrigid", "emulate"], stdout=subprocess.PIPE, text=True)
    try:
        line = emu.stdout.readline()
        assert line.startswith("device ready at /dev/")
        port_path = line.split()[-1]
        port = PortHandler(port_path)
        port.openPort()
        port.setBaudRate(1_000_000)
        assert PacketHandler(2.0).ping(port, 1)[0] == 1020
        port.closePort()
        out = subprocess.run(
            [
                "softrigid",
                "evaluate",
                "softrigid/TestbedHardware-v0",
                "--policy",
                "pd:feedback",
                "--env-kwargs",
                f"port={port_path}",
                "control_hz=0",
                "max_episode_steps=300",
                f"log={str(tmp_path / 'hw.csv')!r}",
                "--out",
                str(tmp_path),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        assert "pd:feedback" in out.stdout
        metrics = json.loads((tmp_path / "metrics.json").read_text())
        assert metrics["pd:feedback"]["steady_state_error"] < 5e-3
        assert (tmp_path / "hw.csv").read_text().count("\n") == 301  # header + 300 steps
    finally:
        emu.send_signal(signal.SIGINT)
        emu.wait(timeout=10)
