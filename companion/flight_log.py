"""Flight log written as the flight goes, and loop statistics in bounded memory.

A 30-minute flight at 250 Hz is 450 000 cycles: kept in lists, its rows and timings would grow
the companion by hundreds of MB. Rows go to disk as they are produced (a batch per 250 cycles,
so a crash loses at most 1 s; Parquet row groups of 1000); timings go into fixed-bin histograms.

A Parquet file is readable only once its footer is written, at close: a companion killed in
the air (SIGKILL, a power cut, the out-of-memory killer) would leave a file nothing opens. So
each batch also goes to a journal beside it (``flight_log.parquet.journal``, an Arrow IPC
stream: every batch a self-delimited message, readable up to the last complete one), and the
journal is removed once the Parquet file is closed. :func:`read_flight_log` reads the journal
where the Parquet file has no footer.
"""

from __future__ import annotations

import queue
import threading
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


class LogWriterError(RuntimeError):
    """The flight log's writer thread failed (disk full, file removed): named with the file."""


class ParquetFlightLog:
    """The flight log as one Parquet file: a column per logged quantity, a row per control
    cycle, batches of ``batch_rows`` handed to a writer thread as the flight goes and gathered
    into row groups of at least ``row_group_rows`` (a crash loses at most one
    batch), and the flight's metadata (config hash, git revision, vehicle, controller,
    mission, ...) in the file's key-value metadata under ``companion.*``.

    Nothing slow runs on the caller's (the control loop's) thread: ``write`` copies the row's
    numbers into a preallocated ``(batch_rows, n_numeric)`` float64 buffer (a few us); a full
    buffer is handed to a writer thread, which wraps it as Arrow arrays (no copy) and writes
    the compressed row group (pyarrow releases the GIL while it compresses and writes).
    pyarrow's first-call costs (measured 320 ms for the first ``pa.array`` + ``write_table``
    in a fresh process: 80 control periods at 250 Hz) are paid in ``__enter__``, before the
    flight, by writing one dummy row group to memory. The hand-over queue is bounded
    (``max_pending_batches``): if the disk cannot keep up, a batch is dropped and counted in
    ``rows_dropped`` rather than the loop blocking or memory growing. Every batch is also
    appended to the journal (:func:`journal_path`), flushed to the OS at once, and the journal
    is removed after a clean close.

    Why Parquet and not MCAP: the log is a table of numbers at one rate, read back as columns
    (pandas ``read_parquet``, polars, DuckDB, PlotJuggler's Parquet loader); Parquet stores
    exactly that, compressed per column, with a schema. MCAP suits many timestamped message
    streams at mixed rates (ROS / Foxglove); here it would add a message schema for what is a
    table.
    """

    def __init__(self, path: str | Path, columns: tuple[str, ...], text_columns: tuple[str, ...] = (),
                 metadata: dict | None = None, batch_rows: int = 250, max_pending_batches: int = 64,
                 row_group_rows: int = 1000):
        self.path = Path(path)
        self.columns = columns
        self.text_idx = {columns.index(c) for c in text_columns}
        if self.text_idx and max(self.text_idx) >= len(self.text_idx) + min(self.text_idx):
            raise ValueError("text columns must be next to each other")
        if batch_rows < 1 or max_pending_batches < 1:
            raise ValueError(f"batch_rows ({batch_rows}) and max_pending_batches ({max_pending_batches}) must be >= 1")
        self._t0 = min(self.text_idx) if self.text_idx else 0
        self._t1 = self._t0 + len(self.text_idx)
        self.metadata = dict(metadata or {})
        self.batch_rows = batch_rows
        self.row_group_rows = row_group_rows
        self.max_pending_batches = max_pending_batches
        self.rows = 0  # rows given to write()
        self.rows_written = 0  # rows on disk, in the journal (writer thread); all in the Parquet file once closed
        self.rows_dropped = 0  # rows of batches dropped because the queue was full
        self._n_num = len(columns) - len(self.text_idx)
        self._num = None
        self._text: list[list] = []
        self._k = 0
        self._queue = None
        self._thread = None
        self._error: BaseException | None = None
        self._writer = None
        self._journal = None
        self._journal_sink = None
        self._schema = None

    def __enter__(self) -> ParquetFlightLog:
        import json

        import pyarrow as pa
        import pyarrow.parquet as pq

        fields = [pa.field(self.columns[i], pa.string() if i in self.text_idx else pa.float64())
                  for i in range(len(self.columns))]
        meta = {f"companion.{k}": (v if isinstance(v, str) else json.dumps(v)) for k, v in self.metadata.items()}
        self._schema = pa.schema(fields, metadata=meta)
        # pay pyarrow's first-call costs now: one row group of the same schema, to memory
        warm = self._table(np.zeros((self._n_num, 1)), [[""] for _ in self.text_idx])
        with pq.ParquetWriter(pa.BufferOutputStream(), self._schema, compression="zstd",
                              compression_level=1, write_statistics=False) as w:
            w.write_table(warm)
        # no per-row-group statistics: they are footer metadata held in memory until close (12 MB
        # per 300k cycles measured), and nothing here needs predicate push-down
        self._writer = pq.ParquetWriter(self.path, self._schema, compression="zstd", compression_level=1,
                                        write_statistics=False)
        self._journal_sink = pa.OSFile(str(journal_path(self.path)), "wb")
        self._journal = pa.ipc.new_stream(self._journal_sink, self._schema,
                                          options=pa.ipc.IpcWriteOptions(compression="zstd"))
        # the schema on disk now (Arrow writes it with the first batch): a journal killed before
        # its first full batch reads as an empty log with its columns
        self._journal.write_batch(pa.RecordBatch.from_pylist([], schema=self._schema))
        self._journal_sink.flush()
        self._num = np.empty((self.batch_rows, self._n_num))
        self._text = [[] for _ in self.text_idx]
        self._k = 0
        self._queue = queue.Queue(maxsize=self.max_pending_batches)
        self._thread = threading.Thread(target=self._drain, name=f"flight-log {self.path.name}", daemon=True)
        self._thread.start()
        return self

    def write(self, row: list) -> None:
        """Per cycle: a length check and a copy of the numbers into the batch buffer."""
        if len(row) != len(self.columns):
            raise ValueError(f"flight log row has {len(row)} values for {len(self.columns)} columns")
        if self._error is not None:
            raise LogWriterError(f"{self.path}: the log writer failed: {self._error!r}") from self._error
        a, b = self._t0, self._t1
        if b > a:
            self._num[self._k, :a] = row[:a]
            self._num[self._k, a:] = row[b:]
            for j in range(b - a):
                self._text[j].append(row[a + j])
        else:
            self._num[self._k] = row
        self._k += 1
        self.rows += 1
        if self._k == self.batch_rows:
            self._hand_over()

    def _hand_over(self) -> None:
        if self._k == 0:
            return
        batch = (self._num[:self._k], self._text)
        try:
            self._queue.put_nowait(batch)
        except queue.Full:  # the disk is behind by max_pending_batches: drop, never block the loop
            self.rows_dropped += self._k
        self._num = np.empty((self.batch_rows, self._n_num))
        self._text = [[] for _ in self.text_idx]
        self._k = 0

    def _table(self, num_rows_by_col: np.ndarray, text: list[list]):
        import pyarrow as pa

        a, b = self._t0, self._t1
        arrays = []
        for i in range(len(self.columns)):
            if a <= i < b:
                arrays.append(pa.array(text[i - a], type=pa.string()))
            else:
                arrays.append(pa.array(num_rows_by_col[i if i < a else i - (b - a)]))
        return pa.Table.from_arrays(arrays, schema=self._schema)

    def _drain(self) -> None:
        """Writer thread: each batch to the journal at once, and to the Parquet file in row
        groups of at least ``row_group_rows``, until the None sentinel."""
        pending: list = []
        n_pending = 0
        while True:
            batch = self._queue.get()
            try:
                if batch is None:
                    if pending:
                        self._writer.write_table(pa_concat(pending))
                    return
                num, text = batch
                table = self._table(np.ascontiguousarray(num.T), text)
                self._journal.write_table(table)  # first: what a kill leaves readable
                self._journal_sink.flush()
                self.rows_written += len(num)
                pending.append(table)
                n_pending += len(num)
                if n_pending >= self.row_group_rows:
                    self._writer.write_table(pa_concat(pending))
                    pending, n_pending = [], 0
            except Exception as exc:  # kept and raised on the caller's thread at the next write
                self._error = exc
                return

    def __exit__(self, *exc) -> None:
        if self._writer is None:
            return
        self._hand_over()
        while self._thread.is_alive():  # the sentinel goes after every batch: all are written
            try:
                self._queue.put(None, timeout=0.1)
                break
            except queue.Full:  # the thread may have failed with the queue full: check again
                continue
        self._thread.join()
        self._writer.close()
        self._writer = None
        self._journal.close()
        self._journal_sink.close()
        if self._error is None:  # the Parquet file is whole: the journal has done its work
            journal_path(self.path).unlink(missing_ok=True)
        if self._error is not None and exc[0] is None:
            raise LogWriterError(f"{self.path}: the log writer failed: {self._error!r}") from self._error


