"""Byte transports for the Dynamixel bus: a real serial port (pyserial) driven by asyncio.

A transport moves bytes and nothing else: framing, CRC and timeouts live in
:mod:`arm_driver.protocol` and :mod:`arm_driver.bus`. Constructors do no I/O; ``async with``
opens and closes.
"""

from __future__ import annotations

import asyncio
import logging
import os
from pathlib import Path
from typing import Protocol

import serial

log = logging.getLogger(__name__)


class TransportError(IOError):
    """The port could not be opened, or failed while open."""


class Transport(Protocol):
    async def __aenter__(self) -> Transport: ...
    async def __aexit__(self, *exc) -> None: ...
    def write(self, data: bytes) -> None: ...
    async def read_some(self, timeout_s: float) -> bytes:
        """Bytes received so far, waiting at most ``timeout_s`` for the first; b"" on timeout."""
        ...
    def discard_input(self) -> None: ...


def ftdi_latency_timer_ms(port: str) -> int | None:
    """The FTDI latency timer of ``port`` (e.g. /dev/ttyUSB0) from sysfs, or None when the
    port is not an FTDI USB-serial device (a pty, a CDC-ACM port)."""
    try:
        name = Path(os.path.realpath(port)).name
        p = Path("/sys/bus/usb-serial/devices") / name / "latency_timer"
        return int(p.read_text().strip())
    except (OSError, ValueError):
        return None


class SerialTransport:
    """Serial port (U2D2 in flight, the bridge's pty in SITL), 8N1, non-blocking reads fed by
    the event loop's reader callback."""

    def __init__(self, port: str, baudrate: int = 1_000_000):
        self.port = port
        self.baudrate = baudrate
        self._ser: serial.Serial | None = None
        self._buf = bytearray()
        self._event: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.latency_timer_ms: int | None = None

    async def __aenter__(self) -> SerialTransport:
        try:
            self._ser = serial.Serial(self.port, self.baudrate, timeout=0, write_timeout=0.1)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise TransportError(f"cannot open serial port {self.port}: {exc}") from exc
        try:
            self._ser.set_low_latency_mode(True)
        except (OSError, ValueError, AttributeError):
            pass  # ptys and some drivers do not support ASYNC_LOW_LATENCY
        self.latency_timer_ms = ftdi_latency_timer_ms(self.port)
        if self.latency_timer_ms is not None and self.latency_timer_ms > 2:
            log.warning(
                "%s: FTDI latency_timer is %d ms; replies wait that long in the adapter and the "
                "arm loop is capped near %d Hz. Run scripts/set_latency_timer.sh or install "
                "scripts/99-u2d2.rules", self.port, self.latency_timer_ms,
                int(1000 / (2 * self.latency_timer_ms)),
            )
        self._loop = asyncio.get_running_loop()
        self._event = asyncio.Event()
        self._loop.add_reader(self._ser.fileno(), self._on_readable)
        return self

    async def __aexit__(self, *exc) -> None:
        if self._ser is not None:
            if self._loop is not None:
                self._loop.remove_reader(self._ser.fileno())
            self._ser.close()
            self._ser = None

    def _on_readable(self) -> None:
        try:
            data = os.read(self._ser.fileno(), 4096)
        except BlockingIOError:
            return
        except OSError as exc:
            log.error("%s: read failed: %s", self.port, exc)
            return
        if data:
            self._buf += data
            self._event.set()

    def write(self, data: bytes) -> None:
        if self._ser is None:
            raise TransportError(f"{self.port}: not open")
        try:
            os.write(self._ser.fileno(), data)
        except OSError as exc:
            raise TransportError(f"{self.port}: write failed: {exc}") from exc

    async def read_some(self, timeout_s: float) -> bytes:
        if not self._buf:
            self._event.clear()
            # the timeout sets the event too: woken with nothing received is the timeout. Not
            # asyncio.wait_for, which makes a task per read (two or more a bus cycle) and before
            # Python 3.12 can swallow a cancellation
            h = asyncio.get_running_loop().call_later(max(0.0, timeout_s), self._event.set)
            try:
                await self._event.wait()
            finally:
                h.cancel()
            if not self._buf:
                return b""
        data = bytes(self._buf)
        self._buf.clear()
        return data

    def discard_input(self) -> None:
        self._buf.clear()
