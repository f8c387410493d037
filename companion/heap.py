"""The flight's garbage-collection policy: the heap built before the flight frozen out of the
collector's reach.

CPython's cyclic collector runs a full (generation 2) collection every so often, and a full
collection walks every object the process holds: pymavlink's dialect, numpy, pyarrow, the
vehicle model, a few hundred thousand objects. Measured in a flight against the emulated
bridge: two full collections, one of them 42.5 ms, ten control periods at 250 Hz with no
setpoint computed. ``gc.freeze()`` after the set-up moves everything alive then into a
permanent generation the collector no longer walks; what the flight allocates is still
collected, young generations as before, and a full collection walks only that (none happened
in the same flight). https://docs.python.org/3/library/gc.html#gc.freeze
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator
from dataclasses import dataclass


@dataclass(frozen=True)
class FrozenHeap:
    """``objects``: how many were frozen; ``collections_before``: the collector's count per
    generation (0, 1, 2) when they were."""

    objects: int
    collections_before: tuple[int, ...]

    def collections_since(self) -> dict[str, int]:
        """Collections per generation since the freeze: ``{"gen0": n, "gen1": n, "gen2": n}``."""
        now = [g["collections"] for g in gc.get_stats()]
        return {f"gen{k}": now[k] - self.collections_before[k] for k in range(len(now))}


@contextlib.contextmanager
def frozen_heap() -> Iterator[FrozenHeap]:
    """Collect once, then freeze what is alive for the block; unfrozen after it, so a process
    that flies again (a test) can free it. Enter it before the vehicle is armed: the one
    collection takes tens of milliseconds."""
    gc.collect()
    gc.freeze()
    try:
        yield FrozenHeap(gc.get_freeze_count(), tuple(g["collections"] for g in gc.get_stats()))
    finally:
        gc.unfreeze()
