"""The one way the simulator's long-running commands stop: SIGINT or SIGTERM sets an event the
command's main task awaits, so every ``async with`` unwinds (ports closed, logs flushed) instead
of the process dying mid-write. Any other signal a command answers goes through
:func:`call_on_signal` here too, so the signals a process reacts to are in one file."""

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


def call_on_signal(sig: int, fn) -> None:
    """``fn()`` on ``sig`` (e.g. SIGUSR1: ``sim-bridge physics --faults-start signal``), in the
    running loop; call from inside it."""
    asyncio.get_running_loop().add_signal_handler(sig, fn)
