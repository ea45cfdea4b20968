"""``softrigid/TestbedHardware-v0``: the real two-link testbed over the official ``dynamixel-sdk``.

Same observation and action spaces as ``Testbed-v0`` (``task="regulate"``) or ``TestbedForce-v0``
(``task="force"``), so a policy that runs in simulation runs on the device unchanged. The bus: one
XM430-W350 (default ID 1) in current control on link 1, the encoder board (default ID 2) on link 2;
see ``docs/hardware.md``.

Each ``step(action)``: the torque is checked (finite), limited (``torque_limit``, and to zero in the
direction that would push link 1 past ``angle_limits``), turned into Goal Current units through the
calibration, sync-written; the env waits for the control period (``control_hz``, 0 = no wait;
overruns are counted in ``info``), then one sync read of addresses 64-135 of both devices gives
torque enable, hardware error status (70), bus watchdog (98), present current, velocity and
position, and the encoder board's magnet status. Values are converted (signed, units, calibration);
the encoder velocity is the board's, or a filtered difference of its position when the board gives
none. A failed read is retried (``retries``); a fault that cannot be retried — a hardware error bit,
the magnet lost, a tripped watchdog, torque found off, a device that stays silent — disables torque
and raises :class:`HardwareError` saying what happened and what to check. So does any exception,
Ctrl-C included, inside ``step`` and ``reset``; ``close()`` disables torque too. Every step is appended
to a trial-log CSV (SPEC section 6) and flushed, so a crash loses at most the last step.
"""

from __future__ import annotations

import atexit
import glob
import math
import os
import pathlib
import time
import warnings
import weakref
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from softrigid.envs.core import Task
from softrigid.envs.equilibrium import static_contact_force, unactuated_equilibrium
from softrigid.envs.multibody import MultibodyModel
from softrigid.envs.robots import TestbedParams, params_from

from .calibration import Calibration
from .control_table import (
    BAUD_RATES,
    HARDWARE_ERRORS,
    MAGNET_ERRORS,
    VELOCITY_UNIT_RAD_S,
    XM430_MODEL_NUMBER,
    describe_bits,
)
from .trial_log import TrialLog

__all__ = ["TestbedHardwareEnv", "HardwareError", "HardwareConnectionError"]

READ_START, READ_LENGTH = 64, 72  # torque enable (64) .. present position (132-135)
ADDR = {
    "operating_mode": 11,
    "return_delay_time": 9,
    "current_limit": 38,
    "torque_enable": 64,
    "hardware_error_status": 70,
    "bus_watchdog": 98,
    "goal_current": 102,
    "realtime_tick": 120,
    "present_current": 126,
    "present_velocity": 128,
    "present_position": 132,
}


class HardwareError(RuntimeError):
    """The device reported or showed a fault; torque has been disabled."""


class HardwareConnectionError(HardwareError):
    """The bus or a device could not be reached at construction."""


def _result(ph: Any, result: int, error: int = 0) -> str:
    text = ph.getTxRxResult(result)
    if error:
        text += f" ({ph.getRxPacketError(error).strip()})"
    return text


