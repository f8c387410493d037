"""scripts/cycle_profile: a real-time flight against the emulated bridge, the cycle's pieces
timed in flight. Every piece is called (the wrappers sit where the callers look them up) and
the nesting holds: a piece's median is within the median of what contains it."""

import io
import json
from contextlib import redirect_stdout

import pytest

from scripts import cycle_profile as C

pytestmark = pytest.mark.sitl


def test_cycle_profile_times_every_piece_of_a_flight():
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert C.main([]) == 0
    out = json.loads(buf.getvalue())  # stdout is the JSON alone
    f, pieces = out["flight"], out["pieces_in_flight"]
    assert f["outcome"] == "landed and disarmed" and f["cycles"] > 2000, f
    assert set(pieces) == {label for _, _, label in C.PIECES}, set(pieces) ^ {label for _, _, label in C.PIECES}
    cycles = f["cycles"]
    for label, p in pieces.items():
        assert p["calls"] > 0 and 0 < p["p50_us"] <= p["p99_us"], (label, p)
    assert pieces["ANNB step"]["calls"] == pieces["control_cycle (all below to saturate_rates)"]["calls"] == cycles
    assert pieces["state assembler, per message"]["calls"] >= 3 * cycles  # three state messages a cycle
    outer = pieces["control_cycle (all below to saturate_rates)"]["p50_us"]
    assert pieces["supervisor + controller"]["p50_us"] + pieces["estimator"]["p50_us"] <= outer
    assert pieces["ANNB step"]["p50_us"] <= pieces["supervisor + controller"]["p50_us"]
    inner = sum(pieces[f"ANNB: {k}"]["p50_us"] for k in ("coupling feed-forward (VIP + paper wrench)",
                                                         "RBF basis + output", "RBF update + weight norms"))
    assert inner <= pieces["ANNB step"]["p50_us"]
    per_msg = pieces["MAVLink decode, per message"]["calls"]
    assert per_msg == pieces["MAVLink filing, per message"]["calls"]  # every decoded frame is filed
