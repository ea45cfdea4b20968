"""Shared fixtures: every robot, every coupling model."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

import signal  # noqa: E402

# A CI runner may start the tests as a background job or under nohup, with SIGINT and SIGHUP
# ignored; a child process inherits ignored signals, and the tests that signal a subprocess (Ctrl-C
# to a training run, SIGHUP to a program driving the hardware env) would then test nothing. Give
# this process, and so every child, the default dispositions.
signal.signal(signal.SIGINT, signal.default_int_handler)
for _sig in (signal.SIGHUP, signal.SIGTERM):
    signal.signal(_sig, signal.SIG_DFL)


from robots_under_test import COUPLINGS, ROBOTS  # noqa: E402


@pytest.fixture(params=COUPLINGS)
def coupling(request) -> str:
    return request.param


@pytest.fixture(params=list(ROBOTS))
def robot_params(request):
    return ROBOTS[request.param]()


@pytest.fixture
def sdk_patience(monkeypatch):
    """Give the SDK's reply timeout more room (the SDK computes it from LATENCY_TIMER: 2 * 16 + 2 =
    34 ms): an in-process emulator shares the CPU with the test, and on a loaded machine a reply can
    take longer than that. Fault tests inject delays well beyond this timeout."""
    import dynamixel_sdk.port_handler as ph

    monkeypatch.setattr(ph, "LATENCY_TIMER", 50)  # 102 ms
    return 2 * 50 + 2
