"""The emulator's transport: a Linux pseudo-terminal in raw mode at the bus's baud rate, the serve
loop (a background thread, or the foreground for ``softrigid emulate``) that parses the host's
packets and hands them to the instruction handlers, and the clock ticks between packets (the bus
watchdog; the physics in ``mode="realtime"``). A mixin of
:class:`~softrigid.hardware.emulator.Emulator`; see ``docs/hardware.md`` (the emulator).
"""

from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty
from typing import Any, TypeVar

from ..control_table import BAUD_RATES

_T = TypeVar("_T", bound="PtyTransport")


class PtyTransport:
    """The pty (``open``, ``port``, ``start``, ``stop``, a context manager) and the serve loop."""

    def open(self) -> str:
        """Create the pty (raw mode); returns the device path the host opens."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._master)
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        speed = getattr(termios, f"B{self.baudrate}")
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        return self.port

    @property
    def port(self) -> str:
        if self._slave < 0:
            raise RuntimeError("the emulator is not open; call open() or start()")
        return os.ttyname(self._slave)

    def start(self) -> str:
        """Open the pty and serve it from a background thread; returns the device path."""
        if self._master < 0:
            self.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self.serve_forever, name="dxl-emulator", daemon=True)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            # The thread must be gone before the descriptors are closed: a new pty may get the
            # same numbers, and a thread still running would read and write the new one's.
            self._thread.join(timeout=10.0)
            if self._thread.is_alive():
                raise RuntimeError("the emulator's thread did not stop")
            self._thread = None
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1

    def __enter__(self: _T) -> _T:
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Answer packets until :meth:`stop` (the foreground loop of ``softrigid emulate``)."""
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.005)
            if self._stop.is_set():
                return
            now = time.monotonic()
            with self._lock:
                self._check_watchdogs(now)
                if self.mode == "realtime":
                    self._advance(now - self._last_wall)
                self._last_wall = now
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            speed = self._host_speed()
            for packet in self._parser.feed(data):
                if self._stop.is_set():
                    return
                try:
                    self.handle(packet, speed)
                except Exception as err:  # keep serving; the host sees a missing reply
                    self.error = err

    def _host_speed(self) -> int | None:
        """The host's baud rate (None when the pty cannot tell)."""
        try:
            code = termios.tcgetattr(self._slave)[5]
        except termios.error:
            return None
        for rate in BAUD_RATES.values():
            if getattr(termios, f"B{rate}", None) == code:
                return rate
        return -1

    def _send(self, packet: bytes) -> None:
        """Write one status packet to the host (nothing if the pty is gone)."""
        try:
            os.write(self._master, packet)
        except OSError:
            pass
