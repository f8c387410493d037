"""Does the control loop fit this computer? Measured before arming, judged by a pure rule.

Two measurements, both before the vehicle is armed:

- **the CPU available** (:func:`available_cpu_share`): a short CPU-bound burst timed on the wall
  clock. On a free core it gets the whole core (1.0); under a kernel CPU quota (a cgroup's CFS
  bandwidth: a container, ``systemd``'s ``CPUQuota=``) or beside a busy process, the share the
  kernel gives it.
- **the loop's need** (:class:`ProbeMemory`, :func:`probe_step`): while the companion streams idle
  setpoints and the arm holds its start pose, every cycle also runs the whole control cycle on
  the live state, dry (its setpoint is not sent, its memory is thrown away), and posts the arm's
  goal, as in flight. Over ``probe_s`` of autopilot time the probe counts the cycles the loop
  kept up with and the process's CPU time (every thread: the MAVLink reader, the arm bus, the
  flight log).

:func:`judge` then says whether the configured rate fits: the loop kept its rate (at least
``MIN_RATE_SHARE`` of the configured cycles) and its CPU share is at most ``max_load`` of what
is available. A loop that does not fit is flown at ``fallback_rate_hz`` when the config names
one (its gains validated at that rate), or refused before arming with the figures measured.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

#: the loop keeps its rate when it ran at least this share of the configured cycles
MIN_RATE_SHARE = 0.95
#: CPU time the availability burst uses (s): long enough to span many CFS periods (4-100 ms)
BURST_CPU_S = 0.05
#: the burst gives up after this wall time (s): a share below BURST_CPU_S / this reads as 0
BURST_WALL_MAX_S = 2.0


@dataclass(frozen=True)
class BudgetParams:
    """The config's ``budget`` section. ``fallback_rate_hz``: the rate flown when the configured
    one does not fit (None: refuse); ``max_load``: the share of the available CPU the loop may
    take (headroom for the rest of the computer and for bursts); ``probe_s``: the probe's
    length in autopilot seconds; ``enabled``: false skips the check (a bench machine)."""

    enabled: bool = True
    fallback_rate_hz: float | None = None
    max_load: float = 0.8
    probe_s: float = 1.0


def available_cpu_share(cpu_clock: Callable[[], float] = time.process_time,
                        wall_clock: Callable[[], float] = time.perf_counter) -> float:
    """The share of one core this thread gets now: ``BURST_CPU_S`` of CPU over the wall time it
    took (blocks for that wall time: call it before the flight, never in the loop)."""
    c0, w0 = cpu_clock(), wall_clock()
    x = 0
    while cpu_clock() - c0 < BURST_CPU_S and wall_clock() - w0 < BURST_WALL_MAX_S:
        for i in range(2000):
            x ^= i * i
    return min(1.0, (cpu_clock() - c0) / max(wall_clock() - w0, 1e-9))


@dataclass(frozen=True)
class ProbeMemory:
    """The probe so far: at its first cycle the autopilot, wall and CPU clocks (s); cycles run;
    each dry cycle's compute (ms); the last cycle's clocks."""

    t0_ap_s: float | None = None
    t0_wall_s: float = 0.0
    t0_cpu_s: float = 0.0
    cycles: int = 0
    compute_ms: tuple[float, ...] = ()
    t_ap_s: float = 0.0
    t_wall_s: float = 0.0
    t_cpu_s: float = 0.0


def probe_step(mem: ProbeMemory, t_ap_s: float, t_wall_s: float, t_cpu_s: float, compute_ms: float) -> ProbeMemory:
    """One dry cycle at autopilot time ``t_ap_s``; the wall and process-CPU clocks read then."""
    if mem.t0_ap_s is None:  # the first cycle only starts the clocks
        return ProbeMemory(t_ap_s, t_wall_s, t_cpu_s, 0, (), t_ap_s, t_wall_s, t_cpu_s)
    return replace(mem, cycles=mem.cycles + 1, compute_ms=mem.compute_ms + (compute_ms,),
                   t_ap_s=t_ap_s, t_wall_s=t_wall_s, t_cpu_s=t_cpu_s)


def probe_done(mem: ProbeMemory, params: BudgetParams) -> bool:
    return mem.t0_ap_s is not None and mem.t_ap_s - mem.t0_ap_s >= params.probe_s


@dataclass(frozen=True)
class Headroom:
    """The verdict. ``rate_hz``: cycles per autopilot second the loop kept; ``cpu_share``: the
    process's CPU over the probe's wall time (of one core); ``available_share``: the burst's
    measure; ``compute_ms_p50``: one dry cycle's compute, median."""

    fits: bool
    rate_hz: float
    configured_rate_hz: float
    cpu_share: float
    available_share: float
    compute_ms_p50: float
    max_load: float

    def describe(self) -> str:
        return (f"at {self.configured_rate_hz:g} Hz the loop ran {self.rate_hz:.0f} Hz using "
                f"{100 * self.cpu_share:.0f} % of a core (one cycle's compute {self.compute_ms_p50:.2f} ms, "
                f"median) with {100 * self.available_share:.0f} % of a core available; it may use "
                f"{100 * self.max_load:.0f} % of that ({100 * self.max_load * self.available_share:.0f} % of a core)")

    def as_dict(self) -> dict:
        return {"fits": self.fits, "rate_hz": round(self.rate_hz, 1), "configured_rate_hz": self.configured_rate_hz,
                "cpu_share": round(self.cpu_share, 3), "available_share": round(self.available_share, 3),
                "compute_ms_p50": round(self.compute_ms_p50, 3), "max_load": self.max_load}


def judge(mem: ProbeMemory, rate_hz: float, available_share: float, params: BudgetParams) -> Headroom:
    """The rule of the module docstring, on a finished probe."""
    span_ap = mem.t_ap_s - (mem.t0_ap_s or 0.0)
    span_wall = mem.t_wall_s - mem.t0_wall_s
    kept = mem.cycles / span_ap if span_ap > 0 else 0.0
    share = (mem.t_cpu_s - mem.t0_cpu_s) / span_wall if span_wall > 0 else 1.0
    fits = kept >= MIN_RATE_SHARE * rate_hz and share <= params.max_load * available_share
    p50 = statistics.median(mem.compute_ms) if mem.compute_ms else 0.0
    return Headroom(fits, kept, rate_hz, share, available_share, p50, params.max_load)
