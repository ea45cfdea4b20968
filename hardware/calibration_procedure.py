"""``softrigid calibrate``: find the zero offsets and directions of the real testbed, write the file.

The user is walked through three poses (both links at zero, link 1 turned, link 2 turned) with the
servo's torque off; the torque constant comes from the datasheet unless the user gives a measured
one. The result is a :class:`~softrigid.hardware.calibration.Calibration` TOML file.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from typing import Any

from .bus import HardwareConnectionError, PortLock, result_text
from .calibration import Calibration
from .control_table import ENCODER, XM430, decode

__all__ = ["calibrate"]

MIN_TICKS = 100  # about 9 degrees: a turn smaller than this is not a turn


def _positions(port: Any, ph: Any, ids: tuple[int, int]) -> tuple[int, int]:
    """Present Position (ticks) of the servo and the encoder board, one READ each."""
    out = []
    for dxl_id, table in zip(ids, (XM430, ENCODER)):
        item = table["present_position"]
        data, result, error = ph.readTxRx(port, dxl_id, item.address, item.size)
        if result != 0 or len(data) != item.size:
            why = result_text(ph, result, error) if result else f"{len(data)} of {item.size} bytes"
            raise HardwareConnectionError(f"cannot read the position of ID {dxl_id}: {why}")
        out.append(decode(data, item.address, item))
    return out[0], out[1]


def calibrate(
    port: str,
    *,
    out: str | pathlib.Path = "calibration.toml",
    baudrate: int = 1_000_000,
    motor_id: int = 1,
    encoder_id: int = 2,
    ask: Callable[[str], str] = input,
    say: Callable[[str], None] = print,
) -> Calibration:
    """Interactive calibration; ``ask`` and ``say`` are the prompt and the output (a terminal by
    default). Returns the calibration and writes it to ``out``."""
    from dynamixel_sdk import PacketHandler, PortHandler

    lock = PortLock(port)  # not while an env drives the same servo
    lock.acquire()
    handler = PortHandler(port)
    try:
        if not handler.openPort() or not handler.setBaudRate(baudrate):
            raise HardwareConnectionError(f"cannot open {port} at {baudrate} baud")
    except HardwareConnectionError:
        lock.release()
        raise
    except Exception as err:
        lock.release()
        raise HardwareConnectionError(f"cannot open {port}: {err}") from err
    ph = PacketHandler(2.0)
    try:
        for dxl_id, what in ((motor_id, "servo"), (encoder_id, "encoder board")):
            _, result, _ = ph.ping(handler, dxl_id)
            if result != 0:
                raise HardwareConnectionError(
                    f"no answer from the {what} (ID {dxl_id}) at {baudrate} baud: {result_text(ph, result)}"
                )
        ph.write1ByteTxRx(handler, motor_id, XM430["torque_enable"].address, 0)
        ids = (motor_id, encoder_id)
        say(
            "Torque is off. 1/3: put both links at their zero pose (the silicone at rest) and press Enter."
        )
        ask("> ")
        zero1, zero2 = _positions(handler, ph, ids)
        directions = []
        for k, name in ((0, "link 1 (the servo)"), (1, "link 2 (the encoder)")):
            say(
                f"{k + 2}/3: turn {name} by hand counter-clockwise (seen from above) by about 30 degrees, hold it there, and press Enter."
            )
            ask("> ")
            now = _positions(handler, ph, ids)[k]
            delta = now - (zero1, zero2)[k]
            if abs(delta) < MIN_TICKS:
                raise HardwareConnectionError(
                    f"{name} moved only {delta} ticks; turn it further (about 30 degrees) and run calibrate again"
                )
            directions.append(1 if delta > 0 else -1)
            say(f"   {name}: {delta:+d} ticks, direction {directions[-1]:+d}")
        answer = ask("Torque constant in N m/A (Enter for the datasheet's 1.78): ").strip()
        torque_constant = float(answer) if answer else 1.78
        calibration = Calibration(
            motor_zero=zero1,
            encoder_zero=zero2,
            motor_direction=directions[0],
            encoder_direction=directions[1],
            torque_constant=torque_constant,
        )
        path = calibration.save(out)
        say(
            f"wrote {path}: zero ticks {zero1}, {zero2}; directions {directions[0]:+d}, {directions[1]:+d}"
        )
        return calibration
    finally:
        handler.closePort()
        lock.release()
