"""What every hardware suite shares: a patient SDK, an in-process emulator and a raw link to one."""

from __future__ import annotations

import pytest
from hardware_envs import connect
from softrigid.hardware import Emulator


@pytest.fixture(autouse=True)
def _patient_sdk(sdk_patience, monkeypatch):
    # More patient still than the root conftest's 102 ms: on a loaded 2-CPU machine the in-process
    # emulator's thread can be kept off the CPU for longer than that. Delay faults exceed it, and
    # the faults of the bad-input suite are scaled to the timeout in force.
    import dynamixel_sdk.port_handler as sdk_port

    monkeypatch.setattr(sdk_port, "LATENCY_TIMER", 100)  # reply timeout 2 * 100 + 2 = 202 ms
    return 202


@pytest.fixture
def emulator():
    emu = Emulator()
    emu.start()
    yield emu
    emu.stop()


@pytest.fixture
def link():
    """A default emulator and an open Protocol 2.0 connection to it: ``(emu, port, ph)``."""
    with Emulator() as emu:
        port, ph = connect(emu)
        try:
            yield emu, port, ph
        finally:
            port.closePort()
