"""Flight log written as the flight goes, and loop statistics in bounded memory.

A 30-minute flight at 250 Hz is 450 000 cycles: kept in lists, its rows and timings would grow
the companion by hundreds of MB. Rows go to disk as they are produced (a Parquet row group per
1000 cycles, so a crash loses at most 4 s); timings go into fixed-bin histograms.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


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


class ParquetFlightLog:
    """The flight log as one Parquet file: a column per logged quantity, a row per control
    cycle, row groups of ``batch_rows`` written as the flight goes (a crash loses at most one
    batch), and the flight's metadata (config hash, git revision, vehicle, controller,
    mission, ...) in the file's key-value metadata under ``companion.*``.

    Why Parquet and not MCAP: the log is a table of numbers at one rate, read back as columns
    (pandas ``read_parquet``, polars, DuckDB, PlotJuggler's Parquet loader); Parquet stores
    exactly that, compressed per column, with a schema. MCAP suits many timestamped message
    streams at mixed rates (ROS / Foxglove); here it would add a message schema for what is a
    table. ``scripts/parquet_to_csv`` style conversion is one pandas call.
    """

    def __init__(self, path: str | Path, columns: tuple[str, ...], text_columns: tuple[str, ...] = (),
                 metadata: dict | None = None, batch_rows: int = 1000):
        self.path = Path(path)
        self.columns = columns
        self.text_idx = {columns.index(c) for c in text_columns}
        if self.text_idx and max(self.text_idx) >= len(self.text_idx) + min(self.text_idx):
            raise ValueError("text columns must be next to each other")
        self._t0 = min(self.text_idx) if self.text_idx else 0
        self._t1 = self._t0 + len(self.text_idx)
        self.metadata = dict(metadata or {})
        self.batch_rows = batch_rows
        self.rows = 0
        self._batch: list[list] = []  # rows as given; columns are built once per batch
        self._writer = None
        self._schema = None

    def __enter__(self) -> ParquetFlightLog:
        import json

        import pyarrow as pa
        import pyarrow.parquet as pq

        fields = [pa.field(self.columns[i], pa.string() if i in self.text_idx else pa.float64())
                  for i in range(len(self.columns))]
        meta = {f"companion.{k}": (v if isinstance(v, str) else json.dumps(v)) for k, v in self.metadata.items()}
        self._schema = pa.schema(fields, metadata=meta)
        # no per-row-group statistics: they are footer metadata held in memory until close (12 MB
        # per 300k cycles measured), and nothing here needs predicate push-down
        self._writer = pq.ParquetWriter(self.path, self._schema, compression="zstd", compression_level=1,
                                        write_statistics=False)
        return self

    def write(self, row: list) -> None:
        """Per cycle: a length check and a list append (the columns are built per batch)."""
        if len(row) != len(self.columns):
            raise ValueError(f"flight log row has {len(row)} values for {len(self.columns)} columns")
        self._batch.append(row)
        self.rows += 1
        if len(self._batch) >= self.batch_rows:
            self._flush()

    def _flush(self) -> None:
        import pyarrow as pa

        if not self._batch:
            return
        a, b = self._t0, self._t1
        # one C-level conversion for all numbers of the batch
        num = np.array([r[:a] + r[b:] for r in self._batch] if b > a else self._batch, dtype=np.float64)
        num = np.ascontiguousarray(num.T)  # a column per row: Arrow wraps each without copying
        arrays = []
        for i in range(len(self.columns)):
            if a <= i < b:
                arrays.append(pa.array([r[i] for r in self._batch], type=pa.string()))
            else:
                arrays.append(pa.array(num[i if i < a else i - (b - a)]))
        self._writer.write_table(pa.Table.from_arrays(arrays, schema=self._schema))
        self._batch = []

    def __exit__(self, *exc) -> None:
        if self._writer is not None:
            self._flush()
            self._writer.close()
            self._writer = None


def columns_of_table(t) -> dict[str, np.ndarray]:
    """A pyarrow.Table -> one numpy array per column (strings as a numpy string array)."""
    out = {}
    for name in t.column_names:
        col = t.column(name)
        out[name] = np.array(col.to_pylist()) if str(col.type) == "string" else col.to_numpy()
    return out


def read_flight_log(path: str | Path, columns: tuple[str, ...] | None = None
                    ) -> tuple[dict[str, np.ndarray], dict]:
    """(columns, metadata) of a Parquet flight log, all columns or only ``columns`` (a
    30-minute log is 450 000 rows: read what is needed); metadata values decoded from JSON."""
    import json

    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)  # the footer is parsed once, for the check and the read
    if columns is not None:
        missing = [c for c in columns if c not in pf.schema_arrow.names]
        if missing:
            raise ValueError(f"{path}: no column {', '.join(missing)} in the flight log")
    t = pf.read(columns=list(columns) if columns is not None else None, use_threads=False)
    meta = {}
    for k, v in (t.schema.metadata or {}).items():
        k, v = k.decode(), v.decode()
        if k.startswith("companion."):
            try:
                meta[k[len("companion."):]] = json.loads(v)
            except json.JSONDecodeError:
                meta[k[len("companion."):]] = v
    return columns_of_table(t), meta
