"""The emulator's instruction handlers: PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET,
REBOOT, CLEAR, SYNC_READ, SYNC_WRITE, FAST_SYNC_READ, BULK_READ, BULK_WRITE and FAST_BULK_READ,
with the e-Manual's status rules (Status Return Level, broadcast, the alert bit, the devices' error
numbers). A mixin of :class:`~softrigid.hardware.emulator.Emulator`; ``docs/hardware.md`` lists
each instruction and what is not emulated.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from ..protocol import BROADCAST_ID, Error, Instruction, Packet, fast_status_packet, status_packet
from .devices import Device, Servo

CLEAR_MULTI_TURN = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])
FACTORY_RESET_OPTIONS = (0xFF, 0x01, 0x02)


class InstructionHandlers:
    """Acting on one instruction packet as the devices listening at the host's baud rate would,
    and answering it (:meth:`handle`)."""

    def _listening(self, speed: int | None) -> list[Device]:
        return [d for d in self.devices if speed is None or d.baudrate == speed]

    def _alert(self, dev: Device) -> int:
        if dev.has("hardware_error_status") and dev.get("hardware_error_status"):
            return Error.ALERT
        return 0

    def _reply(
        self,
        dev: Device,
        error: int,
        params: bytes = b"",
        kind: str = "other",
        reply_id: int | None = None,
    ) -> None:
        """A status packet from ``dev`` if its Status Return Level lets it answer ``kind`` ("ping",
        "read" or "other") instructions."""
        level = dev.status_level()
        if (kind == "other" and level < 2) or (kind == "read" and level < 1):
            return
        dxl_id = dev.id if reply_id is None else reply_id
        if dxl_id in self.faults.silent:
            return
        delay = dev.get("return_delay_time") * 2e-6
        if delay:
            time.sleep(delay)
        error |= self._alert(dev)
        self._write_out(
            dxl_id,
            status_packet(dxl_id, error, params),
            len(params),
            lambda: status_packet(dxl_id, error, params[: len(params) // 2]),
        )

    def handle(self, packet: Packet, speed: int | None = None) -> None:
        """Act on one instruction packet (and answer it) as the devices listening at ``speed``
        (the host's baud rate; None: all) would."""
        with self._lock:
            self.packets += 1
            devices = self._listening(speed)
            broadcast = packet.id == BROADCAST_ID
            if not packet.crc_ok:
                for dev in devices:
                    if dev.id == packet.id:
                        self._reply(dev, Error.CRC)
                return
            now = time.monotonic()
            for servo in self.motors:
                if servo in devices and (broadcast or servo.id == packet.id):
                    servo.last_packet = now
            targets = devices if broadcast else [d for d in devices if d.id == packet.id][:1]
            if not targets:
                return  # nobody on the bus has that id
            handler = self._HANDLERS.get(packet.instruction)
            if handler is None:
                for dev in targets:  # an instruction the devices do not know: broadcast too
                    self._reply(dev, Error.INSTRUCTION)
                return
            try:
                handler(self, packet, targets, broadcast, devices)
            finally:
                self._settle()

    # --- one device (or all, for broadcast)
    def _ping(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        for dev in targets:
            self._reply(
                dev, Error.NONE, dev.raw("model_number") + dev.raw("firmware_version"), "ping"
            )

    def _read(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        if broadcast:
            return  # READ is not executed for the broadcast ID
        (dev,) = targets
        p = packet.params
        if len(p) != 4:
            self._reply(dev, Error.DATA_LENGTH, kind="read")
            return
        address, length = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        self._before_read([dev])
        data = dev.read(address, length)
        if data is None:
            self._reply(dev, Error.ACCESS, kind="read")  # outside the control table: no data
            return
        self._reply(dev, Error.NONE, data, "read")

    def _write(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        p = packet.params
        for dev in targets:
            reply_id = dev.id
            if len(p) < 3:
                error = Error.DATA_LENGTH
            else:
                error, runs = self._plan(dev, p[0] | (p[1] << 8), p[2:])
                if not error:
                    self._commit(dev, runs)
            if not broadcast:
                self._settle()
                self._reply(dev, error, reply_id=reply_id)

    def _reg_write(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        p = packet.params
        for dev in targets:
            if len(p) < 3:
                error = Error.DATA_LENGTH
            else:
                error, _runs = self._plan(dev, p[0] | (p[1] << 8), p[2:])
                if not error:
                    dev.registered = (p[0] | (p[1] << 8), bytes(p[2:]))
                    if dev.has("registered_instruction"):
                        dev.set("registered_instruction", 1)
            if not broadcast:
                self._reply(dev, error)

    def _action(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        for dev in targets:
            if dev.registered is None:
                if not broadcast:
                    self._reply(dev, Error.INSTRUCTION)  # ACTION without REG_WRITE
                continue
            address, data = dev.registered
            dev.registered = None
            if dev.has("registered_instruction"):
                dev.set("registered_instruction", 0)
            error, runs = self._plan(dev, address, data)  # the device may have changed since
            if not error:
                self._commit(dev, runs)
            if not broadcast:
                self._settle()
                self._reply(dev, error)

    def _factory_reset(
        self, packet: Packet, targets: list[Device], broadcast: bool, _: Any
    ) -> None:
        p = packet.params
        for dev in targets:
            if len(p) != 1:
                error = Error.DATA_LENGTH
            elif p[0] not in FACTORY_RESET_OPTIONS:
                error = Error.DATA_RANGE
            elif broadcast and p[0] == 0xFF:
                continue  # "Reset all" is not executed for the broadcast ID
            else:
                error = Error.NONE
            if not broadcast:
                self._reply(dev, error)
            if not error:
                dev.factory_reset(p[0])
                self._reboot(dev)

    def _reboot_instruction(
        self, packet: Packet, targets: list[Device], broadcast: bool, _: Any
    ) -> None:
        for dev in targets:
            if not broadcast:
                self._reply(dev, Error.NONE)
            self._reboot(dev)

    def _clear(self, packet: Packet, targets: list[Device], broadcast: bool, _: Any) -> None:
        p = packet.params
        for dev in targets:
            if not isinstance(dev, Servo):
                error = Error.INSTRUCTION  # the encoder board's firmware has no CLEAR
            elif len(p) != len(CLEAR_MULTI_TURN):
                error = Error.DATA_LENGTH
            elif bytes(p) != CLEAR_MULTI_TURN:
                error = Error.DATA_RANGE
            elif dev.get("moving"):
                error = Error.RESULT_FAIL  # only while the servo stands still
            else:
                error = Error.NONE
                self._wrap_turns(dev)
                position = self._present_position(dev)
                dev.reset_controller(position)
                dev.set("goal_position", position)
                self._refresh()
            if not broadcast:
                self._reply(dev, error)

    # --- many devices in one packet (broadcast only)
    def _broadcast_only(self, packet: Packet, targets: list[Device], broadcast: bool) -> bool:
        if not broadcast:
            for dev in targets:
                self._reply(dev, Error.INSTRUCTION)
        return broadcast

    def _sync_read(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        if len(p) < 5:
            return
        address, length = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        requests = [(dxl_id, address, length) for dxl_id in p[4:]]
        fast = packet.instruction == Instruction.FAST_SYNC_READ
        self._answer_reads(requests, devices, fast)

    def _bulk_read(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        requests, seen = [], set()
        for k in range(0, len(p) - 4, 5):
            dxl_id = p[k]
            if dxl_id in seen:
                continue  # one read per device
            seen.add(dxl_id)
            requests.append((dxl_id, p[k + 1] | (p[k + 2] << 8), p[k + 3] | (p[k + 4] << 8)))
        fast = packet.instruction == Instruction.FAST_BULK_READ
        self._answer_reads(requests, devices, fast)

    def _answer_reads(
        self, requests: list[tuple[int, int, int]], devices: list[Device], fast: bool
    ) -> None:
        by_id = {d.id: d for d in devices}
        self._before_read([by_id[i] for i, _, _ in requests if i in by_id])
        if not fast:
            for dxl_id, address, length in requests:  # each device answers in turn
                dev = by_id.get(dxl_id)
                if dev is None:
                    continue
                data = dev.read(address, length)
                if data is None:
                    self._reply(dev, Error.ACCESS, kind="read")
                else:
                    self._reply(dev, Error.NONE, data, "read")
            return
        # one status packet built by the devices in turn; one that does not answer leaves it short
        parts: list[tuple[int, int, bytes]] = []
        for dxl_id, address, length in requests:
            dev = by_id.get(dxl_id)
            if dev is None or dxl_id in self.faults.silent or dev.status_level() < 1:
                break
            data = dev.read(address, length)
            error = Error.NONE if data is not None else Error.ACCESS
            parts.append(
                (error | self._alert(dev), dxl_id, data if data is not None else bytes(length))
            )
        if not parts:
            return
        total = 1 + sum(length + 4 for _, _, length in requests)
        first = by_id[requests[0][0]]
        delay = first.get("return_delay_time") * 2e-6
        if delay:
            time.sleep(delay)
        self._write_out(
            BROADCAST_ID,
            fast_status_packet(parts, total),
            sum(len(d) for _, _, d in parts),
            lambda: fast_status_packet(parts[:1]),
        )

    def _sync_write(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        if len(p) < 4:
            return
        address, length = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        body = p[4:]
        by_id = {d.id: d for d in devices}
        for k in range(0, len(body) - length, length + 1):
            dev = by_id.get(body[k])
            if dev is not None:
                error, runs = self._plan(dev, address, body[k + 1 : k + 1 + length])
                if not error:  # no status packet: an error is invisible to the host
                    self._commit(dev, runs)

    def _bulk_write(
        self, packet: Packet, targets: list[Device], broadcast: bool, devices: list[Device]
    ) -> None:
        if not self._broadcast_only(packet, targets, broadcast):
            return
        p = packet.params
        by_id = {d.id: d for d in devices}
        k = 0
        while k + 5 <= len(p):
            dxl_id, address, length = p[k], p[k + 1] | (p[k + 2] << 8), p[k + 3] | (p[k + 4] << 8)
            data = p[k + 5 : k + 5 + length]
            k += 5 + length
            dev = by_id.get(dxl_id)
            if dev is None or len(data) != length:
                continue
            error, runs = self._plan(dev, address, data)
            if not error:
                self._commit(dev, runs)

    _HANDLERS: dict[int, Callable[..., None]] = {
        Instruction.PING: _ping,
        Instruction.READ: _read,
        Instruction.WRITE: _write,
        Instruction.REG_WRITE: _reg_write,
        Instruction.ACTION: _action,
        Instruction.FACTORY_RESET: _factory_reset,
        Instruction.REBOOT: _reboot_instruction,
        Instruction.CLEAR: _clear,
        Instruction.SYNC_READ: _sync_read,
        Instruction.FAST_SYNC_READ: _sync_read,
        Instruction.SYNC_WRITE: _sync_write,
        Instruction.BULK_READ: _bulk_read,
        Instruction.FAST_BULK_READ: _bulk_read,
        Instruction.BULK_WRITE: _bulk_write,
    }
