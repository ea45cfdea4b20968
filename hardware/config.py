"""The hardware env's configuration, checked: :class:`HardwareConfig` holds every argument of
``softrigid/TestbedHardware-v0`` and refuses a bad one in ``__post_init__``, before the env opens
the port, so nothing moves on bad input. The env takes its fields as keyword arguments (the same
ones ``gym.make`` passes). See ``docs/hardware.md`` (safety: "a bad argument").
"""

from __future__ import annotations

import math
import os
import pathlib
import tempfile
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from softrigid.envs import step_contract
from softrigid.envs.episode import check_holding_force
from softrigid.envs.robot_params import TestbedParams, params_from
from softrigid.envs.testbed import TESTBED_TASKS, Task
from softrigid.envs.validation import check_bool, check_number, number_problem

from .bus import STEP_BYTES, WatchdogOffWarning, max_control_hz, step_read_timeout_ms
from .calibration import Calibration
from .control_table import CURRENT_UNIT_A, WATCHDOG_UNIT_MS, XM430, check_baudrate

__all__ = ["HardwareConfig"]

#: The longest bus watchdog the servo takes, ms (Bus Watchdog 98 is 1..127 units of 20 ms).
LONGEST_WATCHDOG_MS = XM430["bus_watchdog"].high * WATCHDOG_UNIT_MS


def checked_log_target(log: Any) -> pathlib.Path | None:
    """``log`` as a path whose folder can be written (checked now, before the bus is opened: a
    log that cannot be written would only show at ``reset()``), or None."""
    if log is None:
        return None
    if not isinstance(log, (str, os.PathLike)):
        raise TypeError(f"log={log!r}: expected a folder, a .csv path, or None")
    if not os.fspath(log).strip():
        # pathlib reads '' as '.': the log would go into whatever folder the program runs in
        raise ValueError(
            f"log={os.fspath(log)!r} is an empty path: expected a folder, a .csv path, or None "
            "(no log)"
        )
    target = pathlib.Path(log)
    if target.suffix == ".csv" and target.is_dir():
        raise ValueError(f"log={str(log)!r} is a folder; a log file's name must end in .csv")
    folder = target.parent if target.suffix == ".csv" else target
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"log={str(log)!r}: {probe} is a file, not a folder the log can go in")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as err:
        raise ValueError(
            f"log={str(log)!r}: cannot write in {probe} ({err.strerror or err}); give a writable "
            "folder or log=None"
        ) from err
    return target


#: Hz, the link-2 velocity filter's cutoff for ``velocity_cutoff_hz=None`` (or the loop's
#: Nyquist rate, half of its rate, if that is lower).
DEFAULT_VELOCITY_CUTOFF_HZ = 20.0


