"""The arm worker: bus cycles beside the loop, newest goal first, results in order, errors
surfaced to the owner, the task gone on exit."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from companion.arm_worker import ArmWorker

pytestmark = pytest.mark.asyncio


async def test_the_loop_never_waits_on_a_slow_bus_and_the_newest_goal_is_sent():
    sent = []

    async def cycle(q, tm, t):
        sent.append(float(q[0]))
        await asyncio.sleep(0.02)  # a bus cycle 5x longer than a 4 ms control period
        return ("reading", q[0]), None

    async with ArmWorker(cycle) as w:
        loop = asyncio.get_running_loop()
        took = []
        for k in range(10):  # ten 4 ms control cycles
            t0 = loop.time()
            w.post(np.array([float(k)]), 0.004 * k, 0.004 * k)
            took += w.take()
            assert loop.time() - t0 < 0.004  # posting and taking never wait on the bus
            await asyncio.sleep(0.004)
        await asyncio.sleep(0.05)
        took += w.take()
    # the bus ran about 40 ms / 20 ms cycles; each sent the newest goal posted before it began
    assert 2 <= len(sent) <= 4 and sent[0] == 0.0
    assert sent == sorted(sent) and sent[-1] >= 5.0
    assert [r.reading[1] for r in took] == sent  # every completed cycle reported once, in order
    assert all(r.why is None for r in took)


async def test_a_failed_cycle_is_a_result_and_an_unexpected_error_reaches_the_owner():
    calls = []

    async def cycle(q, tm, t):
        calls.append(q)
        if len(calls) == 1:
            return None, "DxlError: no reply"
        raise RuntimeError("driver bug")

    async with ArmWorker(cycle) as w:
        w.post(np.zeros(4), 0.0, 0.0)
        await asyncio.sleep(0.01)
        r = w.take()
        assert len(r) == 1 and r[0].reading is None and r[0].why == "DxlError: no reply"
        w.post(np.zeros(4), 0.0, 0.0)
        await asyncio.sleep(0.01)
        with pytest.raises(RuntimeError, match="driver bug"):
            w.take()


async def test_exit_cancels_a_cycle_in_flight():
    started = asyncio.Event()

    async def cycle(q, tm, t):
        started.set()
        await asyncio.sleep(10.0)
        return None, None

    async with ArmWorker(cycle) as w:
        w.post(np.zeros(4), 0.0, 0.0)
        await asyncio.wait_for(started.wait(), 1.0)
        task = w._task
    assert task.done() and task.cancelled()
