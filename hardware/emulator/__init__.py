"""A software XM430-W350 bus (servos and the encoder board) behind a pseudo-terminal, driven by the
testbed model.

The emulator opens a Linux pty in raw mode and answers DYNAMIXEL Protocol 2.0 on it as the bus
devices of the paper's testbed would: one or more XM430-W350 servos (default: one, ID 1) and the
encoder board on the free link (default ID 2). The host connects to ``emulator.port`` exactly as it
would to ``/dev/ttyUSB0``, with the real ``dynamixel-sdk``; a program written for a real XM430 runs
unchanged apart from the port, the baud rate and the IDs.

Instructions: PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET (0xFF, 0x01, 0x02), REBOOT,
CLEAR, SYNC_READ, SYNC_WRITE, FAST_SYNC_READ, BULK_READ, BULK_WRITE, FAST_BULK_READ, with the
e-Manual's packet formats and status rules: Status Return Level (68), no status for broadcast
except PING and the (fast) sync and bulk reads, the alert bit while a hardware error is set, the
error numbers of the device (an address it does not have is an Access error, a value outside an
item's range a Data Range error, beyond a configured limit a Data Limit error, part of an item a
Data Length error). Anything else answers an Instruction Error, to broadcast too
(``docs/hardware.md`` lists what is not emulated).

Each servo runs its own control law every millisecond in its Operating Mode (11): current (0),
velocity (1, the velocity PI of gains 76/78 and Profile Acceleration), position (3) and extended
position (4) (the position PID of gains 84/82/80 and the feedforward gains, on the trajectory of
Profile Velocity 112 / Profile Acceleration 108), current-based position (5, the same PID giving a
current limited by Goal Current), PWM (16); the limits (Current, Velocity, PWM, Min/Max Position)
and units of the e-Manual. The PWM output drives the datasheet's DC motor (12 V, 2.3 A stall, 46
rpm no load: ``XM430_MOTOR``); in the current modes the current follows its target at once. The
first servo turns link 1 of the testbed's multibody model from ``softrigid.envs``; any further
servo turns an unloaded rotor (the model's rotor inertia and link-1 damping). The devices report
the physics through a :class:`Calibration` (the same class the env reads them with): ticks from
angles with its zero offsets and directions, and link 1's torque from the current with its torque
constant and offset.

- ``mode="lockstep"`` (deterministic, a run is reproducible bit for bit): the physics advances by
  ``lockstep_dt`` with every packet that writes a goal (Goal PWM, Current, Velocity or Position)
  of a servo, and, while a servo with torque on moves by itself (every mode but current control),
  with every read of a servo that follows no goal write — so a program that writes a Goal Position
  once and polls Present Position sees the servo move;
- ``mode="realtime"``: the physics follows the wall clock.

What the devices do that the host must handle: EEPROM writes are refused while torque is on (access
error); the bus watchdog (address 98, 20 ms units) stops the motor when the host goes quiet and then
refuses goal writes until it is written 0; a hardware error (address 70) disables torque (the bits
of Shutdown, 63) and sets the alert bit of every status packet until a REBOOT. Faults to inject:
dropped, delayed, corrupted and short status packets, hardware error bits, a watchdog trip, the
encoder losing its magnet, a device that stops answering, a wrong baud rate.

Use it as a context manager (``with Emulator() as emu: emu.port``), ``softrigid emulate``, or
``python -m softrigid.hardware.emulator`` (:func:`main`).
"""

from __future__ import annotations

import math
import os
import select
import struct
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from softrigid.envs.robot_params import TestbedParams, params_from

from ..calibration import Calibration
from ..control_table import (
    BAUD_RATES,
    BUS_WATCHDOG_TRIPPED,
    CURRENT_UNIT_A,
    ENCODER,
    ENCODER_TABLE_SIZE,
    MAGNET_MISSING,
    PROFILE_ACCELERATION_UNIT_RPM2,
    REALTIME_TICK_WRAP,
    TICKS_PER_REV,
    VELOCITY_UNIT_RAD_S,
    WATCHDOG_UNIT_MS,
    XM430,
    XM430_MOTOR,
    XM430_TABLE_SIZE,
    Item,
    rad_to_ticks,
)
from ..protocol import (
    BROADCAST_ID,
    Error,
    Instruction,
    Packet,
    PacketParser,
    fast_status_packet,
    status_packet,
)

