"""``companion mcap``: the flight log (written by the flight's own writer) and a firmware log
(written from the ULog specification, tests/companion/fwlog/logwriters.py) exported as MCAP and
read back with the ``mcap`` package, Foxglove's own reader library: every row arrives once, on
its channel, with its stamp and values, and the firmware's messages sit on the companion's clock."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader
from numpy.testing import assert_allclose

from companion.export_mcap import TOPICS
from companion.flight_log import ParquetFlightLog, read_flight_log
from companion.flight_record import LOG_COLUMNS
from tests.companion.fwlog.logwriters import ULogWriter

N = 600  # rows, 250 Hz from t = 1 s
OFFSET_S = 0.012  # the companion's stamps run this much behind the firmware's (a link delay)


def _flight(tmp_path):
    d = tmp_path / "flight"
    d.mkdir()
    rng = np.random.default_rng(4)
    t = 1.0 + np.arange(N) * 0.004
    with ParquetFlightLog(d / "flight_log.parquet", LOG_COLUMNS, ("phase", "controller"),
                          metadata={"controller": "annb", "mission": "test"}, batch_rows=128) as lg:
        for k in range(N):
            row = []
            for c in LOG_COLUMNS:
                if c == "t_ap_s":
                    row.append(t[k])
                elif c == "phase":
                    row.append("hover" if k < 300 else "arm_joints")
                elif c == "controller":
                    row.append("annb")
                elif c == "roll_rad":
                    row.append(0.05 * math.sin(2 * math.pi * 0.7 * (t[k] - OFFSET_S)))
                elif c == "pitch_rad":
                    row.append(0.03 * math.sin(2 * math.pi * 1.3 * (t[k] - OFFSET_S)))
                else:
                    row.append(float(rng.normal()))
            lg.write(row)
    w = ULogWriter()
    w.topic("vehicle_attitude", [("float[4]", "q")])
    w.topic("vehicle_rates_setpoint", [("float", "roll"), ("float", "pitch"), ("float", "yaw")])
    for tu in np.arange(900_000, 3_500_000, 4000):
        ts = tu * 1e-6
        r, p = 0.05 * math.sin(2 * math.pi * 0.7 * ts), 0.03 * math.sin(2 * math.pi * 1.3 * ts)
        w.write("vehicle_attitude", int(tu), math.cos(r / 2) * math.cos(p / 2), math.sin(r / 2) * math.cos(p / 2),
                math.cos(r / 2) * math.sin(p / 2), -math.sin(r / 2) * math.sin(p / 2))
        w.write("vehicle_rates_setpoint", int(tu), 0.25, -0.5, 0.125)
    (tmp_path / "firmware_log").mkdir()
    w.save(tmp_path / "firmware_log" / "10_00_00.ulg")
    return d


def test_the_flight_and_the_firmware_log_read_back_from_mcap(tmp_path):
    d = _flight(tmp_path)
    out = tmp_path / "f.mcap"
    r = subprocess.run([sys.executable, "-m", "companion.cli", "mcap", str(d), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "firmware clock + 12.0 ms = companion clock" in r.stdout, r.stdout
    cols, _ = read_flight_log(d / "flight_log.parquet")
    got: dict[str, list] = {}
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        encodings = {ch.topic: (ch.message_encoding, summary.schemas[ch.schema_id].encoding)
                     for ch in summary.channels.values()}
        for _schema, channel, message in reader.iter_messages():
            got.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert set(TOPICS) | {"/firmware/rpy_rad", "/firmware/rate_sp_frd_rad_s"} == set(got)
    assert all(e == ("json", "jsonschema") for e in encodings.values()), encodings
    est = got["/companion/estimate"]
    assert len(est) == N
    assert [t for t, _ in est] == [round(x * 1e9) for x in cols["t_ap_s"]]
    assert_allclose([m["pos_ned_m"] for _, m in est], np.stack([cols["x_m"], cols["y_m"], cols["z_m"]], axis=1))
    assert_allclose([m["q_goal_rad"][3] for _, m in got["/arm/joints"]], cols["q4_goal_rad"])
    assert [m["phase"] for _, m in got["/companion/loop"]][299:301] == ["hover", "arm_joints"]
    # the firmware's messages: shifted onto the companion's clock by the measured offset
    fw = got["/firmware/rate_sp_frd_rad_s"]
    assert fw[0][1] == {"roll": 0.25, "pitch": -0.5, "yaw": 0.125}
    assert fw[0][0] == pytest.approx((0.9 + 0.012) * 1e9, abs=1.5e6)
    assert json.loads(meta["firmware.clock"]["determined"].lower()) is True
    assert meta["companion.flight"]["controller"] == "annb"


def test_a_bad_firmware_log_is_refused_by_name_and_no_file_is_left(tmp_path):
    d = _flight(tmp_path)
    bad = tmp_path / "bad.BIN"
    bad.write_bytes(b"\x00" * 64)
    out = tmp_path / "f.mcap"
    r = subprocess.run([sys.executable, "-m", "companion.cli", "mcap", str(d), "--out", str(out),
                        "--firmware-log", str(bad)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "bad.BIN" in r.stderr, r.stderr
    assert not out.exists() and not list(tmp_path.glob("*.part"))
