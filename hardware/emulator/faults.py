"""Faults to inject into the emulated bus: dropped, corrupted, short and delayed status packets, a
device that stops answering, hardware error bits, a bus-watchdog trip and the encoder board's
magnet lost. :class:`Faults` counts what is pending; every status packet goes out through
:meth:`FaultInjection._write_out`. A mixin of :class:`~softrigid.hardware.emulator.Emulator`; see
``docs/hardware.md`` (the emulator).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from softrigid.envs.validation import check_number

from ..control_table import MAGNET_MISSING
from .devices import Servo

#: s, the longest delay of a status packet a fault takes: far beyond every timeout of the bus (the
#: SDK's reply timeouts are tens of ms, a patient one 0.2 s; torque off tries for 2 s), so any late
#: reply can be emulated; a device that does not answer at all is :meth:`FaultInjection.silence`
MAX_DELAY_S = 60.0


@dataclass
class Faults:
    """What goes wrong on the bus, counted in status packets (each is consumed as it is used)."""

    drop: int = 0  # status packets not sent
    corrupt: int = 0  # status packets with a wrong CRC
    short: int = 0  # status packets cut short, with a valid CRC (missing data)
    delay: float = 0.0  # s before every status packet
    late: int = 0  # status packets sent late (after late_delay), then on time again
    late_delay: float = 0.0  # s before each of those
    silent: set[int] = field(default_factory=set)  # ids that do not answer


class FaultInjection:
    """The fault methods of the emulator (each thread-safe) and the send path they act on."""

    def drop_next(self, n: int = 1) -> None:
        """The next ``n`` (an integer >= 0) status packets are not sent."""
        n = check_number("n", n, low=0, integer=True)
        with self._lock:
            self.faults.drop += n

    def corrupt_next(self, n: int = 1) -> None:
        """The next ``n`` (an integer >= 0) status packets go out with a wrong CRC."""
        n = check_number("n", n, low=0, integer=True)
        with self._lock:
            self.faults.corrupt += n

    def short_next(self, n: int = 1) -> None:
        """The next ``n`` (an integer >= 0) status packets with data are cut short."""
        n = check_number("n", n, low=0, integer=True)
        with self._lock:
            self.faults.short += n

    def set_delay(self, seconds: float) -> None:
        """Every status packet goes out ``seconds`` (0 to :data:`MAX_DELAY_S`) late."""
        seconds = check_number("delay", seconds, low=0, high=MAX_DELAY_S)
        with self._lock:
            self.faults.delay = seconds

    def delay_next(self, seconds: float, n: int = 1) -> None:
        """The next ``n`` status packets go out ``seconds`` (0 to :data:`MAX_DELAY_S`) late (on
        top of :meth:`set_delay`); the ones after them on time."""
        seconds = check_number("delay", seconds, low=0, high=MAX_DELAY_S)
        n = check_number("n", n, low=0, integer=True)
        with self._lock:
            self.faults.late += n
            self.faults.late_delay = float(seconds)

    def silence(self, dxl_id: int, silent: bool = True) -> None:
        """The device ``dxl_id`` stops answering (or answers again)."""
        with self._lock:
            (self.faults.silent.add if silent else self.faults.silent.discard)(dxl_id)

    def set_hardware_error(self, bits: int, dxl_id: int | None = None) -> None:
        """Raise hardware error bits on a servo (default: the first; e.g. overload 0x20): the alert
        bit in its status packets, and torque off when Shutdown (63) has one of the bits."""
        with self._lock:
            servo = self.motor if dxl_id is None else self.device(dxl_id)
            if not isinstance(servo, Servo):
                raise ValueError(f"ID {dxl_id} is not a servo")
            servo.set("hardware_error_status", bits)
            if bits & servo.get("shutdown"):
                servo.set("torque_enable", 0)
            self._refresh()

    def trip_watchdog(self, dxl_id: int | None = None) -> None:
        with self._lock:
            self._trip(self.motor if dxl_id is None else self.device(dxl_id))

    def lose_magnet(self, bits: int = MAGNET_MISSING) -> None:
        """The encoder board loses its magnet: status bits at 70, and its position goes stale
        (``lose_magnet(0)``: the magnet is back)."""
        with self._lock:
            if self.encoder is not None:
                self.encoder.set("magnet_status", bits)
                self._refresh()

    def _write_out(
        self, dxl_id: int, packet: bytes, data_bytes: int, rebuild: Callable[[], bytes]
    ) -> None:
        """Send one status packet through the faults."""
        f = self.faults
        if dxl_id in f.silent:
            return
        if f.drop > 0:
            f.drop -= 1
            return
        if f.short > 0 and data_bytes:
            f.short -= 1
            packet = rebuild()  # cut short but well formed (valid length and CRC)
        elif f.corrupt > 0:
            f.corrupt -= 1
            packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
        delay = f.delay
        if f.late > 0:
            f.late -= 1
            delay += f.late_delay
        if delay > 0 and self._stop.wait(delay):
            return  # stopped meanwhile
        self._send(packet)
