"""A flight scored against the simulator's truth: the truth log's reader, and the error tables of
a SITL or real-firmware flight in the layout ``companion sim`` writes (``controllers -> {name:
{metrics: {window: {axis: {mean, max, rmse}}}}}``), so one table (:mod:`companion.results_table`)
reads both. Position error: truth - the mission's reference; attitude error: truth - the
attitude the companion's controller asked for (its flight log, nearest earlier sample).

The simulator's side: the companion flies with no truth. ``sim-bridge score FLIGHT_DIR TRUTH_CSV``
runs it after a flight (``scripts/sitl_flight``, ``sim-bridge firmware-flight``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from aerial_common.frames import wrap_pi
from companion.flight_log import columns_of_table, read_flight_log
from companion.results_table import AXES, table_md

#: what the error tables read of the two logs (not all of it: a 30-minute flight is 450 000 rows)
TRUTH_COLUMNS = ("t_s", "x_ned_m", "y_ned_m", "z_ned_m", "vx_ned_m_s", "vy_ned_m_s", "vz_ned_m_s",
                 "roll_rad", "pitch_rad", "yaw_rad")
LOG_COLUMNS_USED = ("t_ap_s", "t_mission_s", "ref_x_m", "ref_y_m", "ref_z_m", "roll_d_rad", "pitch_d_rad",
                    "yaw_d_rad", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
                    "p_sp_rad_s", "q_sp_rad_s", "r_sp_rad_s")
#: the estimate's axes: the autopilot's position (m) and velocity (m/s) estimate against the truth
EST_AXES = ("x", "y", "z", "vx", "vy", "vz")
RATE_AXES = ("p", "q", "r")


def setpoint_quality(rates_sp: np.ndarray, limits_rad_s: np.ndarray | None) -> dict:
    """Per body axis (FRD p, q, r) of the rate setpoints sent (n, 3) rad/s, one row per cycle:
    the fraction of cycles at the rate limit (``|w_sp| >= 0.999 limit``; None without limits)
    and the RMS change per cycle (rad/s): what a vehicle's motors and its rate loop are asked
    to follow."""
    out = {}
    d = np.diff(rates_sp, axis=0)
    for i, ax in enumerate(RATE_AXES):
        at = (float(np.mean(np.abs(rates_sp[:, i]) >= 0.999 * limits_rad_s[i]))
              if limits_rad_s is not None and len(rates_sp) else None)
        out[ax] = {"at_limit_fraction": at,
                   "rms_change_per_cycle_rad_s": float(np.sqrt(np.mean(d[:, i] ** 2))) if len(d) else 0.0}
    return out


def read_truth_csv(path: Path, columns: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """A truth CSV as columns (all, or ``columns``). pyarrow's reader: a 30-minute truth log is
    450 000 rows, which Python lists of floats would blow up to hundreds of MB after the flight;
    reading only the columns wanted keeps the post-flight tables small too."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    with path.open() as f:
        names = f.readline().strip().split(",")
    missing = [c for c in columns or () if c not in names]
    if missing:
        raise ValueError(f"{path}: no column {', '.join(missing)} in the truth log")
    # typed from the header, not inferred from the first block: a column that starts as "0"
    # (a thrust before arming) would be read as integers and fail at its first decimal
    types = {n: (pa.string() if n == "mode" else pa.float64()) for n in names}
    opts = pacsv.ConvertOptions(column_types=types, include_columns=list(columns) if columns else None)
    # one thread, 1 MB blocks: the parallel reader's per-thread blocks add to the peak after a
    # flight (30-minute log, 7 columns: +42 MB this way, +95 MB threaded, measured)
    t = pacsv.read_csv(path, read_options=pacsv.ReadOptions(use_threads=False, block_size=1 << 20),
                       convert_options=opts)
    return columns_of_table(t)


