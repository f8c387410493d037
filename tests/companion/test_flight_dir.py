"""No flight writes over another: ``--out`` refuses a folder holding a flight, ``--flights-dir``
makes a new folder per flight, and ``companion fly`` says which status a flight ended with."""

import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

import pytest

from companion.flight_dir import FlightDirError, check_fresh, new_flight_dir
from companion.fly_cli import FlyExit, _exit_status

ROOT = Path(__file__).resolve().parents[2]


def test_a_folder_holding_a_flight_is_refused_naming_the_files(tmp_path):
    check_fresh(tmp_path / "new")  # absent: fine
    (tmp_path / "truth.csv").write_text("t_s\n")  # a bench's own file beside: fine
    check_fresh(tmp_path)
    (tmp_path / "flight_log.parquet.journal").write_bytes(b"")
    (tmp_path / "flight.json").write_text("{}")
    with pytest.raises(FlightDirError, match=r"already holds a flight \(flight.json, flight_log.parquet.journal\)"):
        check_fresh(tmp_path)
    (tmp_path / "file").write_text("")
    with pytest.raises(FlightDirError, match="not a folder"):
        check_fresh(tmp_path / "file")


def test_flights_in_the_same_second_get_folders_of_their_own(tmp_path):
    t = datetime(2026, 12, 21, 14, 33, 17, tzinfo=UTC)
    got = [new_flight_dir(tmp_path / "flights", t) for _ in range(3)]
    assert [p.name for p in got] == ["20261221-143317", "20261221-143317-2", "20261221-143317-3"]
    assert all(p.is_dir() for p in got)
    local = datetime(2026, 12, 21, 15, 33, 17).astimezone()  # named in UTC whatever the zone
    assert new_flight_dir(tmp_path / "b", local).name == local.astimezone(UTC).strftime("%Y%m%d-%H%M%S")


def test_fly_refuses_an_earlier_flights_folder_before_it_connects(tmp_path):
    (tmp_path / "flight_log.parquet").write_bytes(b"PAR1")
    r = subprocess.run([str(Path(sys.executable).parent / "companion"), "fly", "--config",
                        str(ROOT / "configs/companion/sitl_px4.yaml"), "--mission",
                        str(ROOT / "configs/missions/paper_sim_short.yaml"), "--mavlink", "udpin:127.0.0.1:1",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == FlyExit.USAGE, r.stderr
    assert f"--out {tmp_path} already holds a flight (flight_log.parquet)" in r.stderr
    assert (tmp_path / "flight_log.parquet").read_bytes() == b"PAR1"  # untouched


@pytest.mark.parametrize(("outcome", "status"), [
    ("landed and disarmed", FlyExit.FLOWN),
    ("mission done, left in the air (land: false)", FlyExit.FLOWN),
    ("mission aborted (arm fault); landed and disarmed", FlyExit.NOT_COMPLETED),
    ("handed over (PX4 POSCTL)", FlyExit.NOT_COMPLETED),
    ("companion stalled; autopilot failsafe (PX4 AUTO.LAND)", FlyExit.NOT_COMPLETED),
    ("held off: the vehicle was armed (PX4 AUTO.LOITER) before the companion started; control not taken",
     FlyExit.HELD_OFF),
])
def test_each_outcome_has_its_exit_status(outcome, status):
    assert _exit_status(outcome) == status
