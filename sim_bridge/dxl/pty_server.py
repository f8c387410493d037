"""Serve a :class:`VirtualDxlBus` on a pseudo-terminal, with a stable symlink path.

Clients open the symlink as a serial port (pyserial, the ROBOTIS SDK, ...). The slave end is
set raw so bytes pass unchanged. Time: by default the servos advance on the injected clock
(monotonic wall time) before each instruction; in lockstep the plant calls
``bus.advance_to`` itself and passes ``clock=None``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import time
import tty
from collections.abc import Callable
from pathlib import Path

from arm_driver.protocol import StreamParser
from sim_bridge.dxl.bus import VirtualDxlBus

log = logging.getLogger(__name__)
#: the servo models are advanced this often between requests (real-time clock only)
ADVANCE_PERIOD_S = 0.005


class PtyDxlServer:
    def __init__(self, bus: VirtualDxlBus, link_path: str | Path,
                 clock: Callable[[], float] | None = time.monotonic):
        self.bus = bus
        self.link_path = Path(link_path)
        self.clock = clock
        self.parser = StreamParser()
        self._master: int | None = None
        self._slave: int | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._t0: float | None = None
        self._pending: set[asyncio.TimerHandle] = set()
        self._ticker: asyncio.Task | None = None

    async def __aenter__(self) -> PtyDxlServer:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        if self.link_path.is_symlink() or self.link_path.exists():
            if not self.link_path.is_symlink():
                raise FileExistsError(f"{self.link_path} exists and is not a symlink; refusing to replace it")
            self.link_path.unlink()
        self.link_path.parent.mkdir(parents=True, exist_ok=True)
        self.link_path.symlink_to(os.ttyname(self._slave))
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(self._master, self._on_readable)
        if self.clock is not None:
            self._t0 = self.clock()
            # the servos run on their own clock, not only when asked: after an idle bus the
            # reply must not wait for seconds of model catch-up (0.3 s idle made the official
            # SDK time out; a real XM430 answers within its return delay whatever came before)
            self._ticker = asyncio.create_task(self._tick(), name=f"dxl servos {self.link_path.name}")
        return self

    async def _tick(self) -> None:
        while True:
            await asyncio.sleep(ADVANCE_PERIOD_S)
            self.bus.advance_to(self.clock() - self._t0)

    async def __aexit__(self, *exc) -> None:
        if self._ticker is not None:
            self._ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._ticker
            self._ticker = None
        for h in self._pending:
            h.cancel()
        if self._master is not None:
            self._loop.remove_reader(self._master)
            os.close(self._master)
            os.close(self._slave)
            self._master = self._slave = None
        if self.link_path.is_symlink():
            self.link_path.unlink()

    @property
    def device(self) -> str:
        return os.ttyname(self._slave)

    def _on_readable(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no client has the slave open
            return
        if self.clock is not None:
            self.bus.advance_to(self.clock() - self._t0)
        for pkt in self.parser.feed(data):
            replies = self.bus.handle(pkt)
            if not replies:
                continue
            delay = self.bus.return_delay_s(pkt.dxl_id if pkt.dxl_id != 0xFE else min(self.bus.servos))
            payload = b"".join(replies)
            if delay <= 0:
                self._send(payload)
            else:
                h = self._loop.call_later(delay, self._send_later, payload)
                self._pending.add(h)

    def _send_later(self, payload: bytes) -> None:
        # forget the handles that have fired (kept only so that exit can cancel the rest): a
        # set of every reply's handle grew by two per control cycle, 120 MB in a 20-min soak
        self._pending = {h for h in self._pending if not h.cancelled() and h.when() > self._loop.time()}
        self._send(payload)

    def _send(self, payload: bytes) -> None:
        if self._master is None:
            return
        try:
            os.write(self._master, payload)
        except OSError as exc:
            log.warning("virtual dxl: write failed: %s", exc)
