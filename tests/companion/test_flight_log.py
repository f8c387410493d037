"""The flight log must never stall the control loop (seen: the first row-group
flush blocked the asyncio loop 350-520 ms, and real PX4 flew the last saturated setpoint
meanwhile). Measured in a fresh interpreter, where pyarrow's first-call costs are still due."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pyarrow.parquet as pq
import pytest

from companion.flight_log import LogWriterError, ParquetFlightLog

N_NUM = 50

# an asyncio loop with a 1 ms ticker beside the "control cycle" that writes one row per 4 ms
PROBE = textwrap.dedent("""
    import asyncio, json, sys, time
    from companion.flight_log import ParquetFlightLog

    cols = ("phase", "controller") + tuple(f"c{i}" for i in range(N_NUM))

    async def main():
        gaps, blocked = [], []
        stop = False

        async def ticker():
            last = time.perf_counter()
            while not stop:
                await asyncio.sleep(0.001)
                now = time.perf_counter()
                gaps.append(now - last)
                last = now

        t = asyncio.create_task(ticker())
        with ParquetFlightLog(sys.argv[1], cols, ("phase", "controller"), batch_rows=500) as lg:
            for k in range(2600):
                t0 = time.perf_counter()
                lg.write(["mission", "annb"] + [float(k)] * N_NUM)
                blocked.append(time.perf_counter() - t0)
                await asyncio.sleep(0.004)
        stop = True
        await t
        print(json.dumps({"max_gap_s": max(gaps), "max_write_s": max(blocked)}))

    asyncio.run(main())
""").replace("N_NUM", str(N_NUM))


def test_row_group_flushes_do_not_stall_the_event_loop(tmp_path):
    path = tmp_path / "log.parquet"
    r = subprocess.run([sys.executable, "-c", PROBE, str(path)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout.strip().splitlines()[-1])
    # the old writer blocked ~320 ms at the first flush and ~10 ms at each later one; a loaded
    # 2-core machine can delay a 1 ms ticker by tens of ms, so the bound sits between the two
    assert m["max_write_s"] < 0.1, m
    assert m["max_gap_s"] < 0.15, m
    t = pq.read_table(path)
    assert t.num_rows == 2600
    np.testing.assert_array_equal(t.column("c7").to_numpy(), np.arange(2600.0))
    assert set(t.column("phase").to_pylist()) == {"mission"}


def test_rows_keep_their_order_types_and_text_columns(tmp_path):
    cols = ("t_s", "phase", "controller", "x_m", "y_m")
    with ParquetFlightLog(tmp_path / "a.parquet", cols, ("phase", "controller"), {"vehicle": "quad"},
                          batch_rows=7) as lg:
        for k in range(30):
            lg.write([0.004 * k, "stream" if k < 10 else "mission", "pid", np.float64(k), -k])
    assert (lg.rows, lg.rows_written, lg.rows_dropped) == (30, 30, 0)
    t = pq.read_table(tmp_path / "a.parquet")
    assert t.column_names == list(cols)
    np.testing.assert_allclose(t.column("t_s").to_numpy(), 0.004 * np.arange(30))
    np.testing.assert_allclose(t.column("y_m").to_numpy(), -np.arange(30.0))
    assert t.column("phase").to_pylist() == ["stream"] * 10 + ["mission"] * 20
    assert t.schema.metadata[b"companion.vehicle"] == b"quad"


def test_a_short_row_is_refused_with_the_counts(tmp_path):
    with ParquetFlightLog(tmp_path / "a.parquet", ("a", "b"), batch_rows=4) as lg, \
            pytest.raises(ValueError, match="1 values for 2 columns"):
        lg.write([1.0])


def test_a_failing_disk_is_a_typed_error_not_a_silent_loss(tmp_path):
    lg = ParquetFlightLog(tmp_path / "a.parquet", ("a", "b"), batch_rows=2)
    with pytest.raises(LogWriterError, match="a.parquet"), lg:
        def broken(_table):
            raise OSError("disk full")

        lg._writer.write_table = broken  # the writer thread's next row group fails
        for k in range(200):
            lg.write([float(k), 0.0])
            if lg._error is not None:
                lg.write([0.0, 0.0])  # the next write on the caller's thread raises


def test_a_slow_disk_drops_and_counts_batches_instead_of_blocking(tmp_path):
    import threading

    gate = threading.Event()
    with ParquetFlightLog(tmp_path / "a.parquet", ("a",), batch_rows=2, max_pending_batches=2) as lg:
        real = lg._writer.write_table

        def slow(table):
            gate.wait(30)
            real(table)

        lg._writer.write_table = slow
        for k in range(20):  # 10 batches: one in the thread, two queued, the rest dropped
            lg.write([float(k)])
        dropped = lg.rows_dropped
        gate.set()
    assert dropped >= 10  # at least 5 of the 10 batches could not be queued
    assert lg.rows_written + lg.rows_dropped == 20
    assert pq.read_table(tmp_path / "a.parquet").num_rows == lg.rows_written


KILLED = textwrap.dedent("""
    import os, signal, sys, time
    from companion.flight_log import ParquetFlightLog

    cols = ("t_s", "phase", "controller", "x_m")
    lg = ParquetFlightLog(sys.argv[1], cols, ("phase", "controller"), {"vehicle": "quad"}, batch_rows=100)
    lg.__enter__()
    for k in range(1050):
        lg.write([0.004 * k, "mission", "annb", float(k)])
    while lg.rows_written < 1000:  # the writer thread has the ten full batches on disk
        time.sleep(0.01)
    os.kill(os.getpid(), signal.SIGKILL)  # no close, no footer: what a kill in the air leaves