class TestbedHardwareEnv(gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """
    ## Description

    The paper's testbed itself (module docstring): link 1 on a Dynamixel XM430-W350-T in current
    control, link 2 free with a magnetic encoder board on the same bus. The task and spaces are
    those of ``Testbed-v0`` (``task="regulate"``) or ``TestbedForce-v0`` (``task="force"``; the
    force is not measured, as in the paper's sensorless experiment).

    ## Action Space

    ``Box(-torque_limit, torque_limit, (1,), float64)``: the torque on link 1 in N m.

    ## Observation Space

    ``Box(-inf, inf, (5,), float64)``: ``[q1, q2, q1', q2', goal]`` in rad, rad/s, and the goal
    ``qbar_a`` (rad) or ``F_d`` (N), as in the simulated envs.

    ## Rewards

    As ``Testbed-v0`` (the force task's error term uses the coupling-estimated force, since no
    sensor is read).

    ## Starting State

    ``reset()`` drives link 1 to ``start`` (rad) with a PD in current mode, waits until both links
    are still, and returns the first observation.

    ## Episode End

    Truncation by ``max_episode_steps`` (2000 = 10 s at 200 Hz). A fault raises
    :class:`HardwareError` after disabling torque (module docstring).

    ## Arguments

    ``gymnasium.make("softrigid/TestbedHardware-v0", port="/dev/ttyUSB0", baudrate=1_000_000,
    motor_id=1, encoder_id=2, calibration=None, task="regulate", target=None, control_hz=200.0,
    torque_limit=None, angle_limits=(-2.5, 2.5), current_limit=1193, watchdog_ms=100, retries=3,
    encoder_velocity="board", velocity_cutoff_hz=20.0, log="runs/hardware", start=0.0,
    model=None, coupling="linear", compensate_friction=False)``

    - ``calibration``: a ``Calibration``, the path of a TOML calibration file, or None (datasheet
      defaults, with a warning).
    - ``model``/``coupling``: the nominal ``TestbedParams`` of this robot for model-based
      controllers (a ``TestbedParams`` or a dict of overrides).
    - ``log``: a folder for ``trial-<time>.csv``, a ``.csv`` path, or None for no log.

    ## Version History

    - v0: first version.
    """

    metadata = {"render_modes": [], "render_fps": 200}

    def __init__(
        self,
        port: str = "/dev/ttyUSB0",
        *,
        baudrate: int = 1_000_000,
        motor_id: int = 1,
        encoder_id: int = 2,
        calibration: Any = None,
        task: str = "regulate",
        target: Any = None,
        control_hz: float = 200.0,
        torque_limit: float | None = None,
        angle_limits: tuple[float, float] = (-2.5, 2.5),
        current_limit: int = 1193,
        watchdog_ms: int = 100,
        retries: int = 3,
        encoder_velocity: str = "board",
        velocity_cutoff_hz: float = 20.0,
        log: str | os.PathLike | None = "runs/hardware",
        start: float = 0.0,
        model: Any = None,
        coupling: Any = "linear",
        compensate_friction: bool = False,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError("TestbedHardware-v0 has no render modes (watch the robot)")
        if task not in ("regulate", "force"):
            raise ValueError(f"task={task!r}: expected 'regulate' or 'force'")
        if not (
            isinstance(control_hz, (int, float)) and control_hz >= 0 and math.isfinite(control_hz)
        ):
            raise ValueError(
                f"control_hz={control_hz!r}: expected a rate in Hz >= 0 (0: no waiting)"
            )
        if encoder_velocity not in ("board", "filter"):
            raise ValueError(f"encoder_velocity={encoder_velocity!r}: expected 'board' or 'filter'")
        if baudrate not in BAUD_RATES.values():
            raise ValueError(f"baudrate={baudrate}: expected one of {sorted(BAUD_RATES.values())}")
        if not (isinstance(retries, int) and retries >= 0):
            raise ValueError(f"retries={retries!r}: expected an integer >= 0")
        if not (isinstance(watchdog_ms, int) and 0 <= watchdog_ms <= 127 * 20):
            raise ValueError(f"watchdog_ms={watchdog_ms!r}: expected 0 (off) to 2540 ms")
        lo, hi = (float(v) for v in angle_limits)
        if not lo < hi:
            raise ValueError(
                f"angle_limits={angle_limits!r}: expected (low, high) with low < high in rad"
            )
        if isinstance(calibration, Calibration):
            self.calibration = calibration
        elif calibration is None:
            warnings.warn(
                "TestbedHardware-v0 without a calibration: using datasheet defaults (zero at "
                "ticks 2048/1024, directions +1, 1.78 N m/A); run `softrigid calibrate` first",
                stacklevel=2,
            )
            self.calibration = Calibration()
        else:
            self.calibration = Calibration.load(calibration)
        self._params = params_from(TestbedParams, model)
        self._coupling = coupling
        self._model = self._params.build(coupling)
        limit = float(self._params.torque_limit[0] if torque_limit is None else torque_limit)
        if not (math.isfinite(limit) and limit > 0):
            raise ValueError(f"torque_limit={torque_limit!r}: expected N m > 0")
        self.torque_limit = limit
        self.angle_limits = (lo, hi)
        self.control_hz = float(control_hz)
        self.period = 1.0 / control_hz if control_hz > 0 else 0.0
        self.current_limit = int(current_limit)
        self.watchdog_ms = watchdog_ms
        self.retries = retries
        self.encoder_velocity = encoder_velocity
        self.velocity_cutoff_hz = float(velocity_cutoff_hz)
        self.start = float(start)
        self.compensate_friction = bool(compensate_friction)
        self.task = Task(
            kind="regulate" if task == "regulate" else "force",
            default_target=(0.5,) if task == "regulate" else (1.0,),
            target_low=(-1.0,) if task == "regulate" else (0.5,),
            target_high=(1.0,) if task == "regulate" else (2.0,),
        )
        self.target = float(
            self.task.default_target[0]
            if target is None
            else np.asarray(target, float).reshape(-1)[0]
        )
        self.motor_id, self.encoder_id = int(motor_id), int(encoder_id)
        self.port_name, self.baudrate = str(port), int(baudrate)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float64)
        self.action_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float64)
        self.render_mode = None
        self.held = False  # set by `softrigid collect` when a person holds link 2
        self.trial = -1
        self.fault: str | None = None
        self._port = self._ph = self._writer = self._reader = None
        self._log: TrialLog | None = None
        self._log_target = log
        self._t0 = time.perf_counter()
        self._deadline: float | None = None
        self._state = np.zeros(4)
        self._last_pos2: tuple[int, int] | None = None
        self.steps = 0
        self.overruns = 0
        self._eq: tuple[float, NDArray] | None = None
        self._log_path_text: str | None = None
        self._connect()
        # Last line of defence for a program that dies without close(): torque off at exit.
        ref = weakref.ref(self)
        atexit.register(lambda: (env := ref()) is not None and env.close())

    # ------------------------------------------------------------------ what controllers read
    @property
    def model(self) -> MultibodyModel:
        """The nominal model of this robot (from ``model=`` and ``coupling=``)."""
        return self._model

    @property
    def params(self) -> TestbedParams:
        return self._params

    @property
    def coupling(self) -> Any:
        return self._coupling

    @property
    def dt(self) -> float:
        return self.period if self.period > 0 else 0.005

    @property
    def observation_layout(self) -> dict[str, Any]:
        return {
            "n": 2,
            "actuated": (0,),
            "unactuated": (1,),
            "goal_dim": 1,
            "task": self.task.kind,
            "dt": self.dt,
            "torque_limit": (self.torque_limit,),
        }

    @property
    def log_path(self) -> pathlib.Path | None:
        return None if self._log is None else self._log.path

    # ------------------------------------------------------------------ connection
    def _connect(self) -> None:
        from dynamixel_sdk import GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler

        if not os.path.exists(self.port_name):
            candidates = sorted(glob.glob("/dev/ttyUSB*") + glob.glob("/dev/ttyACM*"))
            raise HardwareConnectionError(
                f"serial port {self.port_name} does not exist; is the U2D2 (or other USB-serial "
                f"adapter) plugged in? ports present: {', '.join(candidates) or 'none'}; for the "
                "emulator, run `softrigid emulate` and pass the path it prints"
            )
        self._check_latency_timer()
        port = PortHandler(self.port_name)
        try:
            opened = port.openPort()
        except Exception as err:  # pyserial's SerialException, permissions
            raise HardwareConnectionError(
                f"cannot open {self.port_name}: {err}; check permissions (the dialout group)"
            ) from err
        if not opened or not port.setBaudRate(self.baudrate):
            raise HardwareConnectionError(f"cannot set {self.port_name} to {self.baudrate} baud")
        self._port, self._ph = port, PacketHandler(2.0)
        try:
            for dxl_id, what in ((self.motor_id, "servo"), (self.encoder_id, "encoder board")):
                model_number, result, error = self._ph.ping(port, dxl_id)
                if result != 0:
                    raise HardwareConnectionError(
                        f"no answer from the {what} (ID {dxl_id}) at {self.baudrate} baud on "
                        f"{self.port_name} ({_result(self._ph, result)}): check its power, its ID, "
                        "and the baud rate (an XM430 leaves the factory at 57600; this env expects "
                        f"{self.baudrate}: set it with the DYNAMIXEL Wizard)"
                    )
                if dxl_id == self.motor_id and model_number != XM430_MODEL_NUMBER:
                    raise HardwareConnectionError(
                        f"ID {dxl_id} is model number {model_number}, not an XM430-W350 ({XM430_MODEL_NUMBER})"
                    )
            self._configure()
        except BaseException:
            port.closePort()
            self._port = None
            raise
        self._writer = GroupSyncWrite(port, self._ph, ADDR["goal_current"], 2)
        self._writer.addParam(self.motor_id, [0, 0])
        self._reader = GroupSyncRead(port, self._ph, READ_START, READ_LENGTH)
        self._reader.addParam(self.motor_id)
        self._reader.addParam(self.encoder_id)

    def _check_latency_timer(self) -> None:
        name = os.path.basename(os.path.realpath(self.port_name))
        path = f"/sys/bus/usb-serial/devices/{name}/latency_timer"
        try:
            value = int(pathlib.Path(path).read_text().strip())
        except (OSError, ValueError):
            return
        if value != 1:
            warnings.warn(
                f"the USB serial latency timer of {name} is {value} ms (every reply waits that long); "
                f"set it to 1 ms: echo 1 | sudo tee {path}",
                stacklevel=3,
            )

    def _write1(self, address: int, value: int, what: str) -> None:
        result, error = self._ph.write1ByteTxRx(self._port, self.motor_id, address, value)
        if result != 0 or error:
            raise HardwareConnectionError(
                f"could not set {what} on the servo: {_result(self._ph, result, error)}"
            )

    def _configure(self) -> None:
        """Servo settings, written with torque off (EEPROM is locked while torque is on)."""
        self._write1(ADDR["torque_enable"], 0, "Torque Enable = 0")
        self._write1(ADDR["bus_watchdog"], 0, "Bus Watchdog = 0 (clear)")
        self._write1(ADDR["return_delay_time"], 0, "Return Delay Time = 0")
        self._write1(ADDR["operating_mode"], 0, "Operating Mode = 0 (current control)")
        result, error = self._ph.write2ByteTxRx(
            self._port, self.motor_id, ADDR["current_limit"], self.current_limit
        )
        if result != 0 or error:
            raise HardwareConnectionError(
                f"could not set Current Limit: {_result(self._ph, result, error)}"
            )

    def _enable(self) -> None:
        self._write1(ADDR["bus_watchdog"], 0, "Bus Watchdog = 0 (clear)")
        self._write1(ADDR["torque_enable"], 1, "Torque Enable = 1")
        if self.watchdog_ms:
            self._write1(ADDR["bus_watchdog"], max(1, round(self.watchdog_ms / 20)), "Bus Watchdog")

    def disable_torque(self) -> bool:
        """Goal current 0 and torque off, trying a few times; True when the servo confirmed."""
        if self._port is None:
            return False
        for _ in range(3):
            try:
                self._ph.write2ByteTxRx(self._port, self.motor_id, ADDR["goal_current"], 0)
                result, _ = self._ph.write1ByteTxRx(
                    self._port, self.motor_id, ADDR["torque_enable"], 0
                )
                if result == 0:
                    return True
            except Exception:  # the port itself may be gone; keep trying, then give up
                time.sleep(0.01)
        return False

    def reboot_motor(self) -> None:
        """REBOOT the servo (clears a hardware error); check the cause first."""
        self._ph.reboot(self._port, self.motor_id)
        time.sleep(0.5)
        self._configure()

    # ------------------------------------------------------------------ bus I/O
    def _send_torque(self, tau: float) -> tuple[float, int]:
        q1, qd1 = self._state[0], self._state[2]
        tau = min(max(tau, -self.torque_limit), self.torque_limit)
        lo, hi = self.angle_limits
        if (q1 >= hi and tau > 0) or (q1 <= lo and tau < 0):
            tau = 0.0  # never push further past an angle limit
        command = tau
        if self.compensate_friction:
            c = self.calibration
            command += c.friction_viscous * qd1 + c.friction_coulomb * np.sign(qd1)
            command = min(max(command, -self.torque_limit), self.torque_limit)
        units = self.calibration.current_units(command)
        units = min(max(units, -self.current_limit), self.current_limit)
        raw = units & 0xFFFF
        self._writer.changeParam(self.motor_id, [raw & 0xFF, raw >> 8])
        result = self._writer.txPacket()
        if result != 0:
            raise HardwareError(
                f"sync write of the goal current failed: {_result(self._ph, result)}"
            )
        return tau, units

    def _read(self) -> tuple[dict[str, int], dict[str, int], int]:
        """One fresh status of both devices; retried, then a HardwareError."""
        reader, last = self._reader, ""
        for attempt in range(self.retries + 1):
            result = reader.txRxPacket()
            if result == 0:
                short = [
                    i
                    for i in (self.motor_id, self.encoder_id)
                    if len(reader.data_dict.get(i, [])) != READ_LENGTH
                ]
                if not short:
                    return self._decode(self.motor_id), self._decode(self.encoder_id), attempt
                last = f"short status from ID {short[0]} ({len(reader.data_dict.get(short[0], []))} of {READ_LENGTH} bytes)"
            else:
                last = _result(self._ph, result)
            self._port.clearPort()
        raise HardwareError(
            f"no valid status from the bus after {self.retries + 1} tries (last: {last}); check the "
            "cable and the power supply, and that nothing else uses the port"
        )

    def _decode(self, dxl_id: int) -> dict[str, int]:
        """The fields of one device's block (its length was checked), as signed integers where
        the control table says so (``getData`` would return them unsigned)."""
        data = bytes(self._reader.data_dict[dxl_id])

        def get(name: str, size: int, is_signed: bool = False) -> int:
            start = ADDR[name] - READ_START
            return int.from_bytes(data[start : start + size], "little", signed=is_signed)

        return {
            "torque_enable": data[ADDR["torque_enable"] - READ_START],
            "status": data[ADDR["hardware_error_status"] - READ_START],
            "bus_watchdog": data[ADDR["bus_watchdog"] - READ_START],
            "tick": get("realtime_tick", 2),
            "current": get("present_current", 2, True),
            "velocity": get("present_velocity", 4, True),
            "position": get("present_position", 4, True),
        }

    def _observe(self) -> dict[str, Any]:
        motor, encoder, retries = self._read()
        if motor["status"]:
            raise HardwareError(
                f"the servo reports a hardware error: {describe_bits(motor['status'], HARDWARE_ERRORS)} "
                "(address 70). Torque is off. Check for a blocked link, the load and the supply; then "
                "power-cycle the servo or call env.unwrapped.reboot_motor()"
            )
        if encoder["status"]:
            raise HardwareError(
                f"the encoder board reports {describe_bits(encoder['status'], MAGNET_ERRORS)} (address 70): "
                "its angle cannot be trusted. Check the magnet's position and gap over the sensor"
            )
        if motor["bus_watchdog"] == 0xFF:
            raise HardwareError(
                f"the servo's bus watchdog tripped (no packet within {self.watchdog_ms} ms): the "
                "control loop stalled. reset() clears it"
            )
        if motor["torque_enable"] != 1:
            raise HardwareError(
                "the servo's torque went off by itself; check the supply voltage and address 70"
            )
        c = self.calibration
        q1 = c.motor_angle(motor["position"])
        q2 = c.encoder_angle(encoder["position"])
        dq1 = c.motor_direction * motor["velocity"] * VELOCITY_UNIT_RAD_S
        if self.encoder_velocity == "board":
            dq2 = c.encoder_direction * encoder["velocity"] * VELOCITY_UNIT_RAD_S
        else:
            dq2 = self._filtered_velocity(q2, encoder["tick"])
        self._state = np.array([q1, q2, dq1, dq2])
        return {"retries": retries, "present_current": motor["current"], "tick": encoder["tick"]}

    def _filtered_velocity(self, q2: float, tick: int) -> float:
        previous = self._last_pos2
        self._last_pos2 = (q2, tick)
        if previous is None:
            return 0.0
        dt = ((tick - previous[1]) % 32768) / 1000.0
        if dt <= 0:
            return self._state[3]
        raw = (q2 - previous[0]) / dt
        alpha = 1.0 - math.exp(-2 * math.pi * self.velocity_cutoff_hz * dt)
        return float(self._state[3] + alpha * (raw - self._state[3]))

    def _wait(self) -> bool:
        """Sleep to the next control deadline; True when the deadline had already passed."""
        now = time.perf_counter()
        if self._deadline is None or self.period == 0:
            self._deadline = now + self.period
            return False
        overrun = now > self._deadline
        if overrun:
            self._deadline = now + self.period  # do not try to catch up
        else:
            while time.perf_counter() < self._deadline:
                remaining = self._deadline - time.perf_counter()
                if remaining > 0.002:
                    time.sleep(remaining - 0.001)
            self._deadline += self.period
        return overrun

    # ------------------------------------------------------------------ safety wrapper
    def _fail(self, err: BaseException) -> None:
        self.fault = f"{type(err).__name__}: {err}"
        self.disable_torque()
        if self._log is not None:
            self._log.close()

    # ------------------------------------------------------------------ gymnasium API
    def _obs(self) -> NDArray[np.float64]:
        s = self._state
        return np.array([s[0], s[1], s[2], s[3], self.target])

    def _estimated_force(self) -> float:
        """The contact force the nominal model reads from the coupling (no sensor on the bus)."""
        return float(
            static_contact_force(self._model, self._state[:2], 1, self._params.contact_radius)
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"target", "random_target", "start"})
        if unknown:
            raise ValueError(
                f"reset options {', '.join(map(repr, unknown))} are not understood; accepted: target, random_target, start"
            )
        try:
            if "target" in options:
                self.target = float(np.asarray(options["target"], float).reshape(-1)[0])
            elif options.get("random_target"):
                self.target = float(
                    self.np_random.uniform(self.task.target_low[0], self.task.target_high[0])
                )
            start = float(options.get("start", self.start))
            self.fault = None
            self._enable()
            self._observe()
            self._go_to(start)
            self.trial += 1
            self._open_log()
            self.steps = 0
            self.overruns = 0
            self._t0 = time.perf_counter()
            self._deadline = None
            return self._obs(), {
                "t": 0.0,
                "q_u_eq": self._q_u_eq(),
                "log_path": str(self.log_path) if self._log else None,
            }
        except BaseException as err:
            self._fail(err)
            raise

    def _go_to(
        self,
        angle: float,
        kp: float = 0.5,
        kd: float = 0.03,
        tol: float = 0.02,
        still: float = 0.05,
        settle_s: float = 0.3,
        timeout_s: float = 10.0,
    ) -> None:
        """A PD in current mode to ``angle`` until both links are still for ``settle_s``."""
        period = self.dt
        quiet, steps = 0, int(timeout_s / period)
        for _ in range(steps):
            q1, q2, dq1, dq2 = self._state
            # the coupling's pull on link 1 is compensated with the measured q2 (the paper's feedback form)
            q = np.array([angle, q2])
            hold = float(self._model.elastic_force(q)[0])
            self._send_torque(hold + kp * (angle - q1) - kd * dq1)
            self._wait()
            self._observe()
            if (
                abs(self._state[0] - angle) < tol
                and abs(self._state[2]) < still
                and abs(self._state[3]) < still
            ):
                quiet += 1
                if quiet * period >= settle_s:
                    return
            else:
                quiet = 0
        raise HardwareError(
            f"reset: link 1 did not settle at {angle:.3f} rad within {timeout_s} s (q = {self._state[:2].round(3).tolist()}); "
            "check the calibration (zero, direction, torque constant) and that nothing blocks the links"
        )

    def _open_log(self) -> None:
        if self._log_target is None:
            return
        if self._log is None or self._log._file.closed:
            target = pathlib.Path(self._log_target)
            path = (
                target
                if target.suffix == ".csv"
                else target / f"trial-{time.strftime('%Y%m%d-%H%M%S')}.csv"
            )
            k = 1
            while path.exists():  # never overwrite an earlier log (a run after a fault, say)
                base = target if target.suffix == ".csv" else path
                path = base.with_name(f"{base.stem}-{k}.csv")
                k += 1
            self._log = TrialLog(
                path,
                extra_columns=(
                    "step",
                    "goal_current",
                    "present_current",
                    "overrun",
                    "retries",
                    "target",
                ),
            )
            self._log_path_text = str(path)
            print(f"TestbedHardware-v0: logging every step to {path}")

    def _q_u_eq(self) -> NDArray:
        """Theorem 1's equilibrium of the target on the nominal model (cached per target)."""
        if self.task.kind == "force":
            return np.array([np.nan])
        if self._eq is None or self._eq[0] != self.target:
            self._eq = (self.target, unactuated_equilibrium(self._model, np.array([self.target])))
        return self._eq[1].copy()

    def step(self, action: NDArray[np.float64]):
        if self.fault is not None:
            raise HardwareError(
                f"the env stopped after a fault ({self.fault}); call reset() to try again"
            )
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (1,) or not math.isfinite(a[0]):
            raise ValueError(
                f"action {np.asarray(action).tolist()} is not one finite torque in N m"
            )
        try:
            tau, units = self._send_torque(float(a[0]))  # a Python float from here on
            overrun = self._wait()
            extra = self._observe()
            self.steps += 1
            self.overruns += int(overrun)
            t = time.perf_counter() - self._t0 if self.period == 0 else self.steps * self.period
            if self._log is not None:
                s = self._state
                self._log.write(
                    t=t,
                    q1=s[0],
                    q2=s[1],
                    dq1=s[2],
                    dq2=s[3],
                    tau=tau,
                    held=int(self.held),
                    trial=self.trial,
                    step=self.steps,
                    goal_current=units,
                    present_current=extra["present_current"],
                    overrun=int(overrun),
                    retries=extra["retries"],
                    target=self.target,
                )
            obs = self._obs()
            s = self._state
            if self.task.kind == "force":
                err = self._estimated_force() - self.target
            else:
                err = float(s[0]) - self.target
            r_err = -(err * err)
            r_vel = -0.01 * float(s[2] * s[2] + s[3] * s[3])
            r_tau = -0.001 * (tau / self.torque_limit) ** 2
            info = {
                "t": t,
                "tau": np.array([tau]),
                "q_u_eq": self._q_u_eq(),
                "overrun": overrun,
                "overruns": self.overruns,
                "retries": extra["retries"],
                "goal_current": units,
                "reward_error": r_err,
                "reward_velocity": r_vel,
                "reward_torque": r_tau,
                "log_path": self._log_path_text,
            }
            return obs, r_err + r_vel + r_tau, False, False, info
        except BaseException as err:
            self._fail(err)
            raise

    def close(self) -> None:
        if self._port is not None:
            self.disable_torque()
            self._port.closePort()
            self._port = None
        if self._log is not None:
            self._log.close()
