"""The emulated testbed bus, composed: :class:`Emulator` holds the devices and the physical state
and takes its jobs from one mixin each (transport, instruction handlers, faults, servo life,
physics); here are only its construction and the hands on the robot (``push``, ``hold``,
``set_state``) and what a test reads (``q``, ``torque_enabled``, ``device``). See
``docs/hardware.md`` (the emulator).
"""

from __future__ import annotations

import math
import os
import termios
import threading
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from softrigid.envs.effects import load_effects
from softrigid.envs.robot_params import BOUNDS, TestbedParams, params_from
from softrigid.envs.validation import number_problem

from ..calibration import Calibration
from ..control_table import (
    BAUD_RATES,
    ENCODER,
    ENCODER_TABLE_SIZE,
    XM430_MOTOR,
    check_baudrate,
)
from ..protocol import PacketParser
from .bus_ids import parse_ids
from .devices import SERVO_PERIOD, Device, Servo
from .faults import FaultInjection, Faults
from .handlers import InstructionHandlers
from .physics import TestbedPhysics
from .servo_life import ServoLife
from .transport import PtyTransport


class Emulator(PtyTransport, InstructionHandlers, FaultInjection, ServoLife, TestbedPhysics):
    """The testbed's servos and encoder board on a pty (the package's docstring).

    Args:
        params: the testbed's physical parameters (a ``TestbedParams`` or a dict of overrides).
        coupling: the coupling law of the emulated silicone.
        motor_ids: the servos' bus ids (a sequence or ``"1,3"``; default ``(1,)``); the first one
            turns link 1. ``motor_id`` is the one-servo spelling of it.
        encoder_id: the encoder board's id (2), or None for a bus without it.
        baudrate: the devices' baud rate; a host port set to another rate gets no answer.
        mode: ``"lockstep"`` or ``"realtime"``.
        lockstep_dt: s of physics per control cycle (lockstep mode), 1e-5 to 1 (a control step
            of the robots, ``robot_params.BOUNDS["dt"]``).
        physics_dt: s, the longest RK4 step, in the same range.
        calibration: how the devices report the physics (a ``Calibration``, the path of a TOML
            calibration file, or None for ``Calibration()``): zero offsets and directions of both
            encoders, the motor's torque constant and offset. An env given the same calibration
            reads the emulator's true angles.
        encoder_velocity: whether the encoder board estimates velocity (else it reads 0).
        q0: (2,) start angles in rad.
        effects: the testbed twin's unmodeled effects, as ``Testbed-v0`` takes them (None: the
            ideal plant; ``"testbed"``; a mapping of effect name to parameters; a
            ``TestbedEffects``; see ``softrigid.envs.effects`` and ``docs/models.md``): friction,
            backlash and the viscoelastic coupling in the model's step, the XM430's
            torque-current curve for the current the servo drives, and the sensing effects
            (latency of ``latency.steps * lockstep_dt``, noise, an encoder grid) in the Present
            values the encoders report. The registers' own 4096 ticks and 0.229 rpm units are
            the device's, with or without effects.
        seed: the generator of the sensor noise (with the noise effect).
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
        effects: Any = None,
        seed: int | None = 0,
    ) -> None:
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode={mode!r}: expected 'lockstep' or 'realtime'")
        baudrate = check_baudrate(baudrate)
        if not hasattr(termios, f"B{baudrate}"):
            raise ValueError(f"baudrate={baudrate} has no termios constant on this system")
        # a control step as the robots take one (robot_params.BOUNDS["dt"], 10 us to 1 s): at
        # 1e-12 s a goal write advanced nothing, at 1e9 s one write was 31 years of physics
        lo, hi = BOUNDS["dt"]
        for name, value in (("lockstep_dt", lockstep_dt), ("physics_dt", physics_dt)):
            problem = number_problem(value, lo, hi)
            if problem is not None:
                raise ValueError(f"{name}={value!r} is {problem}; expected s from {lo:g} to {hi:g}")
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
        if encoder_id in ids:
            raise ValueError(
                f"encoder_id={encoder_id} is also a servo's id (motor ids {ids}): every device "
                "needs its own id"
            )
        self.params = params_from(TestbedParams, params)
        self.effects = load_effects(effects)
        self.model = self.params.build(coupling, effects=self.effects)
        self.held_model = self.params.build(coupling, locked=(False, True), effects=self.effects)
        self._rng = np.random.default_rng(seed)
        self._history: deque[tuple[float, np.ndarray]] = deque()  # (t, state) seen, for latency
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
        self.X = self.model.initial_state(np.array([[q0[0], q0[1]]]))
        self.rotors = np.zeros((max(0, len(ids) - 1), 2))  # unloaded servos: angle, rate
        self.t = 0.0  # emulated time, s
        self.external_torque = 0.0  # on link 2, N m (a hand pushing it)
        self.held = False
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
            self.X[0, :4] = [q[0], q[1], qd[0], qd[1]]
            self.model.relax_effects(self.X)  # the effects' own states at rest there
            self._history.clear()  # the sensors see the new pose at once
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
