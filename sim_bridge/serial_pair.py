"""A null-modem serial pair on two pseudo-terminals, at a UART's speed.

A flight controller's TELEM port and the companion's UART are two serial devices joined by
three wires. This joins two ptys the same way: what one side writes, the other reads, no
sooner than the wire would deliver it (10 bits per byte, 8N1, at ``baud``), so a flight over
it pays the serialisation time a real 921600-baud link does (a 60-byte setpoint: 0.65 ms).
Each side opens its path as a serial device (pyserial, pymavlink's ``serial:`` endpoints), as
it would a ``/dev/ttyTHS1``; the pty's line discipline is set raw.

The relay is an asyncio task on the two master ends; :class:`SerialPair` is its async context
manager (the constructor does no I/O; ``__aenter__`` opens, ``__aexit__`` closes and removes
the links).
"""

from __future__ import annotations

import asyncio
import errno
import json
import os
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

BITS_PER_BYTE = 10  # start + 8 data + stop


class SerialPairError(OSError):
    """A pty could not be opened or its link path made, named."""


@dataclass
class _Direction:
    """One direction of the wire: bytes read from ``src`` written to ``dst`` once the wire
    has carried them."""

    src: int
    dst: int
    pending: deque = field(default_factory=deque)  # (due monotonic s, bytes)
    wire_free_s: float = 0.0  # when the wire finishes the last byte queued
    bytes: int = 0
    dropped: int = 0


class SerialPair:
    """``async with SerialPair("/tmp/fc", "/tmp/companion", baud=921600) as sp:`` - the two
    paths are symlinks to the slave ends; ``sp.stats()`` gives the bytes carried each way."""

    def __init__(self, path_a: str | Path, path_b: str | Path, baud: int = 921600,
                 clock: Callable[[], float] = time.monotonic):
        if not baud > 0:
            raise ValueError(f"baud must be > 0, got {baud}")
        self.paths = (Path(path_a), Path(path_b))
        self.baud = int(baud)
        self.clock = clock
        self._fds: list[int] = []
        self._dirs: tuple[_Direction, _Direction] | None = None
        self._task: asyncio.Task | None = None
        self._wake = asyncio.Event()

    async def __aenter__(self) -> SerialPair:
        masters = []
        try:
            for p in self.paths:
                m, s = os.openpty()
                self._fds += [m, s]
                tty.setraw(s)
                os.set_blocking(m, False)
                if p.is_symlink() or p.exists():
                    p.unlink()
                p.symlink_to(os.ttyname(s))
                masters.append(m)
        except OSError as exc:
            self._close()
            raise SerialPairError(exc.errno, f"serial pair {self.paths[0]} <-> {self.paths[1]}: {exc.strerror}") from exc
        a, b = masters
        self._dirs = (_Direction(a, b), _Direction(b, a))
        loop = asyncio.get_running_loop()
        for d in self._dirs:
            loop.add_reader(d.src, self._on_readable, d)
        self._task = asyncio.create_task(self._deliver(), name="serial-pair")
        return self

    async def __aexit__(self, *exc) -> None:
        loop = asyncio.get_running_loop()
        if self._dirs is not None:
            for d in self._dirs:
                loop.remove_reader(d.src)
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
        self._close()

    def _close(self) -> None:
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds = []
        for p in self.paths:
            if p.is_symlink():
                p.unlink()

    def stats(self) -> dict:
        a, b = self._dirs if self._dirs is not None else (None, None)
        return {"baud": self.baud, "bytes_a_to_b": a.bytes if a else 0, "bytes_b_to_a": b.bytes if b else 0,
                "dropped_bytes": (a.dropped + b.dropped) if a else 0}

    # ------------------------------------------------------------------ relay
    def _on_readable(self, d: _Direction) -> None:
        try:
            data = os.read(d.src, 4096)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                return
            if exc.errno == errno.EIO:  # no process has the slave open: nothing to carry
                return
            raise
        if not data:
            return
        now = self.clock()
        # the wire carries bytes one after another from when it is free
        d.wire_free_s = max(d.wire_free_s, now) + len(data) * BITS_PER_BYTE / self.baud
        d.pending.append((d.wire_free_s, data))
        d.bytes += len(data)
        self._wake.set()

    async def _deliver(self) -> None:
        while True:
            now = self.clock()
            next_due = None
            for d in self._dirs:
                while d.pending and d.pending[0][0] <= now:
                    due, data = d.pending.popleft()
                    try:
                        n = os.write(d.dst, data)
                    except OSError as exc:
                        if exc.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EIO):
                            raise
                        # the pty's buffer is full (nobody reads that end): a UART would overrun
                        d.dropped += len(data)
                        continue
                    if n < len(data):
                        d.pending.appendleft((due, data[n:]))
                        break
                if d.pending:
                    due = d.pending[0][0]
                    next_due = due if next_due is None else min(next_due, due)
            self._wake.clear()
            timeout = None if next_due is None else max(0.0, next_due - self.clock())
            try:
                await asyncio.wait_for(self._wake.wait(), timeout)
            except TimeoutError:
                pass


async def serve(path_a: str, path_b: str, baud: int, stop: asyncio.Event | None = None) -> None:
    """Run a pair until ``stop`` is set (or forever)."""
    async with SerialPair(path_a, path_b, baud) as sp:
        print(f"serial pair: {path_a} <-> {path_b} at {baud} baud", flush=True)
        try:
            await (stop.wait() if stop is not None else asyncio.Event().wait())
        finally:
            print(f"serial pair: {json.dumps(sp.stats())}", flush=True)


def add_serial_pair_parser(sub) -> None:
    p = sub.add_parser("serial-pair", help="two pseudo-terminals joined like a UART null-modem",
                       description="Join two ptys like a null-modem UART at BAUD (8N1 wire time), each "
                                   "reachable at a path (a symlink to its slave end): a flight controller's "
                                   "TELEM port for one side, the companion's UART for the other. Runs until "
                                   "interrupted.")
    p.add_argument("path_a", help="symlink made for one end (e.g. /tmp/fc_telem2)")
    p.add_argument("path_b", help="symlink made for the other end (e.g. /tmp/companion_uart)")
    p.add_argument("--baud", type=int, default=921600, help="wire speed, bit/s (default 921600)")
    p.set_defaults(func=_serial_pair_cli)


def _serial_pair_cli(args) -> int:
    import sys

    from sim_bridge.stop_event import stop_on_signals

    if not args.baud > 0:
        print(f"error: --baud must be > 0, got {args.baud}", file=sys.stderr)
        return 2

    async def run() -> None:
        stop = stop_on_signals()
        await serve(args.path_a, args.path_b, args.baud, stop)

    try:
        asyncio.run(run())
    except SerialPairError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
