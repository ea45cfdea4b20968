"""The emulator as a complete Protocol 2.0 bus, driven through the official dynamixel_sdk.

Every instruction an XM430 answers, byte-checked against the e-Manual's example packets (Protocol
2.0, "Instruction Details") in both directions: the SDK's instruction packets as they go on the
wire, and the emulator's status packets for the same conditions. Then each operating mode with the
servo's own control law, the device's error numbers, Status Return Level and broadcast, a bus of
any ids, a program written for a real XM430 (the ROBOTIS read_write example), and a property test
of the packet parser. No mock of the SDK: bytes go through a Linux pty.
"""

from __future__ import annotations

import os
import select
import time
import tty

import numpy as np
import pytest
from dynamixel_sdk import (
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)
from hardware_envs import connect
from hypothesis import given, settings
from hypothesis import strategies as st
from softrigid.hardware import Calibration, Emulator
from softrigid.hardware import protocol as P
from softrigid.hardware.control_table import TICKS_PER_REV, XM430
from softrigid.hardware.emulator import parse_ids

ACCESS, RANGE, LENGTH, LIMIT, INSTRUCTION, RESULT_FAIL = (
    P.Error.ACCESS,
    P.Error.DATA_RANGE,
    P.Error.DATA_LENGTH,
    P.Error.DATA_LIMIT,
    P.Error.INSTRUCTION,
    P.Error.RESULT_FAIL,
)


def _hex(text: str) -> bytes:
    return bytes(int(x, 16) for x in text.split())


def _read4(ph, port, dxl_id, address) -> int:
    value, result, error = ph.read4ByteTxRx(port, dxl_id, address)
    assert (result, error & 0x7F) == (COMM_SUCCESS, 0)
    return int.from_bytes(value.to_bytes(4, "little"), "little", signed=True)


def _transact(ph, port, dxl_id: int, instruction: int, params: bytes = b"") -> tuple[int, int]:
    """Any instruction, and the status packet's ``(result, error)`` (the SDK's own ``action``
    does not wait for one)."""
    packet = [0] * (10 + len(params))
    packet[4:8] = [dxl_id, (len(params) + 3) & 0xFF, (len(params) + 3) >> 8, instruction]
    packet[8 : 8 + len(params)] = list(params)
    port.is_using = False
    assert ph.txPacket(port, packet) == COMM_SUCCESS
    port.setPacketTimeout(11)
    rx, result = ph.rxPacket(port, False)
    return result, (rx[8] if result == COMM_SUCCESS else -1)


def _position_servo(emu: Emulator, ph, port, dxl_id: int = 1, mode: int = 3) -> None:
    assert ph.write1ByteTxRx(port, dxl_id, 64, 0) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, dxl_id, 11, mode) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, dxl_id, 64, 1) == (COMM_SUCCESS, 0)


