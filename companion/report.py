"""``companion report LOG``: one self-contained HTML file (figures inlined as PNG) from a flight
directory: the Parquet flight log, ``flight.json`` beside it and, when the flight had a truth
log, ``results.json`` (the error table against the truth).

Sections: flight summary and metadata; the paper-style figures (position and attitude against
their references, the coupling torque the model fed forward, the NN outputs); the error table;
loop timing histograms; link statistics; NN weight norms; when the firmware's own log is given
or found beside the flight (:func:`companion.fwlog.find_firmware_log`), its signals aligned with
the companion's (:mod:`companion.report_firmware`); safety events and the event log.
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import numpy as np

from companion.flight_log import read_flight_log


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return f'<img src="data:image/png;base64,{base64.b64encode(buf.getvalue()).decode()}"/>'


def _table(head: list[str], rows: list[list]) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def write_report(log_path: Path, out: Path, firmware_log: Path | None = None) -> dict:
    """Write the HTML; returns what it measured: ``{"firmware": firmware_summary or None}``.
    ``firmware_log``: a .ulg / .BIN to read (None: none). A firmware log that cannot be read
    raises :class:`companion.fwlog.FirmwareLogError` before anything is written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols, meta = read_flight_log(log_path)
    fwlog = None
    if firmware_log is not None:
        from companion.fwlog import read_firmware_log

        fwlog = read_firmware_log(firmware_log)
    d = log_path.parent
    flight = json.loads((d / "flight.json").read_text()) if (d / "flight.json").exists() else {}
    results = json.loads((d / "results.json").read_text()) if (d / "results.json").exists() else None
    t = cols["t_mission_s"]
    parts = [f"<h1>Flight report: {html.escape(str(meta.get('mission', '?')))} with "
             f"{html.escape(str(meta.get('controller', '?')))}</h1>"]
    summ = [["outcome", flight.get("outcome", "?")], ["cycles", flight.get("cycles", len(t))],
            ["log rows", len(t)], ["mission time (s)", f"{t[-1]:.2f}" if len(t) else "-"]]
    summ += [[k, v] for k, v in sorted(meta.items()) if k not in ("columns",)]
    parts.append("<h2>Flight</h2>" + _table(["", ""], summ))

    if len(t):
        fig, ax = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
        for i, a in enumerate("xyz"):
            ax[i, 0].plot(t, cols[f"{a}_m"], label=f"{a} (estimate)")
            ax[i, 0].plot(t, cols[f"ref_{a}_m"], "--", label=f"{a} reference")
            ax[i, 0].set_ylabel(f"{a} (m, NED)")
            ax[i, 0].legend(fontsize=7)
        for i, (a, b) in enumerate((("roll_rad", "roll_d_rad"), ("pitch_rad", "pitch_d_rad"), ("yaw_rad", "yaw_d_rad"))):
            ax[i, 1].plot(t, cols[a], label=a)
            ax[i, 1].plot(t, cols[b], "--", label=b)
            ax[i, 1].legend(fontsize=7)
        for a in ax[-1]:
            a.set_xlabel("mission time (s)")
        fig.suptitle("position and attitude (companion's estimate) against their references")
        fig.tight_layout()
        parts.append("<h2>Position and attitude</h2>" + _png(fig))

        fig, ax = plt.subplots(2, 1, figsize=(12, 5), sharex=True)
        for a in "xyz":
            ax[0].plot(t, cols[f"tau_dis_{a}_nm"], label=f"tau_dis {a}")
        ax[0].set_ylabel("coupling torque fed forward (N m)")
        ax[0].legend(fontsize=7)
        for a in ("nn_x", "nn_y", "nn_z", "nn_phi", "nn_theta", "nn_psi"):
            ax[1].plot(t, cols[a], label=a)
        ax[1].set_ylabel("NN outputs")
        ax[1].set_xlabel("mission time (s)")
        ax[1].legend(fontsize=7, ncol=3)
        fig.tight_layout()
        parts.append("<h2>Coupling model and network</h2>" + _png(fig))

    if results is not None:
        rows = []
        for name, r in results.get("controllers", {}).items():
            for w, axes in r.get("metrics", {}).items():
                rows.append([name, w] + [f"{axes[a]['rmse']:.4f}" for a in ("x", "y", "z", "phi", "theta", "psi")])
        parts.append("<h2>Errors against the truth (RMSE)</h2>"
                     + _table(["controller", "window", "x (m)", "y (m)", "z (m)", "phi (rad)", "theta (rad)",
                               "psi (rad)"], rows))
    elif len(t):
        e = np.stack([cols[f"{a}_m"] - cols[f"ref_{a}_m"] for a in "xyz"], axis=1)
        m = t > 5.0
        rmse = np.sqrt((e[m] ** 2).mean(axis=0)) if m.any() else np.full(3, np.nan)
        parts.append("<h2>Errors (companion's estimate against the reference, after 5 s; no truth log)</h2>"
                     + _table(["x (m)", "y (m)", "z (m)"], [[f"{v:.4f}" for v in rmse]]))

    if len(t):
        fig, ax = plt.subplots(1, 2, figsize=(12, 3.5))
        per = cols["period_ms"][cols["period_ms"] > 0]
        ax[0].hist(per, bins=80, color="C0")
        ax[0].set_xlabel("control period (ms, autopilot time)")
        ax[0].set_yscale("log")
        ax[1].hist(cols["compute_ms"], bins=80, color="C1")
        ax[1].set_xlabel("compute per cycle (ms, wall)")
        ax[1].set_yscale("log")
        fig.tight_layout()
        stats = [[k, flight.get(k)] for k in ("loop_rate_hz_mean", "period_ms_p50", "period_ms_p99", "jitter_ms_p99",
                                             "compute_ms_p50", "compute_ms_p99", "wall_jitter_ms_p99",
                                             "stale_episodes", "saturated_cycles") if k in flight]
        stats += [[f"cycles at the {k.replace('_', ' ')} limit", v]
                  for k, v in flight.get("saturation_cycles", {}).items()]
        parts.append("<h2>Loop timing</h2>" + _png(fig) + _table(["", ""], stats))

        fig, ax = plt.subplots(figsize=(12, 3))
        ax.plot(t, cols["nn_weight_norm"])
        ax.set_ylabel("max channel |W|")
        ax.set_xlabel("mission time (s)")
        fig.tight_layout()
        ratio = flight.get("nn_weight_bound_ratio_max")
        parts.append("<h2>NN weight norms</h2>" + _png(fig)
                     + (f"<p>largest |W_c| / bound_c over the flight: {ratio:.3f}</p>" if ratio is not None else ""))

    fw_summary = None
    if fwlog is not None and len(t):
        from companion.report_firmware import firmware_section

        section, fw_summary = firmware_section(cols, flight, fwlog, _png)
        parts.append(section)

    c = flight.get("counters", {})
    link = [[k, v] for k, v in c.get("mavlink", {}).items()] + [[f"state rejected: {k}", v]
                                                              for k, v in c.get("state_rejected", {}).items()]
    ts = flight.get("timesync", {})
    link += [[f"timesync {k}", v] for k, v in ts.items()]
    parts.append("<h2>Link</h2>" + _table(["", ""], link))
    parts.append("<h2>Safety events</h2>" + _table(["autopilot t (s)", "event"], flight.get("safety_events", [])))
    parts.append("<h2>Events</h2><ol>" + "".join(f"<li>{html.escape(e)}</li>" for e in flight.get("events", []))
                 + "</ol>")
    style = ("<style>body{font-family:sans-serif;max-width:1250px;margin:auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 8px;font-size:13px}img{max-width:100%}</style>")
    out.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>flight report</title>{style}"
                   f"</head><body>{''.join(parts)}</body></html>\n")
    return {"firmware": fw_summary}
