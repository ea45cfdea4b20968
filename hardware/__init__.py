"""softrigid.hardware: the real testbed over dynamixel-sdk, its device emulator, calibration, logs.

- :class:`TestbedHardwareEnv` (``softrigid/TestbedHardware-v0``, ``env.py``): the robot as a
  Gymnasium env with the spaces of ``Testbed-v0`` / ``TestbedForce-v0``, its arguments checked by
  :class:`HardwareConfig` (``config.py``);
- :class:`TestbedBus` (``bus.py``): the connection, the per-step sync write and read of both devices,
  and the fault policy (:class:`HardwareError`), over the items of ``control_table.py``;
- :class:`Emulator` (``emulator/``): XM430-W350 servos and the encoder board on a pty, a complete
  Protocol 2.0 bus driven by the testbed model (``python -m softrigid.hardware.emulator``);
- ``safety.py``: SIGTERM and SIGHUP handled like Ctrl-C while an env is open (torque off);
- :class:`Calibration` (TOML), :class:`TrialLog` (the trial-log CSV); see ``docs/hardware.md``.
"""

from __future__ import annotations

from typing import Any

from .bus import (
    HardwareConnectionError,
    HardwareError,
    PortInUseError,
    PortLock,
    PortLostError,
    TestbedBus,
    TorqueNotConfirmedWarning,
    WatchdogOffWarning,
)
from .calibration import Calibration, CalibrationError
from .config import HardwareConfig
from .env import TestbedHardwareEnv
from .trial_log import COLUMNS, TrialLog


def __getattr__(name: str) -> Any:
    # The emulator is imported when it is asked for, so that ``python -m
    # softrigid.hardware.emulator`` runs it as a script without importing it twice.
    if name == "Emulator":
        from .emulator import Emulator

        return Emulator
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Calibration",
    "CalibrationError",
    "Emulator",
    "TestbedHardwareEnv",
    "HardwareConfig",
    "TestbedBus",
    "HardwareError",
    "HardwareConnectionError",
    "PortInUseError",
    "PortLock",
    "PortLostError",
    "TorqueNotConfirmedWarning",
    "WatchdogOffWarning",
    "TrialLog",
    "COLUMNS",
]
