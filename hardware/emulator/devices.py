"""The emulated devices' memory and the servo's law: :class:`Device` (a Protocol 2.0 control table
with the e-Manual's access rules) and :class:`Servo` (an XM430-W350: its table and its controller in
current, velocity, position, extended-position, current-based-position and PWM modes, run every
:data:`SERVO_PERIOD`). No bus and no physics here; see ``docs/hardware.md`` (the emulator).
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Iterable
from typing import Any

from ..control_table import (
    BAUD_RATES,
    PROFILE_ACCELERATION_UNIT_RPM2,
    TICKS_PER_REV,
    XM430,
    XM430_TABLE_SIZE,
    Item,
)
from ..protocol import Error

#: s, the emulated servo's control period. ROBOTIS does not publish it; the e-Manual says the gain
#: conversions (P / 128, I / 65536, D / 16) include the sampling time: they are applied per period.
SERVO_PERIOD = 0.001
#: Pulses per second of one Profile Velocity / Velocity unit (0.229 rpm).
PULSES_PER_S_PER_VELOCITY_UNIT = 0.229 / 60 * TICKS_PER_REV
#: Pulses per second squared of one Profile Acceleration unit (214.577 rev/min^2).
PULSES_PER_S2_PER_ACCELERATION_UNIT = PROFILE_ACCELERATION_UNIT_RPM2 / 3600 * TICKS_PER_REV
#: Velocity units (0.229 rpm) per second of one Profile Acceleration unit, in velocity mode.
VELOCITY_UNITS_PER_S_PER_ACCELERATION_UNIT = PROFILE_ACCELERATION_UNIT_RPM2 / 60 / 0.229
#: Moving Status (123) bit 0, In-Position: |Goal Position - Present Position| within this many pulses.
IN_POSITION_PULSES = 10
GOALS = ("goal_pwm", "goal_current", "goal_velocity", "goal_position")
POSITION_MODES = (3, 4, 5)


class Device:
    """One Protocol 2.0 device: a control table in a bytearray of ``size`` bytes, with the access
    rules of the e-Manual (:meth:`plan_write`), REG_WRITE's registered write and the multi-turn
    offset CLEAR and a reboot reset."""

    kind = "device"

    def __init__(self, items: dict[str, Item], dxl_id: int, size: int) -> None:
        self.items = items
        self.size = size
        self.memory = bytearray(size)
        self.by_address = sorted(items.values(), key=lambda i: i.address)
        self.owner: list[Item | None] = [None] * size
        for item in self.by_address:
            for a in range(item.address, item.address + item.size):
                self.owner[a] = item
        self._indirect = {
            item.address: items[item.name.replace("data", "address")]
            for item in items.values()
            if item.name.startswith("indirect_data_")
        }
        self._first_indirect = min(self._indirect, default=size)
        self.registered: tuple[int, bytes] | None = None
        self.turn_offset = 0  # ticks subtracted from the raw multi-turn count (CLEAR, reboot)
        formats = {1: "B", 2: "H", 4: "I"}
        self._codec = {
            item.name: (
                struct.Struct(
                    "<" + (formats[item.size].lower() if item.signed else formats[item.size])
                ),
                struct.Struct("<" + formats[item.size]),
                item.address,
                (1 << (8 * item.size)) - 1,
            )
            for item in items.values()
        }
        for item in items.values():
            self.set(item.name, item.default)
        self.set("id", dxl_id)

    # ------------------------------------------------------------------ values
    @property
    def id(self) -> int:
        return self.get("id")

    def get(self, name: str) -> int:
        reader, _, address, _ = self._codec[name]
        return reader.unpack_from(self.memory, address)[0]

    def raw(self, name: str) -> bytes:
        """The stored bytes of one item."""
        item = self.items[name]
        return bytes(self.memory[item.address : item.address + item.size])

    def set(self, name: str, value: int) -> None:
        _, writer, address, mask = self._codec[name]
        writer.pack_into(self.memory, address, int(value) & mask)

    def has(self, name: str) -> bool:
        return name in self.items

    @property
    def baudrate(self) -> int:
        return BAUD_RATES[self.get("baud_rate")]

    def status_level(self) -> int:
        """Status Return Level (68): 0 PING only, 1 also reads, 2 everything (a device without it: 2)."""
        return self.get("status_return_level") if self.has("status_return_level") else 2

    def torque_on(self) -> bool:
        return self.has("torque_enable") and self.get("torque_enable") == 1

    # ------------------------------------------------------------------ reads and writes
    def _target(self, address: int) -> int:
        """The address an Indirect Data byte stands for (itself for any other address)."""
        pointer = self._indirect.get(address)
        return address if pointer is None else self.get(pointer.name)

    def read(self, address: int, length: int) -> bytes | None:
        """``length`` bytes from ``address`` (Indirect Data resolved; unused addresses read 0), or
        None beyond the control table (an Access error)."""
        if address < 0 or length < 0 or address + length > self.size:
            return None
        if address + length <= self._first_indirect:
            return bytes(self.memory[address : address + length])
        return bytes(self.memory[self._target(a)] for a in range(address, address + length))

    def plan_write(
        self, address: int, data: bytes, check: Callable[[Item, int], int] | None = None
    ) -> tuple[int, list[tuple[int, bytes]]]:
        """The error a WRITE of ``data`` at ``address`` gets (0 if allowed) and the contiguous runs
        ``(address, bytes)`` it stores (Indirect Data bytes go to the addresses they stand for).
        ``check(item, value)`` adds the device's own rules (an error number or 0)."""
        end = address + len(data)
        if not data or address < 0 or end > self.size:
            return Error.ACCESS, []
        runs: list[list[Any]] = []
        for a, byte in zip(range(address, end), data):
            t = self._target(a)
            if runs and runs[-1][0] + len(runs[-1][1]) == t:
                runs[-1][1].append(byte)
            else:
                runs.append([t, bytearray([byte])])
        torque_on = self.torque_on()
        for start, chunk in runs:
            stop = start + len(chunk)
            if stop > self.size:
                return Error.ACCESS, []
            seen: set[str] = set()
            for a in range(start, stop):
                item = self.owner[a]
                if item is None:
                    return Error.ACCESS, []  # an address the device does not have
                if item.name in seen:
                    continue
                seen.add(item.name)
                if item.address < start or item.address + item.size > stop:
                    return Error.DATA_LENGTH, []  # a part of an item
                if not item.writable:
                    return Error.ACCESS, []
                if item.eeprom and torque_on:
                    return Error.ACCESS, []  # EEPROM is locked while torque is enabled
                raw = bytes(chunk[item.address - start : item.address - start + item.size])
                value = int.from_bytes(raw, "little", signed=item.signed)
                if item.limit is not None and abs(value) > self.get(item.limit):
                    return Error.DATA_LIMIT, []  # beyond the configured limit (Current Limit, ...)
                if item.values is not None and value not in item.values:
                    return Error.DATA_RANGE, []
                if (item.low is not None and value < item.low) or (
                    item.high is not None and value > item.high
                ):
                    return Error.DATA_RANGE, []
                if check is not None:
                    error = check(item, value)
                    if error:
                        return error, []
        return Error.NONE, [(start, bytes(chunk)) for start, chunk in runs]

    def store(self, runs: Iterable[tuple[int, bytes]]) -> set[str]:
        """Store planned runs; the names of the items written."""
        names: set[str] = set()
        for start, chunk in runs:
            self.memory[start : start + len(chunk)] = chunk
            for a in range(start, start + len(chunk)):
                item = self.owner[a]
                if item is not None:
                    names.add(item.name)
        return names

    def factory_reset(self, option: int) -> None:
        """The defaults of every item; ``0x01`` keeps the ID, ``0x02`` the ID and the baud rate."""
        keep = {"id": self.get("id"), "baud_rate": self.get("baud_rate")}
        for item in self.items.values():
            self.set(item.name, item.default)
        if option in (0x01, 0x02):
            self.set("id", keep["id"])
        if option == 0x02:
            self.set("baud_rate", keep["baud_rate"])


