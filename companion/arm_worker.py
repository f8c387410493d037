"""The arm's bus cycles beside the control loop, not in it.

A bus cycle (sync write of the goal, fast sync read of the joints, a status poll at 5 Hz) takes
1-3 ms of waiting on the serial line at 1 Mbps: done in series it took most of a 4 ms control
period (companion compute p50 3.3-3.7 ms against real PX4, of which the controller is ~0.5 ms).
The worker runs those cycles on its own task: the control loop posts the newest goal and takes
whatever cycles completed since it last looked; it never waits on the bus. The joint reading it
flies on is then at most one bus cycle old (the joint estimator filters at 30 rad/s: a 4 ms age
is a small phase lag), and a slow bus reply costs the arm one cycle, not the vehicle a period.

Owned by the control loop (``async with ArmWorker(...) as w``): the task is cancelled and
awaited on exit, whatever ended the loop.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

import numpy as np

#: cycle(goal_q_rad, mission_t_s, autopilot_t_s) -> (reading or None, failure reason or None)
ArmCycle = Callable[[np.ndarray, float, float], Awaitable[tuple[object | None, str | None]]]


@dataclass(frozen=True)
class ArmResult:
    """One completed bus cycle: the goal it sent, the reading (None when the cycle failed)
    and why it failed (None: it did not)."""

    goal_q_rad: np.ndarray
    reading: object | None
    why: str | None


class ArmWorker:
    """Runs ``cycle`` for the newest posted goal, one cycle at a time, until closed."""

    def __init__(self, cycle: ArmCycle, max_results: int = 64):
        self._cycle = cycle
        self._goal: tuple[np.ndarray, float, float] | None = None
        self._wake = asyncio.Event()
        self._results: list[ArmResult] = []
        self._max = max_results
        self._task: asyncio.Task | None = None
        self.cycles = 0
        self.dropped = 0  # results not taken before the buffer filled (the loop stalled)
        self._surfaced = False

    async def __aenter__(self) -> ArmWorker:
        self._task = asyncio.create_task(self._run(), name="arm-worker")
        return self

    async def __aexit__(self, *exc) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
            except Exception:
                if not self._surfaced:  # never lost: raised here if take() did not raise it
                    raise
            finally:
                self._task = None

    def post(self, goal_q_rad: np.ndarray, mission_t_s: float, autopilot_t_s: float) -> None:
        """The goal the next cycle sends (a newer post replaces one not yet sent)."""
        self._goal = (goal_q_rad, mission_t_s, autopilot_t_s)
        self._wake.set()

    def take(self) -> list[ArmResult]:
        """The cycles completed since the last take, oldest first. An error that ended the
        worker (not a bus failure: those are results) is raised here, in the owner's task."""
        t = self._task
        if t is not None and t.done() and not t.cancelled() and t.exception() is not None:
            self._surfaced = True
            raise t.exception()
        out, self._results = self._results, []
        return out

    async def _run(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            goal = self._goal
            if goal is None:
                continue
            reading, why = await self._cycle(*goal)
            self.cycles += 1
            if len(self._results) >= self._max:
                self._results.pop(0)
                self.dropped += 1
            self._results.append(ArmResult(goal[0], reading, why))
