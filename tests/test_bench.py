"""scripts/bench, shortened (``--quick``, two groups): every judged figure carries its spread,
its reference and a ratio that is its median over that reference's median in the same run,
and its verdict is that ratio against the target over the baseline reference."""

import io
import json
from contextlib import redirect_stdout

import pytest

from scripts import bench_figures as B


def test_bench_prints_figures_as_ratios_to_its_own_references():
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert B.main(["--quick", "--only", "model", "plant", "wake_penalty"]) == 0
    out = json.loads(buf.getvalue())
    # the same calls in a tight loop and each after a 3 ms sleep: figures, not verdicts
    wake = out["wake_penalty"]
    assert {"empty_call", "numpy_matmul3", "annb_step_paper"} <= set(wake), wake
    for name, f in wake.items():
        assert f["tight_loop_us"] > 0 and f["after_sleep_3ms_us_p50"] > 0 and f["samples_after_sleep"] >= 100, name
        assert f["after_over_tight"] == pytest.approx(f["after_sleep_3ms_us_p50"] / f["tight_loop_us"], rel=0.05), name
    refs = out["references_us"]
    assert set(refs) == set(B.BASELINE_REF_US) and all(r["median"] > 0 for r in refs.values())
    judged = {**out["model"], **out["plant"]}
    # which variable-inertia path the figures were timed on: the compiled one where it is built
    from companion.model.inertia import VIP_BACKEND
    assert judged.pop("variable_inertia_parameters_backend") == VIP_BACKEND
    from sim_bridge.plant.compiled import PLANT_BACKEND
    assert judged.pop("plant_actuators_backend") == PLANT_BACKEND
    assert set(judged) == {"coupling_wrench_paper", "coupling_wrench_exact", "variable_inertia_parameters",
                           "variable_inertia_parameters_pinocchio", "plant_step_rotors_servo",
                           "plant_step_ideal_prescribed"}
    for name, f in judged.items():
        assert f["min"] <= f["median"] <= f["max"] and f["repeats"] >= 5, name
        assert f["ratio"] == pytest.approx(f["median"] / f["reference_us"], abs=0.01), name
        assert f["reference_us"] > 0 and 0.2 < f["reference_us"] / refs[f["reference"]]["median"] < 5, name
        if "target_max_us" in f:
            tr = f["target_max_us"] / B.BASELINE_REF_US[f["reference"]]
            assert f["target_ratio_max"] == pytest.approx(tr, abs=0.01)
            assert f["met"] == (f["ratio"] <= tr)
            assert (name in out["targets"]["met"]) == f["met"] and (name in out["targets"]["missed"]) != f["met"]
    assert set(out["targets"]["met"]) | set(out["targets"]["missed"]) == {
        "coupling_wrench_paper", "coupling_wrench_exact", "plant_step_rotors_servo"}


def test_bench_refuses_an_unknown_group(capsys):
    with pytest.raises(SystemExit) as e:
        B.main(["--only", "modle"])
    assert e.value.code == 2 and "unknown group(s) ['modle']" in capsys.readouterr().err


def test_the_mocap_group_streams_the_lab_and_forwards_at_100_hz():
    B.QUICK = True
    try:
        m = B.mocap_figures(seconds=1.0)
    finally:
        B.QUICK = False
    assert m["frame_us"] > 0 and 200 <= m["stream_frames_per_s"] <= 245
    assert 80 <= m["forwarded_per_s"] <= 105
    assert {"service_cpu_share_240hz", "service_cpu_share_120hz"} <= set(m)
