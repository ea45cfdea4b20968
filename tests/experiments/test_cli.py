"""experiments/cli.py: the ``softrigid`` console script, run as a user runs it: its help, every
option's help and default, ``softrigid list`` and the version (each command's own work: its
``test_commands_<name>.py``)."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest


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
