"""Preflight's pure checks: the rate-limit comparison and the disk check."""

from __future__ import annotations

import math
import shutil

from companion.preflight import disk_check, rate_limit_check, table

NAMES = ["MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX"]


def test_rate_limits_within_the_autopilots_pass():
    # PX4 defaults 220 / 220 / 200 deg/s = 3.840 / 3.840 / 3.491 rad/s
    c = rate_limit_check((3.0, 3.0, 1.5), [220.0, 220.0, 200.0], NAMES)
    assert c.ok and "3.84/3.84/3.49" in c.detail


def test_a_companion_limit_above_the_autopilots_fails_naming_the_axis_and_parameter():
    c = rate_limit_check((3.0, 3.0, 1.5), [220.0, 220.0, 60.0], NAMES)
    assert not c.ok
    assert "yaw 1.50 rad/s > MC_YAWRATE_MAX 60 deg/s (1.05 rad/s)" in c.detail and "roll" not in c.detail
    # exactly at the limit passes (1 deg/s = pi/180 rad/s)
    assert rate_limit_check((math.radians(220), 3.0, 1.5), [220.0, 220.0, 200.0], NAMES).ok


def test_zero_means_no_limit_and_an_unread_parameter_fails():
    ap = ["ATC_RATE_R_MAX", "ATC_RATE_P_MAX", "ATC_RATE_Y_MAX"]
    c = rate_limit_check((30.0, 30.0, 30.0), [0.0, 0.0, 0.0], ap)
    assert c.ok and "none/none/none" in c.detail
    c = rate_limit_check((3.0, 3.0, 1.5), [0.0, None, 0.0], ap)
    assert not c.ok and "ATC_RATE_P_MAX" in c.detail
    assert rate_limit_check(None, [None] * 3, ap).ok  # no safety section: nothing to compare


def test_disk_check_reads_the_nearest_existing_parent(tmp_path):
    c = disk_check(tmp_path / "not" / "yet" / "made")
    free_mb = shutil.disk_usage(tmp_path).free / 1e6
    assert c.ok == (free_mb >= 200.0) and str(tmp_path) in c.detail
    assert "preflight: PASS" in table([c]) if c.ok else "preflight: FAIL (1 of 1)" in table([c])