class Servo(Device):
    """An XM430-W350: its control table and the state of its controller (trajectory, integrators,
    outputs). The emulator runs :meth:`control` every :data:`SERVO_PERIOD`."""

    kind = "servo"

    def __init__(self, dxl_id: int, load: int) -> None:
        super().__init__(XM430, dxl_id, XM430_TABLE_SIZE)
        self.load = load  # 0: link 1 of the testbed; k > 0: unloaded rotor k
        self.watchdog_tripped = False
        self.last_packet = time.monotonic()
        self.pwm = 0.0  # the PWM output (885 = 100 %)
        self.current = 0.0  # the current output, Goal Current units (2.69 mA)
        self.reset_controller(0.0)
        self.set("goal_current", self.get("current_limit"))
        self.set("goal_pwm", self.get("pwm_limit"))

    @property
    def mode(self) -> int:
        return self.get("operating_mode")

    def driving(self) -> bool:
        """Torque on, no hardware error, no watchdog trip: the motor follows its control law."""
        return (
            self.torque_on() and not self.get("hardware_error_status") and not self.watchdog_tripped
        )

    def moves_by_itself(self) -> bool:
        """Driving in a mode whose goal the servo approaches over time (all but current control)."""
        return self.driving() and self.mode != 0

    def reset_controller(self, position: float) -> None:
        self.traj_pos = float(position)  # pulses
        self.traj_vel = 0.0  # pulses/s
        self.traj_prev = [float(position), float(position)]
        self.vel_traj = 0.0  # velocity mode: velocity units
        self.integral = 0.0
        self.error_prev = 0.0
        self.profile_v = math.inf  # pulses/s
        self.profile_a = math.inf  # pulses/s^2
        self.profile_type = 0x00

    def start_profile(self) -> None:
        """Goal Position written: the trajectory's speed and acceleration (Profile Velocity 112 and
        Acceleration 108; Drive Mode bit 2: both as times in ms) from the trajectory's present
        state (velocity override)."""
        vp, ap = self.get("profile_velocity"), self.get("profile_acceleration")
        distance = abs(self.get("goal_position") - self.traj_pos)
        if self.get("drive_mode") & 0x04:  # time-based profile: t3 = vp ms, t1 = ap ms
            if vp == 0 or distance == 0:
                self.profile_v = self.profile_a = math.inf
            else:
                t3, t1 = vp / 1000, min(ap, vp / 2) / 1000
                self.profile_v = distance / (t3 - t1)
                self.profile_a = self.profile_v / t1 if t1 > 0 else math.inf
        else:
            self.profile_v = vp * PULSES_PER_S_PER_VELOCITY_UNIT if vp else math.inf
            self.profile_a = ap * PULSES_PER_S2_PER_ACCELERATION_UNIT if ap else math.inf
        if math.isinf(self.profile_v):
            self.profile_type = 0x00  # no profile (step)
        elif math.isinf(self.profile_a):
            self.profile_type = 0x10  # rectangular
        elif math.sqrt(distance * self.profile_a) <= self.profile_v:
            self.profile_type = 0x20  # triangular
        else:
            self.profile_type = 0x30  # trapezoidal

    def _trajectory(self, dt: float) -> None:
        goal = float(self.get("goal_position"))
        p, v = self.traj_pos, self.traj_vel
        d = goal - p
        vmax, a = self.profile_v, self.profile_a
        if d == 0 and v == 0:
            pass
        elif math.isinf(vmax):
            p, v = goal, 0.0
        elif math.isinf(a):
            step = math.copysign(min(abs(d), vmax * dt), d)
            p, v = p + step, step / dt
        else:
            target = math.copysign(min(vmax, math.sqrt(2 * a * abs(d))), d)
            v += min(max(target - v, -a * dt), a * dt)
            p += v * dt
            if (goal - p) * d <= 0:  # reached (or passed): stop there
                p, v = goal, 0.0
        if p == goal and abs(v) * dt < 0.5:
            v = 0.0
        self.traj_prev = [self.traj_pos, self.traj_prev[0]]
        self.traj_pos, self.traj_vel = p, v

    def control(self, position: int, velocity: float, dt: float) -> None:
        """One period of the control law: ``position`` (Present Position, pulses) and
        ``velocity`` (velocity units, 0.229 rpm) measured; sets :attr:`pwm` or :attr:`current`."""
        mode = self.mode
        if not self.driving():
            self.pwm = self.current = 0.0
            return
        pwm_cap = min(abs(self.get("goal_pwm")), self.get("pwm_limit"))
        if mode == 0:
            self.current = float(self.get("goal_current"))
        elif mode == 16:
            self.pwm = float(max(-pwm_cap, min(pwm_cap, self.get("goal_pwm"))))
        elif mode == 1:
            step = (
                self.get("profile_acceleration") * VELOCITY_UNITS_PER_S_PER_ACCELERATION_UNIT * dt
            )
            goal = float(self.get("goal_velocity"))
            if step:
                self.vel_traj += max(-step, min(step, goal - self.vel_traj))
            else:
                self.vel_traj = goal
            error = self.vel_traj - velocity
            integral = self.integral + error
            u = (
                self.get("velocity_p_gain") / 128 * error
                + self.get("velocity_i_gain") / 65536 * integral
            )
            if abs(u) < pwm_cap:
                self.integral = integral  # anti-windup: integrate only while not saturated
            self.pwm = max(-pwm_cap, min(pwm_cap, u))
        else:
            self._trajectory(dt)
            error = self.traj_pos - position
            integral = self.integral + error
            d1 = self.traj_pos - self.traj_prev[0]
            d2 = d1 - (self.traj_prev[0] - self.traj_prev[1])
            u = (
                self.get("position_p_gain") / 128 * error
                + self.get("position_i_gain") / 65536 * integral
                + self.get("position_d_gain") / 16 * (error - self.error_prev)
                + self.get("feedforward_1st_gain") / 4 * d1
                + self.get("feedforward_2nd_gain") / 4 * d2
            )
            self.error_prev = error
            cap = (
                min(abs(self.get("goal_current")), self.get("current_limit"))
                if mode == 5
                else pwm_cap
            )
            if abs(u) < cap:
                self.integral = integral
            if mode == 5:
                self.current = max(-cap, min(cap, u))
            else:
                self.pwm = max(-cap, min(cap, u))

    def uses_pwm(self) -> bool:
        return self.mode in (1, 3, 4, 16)
