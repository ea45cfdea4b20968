"""Control tables of the testbed's two bus devices, their units, and how their bytes are read.

The XM430-W350 items the project uses (docs/hardware.md; ROBOTIS e-manual), and the encoder board, a
second Protocol 2.0 device that copies the XM430's layout where they overlap. This is the one place
an address, a size or a signedness is written: the bus (``bus.py``), the emulator and the
calibration walk-through read them from the :class:`Item` definitions here, and turn bytes into
values and back with :func:`decode`, :func:`encode` and :class:`BlockLayout` (a whole sync-read
block decoded in one ``struct`` call).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "Item",
    "XM430",
    "ENCODER",
    "BAUD_RATES",
    "check_baudrate",
    "baud_rates_text",
    "CURRENT_UNIT_A",
    "VELOCITY_UNIT_RAD_S",
    "TICKS_PER_REV",
    "ticks_to_rad",
    "rad_to_ticks",
    "signed",
    "decode",
    "encode",
    "span",
    "BlockLayout",
    "describe_bits",
    "HARDWARE_ERRORS",
    "MAGNET_ERRORS",
    "REALTIME_TICK_WRAP",
    "BUS_WATCHDOG_TRIPPED",
    "WATCHDOG_UNIT_MS",
    "XM430_MODEL_NUMBER",
    "ENCODER_MODEL_NUMBER",
    "OPERATING_MODES",
    "XM430_TABLE_SIZE",
    "ENCODER_TABLE_SIZE",
    "PWM_UNIT",
    "PROFILE_ACCELERATION_UNIT_RPM2",
    "XM430_MOTOR",
]

XM430_MODEL_NUMBER = 1020
ENCODER_MODEL_NUMBER = 0x5301  # this project's encoder board (docs/hardware.md)

CURRENT_UNIT_A = 2.69e-3  # Goal/Present Current: 2.69 mA per unit
VELOCITY_UNIT_RAD_S = 0.229 * 2 * math.pi / 60  # Present Velocity: 0.229 rpm per unit
TICKS_PER_REV = 4096
PWM_UNIT = 1 / 885  # Goal/Present PWM: 885 = 100 % of the supply voltage (0.113 % per unit)
PROFILE_ACCELERATION_UNIT_RPM2 = 214.577  # Profile Acceleration: rev/min^2 per unit
REALTIME_TICK_WRAP = 32768  # Realtime Tick: ms, wraps at 32768
BUS_WATCHDOG_TRIPPED = 0xFF  # Bus Watchdog reads -1 after a trip, until it is written 0
WATCHDOG_UNIT_MS = 20  # Bus Watchdog: 20 ms units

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


def check_baudrate(value: Any, name: str = "baudrate") -> int:
    """``value`` as one of the XM430's rates (:data:`BAUD_RATES`, bit/s); a ``ValueError`` naming
    ``name`` and the rates otherwise (the env, the bus's users and the emulator share it)."""
    if isinstance(value, bool) or value not in BAUD_RATES.values():
        raise ValueError(f"{name}={value!r}: expected one of {baud_rates_text()} (bit/s)")
    return int(value)


def baud_rates_text() -> str:
    """``"9600, 57600, ..., 4500000"``: the rates an XM430 takes."""
    return ", ".join(str(rate) for rate in BAUD_RATES.values())


@dataclass(frozen=True)
class Item:
    """One control-table item: address, size in bytes, signedness, access, EEPROM or RAM; the value
    range of the e-Manual (``low``..``high``, or the only accepted ``values``); ``limit``, the item
    whose value bounds this one's magnitude (Goal Current by Current Limit, ...: a write beyond it
    is a Data Limit error, a write outside ``low``..``high`` a Data Range error)."""

    name: str
    address: int
    size: int
    signed: bool = False
    writable: bool = True
    eeprom: bool = False
    low: int | None = None
    high: int | None = None
    default: int = 0
    values: tuple[int, ...] | None = None
    limit: str | None = None


def _table(*items: Item) -> dict[str, Item]:
    return {item.name: item for item in items}


def _indirect(first: int, data: int, numbers: range) -> list[Item]:
    """Indirect Address n (2 bytes, default: the address of Indirect Data n) and Indirect Data n."""
    items = []
    for k, n in enumerate(numbers):
        items.append(
            Item(f"indirect_address_{n}", first + 2 * k, 2, low=64, high=661, default=data + k)
        )
    for k, n in enumerate(numbers):
        items.append(Item(f"indirect_data_{n}", data + k, 1, default=0))
    return items


#: Operating Mode (11) values of the XM430-W350.
OPERATING_MODES = {
    0: "current control",
    1: "velocity control",
    3: "position control",
    4: "extended position control",
    5: "current-based position control",
    16: "PWM control",
}
#: The control table's length in bytes (the last item is Indirect Data 56 at 661).
XM430_TABLE_SIZE = 662
ENCODER_TABLE_SIZE = 136

XM430 = _table(
    # EEPROM (written only with torque off)
    Item("model_number", 0, 2, writable=False, eeprom=True, default=XM430_MODEL_NUMBER),
    Item("model_information", 2, 4, writable=False, eeprom=True, default=0),
    Item("firmware_version", 6, 1, writable=False, eeprom=True, default=52),
    Item("id", 7, 1, eeprom=True, low=0, high=252, default=1),
    Item("baud_rate", 8, 1, eeprom=True, low=0, high=7, default=1),
    Item("return_delay_time", 9, 1, eeprom=True, low=0, high=254, default=250),
    Item("drive_mode", 10, 1, eeprom=True, low=0, high=13, default=0),
    Item("operating_mode", 11, 1, eeprom=True, default=3, values=tuple(sorted(OPERATING_MODES))),
    Item("secondary_id", 12, 1, eeprom=True, low=0, high=255, default=255),
    Item("protocol_type", 13, 1, eeprom=True, default=2, values=(2,)),
    Item("homing_offset", 20, 4, signed=True, eeprom=True, low=-1_044_479, high=1_044_479),
    Item("moving_threshold", 24, 4, eeprom=True, low=0, high=1023, default=10),
    Item("temperature_limit", 31, 1, eeprom=True, low=0, high=100, default=80),
    Item("max_voltage_limit", 32, 2, eeprom=True, low=95, high=160, default=160),
    Item("min_voltage_limit", 34, 2, eeprom=True, low=95, high=160, default=95),
    Item("pwm_limit", 36, 2, eeprom=True, low=0, high=885, default=885),
    Item("current_limit", 38, 2, eeprom=True, low=0, high=1193, default=1193),
    Item("acceleration_limit", 40, 4, eeprom=True, low=0, high=32767, default=32767),
    Item("velocity_limit", 44, 4, eeprom=True, low=0, high=1023, default=350),
    Item("max_position_limit", 48, 4, eeprom=True, low=0, high=4095, default=4095),
    Item("min_position_limit", 52, 4, eeprom=True, low=0, high=4095, default=0),
    Item("shutdown", 63, 1, eeprom=True, low=0, high=255, default=52),
    # RAM
    Item("torque_enable", 64, 1, low=0, high=1, default=0),
    Item("led", 65, 1, low=0, high=1, default=0),
    Item("status_return_level", 68, 1, low=0, high=2, default=2),
    Item("registered_instruction", 69, 1, writable=False, default=0),
    Item("hardware_error_status", 70, 1, writable=False, default=0),
    Item("velocity_i_gain", 76, 2, low=0, high=16383, default=1920),
    Item("velocity_p_gain", 78, 2, low=0, high=16383, default=100),
    Item("position_d_gain", 80, 2, low=0, high=16383, default=0),
    Item("position_i_gain", 82, 2, low=0, high=16383, default=0),
    Item("position_p_gain", 84, 2, low=0, high=16383, default=800),
    Item("feedforward_2nd_gain", 88, 2, low=0, high=16383, default=0),
    Item("feedforward_1st_gain", 90, 2, low=0, high=16383, default=0),
    Item("bus_watchdog", 98, 1, low=0, high=127, default=0),
    Item("goal_pwm", 100, 2, signed=True, low=-885, high=885, default=885, limit="pwm_limit"),
    Item(
        "goal_current", 102, 2, signed=True, low=-1193, high=1193, default=0, limit="current_limit"
    ),
    Item(
        "goal_velocity",
        104,
        4,
        signed=True,
        low=-1023,
        high=1023,
        default=0,
        limit="velocity_limit",
    ),
    Item("profile_acceleration", 108, 4, low=0, high=32767, default=0, limit="acceleration_limit"),
    Item("profile_velocity", 112, 4, low=0, high=32767, default=0, limit="velocity_limit"),
    Item("goal_position", 116, 4, signed=True, low=-1_048_575, high=1_048_575, default=0),
    Item("realtime_tick", 120, 2, writable=False, default=0),
    Item("moving", 122, 1, writable=False, default=0),
    Item("moving_status", 123, 1, writable=False, default=0),
    Item("present_pwm", 124, 2, signed=True, writable=False, default=0),
    Item("present_current", 126, 2, signed=True, writable=False, default=0),
    Item("present_velocity", 128, 4, signed=True, writable=False, default=0),
    Item("present_position", 132, 4, signed=True, writable=False, default=0),
    Item("velocity_trajectory", 136, 4, signed=True, writable=False, default=0),
    Item("position_trajectory", 140, 4, signed=True, writable=False, default=0),
    Item("present_input_voltage", 144, 2, writable=False, default=120),
    Item("present_temperature", 146, 1, writable=False, default=30),
    *_indirect(168, 224, range(1, 29)),
    *_indirect(578, 634, range(29, 57)),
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
#: The XM430-W350's motor as a DC motor seen at the output shaft, from the datasheet at 12.0 V
#: (stall 4.1 N m at 2.3 A, no load 46 rpm): winding resistance 12 V / 2.3 A and back-EMF constant
#: 12 V / 46 rpm. The emulator turns a PWM output into current with them.
XM430_MOTOR = {
    "resistance_ohm": 12.0 / 2.3,
    "back_emf_v_s_per_rad": 12.0 / (46 * 2 * math.pi / 60),
    "supply_v": 12.0,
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


def decode(block: bytes | bytearray | Sequence[int], start: int, item: Item) -> int:
    """The value of ``item`` in ``block``, bytes read from address ``start`` (little-endian, signed
    where the control table says so: ``getData`` and ``readNByteTxRx`` return them unsigned)."""
    offset = item.address - start
    if offset < 0 or offset + item.size > len(block):
        raise ValueError(
            f"{item.name} ({item.address}, {item.size} bytes) is not inside the {len(block)} "
            f"bytes read from address {start}"
        )
    return int.from_bytes(bytes(block[offset : offset + item.size]), "little", signed=item.signed)


def encode(item: Item, value: int) -> bytes:
    """``value`` as the ``item.size`` little-endian bytes the device stores (two's complement when
    the item is signed); ``OverflowError`` when it does not fit."""
    return int(value).to_bytes(item.size, "little", signed=item.signed)


def span(*items: Item) -> tuple[int, int]:
    """``(start, length)`` of the smallest block of addresses that holds all ``items``."""
    start = min(item.address for item in items)
    return start, max(item.address + item.size for item in items) - start


_FORMATS = {(1, False): "B", (1, True): "b", (2, False): "H", (2, True): "h"}
_FORMATS |= {(4, False): "I", (4, True): "i"}


class BlockLayout:
    """The items of one device inside a block of ``length`` bytes read from address ``start`` (a
    sync read), decoded together by one precompiled ``struct`` format: ``decode(block)`` gives
    ``{name: value}`` with the same values as :func:`decode` item by item, faster (the env does
    this every control step)."""

    def __init__(self, start: int, length: int, items: Mapping[str, Item]) -> None:
        inside = sorted(
            (item for item in items.values() if start <= item.address < start + length),
            key=lambda item: item.address,
        )
        fmt, at = "<", start
        for item in inside:
            if item.address < at:
                raise ValueError(f"{item.name} at {item.address} overlaps the item before it")
            if item.address + item.size > start + length:
                raise ValueError(
                    f"{item.name} ({item.address}, {item.size} bytes) runs past the block's end"
                )
            if item.address > at:
                fmt += f"{item.address - at}x"
            fmt += _FORMATS[item.size, item.signed]
            at = item.address + item.size
        self.start, self.length = start, length
        self.names = tuple(item.name for item in inside)
        self._struct = struct.Struct(fmt)

    def decode(self, block: bytes | bytearray | Sequence[int]) -> dict[str, int]:
        """``{name: value}`` of every item in the block (its length must be ``self.length``)."""
        if len(block) != self.length:
            raise ValueError(f"a block of {len(block)} bytes; expected {self.length}")
        raw = block if isinstance(block, (bytes, bytearray)) else bytes(block)
        return dict(zip(self.names, self._struct.unpack_from(raw)))


def ticks_to_rad(ticks: float) -> float:
    return ticks * 2 * math.pi / TICKS_PER_REV


def rad_to_ticks(angle: float) -> int:
    return int(round(angle * TICKS_PER_REV / (2 * math.pi)))


def describe_bits(value: int, names: dict[int, str]) -> str:
    """``"overload, overheating"`` for the bits set in ``value``."""
    found = [name for bit, name in names.items() if value & bit]
    return ", ".join(found) if found else f"unknown bits 0x{value:02X}"
