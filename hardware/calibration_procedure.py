"""``softrigid calibrate``: find the zero offsets and directions of the real testbed, write the file.

The user is walked through three poses (both links at zero, link 1 turned, link 2 turned) with the
servo's torque off; the torque constant comes from the datasheet unless the user gives a measured
one. The result is a :class:`~softrigid.hardware.calibration.Calibration` TOML file.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable

from .bus import HardwareConnectionError, TestbedBus
from .calibration import Calibration, CalibrationError
from .control_table import ENCODER, XM430

__all__ = ["calibrate"]

MIN_TICKS = 100  # about 9 degrees: a turn smaller than this is not a turn


def _positions(bus: TestbedBus, ids: tuple[int, int]) -> tuple[int, int]:
    """Present Position (ticks) of the servo and the encoder board, one checked READ each."""
    motor, encoder = ids
    return (
        bus.read_item(motor, XM430["present_position"]),
        bus.read_item(encoder, ENCODER["present_position"]),
    )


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
    prompt = ask

    def ask(text: str) -> str:
        try:
            return prompt(text)
        except EOFError:
            raise CalibrationError(
                "stdin was closed at the prompt: calibrate is interactive (it waits for Enter at "
                "each of three poses you set by hand); run it at a terminal. Nothing was written"
            ) from None

    # The bus locks the port (not while an env drives the same servo), PINGs both devices with
    # retries and leaves their settings as they are; torque off is confirmed by a fresh read.
    bus = TestbedBus(
        port, baudrate=baudrate, motor_id=motor_id, encoder_id=encoder_id, configure=False
    )
    try:
        if not bus.disable_torque():
            raise HardwareConnectionError(
                f"the servo (ID {motor_id}) did not confirm torque off; check the cable and its "
                "power before turning the links by hand"
            )
        ids = (motor_id, encoder_id)
        say(
            "Torque is off. 1/3: put both links at their zero pose (the silicone at rest) and press Enter."
        )
        ask("> ")
        zero1, zero2 = _positions(bus, ids)
        directions = []
        for k, name in ((0, "link 1 (the servo)"), (1, "link 2 (the encoder)")):
            say(
                f"{k + 2}/3: turn {name} by hand counter-clockwise (seen from above) by about 30 degrees, hold it there, and press Enter."
            )
            ask("> ")
            now = _positions(bus, ids)[k]
            delta = now - (zero1, zero2)[k]
            if abs(delta) < MIN_TICKS:
                raise HardwareConnectionError(
                    f"{name} moved only {delta} ticks; turn it further (about 30 degrees) and run calibrate again"
                )
            directions.append(1 if delta > 0 else -1)
            say(f"   {name}: {delta:+d} ticks, direction {directions[-1]:+d}")
        answer = ask("Torque constant in N m/A (Enter for the datasheet's 1.78): ").strip()
        try:
            torque_constant = float(answer) if answer else 1.78
        except ValueError:
            raise CalibrationError(
                f"torque constant {answer!r} is not a number; give N m/A (e.g. 1.78), or Enter"
            ) from None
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
        bus.close()
