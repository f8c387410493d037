"""Shortened soak (CI): one minute of simulated flight, lockstep, with recoverable faults at
random times (the 30-minute version is ``scripts/faults --soak 30``; its figures are in the
README). No unhandled exception, no lost record, the flight recovers and lands."""

import pytest

from scripts.fault_matrix import soak

pytestmark = pytest.mark.sitl


def test_one_minute_soak_with_random_faults(tmp_path):
    res = soak(1.0, tmp_path / "soak", seed=3)
    assert res["faults_injected"] >= 2
    assert res["unhandled_exceptions"] == 0
    assert res["records_lost"] == 0
    assert res["outcome"].startswith("recovered"), res
    assert res["max_pos_err_m"] < 0.2, res
    assert res["nn_weight_bound_ratio_max"] <= 1.0 + 1e-9
