"""DYNAMIXEL Protocol 2.0 framing, for the device side (the emulator).

Packet: ``FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAMS... | CRC_L CRC_H``, where ``LEN`` counts the
instruction, the parameters and the CRC; a status packet has ``INST = 0x55`` and an error byte first
among its parameters. Inside ``INST..PARAMS``, every ``FF FF FD`` is stuffed to ``FF FF FD FD``. The
CRC-16 is the one of ROBOTIS's documentation (polynomial 0x8005, initial value 0, not reflected)
over everything before it, after stuffing. The host side is the official ``dynamixel-sdk``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "HEADER",
    "Instruction",
    "Error",
    "crc16",
    "stuff",
    "unstuff",
    "encode",
    "status_packet",
    "Packet",
    "PacketParser",
]

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
BROADCAST_ID = 0xFE


class Instruction:
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REBOOT = 0x08
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83


class Error:
    """The status packet's error byte: bit 7 is the hardware alert, bits 0-6 a number."""

    NONE = 0
    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    DATA_RANGE = 4
    DATA_LENGTH = 5
    DATA_LIMIT = 6
    ACCESS = 7
    ALERT = 0x80


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes | bytearray) -> int:
    """CRC-16 of Protocol 2.0 (poly 0x8005, init 0, MSB first)."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing of ``INST + PARAMS``: each ``FF FF FD`` becomes ``FF FF FD FD``."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-2] == 0xFF and out[-3] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """The inverse of :func:`stuff`."""
    out = bytearray()
    i = 0
    while i < len(body):
        b = body[i]
        out.append(b)
        if (
            b == 0xFD
            and len(out) >= 3
            and out[-2] == 0xFF
            and out[-3] == 0xFF
            and i + 1 < len(body)
            and body[i + 1] == 0xFD
        ):
            i += 1  # drop the stuffed byte
        i += 1
    return bytes(out)


def encode(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A whole packet (instruction or status) with stuffing and CRC."""
    body = stuff(bytes([instruction]) + bytes(params))
    length = len(body) + 2
    head = HEADER + bytes([dxl_id, length & 0xFF, length >> 8])
    packet = head + body
    crc = crc16(packet)
    return packet + bytes([crc & 0xFF, crc >> 8])


def status_packet(dxl_id: int, error: int = 0, params: bytes = b"") -> bytes:
    """A status packet: instruction 0x55, the error byte, then ``params``."""
    return encode(dxl_id, Instruction.STATUS, bytes([error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """A received packet with its parameters unstuffed."""

    id: int
    instruction: int
    params: bytes
    crc_ok: bool


class PacketParser:
    """Splits a byte stream into packets (resynchronizing on the header after garbage)."""

    def __init__(self) -> None:
        self.buffer = bytearray()

    def feed(self, data: bytes) -> list[Packet]:
        self.buffer.extend(data)
        packets = []
        while True:
            start = self.buffer.find(HEADER)
            if start < 0:
                # keep a possible partial header at the end
                del self.buffer[: max(0, len(self.buffer) - 3)]
                return packets
            if start:
                del self.buffer[:start]
            if len(self.buffer) < 7:
                return packets
            length = self.buffer[5] | (self.buffer[6] << 8)
            total = 7 + length
            if length < 3 or length > 1024:
                del self.buffer[:1]  # not a plausible packet: resynchronize
                continue
            if len(self.buffer) < total:
                return packets
            raw = bytes(self.buffer[:total])
            del self.buffer[:total]
            crc = raw[-2] | (raw[-1] << 8)
            body = unstuff(raw[7:-2])
            packets.append(
                Packet(
                    id=raw[4], instruction=body[0], params=body[1:], crc_ok=crc16(raw[:-2]) == crc
                )
            )
