"""MAVLink impairment on the bridge's simulated clock: loss, delay with jitter, outage,
duplication and reordering, per direction. Decisions only (seeded); the bridge moves the bytes.

``decide(t, direction)`` returns the delays (s) after which copies of one message are delivered:
``[]`` drops it, ``[0.0]`` delivers it now, two entries duplicate it. Reordering holds a message
back by one control period plus jitter, so the next one overtakes it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.faults.schedule import FaultSchedule

MAVLINK_KINDS = ("mavlink_loss", "mavlink_delay", "mavlink_outage", "mavlink_duplicate", "mavlink_reorder")


@dataclass
class LinkFaultCounters:
    dropped_to_vehicle: int = 0
    dropped_from_vehicle: int = 0
    delayed: int = 0
    duplicated: int = 0
    reordered: int = 0


class LinkImpairment:
    def __init__(self, schedule: FaultSchedule, period_s: float):
        self.faults = [f for f in schedule.faults if f.kind in MAVLINK_KINDS]
        self.rng = np.random.default_rng(schedule.seed)
        self.period_s = period_s
        self.counters = LinkFaultCounters()

    def any_active(self, t: float) -> bool:
        return any(f.active(t) for f in self.faults)

    def outage(self, t: float) -> bool:
        return any(f.kind == "mavlink_outage" and f.active(t) for f in self.faults)

    def decide(self, t: float, direction: str) -> list[float]:
        active = [f for f in self.faults if f.active(t) and f.direction in ("both", direction)]
        if not active:
            return [0.0]
        delay = 0.0
        copies = 1
        for f in active:
            k = f.kind
            if k == "mavlink_outage" or (k == "mavlink_loss" and self.rng.random() * 100 < f["percent"]):
                if direction == "to_vehicle":
                    self.counters.dropped_to_vehicle += 1
                else:
                    self.counters.dropped_from_vehicle += 1
                return []
            if k == "mavlink_delay":
                delay += f["delay_s"] + (self.rng.random() * f["jitter_s"] if f["jitter_s"] > 0 else 0.0)
                self.counters.delayed += 1
            elif k == "mavlink_duplicate" and self.rng.random() * 100 < f["percent"]:
                copies += 1
                self.counters.duplicated += 1
            elif k == "mavlink_reorder" and self.rng.random() * 100 < f["percent"]:
                delay += self.period_s * (1.0 + self.rng.random())
                self.counters.reordered += 1
        return [delay] * copies
