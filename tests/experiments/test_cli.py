"""The ``softrigid`` console script, run as a user runs it; the run records and default gains."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import yaml
from run_record_checks import _assert_describes_this_install


def test_help():
    out = subprocess.run(["softrigid", "--help"], capture_output=True, text=True, check=True)
    assert "usage: softrigid" in out.stdout


def test_list_shows_every_env():
    import softrigid.envs as se

    out = subprocess.run(
        [sys.executable, "-m", "softrigid.experiments.cli", "list"],
        capture_output=True,
        text=True,
        check=True,
    )
    ids = [line.split()[0] for line in out.stdout.splitlines()[1:] if line.startswith("softrigid/")]
    assert ids == [*se.ENV_IDS, se.HARDWARE_ENV_ID]
    assert "softrigid/TestbedHardware-v0" in ids  # listed without opening a port
    hardware = next(line for line in out.stdout.splitlines() if line.startswith(se.HARDWARE_ENV_ID))
    testbed = next(
        line for line in out.stdout.splitlines() if line.startswith("softrigid/Testbed-v0")
    )
    assert hardware.split()[1:3] == testbed.split()[1:3]  # the same spaces as Testbed-v0
    assert "neo_hookean" in out.stdout


def test_version_and_module_entry_point():
    import importlib.metadata

    version = importlib.metadata.version("softrigid")
    module = [sys.executable, "-m", "softrigid.experiments"]

    def stdout(argv: list[str]) -> str:
        return subprocess.run(argv, capture_output=True, text=True, check=True).stdout

    assert stdout(["softrigid", "--version"]).strip() == f"softrigid {version}"
    assert stdout([*module, "--version"]).strip() == f"softrigid {version}"
    assert "softrigid/TestbedHardware-v0" in stdout([*module, "list"])


SUBCOMMANDS = (
    "list", "evaluate", "certify", "emulate", "collect", "identify", "calibrate", "train",
    "reproduce", "sweep",
)  # fmt: skip


def _option_entries(help_text: str) -> dict[str, str]:
    """The "options:" section of a --help text: {first option string: its whole entry}."""
    section = help_text.split("\noptions:\n", 1)[1]
    entries: dict[str, str] = {}
    current = None
    for line in section.splitlines():
        stripped = line.strip()
        if line.startswith("  -"):
            current = stripped.split()[0].rstrip(",")
            entries[current] = stripped
        elif current is not None and line.startswith("      "):
            entries[current] += " " + stripped
        elif stripped:
            current = None
    return entries


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_option_of_every_subcommand_has_help_and_its_default(command):
    from softrigid.experiments.cli import build_parser

    out = subprocess.run(
        ["softrigid", command, "--help"], capture_output=True, text=True, check=True
    )
    entries = _option_entries(out.stdout)
    sub = next(
        a
        for a in build_parser()._actions
        if isinstance(a, __import__("argparse")._SubParsersAction)
    ).choices[command]
    options = [a for a in sub._actions if a.option_strings and a.dest != "help"]
    assert sorted(entries) == sorted(["-h", *(a.option_strings[0] for a in options)])
    for action in options:
        entry = entries[action.option_strings[0]]
        assert action.help, action.option_strings
        assert "default" in entry.lower() or "required" in entry.lower(), entry
        if action.default not in (None, False) and not isinstance(action.default, (list, tuple)):
            shown = (
                f"{action.default:g}" if isinstance(action.default, float) else str(action.default)
            )
            assert shown in entry.replace("pi", f"{math.pi:g}"), (entry, action.default)


def test_top_level_help_lists_the_subcommands_and_version():
    out = subprocess.run(["softrigid", "--help"], capture_output=True, text=True, check=True)
    assert "--version" in out.stdout
    for command in SUBCOMMANDS:
        assert command in out.stdout


def test_evaluate_numbers_a_taken_default_folder_and_refuses_a_given_one(tmp_path):
    base = ["softrigid", "evaluate", "softrigid/Finger-v0", "--policy", "zero"]
    base += ["--env-kwargs", "max_episode_steps=5"]
    for _ in range(2):
        subprocess.run(base, capture_output=True, text=True, check=True, cwd=tmp_path)
    runs = tmp_path / "runs"
    assert sorted(p.name for p in runs.iterdir()) == ["evaluate-Finger-v0", "evaluate-Finger-v0-2"]
    assert (runs / "evaluate-Finger-v0-2" / "run.yml").is_file()
    given = runs / "evaluate-Finger-v0"
    before = (given / "metrics.json").stat().st_mtime_ns
    refused = subprocess.run(
        [*base, "--out", str(given)], capture_output=True, text=True, cwd=tmp_path
    )
    assert refused.returncode == 2 and "already holds" in refused.stderr
    assert "steady_state_error" not in refused.stdout  # refused before any episode
    assert (given / "metrics.json").stat().st_mtime_ns == before
    forced = subprocess.run(
        [*base, "--out", str(given), "--force"], capture_output=True, text=True, cwd=tmp_path
    )
    assert forced.returncode == 0, forced.stderr
    assert (given / "metrics.json").stat().st_mtime_ns > before
    assert yaml.safe_load((given / "run.yml").read_text())["args"]["force"] is True
    assert sorted(p.name for p in runs.iterdir()) == ["evaluate-Finger-v0", "evaluate-Finger-v0-2"]


def test_certify_refuses_an_existing_report_and_replaces_it_with_force(tmp_path):
    report = tmp_path / "r.json"
    report.write_text("{}")
    argv = ["softrigid", "certify", "softrigid/Testbed-v0", "--samples", "50", "--out", str(report)]
    refused = subprocess.run(argv, capture_output=True, text=True)
    assert refused.returncode == 2 and "r.json already exists" in refused.stderr
    assert "gamma_1" not in refused.stdout and report.read_text() == "{}"
    forced = subprocess.run([*argv, "--force"], capture_output=True, text=True)
    assert forced.returncode == 1, forced.stderr  # written; the default gains fail the check
    assert json.loads(report.read_text())["samples"] >= 50  # the report replaced the old one
    assert (tmp_path / "r.run.yml").is_file()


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

    from softrigid.experiments.run_record import read_run_record

    record = read_run_record(tmp_path)
    assert record == yaml.safe_load((tmp_path / "run.yml").read_text())
    assert record["command"] == "evaluate"
    assert record["argv"][:3] == ["softrigid", "evaluate", "softrigid/Testbed-v0"]
    assert record["argv"][-2:] == ["--out", str(tmp_path)]
    assert record["env_id"] == "softrigid/Testbed-v0"
    assert record["env_kwargs"] == {"max_episode_steps": 300, "random_target": True}
    assert record["seed"] == 0 and record["seeds"] == [0, 1]
    assert record["gains"] == {"K_P": 0.5, "K_D": 0.02}  # Testbed's defaults, none given
    assert record["policies"] == {
        "pd:feedback": {"K_P": 0.5, "K_D": 0.02},
        "pd:none": {"K_P": 0.5, "K_D": 0.02},
    }
    assert record["args"]["specs"] == ["pd:feedback", "pd:none"] and record["args"]["episodes"] == 2
    assert record["outputs"] == ["metrics.json", "trajectories.png", "torques.png"]
    _assert_describes_this_install(record)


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
    record = yaml.safe_load((tmp_path / "run.yml").read_text())
    assert record["env_id"] == "softrigid/TestbedForce-v0" and record["env_kwargs"] == {}
    assert record["policies"] == {"force-pid": {"K_P": 0.02, "K_I": 0.2, "K_D": 0.01}}
    assert "force.png" in record["outputs"]


def test_evaluate_from_python_records_given_gains_and_seeds(tmp_path):
    from softrigid.experiments.evaluate import evaluate
    from softrigid.experiments.run_record import read_run_record

    evaluate(
        "softrigid/Finger-v0",
        ["pd:feedforward", "zero"],
        episodes=3,
        seed=7,
        env_kwargs={"coupling": "neo_hookean", "max_episode_steps": 20},
        gains={"K_P": [2.0, 3.0], "K_D": None},
        out=tmp_path,
        progress=False,
        argv=["my-script", "--flag"],
    )
    record = read_run_record(tmp_path / "run.yml")
    assert record["argv"] == ["my-script", "--flag"]
    assert record["env_kwargs"] == {"coupling": "neo_hookean", "max_episode_steps": 20}
    assert record["seed"] == 7 and record["seeds"] == [7, 8, 9]
    assert record["gains"] == {"K_P": [2.0, 3.0], "K_D": 0.5}  # K_D: the finger's default
    assert record["policies"] == {"pd:feedforward": {"K_P": [2.0, 3.0], "K_D": 0.5}, "zero": None}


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
    assert "policy 'pd:full' is not known; choose one of: pd:feedforward, pd:feedback" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # refused before any work: nothing written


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
    )
    assert out.returncode == 1, out.stderr  # a check that ran and failed
    assert "gamma_1 > (eq. gamma)" in out.stdout
    assert "NOT SATISFIED" in out.stdout and "sufficient, not necessary" in out.stdout
    assert (tmp_path / "r.json").exists()

    import json

    from softrigid.experiments.run_record import read_run_record

    record = read_run_record(tmp_path / "r.json")  # found beside it: r.run.yml
    assert (tmp_path / "r.run.yml").is_file()
    assert record["command"] == "certify"
    assert record["argv"][:3] == ["softrigid", "certify", "softrigid/Testbed-v0"]
    assert record["env_id"] == "softrigid/Testbed-v0" and record["env_kwargs"] == {}
    assert record["gains"] == {"K_P": 0.5, "K_D": 0.02}
    assert record["seed"] == 0 and record["seeds"] == []
    assert record["args"]["samples"] == 2000 and record["args"]["q_range"] == pytest.approx(math.pi)
    assert record["outputs"] == ["r.json"]
    assert json.loads((tmp_path / "r.json").read_text())["samples"] > 0
    _assert_describes_this_install(record)


def test_certify_records_default_gains_and_env_kwargs(tmp_path):
    """Only --kd given: K_P is the env's default from config/gains.yml."""
    from softrigid.experiments.cli import main
    from softrigid.experiments.run_record import read_run_record

    out = tmp_path / "cert" / "finger.json"
    argv = ["certify", "softrigid/Finger-v0", "--kd", "0.7", "--samples", "200"]
    argv += ["--env-kwargs", "coupling=distance", "--out", str(out)]
    assert main(argv) == 1  # NOT SATISFIED: a failed check, the report still written
    record = read_run_record(tmp_path / "cert" / "finger.run.yml")
    assert record["argv"] == ["softrigid", *argv]
    assert record["gains"] == {"K_P": 1.0, "K_D": 0.7}
    assert record["env_kwargs"] == {"coupling": "distance"}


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