""")


def test_a_killed_writer_leaves_a_log_readable_up_to_its_last_batch(tmp_path):
    from companion.flight_log import journal_path, read_flight_log

    path = tmp_path / "flight_log.parquet"
    r = subprocess.run([sys.executable, "-c", KILLED, str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == -9, r.stderr
    import pyarrow as pa

    with pytest.raises(pa.ArrowInvalid):  # the Parquet file itself has no footer
        pq.read_table(path)
    cols, meta = read_flight_log(path, ("t_s", "x_m", "phase"))
    assert meta["recovered_from_journal"] is True and meta["vehicle"] == "quad", meta
    np.testing.assert_array_equal(cols["x_m"], np.arange(1000.0))  # the 50 unflushed rows are the loss
    assert set(cols["phase"].tolist()) == {"mission"}
    # a journal cut inside its last message (killed mid-write) still gives every whole batch
    jp = journal_path(path)
    data = jp.read_bytes()
    jp.write_bytes(data[: len(data) - 40])
    cols, _ = read_flight_log(path, ("x_m",))
    np.testing.assert_array_equal(cols["x_m"], np.arange(900.0))


def test_a_closed_log_removes_its_journal_and_a_log_with_neither_is_named(tmp_path):
    from companion.flight_log import journal_path, read_flight_log

    path = tmp_path / "flight_log.parquet"
    with ParquetFlightLog(path, ("t_s", "x_m"), batch_rows=10) as lg:
        for k in range(25):
            lg.write([0.004 * k, float(k)])
        assert journal_path(path).exists()
    assert not journal_path(path).exists()
    cols, meta = read_flight_log(path)
    assert "recovered_from_journal" not in meta and len(cols["x_m"]) == 25
    bad = tmp_path / "broken.parquet"
    bad.write_bytes(b"PAR1 not a log")
    with pytest.raises(ValueError, match="broken.parquet.*no journal broken.parquet.journal"):
        read_flight_log(bad)


def test_a_writer_killed_before_its_first_batch_leaves_an_empty_log_with_its_columns(tmp_path):
    from companion.flight_log import read_flight_log

    path = tmp_path / "flight_log.parquet"
    code = KILLED.replace("range(1050)", "range(50)").replace("lg.rows_written < 1000", "False")
    r = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == -9, r.stderr
    cols, meta = read_flight_log(path, ("t_s", "x_m"))
    assert meta["recovered_from_journal"] is True and len(cols["x_m"]) == 0
