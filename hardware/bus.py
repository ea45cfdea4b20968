"""The testbed's bus: the XM430-W350 and the encoder board through the official ``dynamixel-sdk``.

:class:`TestbedBus` is everything the hardware env says to the devices and everything it reads back,
in device units (ticks, 0.229 rpm, 2.69 mA; the calibration to rad and N m is the env's):

- the connection: an exclusive lock on the port (:class:`PortLock`: ``flock`` on the device file and
  a lock file naming the holder, so a second env or program gets a clear error instead of driving
  the same motor), ``PortHandler`` and ``PacketHandler(2.0)``, a ping of both devices and the
  servo's model number, a warning when the USB serial latency timer is not 1 ms, the servo's
  configuration (written with torque off: EEPROM is locked while torque is on, and read back),
  torque enable and disable, REBOOT;
- each control step, one ``GroupSyncWrite`` of the Goal Current and one sync read of the block
  64..135 of both devices, decoded in one go by the control table's
  :class:`~softrigid.hardware.control_table.BlockLayout`. The replies are taken with the SDK's
  ``rxPacket`` and kept only when their ID, instruction and length are those of the request: a
  short status, or a stale one that arrives late after a timeout, is never passed off as fresh;
  after a failed try the line is resynchronized (a marker read whose reply ends the backlog)
  before the retry;
- torque off (:meth:`TestbedBus.disable_torque`): the input drained, Goal Current 0 and Torque
  Enable 0 written, then confirmed by a fresh read whose reply matches the request, retried until
  confirmed or ``torque_off_timeout`` s have passed;
- the fault policy: a hardware error bit, the encoder's magnet status, a tripped bus watchdog or torque
  found off is a :class:`HardwareError` saying what happened and what to check.

Every address, size and signedness comes from the items of ``control_table.py``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import glob
import os
import pathlib
import stat
import sys
import tempfile
import termios
import time
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar

from .control_table import (
    BAUD_RATES,
    BUS_WATCHDOG_TRIPPED,
    ENCODER,
    HARDWARE_ERRORS,
    MAGNET_ERRORS,
    WATCHDOG_UNIT_MS,
    XM430,
    XM430_MODEL_NUMBER,
    BlockLayout,
    Item,
    decode,
    describe_bits,
    encode,
    span,
)

__all__ = [
    "TestbedBus",
    "Status",
    "PortLock",
    "HardwareError",
    "HardwareConnectionError",
    "PortInUseError",
    "PortLostError",
    "TorqueNotConfirmedWarning",
    "WatchdogOffWarning",
    "READ_START",
    "READ_LENGTH",
    "STEP_BYTES",
    "step_wire_ms",
    "max_control_hz",
    "result_text",
]

#: The one sync read of each step: Torque Enable (64) .. the end of Present Position (132-135).
READ_START, READ_LENGTH = span(XM430["torque_enable"], XM430["present_position"])
#: The items of the block the env and the fault policy use (the block holds more: goals, gains, ...).
STATUS_ITEMS = (
    "torque_enable",
    "hardware_error_status",
    "bus_watchdog",
    "goal_current",
    "realtime_tick",
    "present_current",
    "present_velocity",
    "present_position",
)
_MOTOR_BLOCK = BlockLayout(READ_START, READ_LENGTH, {n: XM430[n] for n in STATUS_ITEMS})
_ENCODER_BLOCK = BlockLayout(READ_START, READ_LENGTH, ENCODER)
_WANT = frozenset({READ_LENGTH})
_GOAL = XM430["goal_current"]
_TORQUE = XM430["torque_enable"]
_WATCHDOG = XM430["bus_watchdog"]
#: The configuration read back after it is written: Return Delay Time (9) .. Bus Watchdog (98).
_CONFIG_START, _CONFIG_LENGTH = span(XM430["return_delay_time"], XM430["bus_watchdog"])
_STATUS_INSTRUCTION = 0x55
_PING_INSTRUCTION, _WRITE_INSTRUCTION = 0x01, 0x03
_COMM_SUCCESS, _COMM_RX_TIMEOUT, _COMM_RX_CORRUPT = 0, -3001, -3002
#: Tries of each device's PING at connect (a reply dropped or late once is not a missing device).
PING_TRIES = 3
#: What a dead port raises: pyserial's SerialException is an OSError, termios its own error.
_PORT_ERRORS = (OSError, termios.error)
_F = TypeVar("_F", bound=Callable[..., Any])


def reply_timeout_ms(baudrate: int, rx_length: int) -> float:
    """ms the SDK waits for a reply of ``rx_length`` bytes at ``baudrate``: its formula
    (``PortHandler.setPacketTimeout``: the bytes' time plus twice its ``LATENCY_TIMER`` plus 2 ms)
    with the SDK's own ``LATENCY_TIMER``, read now."""
    import dynamixel_sdk.port_handler as sdk_port

    return 10_000.0 / baudrate * rx_length + 2.0 * sdk_port.LATENCY_TIMER + 2.0


def step_read_timeout_ms(baudrate: int) -> float:
    """ms one try of the per-step sync read waits for both devices' replies (the SDK's timeout
    for ``GroupSyncRead``: ``(11 + length) * 2`` bytes)."""
    return reply_timeout_ms(baudrate, (11 + READ_LENGTH) * 2)


#: Bytes one control step puts on the bus (a Protocol 2.0 packet is 10 bytes around its
#: parameters): the Goal Current's sync write to the servo (address, length, its id and value),
#: the sync read of both devices (address, length, two ids) and their two status packets (the
#: error byte and the block).
STEP_BYTES = (10 + 4 + 1 + _GOAL.size) + (10 + 4 + 2) + 2 * (10 + 1 + READ_LENGTH)


def step_wire_ms(baudrate: int) -> float:
    """ms one control step's :data:`STEP_BYTES` take on the wire at ``baudrate`` (10 bits a byte:
    start, 8 data, stop), before any latency: no step can be shorter."""
    return STEP_BYTES * 10 * 1000.0 / baudrate


def max_control_hz(baudrate: int) -> float:
    """The fastest control rate (Hz) the bus can carry at ``baudrate``: one step's bytes per
    period (497 Hz at 1 Mbps, 1,990 Hz at 4 Mbps)."""
    return 1000.0 / step_wire_ms(baudrate)


def baud_rate_hint(baudrate: int) -> str:
    """What to try when the devices do not answer at ``baudrate`` (the rate asked for): the
    XM430's other rates, its factory rate and this project's."""
    others = ", ".join(str(b) for b in BAUD_RATES.values() if b != baudrate)
    return (
        f"the baud rate asked for is {baudrate}; the devices may be set to another of the XM430's "
        f"rates ({others}; it leaves the factory at 57600, this project uses 1000000): give that "
        "one, or set the devices to this one with the DYNAMIXEL Wizard"
    )


class HardwareError(RuntimeError):
    """The device reported or showed a fault; torque has been disabled (the message says so when
    that could not be confirmed)."""


class HardwareConnectionError(HardwareError):
    """The bus or a device could not be reached at construction."""


class PortInUseError(HardwareConnectionError):
    """The port is locked by another bus (:class:`PortLock`); ``pid`` is the holder's, if known."""

    def __init__(self, message: str, pid: int | None = None) -> None:
        super().__init__(message)
        self.pid = pid


class PortLostError(HardwareConnectionError):
    """The serial port stopped working while open (the adapter unplugged, the emulator ended):
    every read and write fails. Torque off is attempted once and reported, not retried."""


class WatchdogOffWarning(RuntimeWarning):
    """The bus watchdog is off (``watchdog_ms=0``): nothing on the servo stops the motor while
    the program pauses between steps."""


def _port_error_text(err: BaseException) -> str:
    """``[Errno 5] Input/output error`` for a termios error as for an OSError."""
    if isinstance(err, termios.error) and len(err.args) == 2:
        return f"[Errno {err.args[0]}] {err.args[1]}"
    return str(err) or type(err).__name__


def _port_guard(method: _F) -> _F:
    """The port's own errors (EIO, a SerialException, a termios error: the port is gone) raised
    as :class:`PortLostError`, and the bus marked lost so torque off does not wait for it."""

    @functools.wraps(method)
    def guarded(self: TestbedBus, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except _PORT_ERRORS as err:
            self.port_lost = True
            raise PortLostError(
                f"the serial port {self.port_name} stopped working ({_port_error_text(err)}): "
                "the USB adapter was unplugged, or the emulator serving it ended. "
                "Check the cable and the adapter, then make a new env"
            ) from err

    return guarded  # type: ignore[return-value]


class TorqueNotConfirmedWarning(RuntimeWarning):
    """Torque off was written but no fresh status confirmed it: the motor may still be driving."""


class Status(NamedTuple):
    """One fresh status of both devices: ``{item name: value}`` of the servo's and the encoder
    board's items in the read block (signed where the control table says so), how many reads
    failed before this one, and the two status packets' error bytes."""

    motor: dict[str, int]
    encoder: dict[str, int]
    retries: int
    errors: tuple[int, int] = (0, 0)


def result_text(ph: Any, result: int, error: int = 0) -> str:
    """The SDK's words for a communication result, and for a status packet's error byte."""
    text = ph.getTxRxResult(result)
    if error:
        text += f" ({ph.getRxPacketError(error).strip()})"
    return text


def _open_hint(err: OSError) -> str:
    """What to check after a failed open: the dialout group only when access was denied."""
    if err.errno in (errno.EACCES, errno.EPERM):
        return (
            "; your user needs the permission to open it (the dialout group: sudo usermod -aG "
            "dialout $USER, then log in again)"
        )
    return ""


def _file_kind(fd: int) -> str:
    mode = os.fstat(fd).st_mode
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISCHR(mode):
        return "a character device that is not a terminal"
    return "not a terminal"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # it exists, owned by someone else
    return True


class PortLock:
    """An exclusive lock on a serial port, so two envs (in one process or two) cannot drive the
    same motor: ``flock(LOCK_EX | LOCK_NB)`` on the device file itself, held while the bus is
    open, and a lock file in the temporary folder naming the holder (PID, program, time) for the
    error message a second opener gets. The ``flock`` is what counts: a stale lock file left by a
    killed program does not block anyone."""

    def __init__(self, port: str) -> None:
        self.port = str(port)
        self.device = os.path.realpath(self.port)
        name = self.device.strip("/").replace("/", "_") or "port"
        self.lock_file = pathlib.Path(tempfile.gettempdir()) / f"softrigid-{name}.lock"
        self._fd = -1

    @property
    def held(self) -> bool:
        return self._fd >= 0

    def holder_pid(self) -> int | None:
        """The PID the lock file names (None without a readable one)."""
        try:
            text = self.lock_file.read_text()
            fields = dict(line.split("=", 1) for line in text.splitlines() if "=" in line)
            return int(fields["pid"])
        except (OSError, ValueError, KeyError):
            return None

    def holder(self) -> str:
        """Who holds the port, from the lock file."""
        try:
            text = self.lock_file.read_text()
            fields = dict(line.split("=", 1) for line in text.splitlines() if "=" in line)
            pid = int(fields["pid"])
        except (OSError, ValueError, KeyError):
            return f"another program (no readable lock file at {self.lock_file})"
        what = f"{fields.get('program', '?')}, since {fields.get('since', '?')}"
        if pid == os.getpid():
            return f"this process (PID {pid}, {what}): another env or TestbedBus on it is still open; close() it first"
        if not _alive(pid):
            return f"a process that inherited the port from PID {pid} ({what}, no longer running)"
        return f"PID {pid} ({what})"

    def acquire(self) -> None:
        """Take the lock; :class:`HardwareConnectionError` naming the holder when it is taken."""
        try:
            fd = os.open(self.device, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as err:
            raise HardwareConnectionError(
                f"cannot open {self.port}: {err.strerror or err}{_open_hint(err)}"
            ) from err
        if not os.isatty(fd):
            kind = _file_kind(fd)
            os.close(fd)
            raise HardwareConnectionError(
                f"{self.port} is not a serial port ({kind}, not a terminal device); give the "
                "USB adapter's port (/dev/ttyUSB0, /dev/ttyACM0) or the path `softrigid emulate` "
                "prints"
            )
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise PortInUseError(
                f"serial port {self.port} is in use by {self.holder()}. Two programs on one bus would "
                "both drive the motor: stop the other one (or close its env) first",
                self.holder_pid(),
            ) from None
        self._fd = fd
        with contextlib.suppress(OSError):
            self.lock_file.write_text(
                f"pid={os.getpid()}\nprogram={' '.join(sys.argv) or sys.executable}\n"
                f"port={self.port}\nsince={time.strftime('%Y-%m-%d %H:%M:%S')}\n"
            )

    def release(self) -> None:
        if self._fd < 0:
            return
        with contextlib.suppress(OSError):
            text = self.lock_file.read_text()
            if f"pid={os.getpid()}\n" in text:
                self.lock_file.unlink()
        with contextlib.suppress(OSError):
            os.close(self._fd)  # closing the descriptor releases the flock
        self._fd = -1

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.release()


class TestbedBus:
    """The servo (``motor_id``) and the encoder board (``encoder_id``) on the serial ``port``.

    Construction locks the port (:class:`PortLock`), opens it, pings both devices, checks the servo
    is an XM430-W350 and configures it (torque off, Status Return Level 2, Bus Watchdog 0, Return
    Delay Time 0, current control, Current Limit ``current_limit``, read back); anything that fails
    is a :class:`HardwareConnectionError` and leaves the port closed and unlocked
    (``configure=False``: the pings only, the devices' settings untouched, for a program that only
    reads them, as ``softrigid calibrate`` does). ``watchdog_ms``
    (0: off) is armed by :meth:`enable_torque`; :meth:`read` tries ``retries + 1`` times;
    :meth:`disable_torque` keeps trying for ``torque_off_timeout`` s.
    """

    __test__ = False  # not a pytest test class, despite the name

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 1_000_000,
        motor_id: int = 1,
        encoder_id: int = 2,
        current_limit: int = 1193,
        watchdog_ms: int = 100,
        retries: int = 3,
        torque_off_timeout: float = 2.0,
        configure: bool = True,
    ) -> None:
        from dynamixel_sdk import GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler

        self.port_name, self.baudrate = str(port), int(baudrate)
        self.motor_id, self.encoder_id = int(motor_id), int(encoder_id)
        self.current_limit = int(current_limit)
        self.watchdog_ms = int(watchdog_ms)
        self.retries = int(retries)
        self.torque_off_timeout = float(torque_off_timeout)
        #: True when the last :meth:`disable_torque` was confirmed by a fresh read, False when it
        #: could not be, None before the first.
        self.torque_off_confirmed: bool | None = None
        #: True once the port itself failed (:class:`PortLostError`).
        self.port_lost = False
        #: Set by a caller that has told the user torque off was not confirmed (the hardware env
        #: puts it in the fault's message): :meth:`close` then does not warn a second time.
        #: Cleared by :meth:`enable_torque`.
        self.torque_off_reported = False
        #: True once a torque off was confirmed and torque has not been enabled since: the motor
        #: is known to be off, so a later unconfirmed one (at close(), the port gone) is no news.
        self.torque_known_off = False
        self._port: Any = None
        self._marker = 0
        self._verify = 0
        if not os.path.exists(self.port_name):
            candidates = sorted(glob.glob("/dev/ttyUSB*") + glob.glob("/dev/ttyACM*"))
            raise HardwareConnectionError(
                f"serial port {self.port_name} does not exist; is the U2D2 (or other USB-serial "
                f"adapter) plugged in? ports present: {', '.join(candidates) or 'none'}; for the "
                "emulator, run `softrigid emulate` and pass the path it prints"
            )
        self._lock = PortLock(self.port_name)
        self._lock.acquire()
        try:
            self._check_latency_timer()
            port_handler = PortHandler(self.port_name)
            try:
                opened = port_handler.openPort()
            except Exception as err:  # pyserial's SerialException, permissions
                hint = _open_hint(err) if isinstance(err, OSError) else ""
                raise HardwareConnectionError(f"cannot open {self.port_name}: {err}{hint}") from err
            if not opened or not port_handler.setBaudRate(self.baudrate):
                raise HardwareConnectionError(
                    f"cannot set {self.port_name} to {self.baudrate} baud"
                )
            self._port, self._ph = port_handler, PacketHandler(2.0)
            try:
                self._ping()
                if configure:
                    self.configure()
            except BaseException:
                port_handler.closePort()
                self._port = None
                raise
        except BaseException:
            self._lock.release()
            raise
        self._writer = GroupSyncWrite(port_handler, self._ph, _GOAL.address, _GOAL.size)
        self._writer.addParam(self.motor_id, list(encode(_GOAL, 0)))
        self._reader = GroupSyncRead(port_handler, self._ph, READ_START, READ_LENGTH)
        self._reader.addParam(self.motor_id)
        self._reader.addParam(self.encoder_id)

    # ------------------------------------------------------------------ connection
    @property
    def is_open(self) -> bool:
        """True until :meth:`close`."""
        return self._port is not None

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
                stacklevel=5,  # the env's constructor
            )

    @_port_guard
    def _ping(self) -> None:
        """PING both devices, each up to :data:`PING_TRIES` times (a reply dropped or late once is
        not a missing device), and check the servo's model number. When no try gets a reply in
        time, the error says what was seen: no reply at all, replies that came late (after the
        timeout), or garbled ones."""
        for dxl_id, what in ((self.motor_id, "servo"), (self.encoder_id, "encoder board")):
            model_number = self._ping_device(dxl_id, what)
            if dxl_id == self.motor_id and model_number != XM430_MODEL_NUMBER:
                raise HardwareConnectionError(
                    f"ID {dxl_id} is model number {model_number}, not an XM430-W350 ({XM430_MODEL_NUMBER})"
                )

    def _ping_device(self, dxl_id: int, what: str) -> int:
        """The model number from a PING of ``dxl_id``; :class:`HardwareConnectionError` naming
        the observed cause when no try gets a fresh reply in time."""
        port, ph = self._port, self._ph
        timeout = reply_timeout_ms(self.baudrate, 14) / 1000  # a PING status is 14 bytes
        late: list[float] = []
        corrupt = 0
        for _ in range(PING_TRIES):
            port.is_using = False
            packet = [0] * 10
            packet[4], packet[5], packet[6], packet[7] = dxl_id, 3, 0, _PING_INSTRUCTION
            sent = time.monotonic()
            if ph.txPacket(port, packet) != _COMM_SUCCESS:
                continue
            seen: list[int] = []
            got = self._receive(dxl_id, {3}, sent + timeout, seen=seen)
            corrupt += seen.count(_COMM_RX_CORRUPT)
            if got is not None:
                data = got[0]
                return data[0] | (data[1] << 8)
            # Listen on for a late reply (its device is there, but slower than the timeout).
            if self._receive(dxl_id, {3}, time.monotonic() + 2 * timeout) is not None:
                late.append(time.monotonic() - sent)
        where = f"at {self.baudrate} baud on {self.port_name}"
        if late:
            return_delay = "Return Delay Time (9; the env sets it to 0 once it is reached)"
            raise HardwareConnectionError(
                f"the {what} (ID {dxl_id}) answers {where}, but late: {len(late)} of "
                f"{PING_TRIES} PING replies came {1000 * min(late):.0f}-{1000 * max(late):.0f} ms "
                f"after the PING, beyond the reply timeout of {1000 * timeout:.0f} ms. Check its "
                f"{return_delay}, the USB latency timer (1 ms) and that the computer is not "
                "overloaded"
            )
        if corrupt:
            raise HardwareConnectionError(
                f"garbled replies from the {what} (ID {dxl_id}) {where}: {corrupt} packets with a "
                f"wrong checksum in {PING_TRIES} PINGs. Check the baud rate "
                f"({baud_rate_hint(self.baudrate)}), the cable and the ground between the devices"
            )
        raise HardwareConnectionError(
            f"no answer from the {what} (ID {dxl_id}) {where}: no reply to {PING_TRIES} PINGs. "
            f"Check its power, its ID, and the baud rate: {baud_rate_hint(self.baudrate)}"
        )

    def _write(
        self, item: Item, value: int, what: str, *, check: bool = True, dxl_id: int | None = None
    ) -> None:
        """WRITE one item of the servo (or of ``dxl_id``). With ``check``, its status packet is
        awaited (one of that ID with no data: a late reply to a read is skipped) and the write
        is sent again, the line resynchronized, when none comes in time (``retries`` times: a
        write sets a value, so repeating it is safe); an error the device reports is raised at
        once. Without ``check`` (a device that may not answer writes yet) one try."""
        target = self.motor_id if dxl_id is None else dxl_id
        data = encode(item, value)
        length = 5 + item.size  # instruction, address (2), data, CRC (2)
        packet = [0] * (7 + length)
        packet[4:8] = [target, length & 0xFF, length >> 8, _WRITE_INSTRUCTION]
        packet[8:10] = [item.address & 0xFF, item.address >> 8]
        packet[10 : 10 + item.size] = list(data)
        timeout = reply_timeout_ms(self.baudrate, 11) / 1000  # a status without data: 11 bytes
        last = "no status packet"
        for attempt in range(self.retries + 1 if check else 1):
            if attempt:
                self._resync()
            self._port.is_using = False
            result = self._ph.txPacket(self._port, list(packet))
            if result != _COMM_SUCCESS:
                last = result_text(self._ph, result)
                continue
            got = self._receive(target, {0}, time.monotonic() + timeout)
            if got is None:
                continue
            if check and got[1] & 0x7F:
                raise HardwareConnectionError(
                    f"could not set {what}: {result_text(self._ph, 0, got[1])}"
                )
            return
        if check:
            raise HardwareConnectionError(
                f"could not set {what}: {last} in {self.retries + 1} tries"
            )

    @_port_guard
    def configure(self) -> None:
        """The servo's settings, written with torque off (EEPROM is locked while torque is on) and
        read back from a fresh status."""
        self._write(_TORQUE, 0, "Torque Enable = 0 on the servo", check=False)
        # With Status Return Level 0 or 1 a write gets no status: this one may time out.
        self._write(XM430["status_return_level"], 2, "Status Return Level = 2", check=False)
        self._write(_TORQUE, 0, "Torque Enable = 0 on the servo")
        self._write(_WATCHDOG, 0, "Bus Watchdog = 0 (clear) on the servo")
        self._write(XM430["return_delay_time"], 0, "Return Delay Time = 0 on the servo")
        self._write(XM430["operating_mode"], 0, "Operating Mode = 0 (current control) on the servo")
        self._write(XM430["current_limit"], self.current_limit, "Current Limit")
        self._write(
            ENCODER["return_delay_time"],
            0,
            "Return Delay Time = 0 on the encoder board",
            dxl_id=self.encoder_id,
        )
        expected = {
            "return_delay_time": 0,
            "operating_mode": 0,
            "current_limit": self.current_limit,
            "torque_enable": 0,
            "status_return_level": 2,
            "bus_watchdog": 0,
        }
        block = self._read_fresh(self.motor_id, _CONFIG_START, _CONFIG_LENGTH)
        if block is None:
            raise HardwareConnectionError(
                "the servo's configuration could not be read back (no fresh status); check the cable"
            )
        data, _ = block
        found = {name: decode(data, _CONFIG_START, XM430[name]) for name in expected}
        wrong = {name: value for name, value in found.items() if value != expected[name]}
        if wrong:
            raise HardwareConnectionError(
                f"the servo did not take its configuration: read back {wrong}, expected "
                f"{ {name: expected[name] for name in wrong} }"
            )

    @_port_guard
    def enable_torque(self) -> None:
        """Clear the bus watchdog, Goal Current 0, torque on, then arm the watchdog
        (``watchdog_ms``, 0: off)."""
        self.torque_off_reported = self.torque_known_off = False  # a new run: news again
        self._write(_WATCHDOG, 0, "Bus Watchdog = 0 (clear) on the servo")
        self._write(_GOAL, 0, "Goal Current = 0 on the servo")
        self._write(_TORQUE, 1, "Torque Enable = 1 on the servo")
        if self.watchdog_ms:
            units = max(1, round(self.watchdog_ms / WATCHDOG_UNIT_MS))
            self._write(_WATCHDOG, units, "Bus Watchdog on the servo")

    @_port_guard
    def read_item(self, dxl_id: int, item: Item) -> int:
        """One item of ``dxl_id`` (an item of ``control_table.py``), by a READ whose reply is
        checked (ID, instruction, length); :class:`HardwareConnectionError` when none comes."""
        got = None
        for _ in range(self.retries + 1):
            got = self._read_fresh(dxl_id, item.address, item.size)
            if got is not None and not got[1] & 0x7F:
                return decode(got[0], item.address, item)
            self._resync()
        why = "no reply" if got is None else result_text(self._ph, 0, got[1])
        raise HardwareConnectionError(
            f"cannot read {item.name} of ID {dxl_id} ({why} in {self.retries + 1} tries)"
        )

    # ------------------------------------------------------------------ fresh replies
    def _receive(
        self,
        dxl_id: int,
        lengths: set[int] | frozenset[int],
        deadline: float,
        *,
        extend: float = 0.0,
        cap: float | None = None,
        seen: list[int] | None = None,
    ) -> tuple[bytes, int, int] | None:
        """The next status packet from ``dxl_id`` with ``len(data)`` in ``lengths``, before
        ``deadline`` (``time.monotonic``): ``(data, error byte, data length)``, or None. Other
        packets (stale, foreign, corrupt, short) are skipped; with ``extend``, each of them moves
        the deadline to at least ``extend`` s after it (a slow device's backlog still coming in),
        never past ``cap``. ``seen`` collects the SDK's result of each packet skipped or not
        received."""
        port, ph = self._port, self._ph
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            port.setPacketTimeoutMillis(remaining * 1000)
            rx, result = ph.rxPacket(port, False)
            if result == _COMM_SUCCESS and rx[4] == dxl_id and rx[7] == _STATUS_INSTRUCTION:
                length = (rx[5] | (rx[6] << 8)) - 4
                if length in lengths:
                    return bytes(rx[9 : 9 + length]), rx[8], length
            if seen is not None:
                seen.append(result)
            if result == _COMM_RX_TIMEOUT:
                return None
            if extend:
                deadline = max(deadline, time.monotonic() + extend)
                if cap is not None:
                    deadline = min(deadline, cap)

    def _timeout_s(self) -> float:
        return max(self._port.packet_timeout, 1.0) / 1000

    def _read_fresh(
        self, dxl_id: int, address: int, length: int, wait: float | None = None
    ) -> tuple[bytes, int] | None:
        """One READ whose reply is checked (ID, instruction, length): ``(data, error)``."""
        self._port.is_using = False
        if self._ph.readTx(self._port, dxl_id, address, length) != _COMM_SUCCESS:
            return None
        deadline = time.monotonic() + (self._timeout_s() if wait is None else wait)
        got = self._receive(dxl_id, {length}, deadline)
        return None if got is None else (got[0], got[1])

    def _drain(self, quiet: float = 0.002, longest: float = 0.02) -> None:
        """Discard what is waiting in the input (the "flush" before a safety write)."""
        port = self._port
        end = time.monotonic() + longest
        last = time.monotonic()
        with contextlib.suppress(Exception):
            port.clearPort()
            while time.monotonic() < end:
                if port.getBytesAvailable():
                    port.readPort(port.getBytesAvailable())
                    last = time.monotonic()
                elif time.monotonic() - last > quiet:
                    return
                else:
                    time.sleep(0.0002)

    def _resync(self) -> bool:
        """A marker READ (a length that no recent request had) of the servo's first bytes, and
        everything before its reply discarded: replies still arriving from requests that timed out
        come first, so the line is clean once the marker's reply is in."""
        self._marker = self._marker % 13 + 1  # 2..14 bytes from address 0: all EEPROM items
        length = self._marker + 1
        self._port.is_using = False
        if self._ph.readTx(self._port, self.motor_id, 0, length) != _COMM_SUCCESS:
            return False
        wait = 3 * self._timeout_s()
        now = time.monotonic()
        got = self._receive(
            self.motor_id, {length}, now + wait, extend=wait, cap=now + max(1.0, 2 * wait)
        )
        return got is not None

    # ------------------------------------------------------------------ torque off
    def disable_torque(self) -> bool:
        """Goal Current 0 and Torque Enable 0, confirmed by a fresh read of Torque Enable whose reply
        matches the request (the input drained before each try, each try's read a length of its
        own, so a late reply to an earlier request cannot confirm it). Retried until confirmed or
        ``torque_off_timeout`` s have passed; True when confirmed (also
        :attr:`torque_off_confirmed`). A Ctrl-C meanwhile is raised once it is done."""
        if self._port is None:
            return False
        port, ph, dxl_id = self._port, self._ph, self.motor_id
        deadline = time.monotonic() + self.torque_off_timeout
        lengths: set[int] = set()
        confirmed = interrupted = False
        while not confirmed and time.monotonic() < deadline:
            try:
                port.is_using = False  # a transaction cut short (Ctrl-C, a signal) left it set
                self._drain()
                ph.write2ByteTxOnly(port, dxl_id, _GOAL.address, 0)
                ph.write1ByteTxOnly(port, dxl_id, _TORQUE.address, 0)
                self._verify = self._verify % 8 + 1  # Torque Enable and 0..7 bytes after it
                lengths.add(self._verify)
                ph.readTx(port, dxl_id, _TORQUE.address, self._verify)
                quiet = max(0.1, 3 * self._timeout_s())
                wait = min(deadline, time.monotonic() + quiet)
                while not confirmed:
                    got = self._receive(dxl_id, lengths, wait, extend=quiet, cap=deadline)
                    if got is None:
                        break  # silence: write again
                    confirmed = got[0][0] == 0
            except KeyboardInterrupt:  # a second Ctrl-C: finish turning torque off first
                interrupted = True
            except _PORT_ERRORS:
                self.port_lost = True  # the port is gone: nothing more can be sent
            except Exception:  # a transaction cut short; keep trying, then give up
                time.sleep(0.01)
            if self.port_lost and not confirmed:
                break  # attempted; a dead port will not answer within the timeout either
        self.torque_off_confirmed = confirmed
        self.torque_known_off = self.torque_known_off or confirmed
        if interrupted:
            raise KeyboardInterrupt
        return confirmed

    @_port_guard
    def reboot_motor(self) -> None:
        """REBOOT the servo (clears a hardware error), then configure it again."""
        self._port.is_using = False
        self._ph.reboot(self._port, self.motor_id)
        time.sleep(0.5)
        self.configure()

    def close(self) -> bool:
        """Torque off (a :class:`TorqueNotConfirmedWarning` when it cannot be confirmed), the port
        closed and unlocked (again: nothing). True when torque off was confirmed."""
        if self._port is None:
            return bool(self.torque_off_confirmed)
        confirmed = self.disable_torque()
        if not (confirmed or self.torque_off_reported or self.torque_known_off):
            warnings.warn(
                f"TORQUE OFF NOT CONFIRMED on {self.port_name}: the servo (ID {self.motor_id}) did "
                "not confirm Torque Enable = 0. The motor may still be driving: cut its power",
                TorqueNotConfirmedWarning,
                stacklevel=2,
            )
        with contextlib.suppress(Exception):
            self._port.closePort()
        self._port = None
        self._lock.release()
        return confirmed

    # ------------------------------------------------------------------ each step
    @_port_guard
    def write_goal_current(self, units: int) -> int:
        """Sync-write the Goal Current (2.69 mA units), clamped to the Current Limit; returns the
        value written. A sync write gets no reply: only a failure to send is seen."""
        units = min(max(int(units), -self.current_limit), self.current_limit)
        self._writer.changeParam(self.motor_id, list(encode(_GOAL, units)))
        self._port.is_using = False
        result = self._writer.txPacket()
        if result != 0:
            raise HardwareError(
                f"sync write of the goal current failed: {result_text(self._ph, result)}"
            )
        return units

    @_port_guard
    def read(self) -> Status:
        """One fresh status of both devices: a sync read retried ``retries`` times when it fails,
        a reply is missing or short, or a device reports an error in its status packet (the line
        resynchronized before each retry), then the fault policy (:meth:`check`)."""
        ids = (self.motor_id, self.encoder_id)
        last = ""
        want = _WANT
        for attempt in range(self.retries + 1):
            if attempt:
                self._resync()
            self._port.is_using = False
            result = self._reader.txPacket()
            if result != 0:
                last = result_text(self._ph, result)
                continue
            deadline = time.monotonic() + self._timeout_s()
            blocks = []
            for dxl_id in ids:
                got = self._receive(dxl_id, want, deadline)
                if got is None:
                    last = f"no status of {READ_LENGTH} bytes from ID {dxl_id} in time"
                    break
                data, error, _ = got
                if error & 0x7F:
                    last = f"ID {dxl_id} answered {result_text(self._ph, 0, error)}"
                    break
                blocks.append((data, error))
            else:
                (motor, e1), (encoder, e2) = blocks
                status = Status(
                    _MOTOR_BLOCK.decode(motor), _ENCODER_BLOCK.decode(encoder), attempt, (e1, e2)
                )
                self.check(status)
                return status
        raise HardwareError(
            f"no valid status from the bus after {self.retries + 1} tries (last: {last}); check the "
            "cable and the power supply, and that nothing else uses the port"
        )

    def check(self, status: Status) -> None:
        """The fault policy: a :class:`HardwareError` for a hardware error bit of the servo, a
        magnet fault of the encoder board, a tripped bus watchdog, or the servo's torque off."""
        motor, encoder = status.motor, status.encoder
        if motor["hardware_error_status"]:
            raise HardwareError(
                f"the servo reports a hardware error: {describe_bits(motor['hardware_error_status'], HARDWARE_ERRORS)} "
                f"(address {XM430['hardware_error_status'].address}). Torque is off. Check for a "
                "blocked link, the load and the supply; then power-cycle the servo or call "
                "env.unwrapped.reboot_motor()"
            )
        if encoder["magnet_status"]:
            raise HardwareError(
                f"the encoder board reports {describe_bits(encoder['magnet_status'], MAGNET_ERRORS)} "
                f"(address {ENCODER['magnet_status'].address}): its angle cannot be trusted. Check "
                "the magnet's position and gap over the sensor"
            )
        if motor["bus_watchdog"] == BUS_WATCHDOG_TRIPPED:
            raise HardwareError(
                f"the servo's bus watchdog tripped (no packet within {self.watchdog_ms} ms): the "
                "control loop stalled. reset() clears it"
            )
        if motor["torque_enable"] != 1:
            raise HardwareError(
                "the servo's torque went off by itself; check the supply voltage and address "
                f"{XM430['hardware_error_status'].address}"
            )
