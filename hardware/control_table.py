"""Control tables of the testbed's two bus devices and the unit conversions the env needs.

The XM430-W350 items the project uses (SPEC section 7; ROBOTIS e-manual), and the encoder board, a
second Protocol 2.0 device that copies the XM430's layout where they overlap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "Item",
    "XM430",
    "ENCODER",
    "BAUD_RATES",
    "CURRENT_UNIT_A",
    "VELOCITY_UNIT_RAD_S",
    "TICKS_PER_REV",
    "ticks_to_rad",
    "rad_to_ticks",
    "signed",
    "XM430_MODEL_NUMBER",
    "ENCODER_MODEL_NUMBER",
]

XM430_MODEL_NUMBER = 1020
ENCODER_MODEL_NUMBER = 0x5301  # this project's encoder board (docs/hardware.md)

CURRENT_UNIT_A = 2.69e-3  # Goal/Present Current: 2.69 mA per unit
VELOCITY_UNIT_RAD_S = 0.229 * 2 * math.pi / 60  # Present Velocity: 0.229 rpm per unit
TICKS_PER_REV = 4096

# Baud Rate (address 8) values of the XM430
BAUD_RATES = {
    0: 9600,
    1: 57600,
    2: 115200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}


@dataclass(frozen=True)
class Item:
    """One control-table item: address, size in bytes, signedness, access, EEPROM or RAM."""

    name: str
    address: int
    size: int
    signed: bool = False
    writable: bool = True
    eeprom: bool = False
    low: int | None = None
    high: int | None = None
    default: int = 0


def _table(*items: Item) -> dict[str, Item]:
    return {item.name: item for item in items}


XM430 = _table(
    Item("model_number", 0, 2, writable=False, eeprom=True, default=XM430_MODEL_NUMBER),
    Item("firmware_version", 6, 1, writable=False, eeprom=True, default=52),
    Item("id", 7, 1, eeprom=True, low=0, high=252, default=1),
    Item("baud_rate", 8, 1, eeprom=True, low=0, high=7, default=1),
    Item("return_delay_time", 9, 1, eeprom=True, low=0, high=254, default=250),
    Item("drive_mode", 10, 1, eeprom=True, low=0, high=13, default=0),
    Item("operating_mode", 11, 1, eeprom=True, low=0, high=16, default=3),
    Item("temperature_limit", 31, 1, eeprom=True, low=0, high=100, default=80),
    Item("current_limit", 38, 2, eeprom=True, low=0, high=1193, default=1193),
    Item("torque_enable", 64, 1, low=0, high=1, default=0),
    Item("led", 65, 1, low=0, high=1, default=0),
    Item("status_return_level", 68, 1, low=0, high=2, default=2),
    Item("hardware_error_status", 70, 1, writable=False, default=0),
    Item("bus_watchdog", 98, 1, low=0, high=127, default=0),
    Item("goal_current", 102, 2, signed=True, default=0),
    Item("realtime_tick", 120, 2, writable=False, default=0),
    Item("present_current", 126, 2, signed=True, writable=False, default=0),
    Item("present_velocity", 128, 4, signed=True, writable=False, default=0),
    Item("present_position", 132, 4, signed=True, writable=False, default=0),
    Item("present_input_voltage", 144, 2, writable=False, default=120),
    Item("present_temperature", 146, 1, writable=False, default=30),
)

ENCODER = _table(
    Item("model_number", 0, 2, writable=False, eeprom=True, default=ENCODER_MODEL_NUMBER),
    Item("firmware_version", 6, 1, writable=False, eeprom=True, default=1),
    Item("id", 7, 1, eeprom=True, low=0, high=252, default=2),
    Item("baud_rate", 8, 1, eeprom=True, low=0, high=7, default=1),
    Item("return_delay_time", 9, 1, eeprom=True, low=0, high=254, default=250),
    Item("magnet_status", 70, 1, writable=False, default=0),
    Item("realtime_tick", 120, 2, writable=False, default=0),
    Item("present_velocity", 128, 4, signed=True, writable=False, default=0),
    Item("present_position", 132, 4, signed=True, writable=False, default=0),
)

# Hardware Error Status bits of the XM430 (address 70)
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20
HARDWARE_ERRORS = {
    HW_INPUT_VOLTAGE: "input voltage error",
    HW_OVERHEATING: "overheating",
    HW_MOTOR_ENCODER: "motor encoder error",
    HW_ELECTRICAL_SHOCK: "electrical shock error",
    HW_OVERLOAD: "overload",
}
# Magnet Status bits of the encoder board (address 70)
MAGNET_MISSING = 0x01
MAGNET_WEAK = 0x02
MAGNET_STRONG = 0x04
MAGNET_ERRORS = {
    MAGNET_MISSING: "magnet missing",
    MAGNET_WEAK: "magnet too weak",
    MAGNET_STRONG: "magnet too strong",
}


def signed(value: int, size: int) -> int:
    """An unsigned ``size``-byte value (as ``GroupSyncRead.getData`` returns it) as signed."""
    bits = 8 * size
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def ticks_to_rad(ticks: float) -> float:
    return ticks * 2 * math.pi / TICKS_PER_REV


def rad_to_ticks(angle: float) -> int:
    return int(round(angle * TICKS_PER_REV / (2 * math.pi)))


def describe_bits(value: int, names: dict[int, str]) -> str:
    """``"overload, overheating"`` for the bits set in ``value``."""
    found = [name for bit, name in names.items() if value & bit]
    return ", ".join(found) if found else f"unknown bits 0x{value:02X}"