def flight_metrics(truth_csv: Path, flight_dir: Path, windows: dict[str, tuple[float, float]]) -> dict:
    """Errors of the truth against the reference the companion flew (its flight log: the
    mission plan's position and the controller's desired attitude, nearest earlier cycle)."""
    meta = json.loads((flight_dir / "flight.json").read_text())
    t0 = meta["mission_start_autopilot_s"]
    if t0 is None:
        raise ValueError(f"{flight_dir}: the flight has no mission start (outcome {meta['outcome']!r})")
    tr = read_truth_csv(truth_csv, TRUTH_COLUMNS)
    fl, _ = read_flight_log(flight_dir / "flight_log.parquet", LOG_COLUMNS_USED)
    if len(fl["t_ap_s"]) == 0:
        raise ValueError(f"{flight_dir}: the flight log is empty (outcome {meta['outcome']!r})")
    tm = tr["t_s"] - t0
    pos = np.stack([tr["x_ned_m"], tr["y_ned_m"], tr["z_ned_m"]], axis=1)
    k = np.clip(np.searchsorted(fl["t_ap_s"], tr["t_s"], side="right") - 1, 0, len(fl["t_ap_s"]) - 1)
    ref = np.stack([fl["ref_x_m"][k], fl["ref_y_m"][k], fl["ref_z_m"][k]], axis=1)
    if not windows:
        windows = {"all": (0.0, float(fl["t_mission_s"][-1]))}
    att_d = np.stack([fl["roll_d_rad"][k], fl["pitch_d_rad"][k], fl["yaw_d_rad"][k]], axis=1)
    att = np.stack([tr["roll_rad"], tr["pitch_rad"], tr["yaw_rad"]], axis=1)
    e = np.hstack((pos - ref, wrap_pi(att - att_d)))
    # the autopilot's estimate (what the companion flew on) against the truth: a truth error
    # that the estimate does not see is the estimator's, not the controller's
    est = np.stack([fl[c][k] for c in ("x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")], axis=1)
    true = np.stack([tr[c] for c in ("x_ned_m", "y_ned_m", "z_ned_m", "vx_ned_m_s", "vy_ned_m_s", "vz_ned_m_s")],
                    axis=1)
    e_est = est - true
    sp = np.stack([fl["p_sp_rad_s"], fl["q_sp_rad_s"], fl["r_sp_rad_s"]], axis=1)
    lim = (meta.get("firmware") or {}).get("rate_limits_rad_s")
    lim = np.asarray(lim, dtype=float) if lim else None
    metrics, estimate, setpoints = {}, {}, {}
    for name, (a, b) in windows.items():
        m = (tm >= a) & (tm <= b)
        if m.any():
            ea = np.abs(e[m])
            metrics[name] = {ax: {"mean": float(ea[:, i].mean()), "max": float(ea[:, i].max()),
                                  "rmse": float(np.sqrt((e[m, i] ** 2).mean()))} for i, ax in enumerate(AXES)}
            estimate[name] = {ax: {"mean": float(e_est[m, i].mean()),
                                   "rmse": float(np.sqrt((e_est[m, i] ** 2).mean()))}
                              for i, ax in enumerate(EST_AXES)}
        ml = (fl["t_mission_s"] >= a) & (fl["t_mission_s"] <= b)
        if ml.any():
            setpoints[name] = setpoint_quality(sp[ml], lim)
    return {"metrics": metrics, "estimate_error": estimate, "setpoints": setpoints, "loop": {k: meta[k] for k in ("loop_rate_hz_mean", "period_ms_p99",
                                                               "jitter_ms_p99", "compute_ms_p50",
                                                               "compute_ms_p99", "cycles", "stale_cycles")},
            "outcome": meta["outcome"], "coupling_model": meta.get("coupling_model"),
            "torque_id": meta.get("torque_id") or {}}


def write_results(out_dir: Path, name: str, summary: dict, window: str) -> str:
    """``results.json`` and ``table.md`` of one scored flight in ``out_dir``; returns the table."""
    res = {"scenario": name, "kind": "sitl_flight", "controllers": {summary["controller"]: summary}}
    (out_dir / "results.json").write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")
    text = table_md(name, res["controllers"], window)
    (out_dir / "table.md").write_text(text)
    return text


def score_flight(flight_dir: Path, truth_csv: Path) -> str:
    """Score a companion flight (its ``flight.json`` names the mission, its metric windows and
    the controller) against the truth log; writes ``results.json`` / ``table.md`` there and
    returns the table. Raises ValueError naming what is missing (no mission start, an empty
    log, a column), KeyError for a ``flight.json`` without the mission's windows."""
    meta = json.loads((flight_dir / "flight.json").read_text())
    windows = {k: (float(a), float(b)) for k, (a, b) in meta["metrics_windows"].items()}
    m = flight_metrics(truth_csv, flight_dir, windows)
    m["controller"] = meta["controller"]
    return write_results(flight_dir, meta["mission_name"], m, next(iter(windows), "all"))


def add_score_parser(sub) -> None:
    p = sub.add_parser("score", help="a companion flight's errors against the truth log: results.json, table.md")
    p.add_argument("flight_dir", help="the companion's --out folder (flight.json, flight_log.parquet)")
    p.add_argument("truth_csv", help="the bridge's or physics backend's --log CSV")
    p.set_defaults(func=_score)


def _score(args) -> int:
    import sys

    try:
        print(score_flight(Path(args.flight_dir), Path(args.truth_csv)))
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: no results for {args.flight_dir}: {exc}", file=sys.stderr)
        return 1
    return 0
