"""Metrics and result files of a scenario run: results.json, table.md, timeseries CSV, PNGs.

Errors: position error = truth position - reference; attitude error = truth attitude - the
attitude the controller asked for (the "desired value" the paper's figures plot against).
Mean, max and RMSE are of |error| over each metrics window.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from aerial_common.frames import wrap_pi
from companion.paper_tables import PAPER_MAPE_PERCENT, PAPER_SIM_TABLE  # noqa: F401 (re-exported)
from sim_bridge.scenario.runner import RunResult

AXES = ("x", "y", "z", "phi", "theta", "psi")



def errors(log: dict[str, np.ndarray]) -> np.ndarray:
    """(rows, 6) errors x, y, z (m), phi, theta, psi (rad)."""
    e_pos = log["pos_ned_m"] - log["ref_pos_ned_m"]
    e_att = log["rpy_rad"] - log["rpy_desired_rad"]
    e_att = wrap_pi(e_att)
    return np.hstack((e_pos, e_att))


def axis_metrics(err: np.ndarray) -> dict[str, dict[str, float]]:
    a = np.abs(err)
    return {ax: {"mean": float(a[:, i].mean()), "max": float(a[:, i].max()),
                 "rmse": float(np.sqrt((err[:, i] ** 2).mean()))} for i, ax in enumerate(AXES)}


def run_summary(r: RunResult, windows: dict[str, tuple[float, float]]) -> dict:
    t = r.log["t_s"][:, 0]
    err = errors(r.log)
    metrics = {}
    for name, (a, b) in windows.items():
        m = (t >= a) & (t <= b)
        if m.any():
            metrics[name] = axis_metrics(err[m])
    out = {
        "metrics": metrics,
        "sim_seconds": r.sim_seconds,
        "physics_steps": r.physics_steps,
        "control_steps": r.control_steps,
        "wall_seconds": r.wall_seconds,
        "control_compute_us_median": float(np.median(r.log["compute_us"])),
        "nn_weight_norm_max": r.log["nn_weight_norm"].max(axis=0).tolist(),
    }
    if r.nn_bound is not None:
        out["nn_weight_norm_bound"] = r.nn_bound.tolist()
        out["nn_within_bound"] = bool((r.log["nn_weight_norm"].max(axis=0) <= r.nn_bound + 1e-12).all())
    return out


def payload_estimate_check(r: RunResult, grasp_s: float, mass_kg: float, m_model_kg: float,
                           g: float, settle_s: float = 2.0) -> dict:
    """NN z-channel estimate vs the payload's additional acceleration (its weight over the
    controller's mass), averaged over [grasp + settle, grasp + settle + 1 s]."""
    t = r.log["t_s"][:, 0]
    m = (t >= grasp_s + settle_s) & (t < grasp_s + settle_s + 1.0)
    true = mass_kg * g / m_model_kg
    est = float(r.log["nn_output"][m, 2].mean())
    f_true_mean = float(r.log["f_add_true"][m, 2].mean())
    return {"grasp_s": grasp_s, "payload_kg": mass_kg, "true_add_acc_m_s2": true,
            "true_add_acc_from_plant_m_s2": f_true_mean, "nn_estimate_m_s2": est,
            "relative_error": abs(est - true) / true, "settle_s": settle_s}


def write_table_md(path: Path, scenario: str, summaries: dict[str, dict], windows: list[str],
                   paper: dict | None) -> str:
    lines = []
    for window in windows:
        lines += _table_lines(scenario, summaries, window, paper if window == "all" else None)
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    return text


def _table_lines(scenario: str, summaries: dict[str, dict], window: str, paper: dict | None) -> list[str]:
    lines = [f"## {scenario}: |error| per axis, window '{window}'", "",
             "| axis: controller | Mean | Max | RMSE | paper Mean | paper Max | paper RMSE |",
             "|---|---|---|---|---|---|---|"]
    for ax in AXES:
        for c, s in summaries.items():
            if window not in s["metrics"]:
                continue
            m = s["metrics"][window][ax]
            p = paper.get(c, {}).get(ax) if paper else None
            ps = [f"{v:.6f}" for v in p] if p else ["-", "-", "-"]
            lines.append(f"| {ax}: {c} | {m['mean']:.6f} | {m['max']:.6f} | {m['rmse']:.6f} | "
                         + " | ".join(ps) + " |")
    return lines + [""]


def write_csv(path: Path, runs: list[RunResult]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        header = ["controller"]
        fields = list(runs[0].log)
        for k in fields:
            width = runs[0].log[k].shape[1]
            header += [k] if width == 1 else [f"{k}[{i}]" for i in range(width)]
        w.writerow(header)
        for r in runs:
            data = np.hstack([r.log[k] for k in fields])
            for row in data:
                w.writerow([r.controller, *(f"{v:.9g}" for v in row)])


def write_json(path: Path, obj: dict) -> None:
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def acceptance(scenario: str, res: dict) -> dict:
    """The issue's acceptance targets evaluated on the figures (reported, not tuned to)."""
    c = res["controllers"]
    out: dict = {}

    def rm(name, window, ax):
        return c[name]["metrics"][window][ax]["rmse"]

    if not all(k in c for k in ("pid", "pid_ff", "annb")):
        return out
    if scenario == "paper_sim":
        w = "all"
        out["ordering_pid_gt_pid_ff_gt_annb"] = {
            ax: rm("pid", w, ax) > rm("pid_ff", w, ax) > rm("annb", w, ax)
            for ax in ("x", "y", "phi", "theta")}
        out["annb_x_rmse_le_paper_2.4e-5"] = rm("annb", w, "x") <= 2.4e-5
        out["annb_y_rmse_le_paper_6e-6"] = rm("annb", w, "y") <= 6e-6
        out["pid_x_over_annb_x"] = rm("pid", w, "x") / rm("annb", w, "x")
        out["pid_x_over_annb_x_ge_100"] = out["pid_x_over_annb_x"] >= 100.0
    elif scenario == "paper_sim_realistic":
        w = "arm_motion"
        for ax in ("x", "y"):
            out[f"annb_{ax}_rmse_arm_motion_le_1cm"] = rm("annb", w, ax) <= 0.01
            out[f"pid_{ax}_over_annb_{ax}_arm_motion"] = rm("pid", w, ax) / rm("annb", w, ax)
            out[f"pid_{ax}_over_annb_{ax}_ge_10"] = out[f"pid_{ax}_over_annb_{ax}_arm_motion"] >= 10
        pe = res.get("payload_estimate", {}).get("annb")
        if pe:
            out["payload_nn_within_20pct_at_2s"] = pe["relative_error"] <= 0.2
    out["nn_weights_within_bound"] = bool(c["annb"].get("nn_within_bound", False))
    return out