def _set_rotor_ticks(emu: Emulator, load: int, ticks: int) -> None:
    """Put unloaded servo ``load`` (1, 2, ...) at Present Position ``ticks``."""
    with emu._lock:
        emu.rotors[load - 1] = [(ticks - TICKS_PER_REV // 2) * 2 * np.pi / TICKS_PER_REV, 0.0]
        emu._refresh()


# ---------------------------------------------------------------------------- the SDK's packets
class _Wire:
    """A raw pty with the SDK on one end and the test on the other: what the SDK sends, byte
    for byte (its TxRx calls time out, nobody answers)."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        self.port = PortHandler(os.ttyname(self.slave))
        assert self.port.openPort()
        self.ph = PacketHandler(2.0)

    def sent(self) -> bytes:
        self.port.is_using = False  # a read's transmit waits for a reply that never comes
        out = b""
        while select.select([self.master], [], [], 0.01)[0]:
            out += os.read(self.master, 4096)
        return out

    def close(self) -> None:
        self.port.closePort()
        os.close(self.master)
        os.close(self.slave)


def test_the_sdk_sends_the_emanual_instruction_packets():
    wire = _Wire()
    port, ph = wire.port, wire.ph
    try:
        # (call, the e-Manual's instruction packet)
        cases = [
            (lambda: ph.ping(port, 1), "FF FF FD 00 01 03 00 01 19 4E"),
            (lambda: ph.read4ByteTxRx(port, 1, 132), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
            (
                lambda: ph.write4ByteTxRx(port, 1, 116, 512),
                "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",
            ),
            (
                lambda: ph.regWriteTxOnly(port, 1, 104, 4, [0xC8, 0, 0, 0]),
                "FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E",
            ),
            (lambda: ph.action(port, 1), "FF FF FD 00 01 03 00 05 02 CE"),
            (lambda: ph.factoryReset(port, 1, 0x01), "FF FF FD 00 01 04 00 06 01 A1 E6"),
            (lambda: ph.reboot(port, 1), "FF FF FD 00 01 03 00 08 2F 4E"),
            (
                lambda: ph.clearMultiTurn(port, 1),
                "FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC",
            ),
        ]
        for call, expected in cases:
            call()
            assert wire.sent() == _hex(expected), expected
        # broadcast ping
        ph.broadcastPing(port)
        assert wire.sent() == _hex("FF FF FD 00 FE 03 00 01 31 42")
        # sync read / fast sync read / sync write / bulk read / fast bulk read / bulk write
        reader = GroupSyncRead(port, ph, 132, 4)
        reader.addParam(1)
        reader.addParam(2)
        reader.txPacket()
        assert wire.sent() == _hex("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA")
        fast = GroupSyncRead(port, ph, 132, 4)
        for dxl_id in (3, 7, 4):
            fast.addParam(dxl_id)
        fast.fastSyncReadTxPacket()
        assert wire.sent() == _hex("FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2")
        writer = GroupSyncWrite(port, ph, 116, 4)
        writer.addParam(1, [0x96, 0, 0, 0])
        writer.addParam(2, [0xAA, 0, 0, 0])
        writer.txPacket()
        assert wire.sent() == _hex(
            "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"
        )
        bulk = GroupBulkRead(port, ph)
        bulk.addParam(1, 144, 2)
        bulk.addParam(2, 146, 1)
        bulk.txPacket()
        assert wire.sent() == _hex("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05")
        fast_bulk = GroupBulkRead(port, ph)
        fast_bulk.addParam(3, 132, 4)
        fast_bulk.addParam(7, 124, 2)
        fast_bulk.addParam(4, 146, 1)
        fast_bulk.fastBulkReadTxPacket()
        # The e-Manual prints this packet with the CRC of its Fast Sync Read example (20 F2, a
        # copy slip): the bytes before it are the e-Manual's, the CRC is the one of those bytes.
        body = _hex("FF FF FD 00 FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00")
        assert wire.sent() == body + bytes([0xDA, 0x2D]) and P.crc16(body) == 0x2DDA
        bulk_write = GroupBulkWrite(port, ph)
        bulk_write.addParam(1, 32, 2, [0xA0, 0x00])
        bulk_write.addParam(2, 31, 1, [0x50])
        bulk_write.txPacket()
        assert wire.sent() == _hex(
            "FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68"
        )
    finally:
        wire.close()


# ---------------------------------------------------------------------------- the emulator's replies
class _Host:
    """The test as the host, raw bytes on the emulator's pty (for the e-Manual's status bytes)."""

    def __init__(self, emu: Emulator) -> None:
        self.fd = os.open(emu.port, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def ask(self, packet: str, wait: float = 0.05) -> bytes:
        while select.select([self.fd], [], [], 0)[0]:
            os.read(self.fd, 4096)
        os.write(self.fd, _hex(packet))
        out = b""
        end = time.monotonic() + wait
        while time.monotonic() < end:
            if select.select([self.fd], [], [], 0.005)[0]:
                out += os.read(self.fd, 4096)
        return out

    def close(self) -> None:
        os.close(self.fd)


def _emanual_bus(*ids: int) -> Emulator:
    """Servos with the e-Manual's values: Return Delay Time 0, XM430-W210 model 1030 firmware 38,
    the first one at Present Position 166."""
    emu = Emulator(motor_ids=ids, encoder_id=None, calibration=Calibration(motor_zero=166))
    for servo in emu.motors:
        servo.set("return_delay_time", 0)
        servo.set("model_number", 1030)
        servo.set("firmware_version", 38)
    return emu


A1_0C = "FF FF FD 00 01 04 00 55 00 A1 0C"  # ID 1: no error, no parameters


def test_emulator_status_packets_are_the_emanuals():
    with _emanual_bus(1, 2) as emu:
        _set_rotor_ticks(emu, 1, 2079)
        host = _Host(emu)
        try:
            assert host.ask("FF FF FD 00 01 03 00 01 19 4E") == _hex(
                "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"
            )
            # broadcast ping: every device, in ID order
            assert host.ask("FF FF FD 00 FE 03 00 01 31 42") == _hex(
                "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D"
            )
            assert host.ask("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15") == _hex(
                "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"
            )
            assert host.ask("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA") == _hex(
                "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0 "
                "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"
            )
            assert host.ask("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89") == _hex(A1_0C)
            assert emu.device(1).get("goal_position") == 512
            # REG_WRITE Goal Velocity 200, then ACTION
            assert host.ask("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E") == _hex(A1_0C)
            assert emu.device(1).get("goal_velocity") == 0
            assert emu.device(1).get("registered_instruction") == 1
            assert host.ask("FF FF FD 00 01 03 00 05 02 CE") == _hex(A1_0C)
            assert emu.device(1).get("goal_velocity") == 200
            assert emu.device(1).get("registered_instruction") == 0
            # sync write: no status packet
            assert (
                host.ask("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
                == b""
            )
            assert (emu.device(1).get("goal_position"), emu.device(2).get("goal_position")) == (
                150,
                170,
            )
            # bulk read: Present Input Voltage 119 of ID 1, Present Temperature 36 of ID 2
            emu.device(1).set("present_input_voltage", 119)
            emu.device(2).set("present_temperature", 36)
            assert host.ask("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05") == _hex(
                "FF FF FD 00 01 06 00 55 00 77 00 C3 69 FF FF FD 00 02 05 00 55 00 24 8B A9"
            )
            # bulk write: Max Voltage Limit 160 (ID 1), Temperature Limit 80 (ID 2); no status
            emu.device(1).set("max_voltage_limit", 100)
            emu.device(2).set("temperature_limit", 70)
            assert (
                host.ask("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68")
                == b""
            )
            assert emu.device(1).get("max_voltage_limit") == 160
            assert emu.device(2).get("temperature_limit") == 80
            assert host.ask("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC") == _hex(A1_0C)
            assert host.ask("FF FF FD 00 01 03 00 08 2F 4E") == _hex(A1_0C)  # REBOOT
            emu.device(1).set("return_delay_time", 0)
            assert host.ask("FF FF FD 00 01 04 00 06 01 A1 E6") == _hex(A1_0C)  # FACTORY_RESET
        finally:
            host.close()


def test_fast_sync_and_fast_bulk_read_status_are_the_emanuals():
    with _emanual_bus(3, 7, 4) as emu:
        _set_rotor_ticks(emu, 1, 2079)
        _set_rotor_ticks(emu, 2, 1023)
        host = _Host(emu)
        try:
            assert host.ask("FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2") == _hex(
                "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA "
                "00 04 FF 03 00 00 D1 9E"
            )
            emu.device(7).set("present_pwm", 421)
            emu.device(4).set("present_temperature", 31)
            assert host.ask(
                "FF FF FD 00 FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00 DA 2D"
            ) == _hex(
                "FF FF FD 00 FE 14 00 55 00 03 A6 00 00 00 67 A4 00 07 A5 01 24 74 00 04 1F D9 C1"
            )
        finally:
            host.close()


# ---------------------------------------------------------------------------- every instruction via the SDK
def test_every_instruction_through_the_sdk():
    with Emulator(motor_ids="1,3", encoder_id=2) as emu:
        port, ph = connect(emu)
        try:
            # PING and broadcast PING: the whole bus, any ids
            assert ph.ping(port, 1)[:2] == (1020, COMM_SUCCESS)
            assert ph.ping(port, 3)[:2] == (1020, COMM_SUCCESS)
            assert ph.ping(port, 2)[:2] == (0x5301, COMM_SUCCESS)
            found, result = ph.broadcastPing(port)
            assert result == COMM_SUCCESS and sorted(found) == [1, 2, 3]
            # READ / WRITE of each size
            assert ph.write1ByteTxRx(port, 3, 65, 1) == (COMM_SUCCESS, 0)  # LED
            assert ph.read1ByteTxRx(port, 3, 65)[:2] == (1, COMM_SUCCESS)
            assert ph.write2ByteTxRx(port, 1, 84, 640) == (COMM_SUCCESS, 0)  # Position P Gain
            assert ph.read2ByteTxRx(port, 1, 84)[:2] == (640, COMM_SUCCESS)
            assert ph.write4ByteTxRx(port, 1, 112, 100) == (COMM_SUCCESS, 0)  # Profile Velocity
            assert ph.read4ByteTxRx(port, 1, 112)[:2] == (100, COMM_SUCCESS)
            # REG_WRITE then ACTION (the broadcast ACTION starts both servos at once)
            assert ph.regWriteTxRx(port, 1, 65, 1, [1]) == (COMM_SUCCESS, 0)
            assert ph.regWriteTxOnly(port, 3, 65, 1, [0]) == COMM_SUCCESS
            time.sleep(0.02)
            assert emu.device(1).get("led") == 0 and emu.device(3).get("led") == 1
            assert ph.read1ByteTxRx(port, 1, 69)[0] == 1  # Registered Instruction
            port.clearPort()
            ph.action(port, P.BROADCAST_ID)
            time.sleep(0.02)
            assert emu.device(1).get("led") == 1 and emu.device(3).get("led") == 0
            assert ph.read1ByteTxRx(port, 1, 69)[0] == 0
            # ACTION with nothing registered: Instruction Error
            assert _transact(ph, port, 1, P.Instruction.ACTION) == (COMM_SUCCESS, INSTRUCTION)
            # SYNC WRITE / SYNC READ / FAST SYNC READ
            writer = GroupSyncWrite(port, ph, 112, 4)
            writer.addParam(1, list((200).to_bytes(4, "little")))
            writer.addParam(3, list((300).to_bytes(4, "little")))
            assert writer.txPacket() == COMM_SUCCESS
            reader = GroupSyncRead(port, ph, 112, 4)
            reader.addParam(1)
            reader.addParam(3)
            assert reader.txRxPacket() == COMM_SUCCESS
            assert (reader.getData(1, 112, 4), reader.getData(3, 112, 4)) == (200, 300)
            fast = GroupSyncRead(port, ph, 128, 8)  # Present Velocity and Position
            for dxl_id in (1, 2, 3):
                fast.addParam(dxl_id)
            assert fast.fastSyncRead() == COMM_SUCCESS
            assert fast.getData(1, 132, 4) == emu.device(1).get("present_position")
            assert fast.getData(2, 132, 4) == emu.device(2).get("present_position") == 1024
            assert fast.getData(3, 132, 4) == 2048
            # BULK WRITE / BULK READ / FAST BULK READ
            bulk_write = GroupBulkWrite(port, ph)
            bulk_write.addParam(1, 65, 1, [0])
            bulk_write.addParam(3, 84, 2, [0x10, 0x02])
            assert bulk_write.txPacket() == COMM_SUCCESS
            bulk = GroupBulkRead(port, ph)
            bulk.addParam(1, 65, 1)
            bulk.addParam(3, 84, 4)
            bulk.addParam(2, 132, 4)
            assert bulk.txRxPacket() == COMM_SUCCESS
            assert bulk.getData(1, 65, 1) == 0 and bulk.getData(3, 84, 2) == 0x210
            assert bulk.getData(2, 132, 4) == 1024
            # (the SDK's fastBulkReadRx finds each id with list.index over all the parameters: an
            # id equal to an earlier address or length byte would break it, so none is here)
            assert bulk.fastBulkRead() == COMM_SUCCESS
            assert bulk.getData(3, 84, 2) == 0x210 and bulk.getData(2, 132, 4) == 1024
            # CLEAR: Present Position back within one turn, only while standing still
            # (on ID 3, the unloaded servo: no spring pulls it back)
            _position_servo(emu, ph, port, 3, mode=4)
            ph.write4ByteTxRx(port, 3, 116, 2048 + 5000)
            for _ in range(400):
                position = _read4(ph, port, 3, 132)
                if abs(position - 7048) < 5 and not ph.read1ByteTxRx(port, 3, 122)[0]:
                    break
            assert abs(position - 7048) < 5
            ph.write1ByteTxRx(port, 3, 64, 0)
            assert ph.clearMultiTurn(port, 3) == (COMM_SUCCESS, 0)
            assert 0 <= _read4(ph, port, 3, 132) < 4096
            assert abs(_read4(ph, port, 3, 132) - (7048 % 4096)) < 5
            ph.write1ByteTxRx(port, 3, 64, 1)
            ph.write4ByteTxRx(port, 3, 116, 0)
            ph.read4ByteTxRx(port, 3, 132)
            ph.read4ByteTxRx(port, 3, 132)
            assert ph.clearMultiTurn(port, 3) == (COMM_SUCCESS, RESULT_FAIL)  # moving
            _position_servo(emu, ph, port, 1, mode=4)
            assert ph.clearMultiTurn(port, 2) == (COMM_SUCCESS, INSTRUCTION)  # not on the board
            # REBOOT: torque off, RAM back to its defaults, EEPROM kept
            assert ph.reboot(port, 1) == (COMM_SUCCESS, 0)
            assert ph.read1ByteTxRx(port, 1, 64)[0] == 0
            assert ph.read2ByteTxRx(port, 1, 84)[0] == 800  # RAM: default again
            assert ph.read1ByteTxRx(port, 1, 11)[0] == 4  # EEPROM: kept
        finally:
            port.closePort()


def test_factory_reset_modes():
    with Emulator(motor_ids=(5,), encoder_id=2) as emu:
        port, ph = connect(emu)
        try:
            for dxl_id in (5, 2):
                assert ph.write1ByteTxRx(port, dxl_id, 9, 7) == (COMM_SUCCESS, 0)
            # 0x02: everything but the ID and the baud rate
            assert ph.factoryReset(port, 5, 0x02) == (COMM_SUCCESS, 0)
            assert ph.read1ByteTxRx(port, 5, 9)[0] == 250
            assert ph.read1ByteTxRx(port, 5, 8)[0] == 3  # 1 Mbps kept
            # 0x01: everything but the ID: back at 57600 baud
            assert ph.factoryReset(port, 5, 0x01) == (COMM_SUCCESS, 0)
            assert ph.ping(port, 5)[1] != COMM_SUCCESS
            port.setBaudRate(57600)
            assert ph.ping(port, 5)[:2] == (1020, COMM_SUCCESS)
            # 0xFF: everything, the ID too
            assert ph.factoryReset(port, 5, 0xFF) == (COMM_SUCCESS, 0)
            assert ph.ping(port, 1)[:2] == (1020, COMM_SUCCESS) and ph.ping(port, 5)[1] != 0
            # broadcast "reset all" is not executed; an unknown option is a Data Range error
            port.setBaudRate(1_000_000)
            ph.factoryReset(port, P.BROADCAST_ID, 0xFF)
            time.sleep(0.02)
            assert emu.encoder.get("return_delay_time") == 7
            assert ph.factoryReset(port, 2, 0x07) == (COMM_SUCCESS, RANGE)
            assert ph.factoryReset(port, 2, 0x02) == (COMM_SUCCESS, 0)
            assert ph.read1ByteTxRx(port, 2, 9)[0] == 250
        finally:
            port.closePort()


# ---------------------------------------------------------------------------- the device's rules
def test_errors_like_the_devices(link):
    emu, port, ph = link
    assert ph.write1ByteTxRx(port, 1, 14, 0) == (COMM_SUCCESS, ACCESS)  # no such address
    assert ph.write2ByteTxRx(port, 1, 65, 0) == (COMM_SUCCESS, ACCESS)  # 66 does not exist
    assert ph.write1ByteTxRx(port, 1, 116, 0) == (COMM_SUCCESS, LENGTH)  # 1 of 4 bytes
    assert ph.write1ByteTxRx(port, 1, 64, 2) == (COMM_SUCCESS, RANGE)
    assert ph.write1ByteTxRx(port, 1, 11, 2) == (COMM_SUCCESS, RANGE)  # no mode 2
    assert ph.write1ByteTxRx(port, 1, 13, 1) == (COMM_SUCCESS, RANGE)  # Protocol 1.0
    assert ph.write4ByteTxRx(port, 1, 116, 5000) == (COMM_SUCCESS, LIMIT)  # Max Position
    assert ph.write4ByteTxRx(port, 1, 104, 351) == (COMM_SUCCESS, LIMIT)  # Velocity Limit
    assert ph.write4ByteTxRx(port, 1, 112, 351) == (COMM_SUCCESS, LIMIT)
    assert ph.write2ByteTxRx(port, 1, 100, 900) == (COMM_SUCCESS, LIMIT)  # PWM Limit
    assert ph.write2ByteTxRx(port, 1, 126, 5) == (COMM_SUCCESS, ACCESS)  # read-only
    data, result, error = ph.readTxRx(port, 1, 700, 2)
    assert (result, error) == (COMM_SUCCESS, ACCESS)  # beyond the control table
    # the encoder board has no Torque Enable: an error, not a silent success
    assert ph.write1ByteTxRx(port, 2, 64, 1) == (COMM_SUCCESS, ACCESS)
    assert ph.write1ByteTxRx(port, 2, 70, 0) == (COMM_SUCCESS, ACCESS)
    # an instruction the device does not have (Control Table Backup): Instruction Error
    backup = bytes([0x01, 0x43, 0x54, 0x52, 0x4C])
    assert _transact(ph, port, 1, P.Instruction.CONTROL_TABLE_BACKUP, backup) == (
        COMM_SUCCESS,
        INSTRUCTION,
    )
    # SYNC_READ sent to one device (not broadcast): Instruction Error
    params = bytes([132, 0, 4, 0, 1])
    assert _transact(ph, port, 1, P.Instruction.SYNC_READ, params) == (
        COMM_SUCCESS,
        INSTRUCTION,
    )
    # ... for broadcast too: each device answers with the error
    host = _Host(emu)
    try:
        raw = P.encode(P.BROADCAST_ID, 0x7F)
        replies = P.PacketParser().feed(host.ask(" ".join(f"{b:02X}" for b in raw)))
        assert [(r.id, r.params) for r in replies] == [(1, bytes([2])), (2, bytes([2]))]
    finally:
        host.close()
    # a wrong CRC: a CRC error
    bad = bytearray(P.encode(1, P.Instruction.PING))
    bad[-1] ^= 0xFF
    port.writePort(bytes(bad))
    time.sleep(0.02)
    (reply,) = P.PacketParser().feed(port.readPort(64))
    assert reply.params == bytes([P.Error.CRC])
    # indirect addresses: Present Position through Indirect Data 1..4, LED through 5
    for k, address in enumerate((132, 133, 134, 135, 65)):
        assert ph.write2ByteTxRx(port, 1, 168 + 2 * k, address) == (COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, 224)[0] == ph.read4ByteTxRx(port, 1, 132)[0]
    assert ph.write1ByteTxRx(port, 1, 228, 1) == (COMM_SUCCESS, 0)
    assert emu.motor.get("led") == 1
    assert ph.write4ByteTxRx(port, 1, 224, 0) == (COMM_SUCCESS, ACCESS)  # read-only target
    assert ph.write1ByteTxRx(port, 1, 224, 0) == (COMM_SUCCESS, LENGTH)  # 1 of its 4 bytes
    assert ph.write2ByteTxRx(port, 1, 168, 20) == (COMM_SUCCESS, RANGE)  # EEPROM: no


def test_status_return_level_and_broadcast(link):
    emu, port, ph = link
    # the level is the one after the write: this write is not answered already
    assert ph.write1ByteTxRx(port, 1, 68, 1)[0] != COMM_SUCCESS
    assert emu.motor.get("status_return_level") == 1
    assert ph.write1ByteTxRx(port, 1, 65, 1)[0] != COMM_SUCCESS  # no status for a write
    assert emu.motor.get("led") == 1  # but it was done
    assert ph.read1ByteTxRx(port, 1, 65)[:2] == (1, COMM_SUCCESS)  # reads answer
    port.clearPort()
    ph.write1ByteTxOnly(port, 1, 68, 0)
    time.sleep(0.02)
    assert ph.read1ByteTxRx(port, 1, 65)[1] != COMM_SUCCESS  # nothing but PING
    assert ph.ping(port, 1)[1] == COMM_SUCCESS
    ph.write1ByteTxOnly(port, 1, 68, 2)
    time.sleep(0.02)
    assert ph.write1ByteTxRx(port, 1, 65, 0) == (COMM_SUCCESS, 0)
    # broadcast: WRITE is done by all and answered by none; READ is not executed
    port.clearPort()
    ph.write1ByteTxRx(port, P.BROADCAST_ID, 9, 3)
    time.sleep(0.02)
    assert port.getBytesAvailable() == 0
    assert emu.motor.get("return_delay_time") == emu.encoder.get("return_delay_time") == 3
    port.writePort(P.encode(P.BROADCAST_ID, P.Instruction.READ, bytes([0, 0, 2, 0])))
    time.sleep(0.02)
    assert port.getBytesAvailable() == 0


def test_hardware_errors_follow_shutdown_and_reboot_clears_them(link):
    emu, port, ph = link
    ph.write1ByteTxRx(port, 1, 64, 1)
    emu.set_hardware_error(0x01)  # input voltage: not in Shutdown (52): torque stays on
    value, result, error = ph.read1ByteTxRx(port, 1, 70)
    assert value == 0x01 and error & P.Error.ALERT and emu.torque_enabled
    emu.set_hardware_error(0x20)  # overload: torque off
    assert not emu.torque_enabled
    assert ph.write1ByteTxRx(port, 1, 64, 1)[1] == ACCESS | P.Error.ALERT
    assert ph.reboot(port, 1) == (COMM_SUCCESS, P.Error.ALERT)  # answered, then rebooted
    assert ph.read1ByteTxRx(port, 1, 70)[:3] == (0, COMM_SUCCESS, 0)


# ---------------------------------------------------------------------------- the operating modes
def _settle(ph, port, dxl_id, goal, tolerance=20, reads=2000):
    for n in range(reads):
        position = _read4(ph, port, dxl_id, 132)
        if abs(goal - position) <= tolerance:
            return position, n
    raise AssertionError(f"ID {dxl_id} did not reach {goal}: at {position}")


def test_position_mode_with_its_pid_and_profile(link):
    emu, port, ph = link
    _position_servo(emu, ph, port)
    start = _read4(ph, port, 1, 132)
    assert _read4(ph, port, 1, 116) == start == 2048  # torque on: it holds where it is
    # no profile: a step to the goal; the servo's dynamics take about 0.1-0.3 s
    ph.write4ByteTxRx(port, 1, 116, 2548)
    t0 = emu.t
    _settle(ph, port, 1, 2548)
    step_time = emu.t - t0
    assert 0.02 < step_time < 0.5
    # a trapezoidal profile: Profile Velocity 50 (11.45 rpm), Acceleration 10
    ph.write4ByteTxRx(port, 1, 108, 10)
    ph.write4ByteTxRx(port, 1, 112, 50)
    ph.write4ByteTxRx(port, 1, 116, 1548)
    t0 = emu.t
    peak = 0
    while True:
        velocity = abs(_read4(ph, port, 1, 136))  # Velocity Trajectory
        peak = max(peak, velocity)
        status = ph.read1ByteTxRx(port, 1, 123)[0]
        if not status & 0x02:  # the profile is over
            break
    distance = 1000 / 4096  # rev
    v, a = 50 * 0.229 / 60, 10 * 214.577 / 3600  # rev/s, rev/s^2
    expected = distance / v + v / a  # trapezoid: travel time
    assert emu.t - t0 == pytest.approx(expected, abs=0.02)
    assert peak == 50 and status & 0x30 == 0x30  # trapezoidal
    _settle(ph, port, 1, 1548, tolerance=3)
    assert ph.read1ByteTxRx(port, 1, 123)[0] & 0x01  # in position
    # Goal PWM limits the output
    ph.write4ByteTxRx(port, 1, 112, 0)
    ph.write2ByteTxRx(port, 1, 100, 100)
    ph.write4ByteTxRx(port, 1, 116, 2548)
    pwm = [
        abs(
            int.from_bytes(
                ph.read2ByteTxRx(port, 1, 124)[0].to_bytes(2, "little"),
                "little",
                signed=True,
            )
        )
        for _ in range(20)
    ]
    assert max(pwm) == 100
    # a higher P gain: a smaller steady-state error against the springs
    ph.write2ByteTxRx(port, 1, 100, 885)
    errors = {}
    for gain in (200, 3200):
        ph.write2ByteTxRx(port, 1, 84, gain)
        ph.write4ByteTxRx(port, 1, 116, 2900)
        for _ in range(400):
            position = _read4(ph, port, 1, 132)
        errors[gain] = abs(2900 - position)
    assert errors[3200] < errors[200]


def test_extended_current_based_velocity_and_pwm_modes(link):
    emu, port, ph = link
    # extended position: beyond one turn
    _position_servo(emu, ph, port, mode=4)
    ph.write4ByteTxRx(port, 1, 116, 2048 + 6000)
    _settle(ph, port, 1, 8048, tolerance=50)  # the springs pull back about 30 pulses
    # position mode wraps Present Position back within one turn
    _position_servo(emu, ph, port, mode=3)
    assert 0 <= _read4(ph, port, 1, 132) < 4096
    # current-based position: the current never exceeds Goal Current
    _position_servo(emu, ph, port, mode=5)
    here = _read4(ph, port, 1, 132)
    assert ph.write2ByteTxRx(port, 1, 102, 200) == (COMM_SUCCESS, 0)
    ph.write4ByteTxRx(port, 1, 116, here + 800)
    currents = []
    for _ in range(600):
        value = ph.read2ByteTxRx(port, 1, 126)[0]
        currents.append(int.from_bytes(value.to_bytes(2, "little"), "little", signed=True))
    assert max(abs(c) for c in currents) == 200
    # held against the springs with at most Goal Current: P gain 800 / 128 = 6.25 units
    # per pulse, so about 200 / 6.25 = 32 pulses short
    assert abs(_read4(ph, port, 1, 132) - (here + 800)) <= 40
    # velocity: the PI holds Goal Velocity; Profile Acceleration ramps it
    _position_servo(emu, ph, port, mode=1)
    ph.write4ByteTxRx(port, 1, 108, 20)
    ph.write4ByteTxRx(port, 1, 104, 60)
    ramp = [_read4(ph, port, 1, 136) for _ in range(3)]
    assert 0 < ramp[0] < ramp[1] < ramp[2] < 60  # 312 units/s: 60 in 0.19 s
    for _ in range(300):
        velocity = _read4(ph, port, 1, 128)
    assert abs(velocity - 60) <= 2 and _read4(ph, port, 1, 136) == 60
    assert ph.read1ByteTxRx(port, 1, 122)[0] == 1  # Moving
    ph.write4ByteTxRx(port, 1, 104, -30)
    for _ in range(300):
        velocity = _read4(ph, port, 1, 128)
    assert abs(velocity + 30) <= 2
    # PWM: the output is Goal PWM
    _position_servo(emu, ph, port, mode=16)
    ph.write2ByteTxRx(port, 1, 100, (-300) & 0xFFFF)
    for _ in range(50):
        pwm = ph.read2ByteTxRx(port, 1, 124)[0]
    assert pwm == (-300) & 0xFFFF and _read4(ph, port, 1, 128) < -20


def test_a_program_written_for_a_real_xm430():
    """The ROBOTIS read_write example (protocol 2.0), unchanged but for the port, the baud rate
    and the two goal positions: factory settings (57600 baud, ID 1, position control), torque on,
    Goal Position written, Present Position polled until within the threshold."""
    with Emulator(baudrate=57600) as emu:
        ADDR_TORQUE_ENABLE, ADDR_GOAL_POSITION, ADDR_PRESENT_POSITION = 64, 116, 132
        DXL_ID, BAUDRATE, DEVICENAME = 1, 57600, emu.port
        TORQUE_ENABLE, TORQUE_DISABLE = 1, 0
        DXL_MINIMUM_POSITION_VALUE, DXL_MAXIMUM_POSITION_VALUE = 1500, 2600
        DXL_MOVING_STATUS_THRESHOLD = 20

        portHandler = PortHandler(DEVICENAME)
        packetHandler = PacketHandler(2.0)
        assert portHandler.openPort()
        assert portHandler.setBaudRate(BAUDRATE)
        dxl_comm_result, dxl_error = packetHandler.write1ByteTxRx(
            portHandler, DXL_ID, ADDR_TORQUE_ENABLE, TORQUE_ENABLE
        )
        assert dxl_comm_result == COMM_SUCCESS and dxl_error == 0
        index = 0
        dxl_goal_position = [DXL_MINIMUM_POSITION_VALUE, DXL_MAXIMUM_POSITION_VALUE]
        for _ in range(4):
            dxl_comm_result, dxl_error = packetHandler.write4ByteTxRx(
                portHandler, DXL_ID, ADDR_GOAL_POSITION, dxl_goal_position[index]
            )
            assert dxl_comm_result == COMM_SUCCESS and dxl_error == 0
            polls = 0
            while 1:
                dxl_present_position, dxl_comm_result, dxl_error = packetHandler.read4ByteTxRx(
                    portHandler, DXL_ID, ADDR_PRESENT_POSITION
                )
                assert dxl_comm_result == COMM_SUCCESS and dxl_error == 0
                polls += 1
                assert polls < 1000, "the servo never got there"
                if (
                    not abs(dxl_goal_position[index] - dxl_present_position)
                    > DXL_MOVING_STATUS_THRESHOLD
                ):
                    break
            index = 1 - index
        packetHandler.write1ByteTxRx(portHandler, DXL_ID, ADDR_TORQUE_ENABLE, TORQUE_DISABLE)
        portHandler.closePort()
        assert not emu.torque_enabled
        last = dxl_goal_position[1 - index]
        assert emu.q[0] == pytest.approx((last - 2048) * 2 * np.pi / 4096, abs=0.04)


def test_any_bus_and_ids():
    assert parse_ids("1,3") == [1, 3] and parse_ids([4]) == [4]
    for bad in ("", "1,1", "1,x", "300"):
        with pytest.raises(ValueError):
            parse_ids(bad)
    with pytest.raises(ValueError, match="its own id"):
        Emulator(motor_ids=(2,), encoder_id=2)
    with Emulator(motor_ids=(4, 9), encoder_id=None) as emu:
        port, ph = connect(emu)
        try:
            assert ph.ping(port, 1)[1] != COMM_SUCCESS and ph.ping(port, 2)[1] != COMM_SUCCESS
            # the second servo turns its own unloaded rotor
            _position_servo(emu, ph, port, 9)
            ph.write4ByteTxRx(port, 9, 116, 3000)
            _settle(ph, port, 9, 3000)
            assert emu.q[0] == pytest.approx(0.0, abs=1e-6)  # link 1 untouched
        finally:
            port.closePort()


# ---------------------------------------------------------------------------- the parser
def _packets() -> st.SearchStrategy[bytes]:
    return st.builds(
        lambda i, inst, params: P.encode(i, inst, params),
        st.integers(0, 0xFE),
        st.integers(0, 255),
        st.binary(max_size=40),
    )


@settings(max_examples=300, deadline=None)
@given(
    garbage=st.binary(max_size=300),
    packet=_packets(),
    cut=st.integers(0, 60),
    flip=st.integers(0, 200),
)
def test_parser_survives_any_stream_and_finds_the_next_valid_packet(garbage, packet, cut, flip):
    parser = P.PacketParser()
    # garbage, a truncated packet and a packet with a wrong CRC never raise ...
    broken = bytearray(packet)
    broken[flip % len(broken)] ^= 0x01 << (flip % 8)
    out = parser.feed(garbage)
    out += parser.feed(packet[: cut % len(packet)])
    out += parser.feed(bytes(broken))
    assert all(isinstance(p, P.Packet) for p in out)
    # ... and do not desynchronize it for good: a valid packet after them is parsed
    valid = P.encode(7, P.Instruction.READ, bytes([132, 0, 4, 0]))
    out = parser.feed(valid)
    assert any(p.crc_ok and p.id == 7 and p.params == bytes([132, 0, 4, 0]) for p in out)


@settings(max_examples=200, deadline=None)
@given(chunks=st.lists(st.binary(max_size=64), max_size=20), split=st.integers(1, 20))
def test_parser_accepts_any_chunks_and_only_bytes(chunks, split):
    parser = P.PacketParser()
    stream = b"".join(chunks) + P.encode(3, P.Instruction.PING)
    found = []
    for k in range(0, len(stream), split):  # in pieces of any size
        found += parser.feed(stream[k : k + split])
    assert any(p.crc_ok and p.id == 3 and p.instruction == P.Instruction.PING for p in found)
    assert len(parser.buffer) <= P.MAX_LENGTH + 7
    with pytest.raises(TypeError):
        parser.feed("FF FF FD 00")  # text is not bytes: the one documented error


def test_parser_does_not_swallow_a_packet_behind_a_false_header():
    # a header announcing 1000 bytes, then a valid PING and silence: the PING is answered
    parser = P.PacketParser()
    fake = P.HEADER + bytes([1, 0xE8, 0x03])
    (ping,) = parser.feed(fake + P.encode(1, P.Instruction.PING))
    assert ping.crc_ok and ping.instruction == P.Instruction.PING
    assert XM430["present_position"].address == 132


def test_the_emulator_command_serves_any_bus():
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "softrigid.hardware.emulator", "--motor-ids", "1,3"]
        + ["--encoder-id", "2", "--baudrate", "57600"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("device ready at /dev/"), proc.stderr.read()
        assert "ID 1,3, encoder board ID 2, 57600 baud" in proc.stdout.readline()
        port = PortHandler(line.split()[-1])
        assert port.openPort() and port.setBaudRate(57600)
        ph = PacketHandler(2.0)
        models = {dxl_id: ph.ping(port, dxl_id)[0] for dxl_id in (1, 2, 3)}
        assert models == {1: 1020, 2: 0x5301, 3: 1020}
        port.closePort()
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    bad = subprocess.run(
        [sys.executable, "-m", "softrigid.hardware.emulator", "--motor-ids", "1,1"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "an id appears twice" in bad.stderr


def test_present_current_is_the_simulated_current_not_goal_current():
    """Present Current (126) is the current that flows: 0 with torque off whatever Goal Current
    holds, and in PWM mode the winding's (V - Ke w) / R, far from the Goal Current left in RAM."""
    from softrigid.hardware.control_table import CURRENT_UNIT_A, VELOCITY_UNIT_RAD_S, XM430_MOTOR

    def signed(value: int, size: int) -> int:
        return int.from_bytes(value.to_bytes(size, "little"), "little", signed=True)

    with Emulator() as emu:
        port, ph = connect(emu)
        try:
            assert ph.write2ByteTxRx(port, 1, 102, 300) == (COMM_SUCCESS, 0)  # torque off
            for _ in range(3):
                assert signed(ph.read2ByteTxRx(port, 1, 126)[0], 2) == 0
            _position_servo(emu, ph, port, mode=16)
            assert signed(ph.read2ByteTxRx(port, 1, 102)[0], 2) == 300  # still in RAM
            m = XM430_MOTOR
            seen = []
            for k in range(40):
                ph.write2ByteTxRx(port, 1, 100, 400 if k < 30 else (-250) & 0xFFFF)
                block, result, _ = ph.readTxRx(port, 1, 124, 8)  # PWM, Current, Velocity
                assert result == COMM_SUCCESS
                pwm = signed(block[0] | block[1] << 8, 2)
                current = signed(block[2] | block[3] << 8, 2)
                omega = signed(int.from_bytes(bytes(block[4:8]), "little"), 4) * VELOCITY_UNIT_RAD_S
                volts = 12.0 * pwm / 885
                expected = (volts - m["back_emf_v_s_per_rad"] * omega) / m["resistance_ohm"]
                # Present Velocity is rounded to 0.229 rpm: 0.012 rad/s of back-EMF, ~2 units
                assert current == pytest.approx(expected / CURRENT_UNIT_A, abs=3)
                seen.append(current)
            assert 300 not in seen and len(set(seen)) > 5  # the motor's, not a register
        finally:
            port.closePort()
