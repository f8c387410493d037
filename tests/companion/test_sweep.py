"""companion sweep: a grid of 8 runs on 2 workers gives the numbers of the same runs done one
by one in this process; specs are validated; the outputs are written."""

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from companion.config.yamlio import ConfigError
from companion.sweep import load_spec, run_one, run_runs, write_outputs

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "configs/scenarios/paper_sim_realistic.yaml")


def test_grid_of_eight_on_two_workers_equals_the_runs_one_by_one(tmp_path):
    spec_path = tmp_path / "s.yaml"
    spec_path.write_text("controller: annb\nduration_s: 3.0\nparameters:\n  payload_kg: [0.0, 0.3]\n"
                         "  model_mass_scale: [0.9, 1.1]\n  eta_scale: [0.5, 2.0]\n")
    spec = load_spec(spec_path, "grid")
    assert len(spec.runs) == 8
    par = run_runs(spec, SCENARIO, workers=2, progress=False)
    one = [run_one(SCENARIO, spec.controller, r, spec.duration_s, spec.window) for r in spec.runs]
    keys = [k for k in par[0] if k.startswith(("rmse_", "max_"))]
    for a, b in zip(par, one):
        assert {k: a[k] for k in spec.runs[0]} == {k: b[k] for k in spec.runs[0]}
        assert [a[k] for k in keys] == [b[k] for k in keys]  # bit for bit: every run is pure
    # the parameters matter: a heavier model error moves the numbers
    assert len({round(r["rmse_z"], 9) for r in par}) > 1
    write_outputs(par, tmp_path / "out", spec)
    t = pq.read_table(tmp_path / "out/sweep.parquet")
    assert t.num_rows == 8 and "rmse_x" in t.column_names
    assert (tmp_path / "out/sweep.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "out/sweep.json").read_text())["runs"] == 8


def test_random_spec_draws_reproducibly_and_bad_specs_are_refused(tmp_path):
    p = ROOT / "configs/sweeps/random_robustness.yaml"
    a, b = load_spec(p, "random"), load_spec(p, "random")
    assert len(a.runs) == 16 and a.runs == b.runs
    assert all(0.0 <= r["payload_kg"] <= 0.5 for r in a.runs)
    bad = tmp_path / "b.yaml"
    bad.write_text("controller: annb\nparameters:\n  payload_kg: [0.0]\n  gains: [1, 2]\n")
    with pytest.raises(ConfigError, match="gains.*unknown key"):
        load_spec(bad, "grid")
    bad.write_text("controller: annb\nparameters:\n  model_mass_scale: [0.0, 1.0]\n")
    with pytest.raises(ConfigError, match="scales > 0"):
        load_spec(bad, "grid")
    assert len(load_spec(ROOT / "configs/sweeps/payload_and_model.yaml", "grid").runs) == 36