@dataclass(frozen=True)
class HardwareConfig:
    """Every argument of ``TestbedHardware-v0``, checked (``ValueError``/``TypeError`` naming the
    argument and what is accepted). After construction the fields hold the resolved values:
    ``port`` a str, ``calibration`` a :class:`Calibration` (a TOML path is read; None gives the
    datasheet defaults with a warning), ``target`` a float (the task's default for None),
    ``torque_limit`` N m (the model's for None), ``angle_limits`` a pair of floats (rad), ``log``
    a ``pathlib.Path`` or None, ``model`` a :class:`TestbedParams`, ``reward_weights`` the full
    dict of weights, ``motor_curve`` a :class:`~softrigid.envs.effects.MotorCurve` or None (the
    linear law). The units and meanings are the env's (``TestbedHardwareEnv``)."""

    port: Any = "/dev/ttyUSB0"
    baudrate: int = 1_000_000
    motor_id: int = 1
    encoder_id: int = 2
    calibration: Any = None
    task: str = "regulate"
    target: Any = None
    control_hz: float = 200.0
    torque_limit: Any = None
    angle_limits: Any = (-2.5, 2.5)
    current_limit: int = 1193
    watchdog_ms: int = 100
    retries: int = 3
    encoder_velocity: str = "board"
    velocity_cutoff_hz: Any = None
    log: Any = "runs/hardware"
    start: float = 0.0
    model: Any = None
    coupling: Any = "linear"
    compensate_friction: bool = False
    reward_weights: Mapping[str, float] | None = None
    motor_curve: Any = False

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if not isinstance(self.port, (str, os.PathLike)):
            raise TypeError(
                f"port={self.port!r}: expected the serial port's path, e.g. /dev/ttyUSB0"
            )
        put("port", os.fspath(self.port))
        if not self.port.strip():
            # the bus's "serial port  does not exist" hid the empty name between two spaces
            raise ValueError(
                f"port={self.port!r} is an empty name; expected the serial port's path, e.g. "
                "/dev/ttyUSB0 (the U2D2), or the path `softrigid emulate` prints"
            )
        if self.task not in TESTBED_TASKS:
            raise ValueError(
                f"task={self.task!r}: expected {' or '.join(map(repr, TESTBED_TASKS))}"
            )
        put(
            "control_hz",
            _number("control_hz", self.control_hz, low=0.0, what="a rate in Hz >= 0 (0: no wait)"),
        )
        if self.encoder_velocity not in ("board", "filter"):
            raise ValueError(
                f"encoder_velocity={self.encoder_velocity!r}: expected 'board' or 'filter'"
            )
        put("baudrate", check_baudrate(self.baudrate))
        fastest = max_control_hz(self.baudrate)
        if self.control_hz > fastest:
            raise ValueError(
                f"control_hz={self.control_hz:g} is faster than the bus: one step puts "
                f"{STEP_BYTES} bytes on it (the Goal Current's sync write, the sync read and both "
                f"replies), {1000 / fastest:.2f} ms at {self.baudrate} baud, so at most "
                f"{fastest:.0f} Hz; give control_hz <= {fastest:.0f}, 0 (as fast as the bus goes), "
                "or a faster baudrate"
            )
        put("motor_id", check_number("motor_id", self.motor_id, low=0, high=252, integer=True))
        put(
            "encoder_id", check_number("encoder_id", self.encoder_id, low=0, high=252, integer=True)
        )
        if self.motor_id == self.encoder_id:
            raise ValueError(
                f"motor_id and encoder_id are both {self.motor_id}: each device needs its own id"
            )
        put("retries", check_number("retries", self.retries, low=0, high=100, integer=True))
        put(
            "watchdog_ms",
            check_number(
                "watchdog_ms", self.watchdog_ms, low=0, high=LONGEST_WATCHDOG_MS, integer=True
            ),
        )
        put(
            "current_limit",
            check_number(
                "current_limit",
                self.current_limit,
                low=0,
                high=XM430["current_limit"].high,
                integer=True,
            ),
        )
        put("angle_limits", _angle_limits(self.angle_limits))
        # the filter runs once a step: a cutoff above half the loop's rate filters nothing
        loop_hz = self.control_hz if self.control_hz > 0 else fastest
        nyquist = loop_hz / 2
        if self.velocity_cutoff_hz is None:
            put("velocity_cutoff_hz", min(DEFAULT_VELOCITY_CUTOFF_HZ, nyquist))
        else:
            put(
                "velocity_cutoff_hz",
                _number(
                    "velocity_cutoff_hz",
                    self.velocity_cutoff_hz,
                    low=0.0,
                    open_low=True,
                    what="Hz > 0 (or None)",
                ),
            )
        if self.velocity_cutoff_hz > nyquist:
            rate = (
                f"control_hz={self.control_hz:g}"
                if self.control_hz > 0
                else f"control_hz=0, at most {fastest:.0f} Hz at {self.baudrate} baud"
            )
            raise ValueError(
                f"velocity_cutoff_hz={self.velocity_cutoff_hz:g} is above the Nyquist rate of the "
                f"control loop ({nyquist:.4g} Hz, half of {rate}): the link-2 velocity filter runs "
                f"once a step, so it could not filter anything there; give velocity_cutoff_hz <= "
                f"{nyquist:.4g}, None ({DEFAULT_VELOCITY_CUTOFF_HZ:g} Hz or that rate) or a faster "
                "control_hz"
            )
        put("start", self.checked_start(self.start))
        put(
            "compensate_friction",
            check_bool("compensate_friction", self.compensate_friction, error=TypeError),
        )
        put("reward_weights", step_contract.reward_weights(self.reward_weights))
        if isinstance(self.calibration, Calibration):
            pass
        elif not isinstance(self.calibration, (str, os.PathLike, type(None))):
            raise TypeError(
                f"calibration={self.calibration!r}: expected a Calibration, the path of a TOML "
                "calibration file (`softrigid calibrate` writes one), or None (datasheet defaults)"
            )
        elif self.calibration is None:
            warnings.warn(
                "TestbedHardware-v0 without a calibration: using datasheet defaults (zero at "
                "ticks 2048/1024, directions +1, 1.78 N m/A); run `softrigid calibrate` first",
                stacklevel=4,  # the env's caller (HardwareConfig <- __init__ <- env <- caller)
            )
            put("calibration", Calibration())
        else:
            put("calibration", Calibration.load(self.calibration))
        put("model", params_from(TestbedParams, self.model))
        put("motor_curve", _motor_curve(self.motor_curve))
        capacity = self.torque_capacity
        given = self.torque_limit
        if given is None:
            if capacity <= 0:
                highest = XM430["current_limit"].high
                # at the highest Current Limit raising it is no remedy: the calibration is at fault
                remedy = (
                    f"raise current_limit (at most {highest})"
                    if self.current_limit < highest
                    else "check torque_constant and torque_offset (run `softrigid calibrate` again)"
                )
                raise ValueError(
                    f"current_limit={self.current_limit} ({self.current_limit * CURRENT_UNIT_A:.3f} "
                    f"A) gives no torque with this calibration (torque constant "
                    f"{self.calibration.torque_constant} N m/A, torque_offset="
                    f"{self.calibration.torque_offset} N m: the offset is larger than the torque "
                    f"the current gives); {remedy}"
                )
            limit = min(float(self.model.torque_limit[0]), capacity)
        else:
            limit = _number("torque_limit", given, low=0.0, open_low=True, what="N m > 0")
            if limit > capacity:
                c = self.calibration
                law = (
                    "the XM430's torque-current graph (motor_curve)"
                    if self.motor_curve is not None
                    else f"the calibration (torque constant {c.torque_constant} N m/A, offset "
                    f"{c.torque_offset} N m)"
                )
                raise ValueError(
                    f"torque_limit={given!r} N m is more than the servo can give: its Current Limit "
                    f"current_limit={self.current_limit} ({self.current_limit * CURRENT_UNIT_A:.3f} "
                    f"A) gives at most {capacity:.3f} N m through {law}; give torque_limit <= "
                    f"{capacity:.3f} or raise current_limit (at most {XM430['current_limit'].high})"
                )
        put("torque_limit", limit)
        if self.watchdog_ms == 0:
            warnings.warn(
                "TestbedHardware-v0 with watchdog_ms=0: the bus watchdog is off, so the motor keeps "
                "its last torque whenever the program pauses between steps (a debugger, a slow "
                "policy, a crash that skips close()); give watchdog_ms > 0 (default 100)",
                WatchdogOffWarning,
                stacklevel=4,
            )
        elif self.retries:
            wait = step_read_timeout_ms(self.baudrate)
            if wait >= self.watchdog_ms:
                longest = LONGEST_WATCHDOG_MS
                raise ValueError(
                    f"retries={self.retries} with watchdog_ms={self.watchdog_ms}: a retry comes only "
                    f"after the read has waited {wait:.0f} ms for its replies, and by then the bus "
                    "watchdog has stopped the motor, so no retry could recover the step. Give "
                    f"watchdog_ms > {wait:.0f} (at most {longest}) or retries=0"
                )
        put(
            "target",
            self.checked_target(
                self.task_spec.default_target[0] if self.target is None else self.target
            ),
        )
        put("log", checked_log_target(self.log))

    # ------------------------------------------------------------------ derived
    @property
    def torque_capacity(self) -> float:
        """N m the servo can put on link 1 in both directions at its Current Limit, through the
        calibration: ``torque_constant * current_limit * 2.69 mA - |torque_offset|``, or with
        ``motor_curve`` the curve's torque at that current."""
        c = self.calibration
        if self.motor_curve is not None:
            return abs(c.torque(self.current_limit, self.motor_curve))
        return c.torque_constant * self.current_limit * CURRENT_UNIT_A - abs(c.torque_offset)

    @property
    def task_spec(self) -> Task:
        """The task (``TESTBED_TASKS`` of the simulated testbed) named by ``task``."""
        return TESTBED_TASKS[self.task]

    @property
    def period(self) -> float:
        """s between steps (0: no waiting)."""
        return 1.0 / self.control_hz if self.control_hz > 0 else 0.0

    # ------------------------------------------------------------------ checks reset() shares
    def checked_start(self, start: Any) -> float:
        """``start`` (rad) if it is a finite angle inside ``angle_limits``."""
        value = _number("start", start, what="rad")
        lo, hi = self.angle_limits
        if not lo <= value <= hi:
            raise ValueError(
                f"start={start!r}: expected an angle inside angle_limits={self.angle_limits!r}"
            )
        return value

    def checked_target(self, target: Any) -> float:
        """One finite number: rad inside ``angle_limits``, or N >= 0 for the force task."""
        force = self.task_spec.kind == "force"
        raw = np.asarray(np.nan)
        try:
            raw = np.asarray(target)
            # a bool is not a number (True read as 1 rad): as start= and the sim envs refuse it
            values = np.array([]) if raw.dtype == np.bool_ else raw.astype(np.float64).reshape(-1)
        except (TypeError, ValueError):
            values = np.array([])
        unit = "N" if force else "rad"
        if raw.dtype == np.bool_:
            raise ValueError(
                f"target={target!r} is not a number (a bool); expected one finite number in {unit}"
            )
        if values.shape != (1,) or not math.isfinite(values[0]):
            raise ValueError(f"target={target!r}: expected one finite number in {unit}")
        value = float(values[0])
        lo, hi = self.angle_limits
        if not force and not lo <= value <= hi:
            raise ValueError(
                f"target={target!r}: outside angle_limits={self.angle_limits!r}, link 1 cannot "
                "reach it"
            )
        if force and value < 0:
            raise ValueError(f"target={target!r}: expected a force >= 0 N")
        if force:
            # the sim TestbedForce-v0's own check, before any port is opened
            model = self.model.build(self.coupling, walls=(self.model.force_wall(),))
            check_holding_force(model, value, f"target={target!r}")
        return value