__all__ = [
    "Emulator",
    "Device",
    "Servo",
    "Faults",
    "parse_ids",
    "id_or_none",
]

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
CLEAR_MULTI_TURN = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])
GOALS = ("goal_pwm", "goal_current", "goal_velocity", "goal_position")
POSITION_MODES = (3, 4, 5)
FACTORY_RESET_OPTIONS = (0xFF, 0x01, 0x02)


@dataclass
class Faults:
    """What goes wrong on the bus, counted in status packets (each is consumed as it is used)."""

    drop: int = 0  # status packets not sent
    corrupt: int = 0  # status packets with a wrong CRC
    short: int = 0  # status packets cut short, with a valid CRC (missing data)
    delay: float = 0.0  # s before every status packet
    silent: set[int] = field(default_factory=set)  # ids that do not answer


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


class Emulator:
    """The testbed's servos and encoder board on a pty (module docstring).

    Args:
        params: the testbed's physical parameters (a ``TestbedParams`` or a dict of overrides).
        coupling: the coupling law of the emulated silicone.
        motor_ids: the servos' bus ids (a sequence or ``"1,3"``; default ``(1,)``); the first one
            turns link 1. ``motor_id`` is the one-servo spelling of it.
        encoder_id: the encoder board's id (2), or None for a bus without it.
        baudrate: the devices' baud rate; a host port set to another rate gets no answer.
        mode: ``"lockstep"`` or ``"realtime"``.
        lockstep_dt: s of physics per control cycle (lockstep mode).
        physics_dt: s, the longest RK4 step.
        calibration: how the devices report the physics (a ``Calibration``, the path of a TOML
            calibration file, or None for ``Calibration()``): zero offsets and directions of both
            encoders, the motor's torque constant and offset. An env given the same calibration
            reads the emulator's true angles.
        encoder_velocity: whether the encoder board estimates velocity (else it reads 0).
        q0: (2,) start angles in rad.
    """

    def __init__(
        self,
        params: Any = None,
        coupling: Any = "linear",
        *,
        motor_ids: Sequence[int] | str | None = None,
        motor_id: int | None = None,
        encoder_id: int | None = 2,
        baudrate: int = 1_000_000,
        mode: str = "lockstep",
        lockstep_dt: float = 0.005,
        physics_dt: float = 0.001,
        calibration: Calibration | str | os.PathLike | None = None,
        encoder_velocity: bool = True,
        q0: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode={mode!r}: expected 'lockstep' or 'realtime'")
        if baudrate not in BAUD_RATES.values():
            raise ValueError(f"baudrate={baudrate}: expected one of {sorted(BAUD_RATES.values())}")
        if not hasattr(termios, f"B{baudrate}"):
            raise ValueError(f"baudrate={baudrate} has no termios constant on this system")
        for name, value in (("lockstep_dt", lockstep_dt), ("physics_dt", physics_dt)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value!r}: expected s > 0")
        if motor_ids is None:
            ids = [1 if motor_id is None else motor_id]
        else:
            ids = parse_ids(motor_ids)
            if motor_id is not None and ids != [motor_id]:
                raise ValueError(f"motor_id={motor_id!r} and motor_ids={motor_ids!r} disagree")
        all_ids = ids + ([] if encoder_id is None else [encoder_id])
        for dxl_id in all_ids:
            if isinstance(dxl_id, bool) or not isinstance(dxl_id, int) or not 0 <= dxl_id <= 252:
                raise ValueError(f"bus id {dxl_id!r}: expected an integer 0..252")
        if len(set(all_ids)) != len(all_ids):
            raise ValueError(f"bus ids {all_ids}: every device needs its own id")
        self.params = params_from(TestbedParams, params)
        self.model = self.params.build(coupling)
        self.held_model = self.params.build(coupling, locked=(False, True))
        self.mode = mode
        self.lockstep_dt = float(lockstep_dt)
        self.physics_dt = float(physics_dt)
        if calibration is None:
            calibration = Calibration()
        elif not isinstance(calibration, Calibration):
            calibration = Calibration.load(calibration)
        self.calibration = calibration
        self.encoder_velocity = bool(encoder_velocity)
        self.motors = [Servo(dxl_id, load) for load, dxl_id in enumerate(ids)]
        self.motor = self.motors[0]
        self.encoder: Device | None = (
            None if encoder_id is None else Device(ENCODER, encoder_id, ENCODER_TABLE_SIZE)
        )
        self.devices: list[Device] = [*self.motors] + ([self.encoder] if self.encoder else [])
        code = {v: k for k, v in BAUD_RATES.items()}[baudrate]
        for dev in self.devices:
            dev.set("baud_rate", code)
        self.baudrate = baudrate
        self.faults = Faults()
        self.X = np.array([[q0[0], q0[1], 0.0, 0.0]])
        self.rotors = np.zeros((max(0, len(ids) - 1), 2))  # unloaded servos: angle, rate
        self.t = 0.0  # emulated time, s
        self.external_torque = 0.0  # on link 2, N m (a hand pushing it)
        self.held = False
        self.goal_writes = 0
        self.packets = 0
        self._lock = threading.RLock()
        self._parser = PacketParser()
        self._master = self._slave = -1
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_wall = time.monotonic()
        self._pending = 0.0  # s of physics not yet run (less than a servo period)
        self._goal_written = False
        self._fresh = False  # a goal write advanced the clock and no read has seen it yet
        # The electrical damping of a PWM-driven motor is applied per RK4 step: enough steps per
        # servo period to keep it stable for the model's inertia.
        m = XM430_MOTOR
        damping = self.calibration.torque_constant * m["back_emf_v_s_per_rad"] / m["resistance_ohm"]
        inertia = float(self.params.rotor_inertia) + float(self.params.link_inertia[0])
        self._substeps = max(
            math.ceil(SERVO_PERIOD / self.physics_dt - 1e-9),
            math.ceil(damping * SERVO_PERIOD / (0.5 * inertia)),
            1,
        )
        # Compile (or load) the physics kernel now, not inside the first reply's time budget.
        for model in (self.model, self.held_model):
            model.step(self.X.copy(), np.zeros((1, 2)), self.physics_dt, 1)
        self.error: BaseException | None = None
        for servo in self.motors:
            self._boot(servo)
        self._refresh()

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> str:
        """Create the pty (raw mode); returns the device path the host opens."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._master)
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        speed = getattr(termios, f"B{self.baudrate}")
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        return self.port

    @property
    def port(self) -> str:
        if self._slave < 0:
            raise RuntimeError("the emulator is not open; call open() or start()")
        return os.ttyname(self._slave)

    def start(self) -> str:
        """Open the pty and serve it from a background thread; returns the device path."""
        if self._master < 0:
            self.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self.serve_forever, name="dxl-emulator", daemon=True)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            # The thread must be gone before the descriptors are closed: a new pty may get the
            # same numbers, and a thread still running would read and write the new one's.
            self._thread.join(timeout=10.0)
            if self._thread.is_alive():
                raise RuntimeError("the emulator's thread did not stop")
            self._thread = None
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1

    def __enter__(self) -> Emulator:
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Answer packets until :meth:`stop` (the foreground loop of ``softrigid emulate``)."""
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.005)
            if self._stop.is_set():
                return
            now = time.monotonic()
            with self._lock:
                self._check_watchdogs(now)
                if self.mode == "realtime":
                    self._advance(now - self._last_wall)
                self._last_wall = now
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            speed = self._host_speed()
            for packet in self._parser.feed(data):
                if self._stop.is_set():
                    return
                try:
                    self.handle(packet, speed)
                except Exception as err:  # keep serving; the host sees a missing reply
                    self.error = err

    def _host_speed(self) -> int | None:
        """The host's baud rate (None when the pty cannot tell)."""
        try:
            code = termios.tcgetattr(self._slave)[5]
        except termios.error:
            return None
        for rate in BAUD_RATES.values():
            if getattr(termios, f"B{rate}", None) == code:
                return rate
        return -1

    # ------------------------------------------------------------------ faults and hands
    def drop_next(self, n: int = 1) -> None:
        with self._lock:
            self.faults.drop += n

    def corrupt_next(self, n: int = 1) -> None:
        with self._lock:
            self.faults.corrupt += n

    def short_next(self, n: int = 1) -> None:
        with self._lock:
            self.faults.short += n

    def set_delay(self, seconds: float) -> None:
        with self._lock:
            self.faults.delay = float(seconds)

    def silence(self, dxl_id: int, silent: bool = True) -> None:
        """The device ``dxl_id`` stops answering (or answers again)."""
        with self._lock:
            (self.faults.silent.add if silent else self.faults.silent.discard)(dxl_id)

    def set_hardware_error(self, bits: int, dxl_id: int | None = None) -> None:
        """Raise hardware error bits on a servo (default: the first; e.g. overload 0x20): the alert
        bit in its status packets, and torque off when Shutdown (63) has one of the bits."""
        with self._lock:
            servo = self.motor if dxl_id is None else self.device(dxl_id)
            if not isinstance(servo, Servo):
                raise ValueError(f"ID {dxl_id} is not a servo")
            servo.set("hardware_error_status", bits)
            if bits & servo.get("shutdown"):
                servo.set("torque_enable", 0)
            self._refresh()

    def trip_watchdog(self, dxl_id: int | None = None) -> None:
        with self._lock:
            self._trip(self.motor if dxl_id is None else self.device(dxl_id))

    def lose_magnet(self, bits: int = MAGNET_MISSING) -> None:
        """The encoder board loses its magnet: status bits at 70, and its position goes stale
        (``lose_magnet(0)``: the magnet is back)."""
        with self._lock:
            if self.encoder is not None:
                self.encoder.set("magnet_status", bits)
                self._refresh()

    def push(self, torque: float) -> None:
        """A hand on link 2: an external torque in N m (0 to let go)."""
        with self._lock:
            self.external_torque = float(torque)

    def hold(self, held: bool) -> None:
        """A hand holding link 2 where it is (the paper's "held" trials)."""
        with self._lock:
            self.held = bool(held)
            if held:
                self.X[0, 3] = 0.0

    def set_state(self, q: tuple[float, float], qd: tuple[float, float] = (0.0, 0.0)) -> None:
        """Put the links at ``q`` (rad) with rates ``qd`` (rad/s), as a hand would."""
        with self._lock:
            self.X[0] = [q[0], q[1], qd[0], qd[1]]
            self._refresh()

    def device(self, dxl_id: int) -> Device:
        """The device with bus id ``dxl_id`` (``KeyError`` if none)."""
        for dev in self.devices:
            if dev.id == dxl_id:
                return dev
        raise KeyError(f"no device with ID {dxl_id} on the emulated bus")

    @property
    def q(self) -> np.ndarray:
        """True link angles (2,) in rad."""
        with self._lock:
            return self.X[0, :2].copy()

    @property
    def torque_enabled(self) -> bool:
        """Whether the first servo's torque is on."""
        with self._lock:
            return self.motor.torque_on()

    @property
    def watchdog_tripped(self) -> bool:
        return self.motor.watchdog_tripped

    # ------------------------------------------------------------------ physics
    def motor_driving(self) -> bool:
        """Whether the first servo drives link 1 (torque on, no trip or hardware error)."""
        return self.motor.driving()

    def motor_torque(self) -> float:
        """N m on link 1 from the first servo's present current through the calibration (0 when
        not driving)."""
        if not self.motor.driving():
            return 0.0
        return self.calibration.torque(self.motor.current)

    def _raw_ticks(self, servo: Servo) -> int:
        if servo.load == 0:
            return self.calibration.motor_ticks(float(self.X[0, 0]))
        return TICKS_PER_REV // 2 + rad_to_ticks(float(self.rotors[servo.load - 1, 0]))

    def _omega(self, servo: Servo) -> float:
        """The servo's output shaft rate, rad/s, counted in its own direction of rotation."""
        if servo.load == 0:
            return self.calibration.motor_direction * float(self.X[0, 2])
        return float(self.rotors[servo.load - 1, 1])

    def _present_position(self, servo: Servo) -> int:
        return self._raw_ticks(servo) - servo.turn_offset + servo.get("homing_offset")

    def _motor_current(self, servo: Servo) -> float:
        """Goal Current units flowing now: the current modes' target, or the PWM's voltage against
        the back-EMF through the winding resistance."""
        if not servo.driving():
            return 0.0
        if servo.mode == 0:
            return float(servo.get("goal_current"))  # an ideal current loop
        if not servo.uses_pwm():
            return servo.current
        m = XM430_MOTOR
        volts = servo.get("present_input_voltage") / 10 * servo.pwm / 885
        amps = (volts - m["back_emf_v_s_per_rad"] * self._omega(servo)) / m["resistance_ohm"]
        return amps / CURRENT_UNIT_A

    def _torques(self) -> tuple[float, np.ndarray]:
        """N m on link 1 and on each unloaded rotor from the servos' currents now."""
        link = 0.0
        rotors = np.zeros(len(self.rotors))
        c = self.calibration
        for servo in self.motors:
            if not servo.driving():
                continue
            units = self._motor_current(servo)
            if servo.load == 0:
                link = c.torque(units)
            else:
                rotors[servo.load - 1] = c.torque_constant * units * CURRENT_UNIT_A
        return link, rotors

    def _integrate(self, seconds: float, steps: int) -> None:
        link, rotor_torques = self._torques()
        u = np.array([[link, self.external_torque]])
        model = self.held_model if self.held else self.model
        model.step(self.X, u, seconds, steps)
        if len(self.rotors):
            h = seconds / steps
            inertia, damping = float(self.params.rotor_inertia), float(self.params.damping[0])
            for _ in range(steps):
                self.rotors[:, 1] += (rotor_torques - damping * self.rotors[:, 1]) / inertia * h
                self.rotors[:, 0] += self.rotors[:, 1] * h

    def _advance(self, seconds: float) -> None:
        """Run the physics (and the servos' control laws) for ``seconds``."""
        if not any(s.moves_by_itself() for s in self.motors):
            steps = int(round(seconds / self.physics_dt))
            if steps <= 0:
                return
            for servo in self.motors:
                servo.control(self._present_position(servo), 0.0, SERVO_PERIOD)
            self._integrate(steps * self.physics_dt, steps)
            self.t += steps * self.physics_dt
            self._pending = 0.0
            self._refresh()
            return
        self._pending += seconds
        periods = int(self._pending / SERVO_PERIOD + 1e-9)
        if periods <= 0:
            return
        self._pending -= periods * SERVO_PERIOD
        h = SERVO_PERIOD / self._substeps
        for _ in range(periods):
            for servo in self.motors:
                velocity = self._omega(servo) / VELOCITY_UNIT_RAD_S
                servo.control(self._present_position(servo), velocity, SERVO_PERIOD)
            for _ in range(self._substeps):
                self._integrate(h, 1)
            self.t += SERVO_PERIOD
        self._refresh()

    def _refresh(self) -> None:
        """Present values from the physical state."""
        tick = int(self.t * 1000) % REALTIME_TICK_WRAP
        c = self.calibration
        for servo in self.motors:
            position = self._present_position(servo)
            omega = self._omega(servo)
            velocity = int(round(omega / VELOCITY_UNIT_RAD_S))
            if servo.load == 0:
                velocity = c.motor_velocity_units(float(self.X[0, 2]))
            units = self._motor_current(servo)
            m = XM430_MOTOR
            if servo.driving() and servo.uses_pwm():
                pwm = servo.pwm
            elif servo.driving():
                volts = (
                    units * CURRENT_UNIT_A * m["resistance_ohm"] + m["back_emf_v_s_per_rad"] * omega
                )
                pwm = max(
                    -885.0, min(885.0, volts / (servo.get("present_input_voltage") / 10) * 885)
                )
            else:
                pwm = 0.0
            servo.set("present_position", position)
            servo.set("present_velocity", velocity)
            servo.set("present_current", int(round(units)))
            servo.set("present_pwm", int(round(pwm)))
            servo.set("realtime_tick", tick)
            servo.set("moving", int(abs(velocity) > servo.get("moving_threshold")))
            if servo.mode in POSITION_MODES:
                ongoing = servo.traj_pos != servo.get("goal_position") or servo.traj_vel != 0
                in_position = abs(servo.get("goal_position") - position) <= IN_POSITION_PULSES
                status = (
                    servo.profile_type | (0x02 if ongoing else 0) | (0x01 if in_position else 0)
                )
                servo.set("moving_status", status if servo.driving() else 0)
                servo.set("position_trajectory", int(round(servo.traj_pos)))
                servo.set(
                    "velocity_trajectory",
                    int(round(servo.traj_vel / PULSES_PER_S_PER_VELOCITY_UNIT)),
                )
            else:
                servo.set("moving_status", 0)
                servo.set(
                    "velocity_trajectory", int(round(servo.vel_traj)) if servo.mode == 1 else 0
                )
        e = self.encoder
        if e is not None:
            e.set("realtime_tick", tick)
            if not e.get("magnet_status"):
                q2, qd2 = float(self.X[0, 1]), float(self.X[0, 3])
                e.set("present_position", c.encoder_ticks(q2) - e.turn_offset)
                e.set(
                    "present_velocity",
                    c.encoder_velocity_units(qd2) if self.encoder_velocity else 0,
                )

    # ------------------------------------------------------------------ servo life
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
            if "goal_current" in names:
                self.goal_writes += 1
        if names & {"torque_enable", "homing_offset", "operating_mode"}:
            self._refresh()  # (a goal write is refreshed by _settle)

    def _settle(self) -> None:
        """After a packet's writes: a goal write ends a lock-step control cycle."""
        if not self._goal_written:
            return
        self._goal_written = False
        if self.mode == "lockstep":
            self._advance(self.lockstep_dt)
            self._fresh = True
        else:
            self._refresh()

    def _before_read(self, devices: Iterable[Device]) -> None:
        """A read of a servo that follows no goal write is a lock-step cycle of a servo that moves
        by itself."""
        if self.mode != "lockstep" or not any(isinstance(d, Servo) for d in devices):
            return
        if self._fresh:
            self._fresh = False
        elif any(s.moves_by_itself() for s in self.motors):
            self._advance(self.lockstep_dt)

    # ------------------------------------------------------------------ protocol
    def _listening(self, speed: int | None) -> list[Device]:
        return [d for d in self.devices if speed is None or d.baudrate == speed]

    def _alert(self, dev: Device) -> int:
        if dev.has("hardware_error_status") and dev.get("hardware_error_status"):
            return Error.ALERT
        return 0

    def _write_out(
        self, dxl_id: int, packet: bytes, data_bytes: int, rebuild: Callable[[], bytes]
    ) -> None:
        """Send one status packet through the faults."""
        f = self.faults
        if dxl_id in f.silent:
            return
        if f.drop > 0:
            f.drop -= 1
            return
        if f.short > 0 and data_bytes:
            f.short -= 1
            packet = rebuild()  # cut short but well formed (valid length and CRC)
        elif f.corrupt > 0:
            f.corrupt -= 1
            packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
        if f.delay > 0 and self._stop.wait(f.delay):
            return  # stopped meanwhile
        try:
            os.write(self._master, packet)
        except OSError:
            pass

    def _reply(
        self,
        dev: Device,
        error: int,
        params: bytes = b"",
        kind: str = "other",
        reply_id: int | None = None,
    ) -> None:
        """A status packet from ``dev`` if its Status Return Level lets it answer ``kind`` ("ping",
        "read" or "other") instructions."""
        level = dev.status_level()
        if (kind == "other" and level < 2) or (kind == "read" and level < 1):
            return
        dxl_id = dev.id if reply_id is None else reply_id
        if dxl_id in self.faults.silent:
            return
        delay = dev.get("return_delay_time") * 2e-6
        if delay:
            time.sleep(delay)
        error |= self._alert(dev)
        self._write_out(
            dxl_id,
            status_packet(dxl_id, error, params),
            len(params),
            lambda: status_packet(dxl_id, error, params[: len(params) // 2]),
        )

    def handle(self, packet: Packet, speed: int | None = None) -> None:
        """Act on one instruction packet (and answer it) as the devices listening at ``speed``
        (the host's baud rate; None: all) would."""
        with self._lock:
            self.packets += 1
            devices = self._listening(speed)
            broadcast = packet.id == BROADCAST_ID
            if not packet.crc_ok:
                for dev in devices:
                    if dev.id == packet.id:
                        self._reply(dev, Error.CRC)
                return
            now = time.monotonic()
            for servo in self.motors:
                if servo in devices and (broadcast or servo.id == packet.id):
                    servo.last_packet = now
            targets = devices if broadcast else [d for d in devices if d.id == packet.id][:1]
            if not targets:
                return  # nobody on the bus has that id
            handler = self._HANDLERS.get(packet.instruction)
            if handler is None:
                for dev in targets:  # an instruction the devices do not know: broadcast too
                    self._reply(dev, Error.INSTRUCTION)
                return
            try:
                handler(self, packet, targets, broadcast, devices)
            finally:
                self._settle()

    # --- one device (or all, for broadcast)
    def _ping(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        for dev in targets:
            self._reply(
                dev, Error.NONE, dev.raw("model_number") + dev.raw("firmware_version"), "ping"
            )

    def _read(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        if broadcast:
            return  # READ is not executed for the broadcast ID
        (dev,) = targets
        p = packet.params
        if len(p) != 4:
            self._reply(dev, Error.DATA_LENGTH, kind="read")
            return
        address, length = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        self._before_read([dev])
        data = dev.read(address, length)
        if data is None:
            self._reply(dev, Error.ACCESS, kind="read")  # outside the control table: no data
            return
        self._reply(dev, Error.NONE, data, "read")

    def _write(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        p = packet.params
        for dev in targets:
            reply_id = dev.id
            if len(p) < 3:
                error = Error.DATA_LENGTH
            else:
                error, runs = self._plan(dev, p[0] | (p[1] << 8), p[2:])
                if not error:
                    self._commit(dev, runs)
            if not broadcast:
                self._settle()
                self._reply(dev, error, reply_id=reply_id)

    def _reg_write(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        p = packet.params
        for dev in targets:
            if len(p) < 3:
                error = Error.DATA_LENGTH
            else:
                error, _runs = self._plan(dev, p[0] | (p[1] << 8), p[2:])
                if not error:
                    dev.registered = (p[0] | (p[1] << 8), bytes(p[2:]))
                    if dev.has("registered_instruction"):
                        dev.set("registered_instruction", 1)
            if not broadcast:
                self._reply(dev, error)

    def _action(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        for dev in targets:
            if dev.registered is None:
                if not broadcast:
                    self._reply(dev, Error.INSTRUCTION)  # ACTION without REG_WRITE
                continue
            address, data = dev.registered
            dev.registered = None
            if dev.has("registered_instruction"):
                dev.set("registered_instruction", 0)
            error, runs = self._plan(dev, address, data)  # the device may have changed since
            if not error:
                self._commit(dev, runs)
            if not broadcast:
                self._settle()
                self._reply(dev, error)

    def _factory_reset(
        self, packet: Packet, targets: list[Device], broadcast: bool, _: Any
    ) -> None:
        p = packet.params
        for dev in targets:
            if len(p) != 1:
                error = Error.DATA_LENGTH
            elif p[0] not in FACTORY_RESET_OPTIONS:
                error = Error.DATA_RANGE
            elif broadcast and p[0] == 0xFF:
                continue  # "Reset all" is not executed for the broadcast ID
            else:
                error = Error.NONE
            if not broadcast:
                self._reply(dev, error)
            if not error:
                dev.factory_reset(p[0])
                self._reboot(dev)

    def _reboot_instruction(
        self, packet: Packet, targets: list[Device], broadcast: bool, _: Any
    ) -> None:
        for dev in targets:
            if not broadcast:
                self._reply(dev, Error.NONE)
            self._reboot(dev)

    def _clear(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        p = packet.params
        for dev in targets:
            if not isinstance(dev, Servo):
                error = Error.INSTRUCTION  # the encoder board's firmware has no CLEAR
            elif len(p) != len(CLEAR_MULTI_TURN):
                error = Error.DATA_LENGTH
            elif bytes(p) != CLEAR_MULTI_TURN:
                error = Error.DATA_RANGE
            elif dev.get("moving"):
                error = Error.RESULT_FAIL  # only while the servo stands still
            else:
                error = Error.NONE
                self._wrap_turns(dev)
                position = self._present_position(dev)
                dev.reset_controller(position)
                dev.set("goal_position", position)
                self._refresh()
            if not broadcast:
                self._reply(dev, error)

    # --- many devices in one packet (broadcast only)
    def _broadcast_only(self, packet: Packet, targets: list[Device], broadcast: bool) -> bool:
        if not broadcast:
            for dev in targets:
                self._reply(dev, Error.INSTRUCTION)
        return broadcast

    def _sync_read(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        if len(p) < 5:
            return
        address, length = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        requests = [(dxl_id, address, length) for dxl_id in p[4:]]
        fast = packet.instruction == Instruction.FAST_SYNC_READ
        self._answer_reads(requests, devices, fast)

    def _bulk_read(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        requests, seen = [], set()
        for k in range(0, len(p) - 4, 5):
            dxl_id = p[k]
            if dxl_id in seen:
                continue  # one read per device
            seen.add(dxl_id)
            requests.append((dxl_id, p[k + 1] | (p[k + 2] << 8), p[k + 3] | (p[k + 4] << 8)))
        fast = packet.instruction == Instruction.FAST_BULK_READ
        self._answer_reads(requests, devices, fast)

    def _answer_reads(
        self, requests: list[tuple[int, int, int]], devices: list[Device], fast: bool
    ) -> None:
        by_id = {d.id: d for d in devices}
        self._before_read([by_id[i] for i, _, _ in requests if i in by_id])
        if not fast:
            for dxl_id, address, length in requests:  # each device answers in turn
                dev = by_id.get(dxl_id)
                if dev is None:
                    continue
                data = dev.read(address, length)
                if data is None:
                    self._reply(dev, Error.ACCESS, kind="read")
                else:
                    self._reply(dev, Error.NONE, data, "read")
            return
        # one status packet built by the devices in turn; one that does not answer leaves it short
        parts: list[tuple[int, int, bytes]] = []
        for dxl_id, address, length in requests:
            dev = by_id.get(dxl_id)
            if dev is None or dxl_id in self.faults.silent or dev.status_level() < 1:
                break
            data = dev.read(address, length)
            error = Error.NONE if data is not None else Error.ACCESS
            parts.append(
                (error | self._alert(dev), dxl_id, data if data is not None else bytes(length))
            )
        if not parts:
            return
        total = 1 + sum(length + 4 for _, _, length in requests)
        first = by_id[requests[0][0]]
        delay = first.get("return_delay_time") * 2e-6
        if delay:
            time.sleep(delay)
        self._write_out(
            BROADCAST_ID,
            fast_status_packet(parts, total),
            sum(len(d) for _, _, d in parts),
            lambda: fast_status_packet(parts[:1]),
        )

    def _sync_write(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        if len(p) < 4:
            return
        address, length = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        body = p[4:]
        by_id = {d.id: d for d in devices}
        for k in range(0, len(body) - length, length + 1):
            dev = by_id.get(body[k])
            if dev is not None:
                error, runs = self._plan(dev, address, body[k + 1 : k + 1 + length])
                if not error:  # no status packet: an error is invisible to the host
                    self._commit(dev, runs)

    def _bulk_write(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        by_id = {d.id: d for d in devices}
        k = 0
        while k + 5 <= len(p):
            dxl_id, address, length = p[k], p[k + 1] | (p[k + 2] << 8), p[k + 3] | (p[k + 4] << 8)
            data = p[k + 5 : k + 5 + length]
            k += 5 + length
            dev = by_id.get(dxl_id)
            if dev is None or len(data) != length:
                continue
            error, runs = self._plan(dev, address, data)
            if not error:
                self._commit(dev, runs)

    _HANDLERS: dict[int, Callable[..., None]] = {
        Instruction.PING: _ping,
        Instruction.READ: _read,
        Instruction.WRITE: _write,
        Instruction.REG_WRITE: _reg_write,
        Instruction.ACTION: _action,
        Instruction.FACTORY_RESET: _factory_reset,
        Instruction.REBOOT: _reboot_instruction,
        Instruction.CLEAR: _clear,
        Instruction.SYNC_READ: _sync_read,
        Instruction.FAST_SYNC_READ: _sync_read,
        Instruction.SYNC_WRITE: _sync_write,
        Instruction.BULK_READ: _bulk_read,
        Instruction.FAST_BULK_READ: _bulk_read,
        Instruction.BULK_WRITE: _bulk_write,
    }


# ---------------------------------------------------------------------- command line
def parse_ids(text: Sequence[int] | str) -> list[int]:
    """``"1,3"`` (or ``[1, 3]``) -> ``[1, 3]``; ``ValueError`` for anything that is not a list of
    distinct bus ids 0..252."""
    if isinstance(text, str):
        try:
            ids = [int(part) for part in text.replace(" ", "").split(",") if part]
        except ValueError:
            raise ValueError(
                f"bus ids {text!r}: expected integers separated by commas, e.g. 1,3"
            ) from None
    else:
        ids = list(text)
    if not ids:
        raise ValueError(f"bus ids {text!r}: expected at least one id")
    for dxl_id in ids:
        if isinstance(dxl_id, bool) or not isinstance(dxl_id, int) or not 0 <= dxl_id <= 252:
            raise ValueError(f"bus id {dxl_id!r}: expected an integer 0..252")
    if len(set(ids)) != len(ids):
        raise ValueError(f"bus ids {text!r}: an id appears twice")
    return ids


def id_or_none(text: str) -> int | None:
    """``"2"`` -> 2, ``"none"`` -> None (a bus without the encoder board); ``ValueError`` else."""
    if text.lower() in ("none", "-", ""):
        return None
    (value,) = parse_ids(text)
    return value
