"""A software XM430-W350 bus (servos and the encoder board) behind a pseudo-terminal, driven by the
testbed model (the ideal plant, or with ``effects="testbed"`` the same twin with the same unmodeled
effects as ``Testbed-v0``): the host connects to ``Emulator().port`` with the real ``dynamixel-sdk``
exactly as it would to ``/dev/ttyUSB0``. One module a job: ``devices`` (control tables, the servo's
law), ``handlers`` (the Protocol 2.0 instructions), ``faults`` (what can be injected), ``transport``
(the pty and the serve loop), ``servo_life`` (boot, reboot, watchdog, write side effects),
``physics`` (the testbed model and the clock), ``emulator`` (:class:`Emulator`, composing them). Use
it as a context manager (``with Emulator() as emu: emu.port``), ``softrigid emulate`` or ``python -m
softrigid.hardware.emulator``; ``docs/hardware.md`` (the emulator) says what it does and does not.
"""

from __future__ import annotations

from .bus_ids import id_or_none, parse_ids
from .devices import Device, Servo
from .emulator import Emulator
from .faults import Faults

__all__ = [
    "Emulator",
    "Device",
    "Servo",
    "Faults",
    "parse_ids",
    "id_or_none",
]
