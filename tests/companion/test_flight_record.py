"""The flight's summary (companion/flight_record.py): cycles accounted, and flight.json."""

from types import SimpleNamespace

from companion.flight_record import FlightSummary, flight_json
from companion.supervisor import Saturation


def test_cycles_periods_and_limits_are_counted():
    s = FlightSummary("annb", "px4")
    s.add_cycle(None, None, 0.7)  # the first cycle has no period
    s.add_cycle(4.0, 4.1, 0.8, int(Saturation.ROLL_RATE | Saturation.THRUST_HIGH))
    s.add_cycle(4.0, 3.9, 0.6, int(Saturation.ROLL_RATE))
    s.add_cycle(4.0)  # the baseline: a period only
    d = s.as_dict()
    assert d["cycles"] == 4 and d["saturated_cycles"] == 2
    assert d["saturation_cycles"]["roll_rate"] == 2 and d["saturation_cycles"]["thrust_high"] == 1
    assert d["saturation_cycles"]["pitch_rate"] == 0
    assert s.period_ms.counts.sum() == 3 and s.wall_period_ms.counts.sum() == 2 and s.compute_ms.counts.sum() == 3
    assert abs(d["loop_rate_hz_mean"] - 250.0) < 1e-9


def test_flight_json_carries_the_link_counters_the_rejects_and_the_extras():
    stats = SimpleNamespace(received=10, bad_data=1, foreign=2, signing_rejects=0, lost=3, skipped=4, sent=9, retries=1,
                            timesync_answered=6)
    meta = flight_json(FlightSummary("pid", "ardupilot"), stats, {"nan": 2}, timesync={"samples": 5}, mission="m.yaml")
    assert meta["counters"]["mavlink"] == {"received": 10, "bad_data": 1, "foreign": 2, "signing_rejects": 0,
                                           "lost": 3, "skipped": 4, "sent": 9, "retries": 1, "timesync_answered": 6}
    assert meta["counters"]["state_rejected"] == {"nan": 2}
    assert meta["timesync"] == {"samples": 5} and meta["mission"] == "m.yaml" and meta["controller"] == "pid"
    assert "mavlink" not in flight_json(FlightSummary("pid", "px4"))["counters"]
