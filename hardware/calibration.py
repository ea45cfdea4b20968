"""Calibration of the real testbed: zero offsets, directions, torque constant and offset, friction.

The one home of the conversions between device units (ticks, 0.229 rpm, 2.69 mA) and the model's
(rad, rad/s, N m), both ways: the env reads the devices through it, and the emulator, given the
same kind of :class:`Calibration`, reports its physics through the inverse methods.

Stored as a small TOML file (read with the standard library's safe ``tomllib``):

    motor_zero = 2048          # ticks read at q1 = 0
    encoder_zero = 1024        # ticks read at q2 = 0
    motor_direction = 1        # +1 if the ticks grow with q1 (counter-clockwise), else -1
    encoder_direction = 1
    torque_constant = 1.78     # N m/A (XM430-W350 datasheet: 4.1 N m at 2.3 A, 12 V)
    torque_offset = 0.0        # N m: tau = direction * torque_constant * current + torque_offset
    friction_viscous = 0.0     # N m s/rad, compensated by the env if compensate_friction=True
    friction_coulomb = 0.0     # N m
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from .control_table import (
    CURRENT_UNIT_A,
    TICKS_PER_REV,
    VELOCITY_UNIT_RAD_S,
    rad_to_ticks,
    ticks_to_rad,
)

if TYPE_CHECKING:
    from softrigid.envs.effects import MotorCurve

__all__ = ["Calibration", "CalibrationError", "ZERO_TURNS", "ZERO_RANGE"]

#: Turns either way of the first one (0..4095) a zero offset may lie: a Present Position read
#: after power-up is within one turn, and the links turn less than one turn from their zero pose,
#: so a zero further away is not this robot's (a typo, another device's file).
ZERO_TURNS = 4
#: The zero offsets accepted, ticks (inclusive): -16384..20479.
ZERO_RANGE = (-ZERO_TURNS * TICKS_PER_REV, (ZERO_TURNS + 1) * TICKS_PER_REV - 1)


class CalibrationError(ValueError):
    """A calibration file that cannot be used, and why."""


#: (key, (low, high), unit): the ranges a calibration value of this robot can have. The torque
#: constant around the XM430's 1.78 N m/A. The torque offset and the Coulomb friction within about
#: twice the gear train's loss the XM430's torque-current graph shows (0.13 A, 0.23 N m at the
#: output): a larger offset is most of the torque a small command gives. The viscous friction at
#: most 0.2 N m s/rad, a fifth of the stall torque (4.1 N m) at the no-load speed (46 rpm, 4.8
#: rad/s): compensating more (``compensate_friction=True``) is a negative damping no homing or
#: controller gain of this robot outweighs, so the link is driven instead of freed.
PLAUSIBLE_RANGES = (
    ("torque_constant", (0.1, 10.0), "N m/A"),
    ("torque_offset", (-0.5, 0.5), "N m"),
    ("friction_viscous", (0.0, 0.2), "N m s/rad"),
    ("friction_coulomb", (0.0, 0.5), "N m"),
)


@dataclass(frozen=True)
class Calibration:
    """How raw device units map to the model's angles (rad) and torques (N m)."""

    motor_zero: int = 2048
    encoder_zero: int = 1024
    motor_direction: int = 1
    encoder_direction: int = 1
    torque_constant: float = 1.78
    torque_offset: float = 0.0
    friction_viscous: float = 0.0
    friction_coulomb: float = 0.0

    def __post_init__(self) -> None:
        for name in ("motor_zero", "encoder_zero"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise CalibrationError(f"{name}={v!r}: expected an integer number of ticks")
            lo, hi = ZERO_RANGE
            if not lo <= v <= hi:
                raise CalibrationError(
                    f"{name}={v!r} ticks is not a zero offset of this robot: expected {lo}..{hi} "
                    f"(a Present Position: 0..{TICKS_PER_REV - 1} within one turn, plus up to "
                    f"{ZERO_TURNS} turns either way); run `softrigid calibrate` again"
                )
        for name in ("motor_direction", "encoder_direction"):
            if getattr(self, name) not in (1, -1):
                raise CalibrationError(f"{name}={getattr(self, name)!r}: expected 1 or -1")
        for name in ("torque_constant", "torque_offset", "friction_viscous", "friction_coulomb"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise CalibrationError(f"{name}={v!r}: expected a finite number")
        # Plausible ranges (as ZERO_RANGE for the zeros): a value outside is a unit or typing slip
        # that would otherwise run (a 1e300 torque constant writes 0 current for every command).
        for name, (lo, hi), unit in PLAUSIBLE_RANGES:
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise CalibrationError(
                    f"{name}={v!r} {unit} is not plausible for this robot: expected {lo}..{hi} "
                    f"{unit} (the XM430-W350 has 1.78 N m/A, a stall torque of 4.1 N m and about "
                    "0.23 N m lost in its gears); "
                    "run `softrigid calibrate` again"
                )

    # ------------------------------------------------------------------ conversions
    # Device units to the model's (what the env reads) and back (what the emulator reports).
    def motor_angle(self, ticks: int) -> float:
        """q1 in rad from the servo's Present Position."""
        return self.motor_direction * ticks_to_rad(ticks - self.motor_zero)

    def encoder_angle(self, ticks: int) -> float:
        """q2 in rad from the encoder board's Present Position."""
        return self.encoder_direction * ticks_to_rad(ticks - self.encoder_zero)

    def motor_ticks(self, angle: float) -> int:
        """The servo's Present Position at q1 = ``angle`` rad (inverse of :meth:`motor_angle`)."""
        return self.motor_zero + self.motor_direction * rad_to_ticks(angle)

    def encoder_ticks(self, angle: float) -> int:
        """The encoder board's Present Position at q2 = ``angle`` rad."""
        return self.encoder_zero + self.encoder_direction * rad_to_ticks(angle)

    def motor_velocity(self, units: int) -> float:
        """q1' in rad/s from the servo's Present Velocity (0.229 rpm units)."""
        return self.motor_direction * units * VELOCITY_UNIT_RAD_S

    def encoder_velocity(self, units: int) -> float:
        """q2' in rad/s from the encoder board's Present Velocity."""
        return self.encoder_direction * units * VELOCITY_UNIT_RAD_S

    def motor_velocity_units(self, rate: float) -> int:
        """The servo's Present Velocity at q1' = ``rate`` rad/s (inverse of :meth:`motor_velocity`)."""
        return int(round(self.motor_direction * rate / VELOCITY_UNIT_RAD_S))

    def encoder_velocity_units(self, rate: float) -> int:
        """The encoder board's Present Velocity at q2' = ``rate`` rad/s."""
        return int(round(self.encoder_direction * rate / VELOCITY_UNIT_RAD_S))

    def current_units(self, tau: float) -> int:
        """Goal Current units (2.69 mA) that give the torque ``tau`` (N m) on link 1."""
        amps = (tau - self.torque_offset) / (self.motor_direction * self.torque_constant)
        return int(round(amps / CURRENT_UNIT_A))

    def torque(self, current_units: float, curve: MotorCurve | None = None) -> float:
        """N m on link 1 from a (Goal or Present) Current value. Without ``curve`` the linear law
        ``direction * torque_constant * current + torque_offset`` (the inverse of
        :meth:`current_units`); with a :class:`~softrigid.envs.effects.MotorCurve` the XM430's
        torque-current graph (:func:`softrigid.envs.effects.motor_torque`) in this calibration's
        direction, its constant and offset unused. The one reading of a current as a torque: the
        hardware env's applied torque and the emulator's motor both come from here."""
        if curve is None:
            return (
                self.motor_direction * self.torque_constant * current_units * CURRENT_UNIT_A
                + self.torque_offset
            )
        from softrigid.envs.effects import motor_torque

        amps = current_units * curve.current_unit
        return self.motor_direction * float(motor_torque(amps, curve))

    # ------------------------------------------------------------------ files
    @classmethod
    def load(cls, path: str | pathlib.Path) -> Calibration:
        """Read a calibration file; a clear :class:`CalibrationError` names the file and the fault."""
        path = pathlib.Path(path)
        try:
            raw = path.read_bytes()
        except OSError as err:
            raise CalibrationError(
                f"cannot read calibration file {path}: {err.strerror or err}"
            ) from err
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise CalibrationError(
                f"calibration file {path} is not a text file (byte 0x{raw[err.start]:02x} at "
                f"offset {err.start} is not UTF-8): give the TOML file `softrigid calibrate` "
                "writes"
            ) from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise CalibrationError(f"calibration file {path} is not valid TOML: {err}") from err
        names = {f.name for f in fields(cls)}
        if not data:
            # an empty file would silently be the datasheet defaults (calibration=None warns)
            raise CalibrationError(
                f"calibration file {path} holds no calibration keys; expected some of: "
                f"{', '.join(sorted(names))} (or calibration=None for the datasheet defaults)"
            )
        unknown = sorted(set(data) - names)
        if unknown:
            raise CalibrationError(
                f"calibration file {path}: unknown key(s) {', '.join(unknown)}; accepted: {', '.join(sorted(names))}"
            )
        try:
            return cls(**data)
        except CalibrationError as err:
            raise CalibrationError(f"calibration file {path}: {err}") from err

    def save(self, path: str | pathlib.Path) -> pathlib.Path:
        """Write this calibration as TOML (the format :meth:`load` reads)."""
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        lines = ["# softrigid testbed calibration (softrigid calibrate)"]
        for key, value in asdict(self).items():
            lines.append(f"{key} = {value!r}")
        path.write_text("\n".join(lines) + "\n")
        return path