def _angle_limits(value: Any) -> tuple[float, float]:
    """``angle_limits`` as ``(low, high)`` floats: finite angles in rad (no bools), ``low <
    high``, both within one turn of zero (``|angle| <= pi``, the rule of every start and target in
    ``softrigid.envs.episode``): link 1 is a revolute joint, and a limit beyond a turn bounds no
    pose the XM430's one-turn Present Position reads (``(-1e9, 1e9)`` reached the connect)."""
    from softrigid.envs.episode import ANGLE_LIMIT

    accepted = (
        f"expected (low, high) in rad with -{ANGLE_LIMIT:.4g} <= low < high <= {ANGLE_LIMIT:.4g} "
        "(one turn)"
    )
    try:
        pair = list(value)
    except TypeError:
        pair = []
    if len(pair) != 2:
        raise ValueError(f"angle_limits={value!r}: {accepted}")
    for v in pair:
        if number_problem(v) is not None:
            raise ValueError(f"angle_limits={value!r}: {v!r} is {number_problem(v)}; {accepted}")
    lo, hi = (float(v) for v in pair)
    if not (-ANGLE_LIMIT <= lo < hi <= ANGLE_LIMIT):
        raise ValueError(f"angle_limits={value!r}: {accepted}")
    return lo, hi


def _motor_curve(value: Any) -> Any:
    """``motor_curve`` as a :class:`~softrigid.envs.effects.MotorCurve` or None: False/None the
    calibration's linear law; True the XM430's torque-current graph with the values of
    ``envs/data/testbed_effects.toml`` (the emulator's ``effects="motor"``); a ``MotorCurve``, or
    a mapping overriding some of its parameters."""
    from softrigid.envs.effects import MotorCurve, load_effects

    if value is None or value is False:
        return None
    if isinstance(value, MotorCurve):
        return value
    if value is True or isinstance(value, Mapping):
        return load_effects({"motor": None if value is True else dict(value)}).motor
    raise TypeError(
        f"motor_curve={value!r}: expected True (the XM430's torque-current graph, "
        "envs/data/testbed_effects.toml), False (the calibration's linear law), a MotorCurve, or "
        "a mapping of its parameters"
    )


def _number(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    open_low: bool = False,
    what: str = "a number",
) -> float:
    """:func:`check_number` with the env's words for what is accepted (``"a rate in Hz >= 0"``)."""
    try:
        return check_number(name, value, low=low, low_open=open_low)
    except ValueError as err:
        raise ValueError(f"{err} ({what})") from None
