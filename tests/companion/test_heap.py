"""companion/heap.py: what is alive at the freeze is out of the collector's reach for the block
and back in it after; cycles made during the block are still collected; the counts per
generation are the collector's own."""

from __future__ import annotations

import gc
import weakref

from companion.heap import frozen_heap


class _Node:
    def __init__(self):
        self.me = self  # a reference cycle: only the cyclic collector frees it


def test_the_heap_is_frozen_for_the_block_and_free_after():
    before = _Node()
    with frozen_heap() as heap:
        assert heap.objects > 1000 and gc.get_freeze_count() > 1000
        assert all(before is not o for o in gc.get_objects())  # frozen: not tracked by any generation
        gc.collect(0)
        assert heap.collections_since()["gen0"] >= 1
    assert gc.get_freeze_count() == 0
    assert any(before is o for o in gc.get_objects())


def test_cycles_made_in_the_block_are_still_collected():
    with frozen_heap() as heap:
        gen2 = heap.collections_since()["gen2"]
        refs = [weakref.ref(_Node()) for _ in range(1000)]
        gc.collect()
        assert all(r() is None for r in refs) and heap.collections_since()["gen2"] == gen2 + 1
