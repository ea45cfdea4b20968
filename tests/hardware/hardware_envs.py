"""What the hardware suites open on an emulator: the hardware env (ideal calibration, no pacing,
a generous bus watchdog: a loaded CI machine may pause a test for longer than 100 ms) and a raw
Protocol 2.0 connection."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import softrigid.envs  # noqa: F401
from dynamixel_sdk import PacketHandler, PortHandler
from softrigid.hardware import Calibration, Emulator

HW = "softrigid/TestbedHardware-v0"


def open_env(emu: Emulator, **kwargs: Any) -> gym.Env:
    """``softrigid/TestbedHardware-v0`` on ``emu``'s port; ``kwargs`` override the defaults."""
    kwargs = {"calibration": Calibration(), "control_hz": 0, "watchdog_ms": 1000} | kwargs
    return gym.make(HW, port=emu.port, **kwargs)


def connect(emu: Emulator, baudrate: int = 1_000_000) -> tuple[PortHandler, PacketHandler]:
    """An open SDK port on ``emu`` at ``baudrate`` and a Protocol 2.0 packet handler."""
    port = PortHandler(emu.port)
    assert port.openPort() and port.setBaudRate(baudrate)
    return port, PacketHandler(2.0)
