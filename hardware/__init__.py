"""softrigid.hardware: the real testbed over dynamixel-sdk, its device emulator, calibration, logs.

- :class:`TestbedHardwareEnv` (``softrigid/TestbedHardware-v0``): the robot as a Gymnasium env with
  the spaces of ``Testbed-v0`` / ``TestbedForce-v0``;
- :class:`Emulator`: an XM430-W350 and the encoder board on a pty, driven by the testbed model;
- :class:`Calibration` (TOML), :class:`TrialLog` (the trial-log CSV of SPEC section 6).
"""

from __future__ import annotations

from .calibration import Calibration, CalibrationError
from .emulator import Emulator
from .env import HardwareConnectionError, HardwareError, TestbedHardwareEnv
from .trial_log import COLUMNS, TrialLog

__all__ = [
    "Calibration",
    "CalibrationError",
    "Emulator",
    "TestbedHardwareEnv",
    "HardwareError",
    "HardwareConnectionError",
    "TrialLog",
    "COLUMNS",
]