def pa_concat(tables: list):
    """One table of ``tables`` (one row group), without a copy for a single table."""
    import pyarrow as pa

    return tables[0] if len(tables) == 1 else pa.concat_tables(tables)


def journal_path(path: str | Path) -> Path:
    """The journal beside a flight log (``flight_log.parquet`` -> ``flight_log.parquet.journal``)."""
    p = Path(path)
    return p.with_name(p.name + ".journal")


def _read_journal(path: Path):
    """The complete batches of a journal (a truncated last message, where the writer was
    killed, is left out) as one pyarrow.Table with the log's schema and metadata."""
    import pyarrow as pa

    batches = []
    with pa.OSFile(str(path), "rb") as f:
        reader = pa.ipc.open_stream(f)
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError):  # the batch being written when the process died
                break
        return pa.Table.from_batches(batches, schema=reader.schema)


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
    30-minute log is 450 000 rows: read what is needed); metadata values decoded from JSON.
    A log whose writer never closed it (the companion killed) is read from its journal, up to
    the last complete batch; ``meta["recovered_from_journal"]`` then says so. Raises
    ``ValueError`` naming the file for a log neither file can give."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    recovered = False
    try:
        pf = pq.ParquetFile(path)  # the footer is parsed once, for the check and the read
        names = pf.schema_arrow.names
    except (pa.ArrowInvalid, OSError) as exc:
        jp = journal_path(path)
        if not jp.is_file():
            raise ValueError(f"{path}: not a readable flight log ({exc}) and no journal {jp.name} beside it") from exc
        try:
            jt = _read_journal(jp)
        except (pa.ArrowInvalid, OSError) as jexc:
            raise ValueError(f"{path}: no footer, and its journal {jp} cannot be read ({jexc})") from jexc
        pf, names, recovered = None, jt.column_names, True
    if columns is not None:
        missing = [c for c in columns if c not in names]
        if missing:
            raise ValueError(f"{path}: no column {', '.join(missing)} in the flight log")
    if pf is not None:
        t = pf.read(columns=list(columns) if columns is not None else None, use_threads=False)
    else:
        t = jt.select(list(columns)) if columns is not None else jt
    meta = {"recovered_from_journal": True} if recovered else {}
    for k, v in (t.schema.metadata or {}).items():
        k, v = k.decode(), v.decode()
        if k.startswith("companion."):
            try:
                meta[k[len("companion."):]] = json.loads(v)
            except json.JSONDecodeError:
                meta[k[len("companion."):]] = v
    return columns_of_table(t), meta
