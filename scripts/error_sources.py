"""Which error source dominates the ideal paper scenario? Switch each off and re-run.

    .venv/bin/python -m scripts.error_sources

Prints X / Y RMSE (m, whole run) of ANNB and PID_ff for: the scenario as shipped, without the
3.75 N step, and without the step with the exact coupling form fed forward instead of the
paper's. Two worker processes.
"""

from __future__ import annotations

import dataclasses as dc
import json
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from sim_bridge.plant.disturbances import Disturbances
from sim_bridge.scenario.config import load_scenario
from sim_bridge.scenario.runner import run_closed_loop

ROOT = Path(__file__).resolve().parents[1]


def _variant(key: str):
    sc = load_scenario(ROOT / "configs/scenarios/paper_sim.yaml")
    ctrl, what = key.split(":")
    if what in ("no_step", "no_step_exact"):
        sc = dc.replace(sc, disturbances=Disturbances())
    if what == "no_step_exact":
        sc.controllers[ctrl] = dc.replace(sc.controllers[ctrl], coupling_model="exact")
    return sc, ctrl


def _run(key: str):
    sc, ctrl = _variant(key)
    r = run_closed_loop(sc, ctrl, progress=False)
    e = r.log["pos_ned_m"] - r.log["ref_pos_ned_m"]
    return key, np.sqrt((e[:, :2] ** 2).mean(axis=0)).tolist()


def main() -> None:
    keys = [f"{c}:{w}" for c in ("annb", "pid_ff") for w in ("as_shipped", "no_step", "no_step_exact")]
    with Pool(2) as pool:
        out = dict(pool.map(_run, keys))
    print(json.dumps({k: {"x_rmse_m": v[0], "y_rmse_m": v[1]} for k, v in out.items()}, indent=2))


if __name__ == "__main__":
    main()
