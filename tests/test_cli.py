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
