"""Shortened soak (CI): one minute of simulated flight, lockstep, with recoverable faults at
random times (the 30-minute version is ``scripts/faults --soak 30``; its figures are in the
docs/faults.md). No unhandled exception, no lost record, the flight recovers and lands."""

import pytest

from scripts.fault_matrix import rss_summary, soak


@pytest.mark.sitl
def test_one_minute_soak_with_random_faults(tmp_path):
    res = soak(1.0, tmp_path / "soak", seed=3)
    assert res["faults_injected"] >= 2
    assert res["unhandled_exceptions"] == 0
    assert res["records_lost"] == 0
    assert res["outcome"].startswith("recovered"), res
    assert res["max_pos_err_m"] < 0.2, res
    assert res["nn_weight_bound_ratio_max"] <= 1.0 + 1e-9
    # the memory series is kept and plotted, both processes sampled in flight
    lines = (tmp_path / "soak" / "rss.csv").read_text().splitlines()
    assert lines[0] == "wall_s,simulated_s,process,rss_mb,phase"
    rows = [ln.split(",") for ln in lines[1:]]
    assert {r[2] for r in rows if r[4] == "flight"} == {"companion", "bridge"}
    assert (tmp_path / "soak" / "rss.png").stat().st_size > 10_000
    assert res["cycles"] > 0 and set(res["saturation_cycles"]) == {"roll_rate", "pitch_rate", "yaw_rate", "tilt",
                                                                   "thrust_low", "thrust_high"}


def test_rss_summary_splits_flight_from_after_landing_and_checks_the_bound():
    # companion: 200 MB in the first minute, 209 MB at 10 min (bound 200 + 10 = 210), 400 MB
    # after landing (the error tables); bridge: 110 MB then 125 MB (bound 120: over)
    rss = [(1.0, 10.0, "companion", 200.0, "flight"), (2.0, 50.0, "companion", 198.0, "flight"),
           (3.0, 300.0, "companion", 209.0, "flight"), (4.0, 600.0, "companion", 400.0, "after landing"),
           (1.0, 10.0, "bridge", 110.0, "flight"), (3.0, 599.0, "bridge", 125.0, "flight")]
    s = rss_summary(rss, 10.0)
    assert s["companion_rss_mb_first_minute"] == 200.0 and s["companion_rss_mb_peak_in_flight"] == 209.0
    assert s["companion_rss_mb_bound"] == 210.0 and s["companion_rss_within_bound"] is True
    assert s["companion_rss_mb_peak_after_landing"] == 400.0
    assert s["bridge_rss_mb_bound"] == 120.0 and s["bridge_rss_within_bound"] is False
    assert s["bridge_rss_mb_peak_after_landing"] is None
