"""The one way the simulator's long-running commands stop: SIGINT or SIGTERM sets an event the
command's main task awaits, so every ``async with`` unwinds (ports closed, logs flushed) instead
of the process dying mid-write."""

from __future__ import annotations

import asyncio
import signal


def stop_on_signals() -> asyncio.Event:
    """An event set by SIGINT or SIGTERM; call from inside the running loop."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    return stop
