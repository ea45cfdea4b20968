"""What the emulated servos do around the packets: boot and reboot values, Present Position
wrapped back within one turn, the bus watchdog's trip on the wall clock, the servo's own write
rules (goals read-only after a trip, position limits, torque locked by a hardware error) and the
side effects of a write (mode and torque changes reset the controller, a goal ends a lock-step
cycle). A mixin of :class:`~softrigid.hardware.emulator.Emulator`; see ``docs/hardware.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from ..control_table import BUS_WATCHDOG_TRIPPED, TICKS_PER_REV, WATCHDOG_UNIT_MS, Item
from ..protocol import Error
from .devices import GOALS, Device, Servo


class ServoLife:
    """Boot, reboot, watchdog and write side effects of the servos (module docstring)."""

    def _wrap_turns(self, dev: Device) -> None:
        """Present Position back within one turn (0..4095), as CLEAR, a reboot and switching to
        position control do."""
        raw = self._raw_ticks(dev) if isinstance(dev, Servo) else self._encoder_raw()
        dev.turn_offset = (raw // TICKS_PER_REV) * TICKS_PER_REV

    def _encoder_raw(self) -> int:
        return self.calibration.encoder_ticks(float(self.X[0, 1]))

    def _boot(self, servo: Servo) -> None:
        """Power-on values of the RAM items whose start depends on others."""
        servo.set("goal_current", servo.get("current_limit"))
        servo.set("goal_pwm", servo.get("pwm_limit"))
        servo.watchdog_tripped = False
        servo.reset_controller(self._present_position(servo))
        servo.set("goal_position", self._present_position(servo))
        servo.last_packet = time.monotonic()

    def _trip(self, dev: Device) -> None:
        if not isinstance(dev, Servo):
            raise ValueError(f"ID {dev.id} has no bus watchdog")
        dev.watchdog_tripped = True
        dev.set("bus_watchdog", BUS_WATCHDOG_TRIPPED)  # reads -1
        self._refresh()

    def _check_watchdogs(self, now: float) -> None:
        for servo in self.motors:
            limit = servo.get("bus_watchdog")
            if (
                servo.watchdog_tripped
                or limit in (0, BUS_WATCHDOG_TRIPPED)
                or not servo.torque_on()
            ):
                continue
            if now - servo.last_packet > limit * WATCHDOG_UNIT_MS / 1000:
                self._trip(servo)

    def _reboot(self, dev: Device) -> None:
        for item in dev.items.values():
            if not item.eeprom and item.name not in (
                "present_position",
                "present_velocity",
                "magnet_status",
            ):
                dev.set(item.name, item.default)
        dev.registered = None
        self._wrap_turns(dev)
        if isinstance(dev, Servo):
            self._boot(dev)
        self._refresh()

    def _servo_check(self, servo: Servo) -> Callable[[Item, int], int]:
        """The servo's own write rules, beyond the items' ranges and limits."""

        def check(item: Item, value: int) -> int:
            if item.name in GOALS and servo.watchdog_tripped:
                return Error.DATA_RANGE  # goal values are read-only after a watchdog trip
            if item.name == "goal_position" and servo.mode == 3:
                if not servo.get("min_position_limit") <= value <= servo.get("max_position_limit"):
                    return Error.DATA_LIMIT
            if item.name == "torque_enable" and value == 1 and servo.get("hardware_error_status"):
                return Error.ACCESS  # torque cannot come back before a reboot
            return Error.NONE

        return check

    def _plan(self, dev: Device, address: int, data: bytes) -> tuple[int, list[tuple[int, bytes]]]:
        check = self._servo_check(dev) if isinstance(dev, Servo) else None
        return dev.plan_write(address, data, check)

    def _commit(self, dev: Device, runs: list[tuple[int, bytes]]) -> None:
        """Store a planned write and do what the device does when those items change."""
        before = {
            "torque": dev.torque_on(),
            "mode": dev.get("operating_mode") if dev.has("operating_mode") else None,
        }
        names = dev.store(runs)
        if not isinstance(dev, Servo):
            return
        servo = dev
        if "bus_watchdog" in names and servo.get("bus_watchdog") == 0:
            servo.watchdog_tripped = False
        if "operating_mode" in names and servo.mode != before["mode"]:
            if servo.mode == 3:
                self._wrap_turns(servo)
            servo.reset_controller(self._present_position(servo))
            servo.set("goal_position", self._present_position(servo))
        if "torque_enable" in names and servo.torque_on() and not before["torque"]:
            if servo.mode == 3:
                self._wrap_turns(servo)
            position = self._present_position(servo)
            servo.reset_controller(position)
            servo.set("goal_position", position)  # holds where it is
            servo.vel_traj = 0.0
        if "goal_position" in names:
            servo.start_profile()
        if names & set(GOALS):
            self._goal_written = True
        if names & {"torque_enable", "homing_offset", "operating_mode"}:
            self._refresh()  # (a goal write is refreshed by _settle)
