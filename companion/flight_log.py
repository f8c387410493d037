"""Flight log written as the flight goes, and loop statistics in bounded memory.

A 30-minute flight at 250 Hz is 450 000 cycles: kept in lists, its rows and timings would grow
the companion by hundreds of MB. Rows go to disk as they are produced (flushed every second of
cycles, so a crash loses at most that); timings go into fixed-bin histograms.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


class FlightLogWriter:
    """CSV rows, header first; ``rows`` counts what was written."""

    def __init__(self, path: str | Path, columns: tuple[str, ...], flush_every: int = 250):
        self.path = Path(path)
        self.columns = columns
        self.flush_every = flush_every
        self.rows = 0
        self._file = None
        self._w = None

    def __enter__(self) -> FlightLogWriter:
        self._file = self.path.open("w", newline="")
        self._w = csv.writer(self._file)
        self._w.writerow(self.columns)
        return self

    def __exit__(self, *exc) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def write(self, row: list) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"flight log row has {len(row)} values for {len(self.columns)} columns")
        self._w.writerow([v if isinstance(v, str) else f"{v:.7g}" for v in row])
        self.rows += 1
        if self.rows % self.flush_every == 0:
            self._file.flush()


class Histogram:
    """Counts of values (ms) in ``bin_ms`` bins from 0 to ``max_ms`` (overflow in the last bin);
    percentiles to one bin, exact mean and max."""

    def __init__(self, bin_ms: float = 0.01, max_ms: float = 500.0):
        self.bin_ms = bin_ms
        self.counts = np.zeros(int(max_ms / bin_ms) + 1, dtype=np.int64)
        self.n = 0
        self.total = 0.0
        self.max = 0.0

    def add(self, v_ms: float) -> None:
        i = min(len(self.counts) - 1, max(0, int(v_ms / self.bin_ms)))
        self.counts[i] += 1
        self.n += 1
        self.total += v_ms
        self.max = max(self.max, v_ms)

    @property
    def mean(self) -> float:
        return self.total / self.n if self.n else 0.0

    def percentile(self, q: float) -> float:
        if self.n == 0:
            return 0.0
        c = np.cumsum(self.counts)
        i = int(np.searchsorted(c, q / 100.0 * self.n))
        return (min(i, len(self.counts) - 1) + 0.5) * self.bin_ms

    def jitter_percentile(self, q: float) -> float:
        """Percentile of |value - median|."""
        if self.n == 0:
            return 0.0
        centres = (np.arange(len(self.counts)) + 0.5) * self.bin_ms
        dev = np.abs(centres - self.percentile(50))
        order = np.argsort(dev)
        c = np.cumsum(self.counts[order])
        i = int(np.searchsorted(c, q / 100.0 * self.n))
        return float(dev[order[min(i, len(order) - 1)]])
