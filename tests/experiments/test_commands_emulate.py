"""experiments/commands/emulate.py: `softrigid emulate` in its own process, serving the official
SDK and `softrigid evaluate`."""

from __future__ import annotations

import json
import subprocess


def test_emulate_command_serves_the_sdk_and_evaluate_runs_on_it(tmp_path):
    """`softrigid emulate` in its own process; `softrigid evaluate` on TestbedHardware-v0 over it."""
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
                # a loaded machine: a watchdog longer than the SDK's retried reads
                "watchdog_ms=1000",
                f"log={str(tmp_path / 'hw.csv')!r}",
                "--out",
                str(tmp_path),
            ],
            capture_output=True,
            text=True,
        )
        assert out.returncode == 0, out.stderr
        assert "pd:feedback" in out.stdout
        metrics = json.loads((tmp_path / "metrics.json").read_text())
        assert metrics["pd:feedback"]["steady_state_error"] < 5e-3
        assert (tmp_path / "hw.csv").read_text().count("\n") == 301  # header + 300 steps
    finally:
        emu.send_signal(signal.SIGINT)
        emu.wait(timeout=10)


def test_emulate_serves_the_bus_the_user_describes():
    """`softrigid emulate --motor-ids 1,3`: both servos answer PING through the official SDK."""
    import signal

    from dynamixel_sdk import PacketHandler, PortHandler

    emu = subprocess.Popen(
        ["softrigid", "emulate", "--motor-ids", "1,3", "--encoder-id", "2"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = emu.stdout.readline()
        assert line.startswith("device ready at /dev/"), line
        assert "ID 1,3" in emu.stdout.readline()
        port = PortHandler(line.split()[-1])
        port.openPort()
        port.setBaudRate(1_000_000)
        ph = PacketHandler(2.0)
        assert [ph.ping(port, i)[0] for i in (1, 3)] == [1020, 1020]
        assert ph.ping(port, 4)[1] != 0  # no such device
        port.closePort()
    finally:
        emu.send_signal(signal.SIGINT)
        emu.wait(timeout=30)
