"""The report's firmware section: what only the firmware's own log knows, beside what the
companion asked for, on one clock.

From a :class:`companion.fwlog.FirmwareLog` aligned to the companion's flight log
(:func:`companion.fwlog.align_clocks`):

- rates: the body-rate setpoint the companion sent, the firmware's rate setpoint and the rate
  its loop measured;
- torque: the firmware's rate-loop output (normalised torque, the mixer's input) beside the
  torque the companion asked, divided by the companion's own model of the mixer
  (``firmware.torque_per_unit_nm`` of flight.json), so a wrong model shows as a gain;
- the motors' outputs and how often each sat at a limit, PX4's unallocated torque;
- the EKF's GNSS innovations.

:func:`firmware_summary` gives the figures as numbers (for the report's tables and for tests),
:func:`firmware_section` the HTML.
"""

from __future__ import annotations

import html

import numpy as np

from companion.fwlog import ClockAlignment, FirmwareLog, align_clocks

AXES = ("roll", "pitch", "yaw")
#: a motor within this of 0 or 1 (normalised) counts as at its limit
MOTOR_LIMIT_MARGIN = 0.01
#: a logged rate setpoint within this of one the companion sent is that setpoint (float32 on the
#: wire: ~1e-7 of a rad/s); searched over this many rows either side of the stamp
RATE_MATCH_TOL_RAD_S = 1e-4
RATE_MATCH_ROWS = 6


def _flying(cols: dict, flight: dict) -> np.ndarray:
    """Rows of the flight proper: from 1 s after lift-off (flight.json ``airborne_mission_s``) to
    the start of the landing step (its event), or the mission's span where those are not known.
    Take-off and landing run the firmware in other states (spool-up, landed relax) and would
    blur what the comparison is for."""
    import re

    t = cols["t_ap_s"]
    t0, t1 = flight.get("mission_start_autopilot_s"), flight.get("mission_end_autopilot_s")
    if t0 is None:
        return np.ones(t.size, dtype=bool)
    lo, hi = t0, (t1 if t1 is not None else t[-1])
    if flight.get("airborne_mission_s") is not None:
        lo = t0 + float(flight["airborne_mission_s"]) + 1.0
    for e in flight.get("events", []):
        m = re.match(r"step \d+: land at mission t = ([0-9.]+) s", e)
        if m:
            hi = min(hi, t0 + float(m.group(1)))
    m = (t >= lo) & (t <= hi)
    return m if m.sum() > 10 else (t >= t0) & (t <= (t1 if t1 is not None else t[-1]))


def firmware_summary(cols: dict, flight: dict, log: FirmwareLog, align: ClockAlignment | None = None) -> dict:
    """Numbers of the firmware section over the flight proper (:func:`_flying`: lift-off + 1 s
    to the landing step):

    ``clock``: the alignment; ``rate_sp_rms_diff_rad_s`` (3,): RMS of the firmware's rate
    setpoint minus the one the companion had sent last; ``rate_sp_sent_fraction``: the share of
    the firmware's logged rate setpoints that are a setpoint the companion sent (1.0 on PX4,
    which flies the offboard setpoint as it comes; near 0 on ArduCopter, whose RATE target is
    the setpoint after its input shaping) and ``rate_sp_delay_ms_p50`` their median delay from
    the companion's row; ``torque_gain_fw_over_model`` (3,): least-squares gain of the firmware's torque output
    on the companion's asked torque through its mixer model, and ``torque_r2`` (3,) its fit;
    ``motor_at_limit_fraction`` per motor; ``innovation_rms`` per signal and axis."""
    if align is None:
        align = align_clocks(cols["t_ap_s"], cols["roll_rad"], cols["pitch_rad"], log)
    out: dict = {"firmware": log.firmware, "version": log.version, "path": str(log.path),
                 "clock": align.as_dict(), "signals": {}}
    for name, s in log.signals.items():
        out["signals"][name] = {"source": s.source, "unit": s.unit, "samples": int(s.t_boot_s.size),
                                "rate_hz": round(s.rate_hz, 1)}
    t_ap = cols["t_ap_s"]
    fly = _flying(cols, flight)
    lo, hi = float(t_ap[fly][0]), float(t_ap[fly][-1])
    off = align.offset_s

    def inside(sig):
        tc = sig.t_boot_s + off  # on the companion's clock
        m = (tc >= lo) & (tc <= hi)
        return tc[m], sig.values[m]

    if log.has("rate_sp_frd_rad_s") and "p_sp_rad_s" in cols:
        tc, v = inside(log.get("rate_sp_frd_rad_s"))
        sent = np.stack([cols[f"{a}_sp_rad_s"] for a in "pqr"], axis=1)
        if tc.size and np.any(sent[fly] != 0.0):  # the firmware's own hold: the companion sent no rates
            last = np.clip(np.searchsorted(t_ap, tc, side="right") - 1, 0, t_ap.size - 1)
            held = sent[last]  # what the companion had sent last by the firmware's stamp
            out["rate_sp_rms_diff_rad_s"] = np.sqrt(np.mean((v - held) ** 2, axis=0)).round(5).tolist()
            # did each logged setpoint arrive as one the companion sent? The nearest of the rows
            # around the stamp (the clocks differ by the link's delay and the logger's stamping)
            best, at = np.full(tc.size, np.inf), last.copy()
            for k in range(-RATE_MATCH_ROWS, RATE_MATCH_ROWS + 1):
                j = np.clip(last - k, 0, t_ap.size - 1)
                e = np.abs(v - sent[j]).max(axis=1)
                at, best = np.where(e < best, j, at), np.minimum(best, e)
            ok = best <= RATE_MATCH_TOL_RAD_S
            out["rate_sp_sent_fraction"] = round(float(ok.mean()), 4)
            if ok.any():
                out["rate_sp_delay_ms_p50"] = round(float(np.median(tc[ok] - t_ap[at[ok]])) * 1e3, 2)
    per_unit = (flight.get("firmware") or {}).get("torque_per_unit_nm")
    if log.has("torque_sp_norm") and per_unit and "tau_ask_x_nm" in cols:
        tc, v = inside(log.get("torque_sp_norm"))
        asked = np.stack([cols[f"tau_ask_{a}_nm"] for a in "xyz"], axis=1)
        if tc.size > 10 and np.any(asked[fly] != 0.0):  # nothing asked: the firmware's own hold
            model = np.stack([np.interp(tc, t_ap, cols[f"tau_ask_{a}_nm"]) / per_unit[i]
                              for i, a in enumerate("xyz")], axis=1)
            gains, r2 = [], []
            for j in range(3):
                A = np.stack((model[:, j], np.ones(tc.size)), axis=1)
                c, *_ = np.linalg.lstsq(A, v[:, j], rcond=None)
                res = v[:, j] - A @ c
                gains.append(round(float(c[0]), 4))
                r2.append(round(float(1.0 - res.var() / v[:, j].var()) if v[:, j].var() > 0 else 0.0, 3))
            out["torque_gain_fw_over_model"], out["torque_r2"] = gains, r2
    if log.has("motor_norm"):
        s = log.get("motor_norm")
        tc, v = inside(s)
        if tc.size:
            at = (v <= MOTOR_LIMIT_MARGIN) | (v >= 1.0 - MOTOR_LIMIT_MARGIN)
            out["motor_at_limit_fraction"] = dict(zip(s.labels, at.mean(axis=0).round(4).tolist()))
            out["motor_mean"] = dict(zip(s.labels, v.mean(axis=0).round(4).tolist()))
    for name in ("innov_vel_ned_m_s", "innov_pos_ned_m"):
        if log.has(name):
            tc, v = inside(log.get(name))
            if tc.size:
                out.setdefault("innovation_rms", {})[name] = np.sqrt(np.mean(v ** 2, axis=0)).round(5).tolist()
    return out


def _table(head, rows) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def firmware_section(cols: dict, flight: dict, log: FirmwareLog, png) -> tuple[str, dict]:
    """(HTML, summary). ``png(fig) -> str`` inlines a matplotlib figure."""
    import matplotlib.pyplot as plt

    summ = firmware_summary(cols, flight, log)
    off = summ["clock"]["offset_ms"] * 1e-3
    t0 = flight.get("mission_start_autopilot_s", float(cols["t_ap_s"][0]))
    t_ap, tm = cols["t_ap_s"], cols["t_ap_s"] - t0
    fly = _flying(cols, flight)
    lo, hi = float(t_ap[fly][0]), float(t_ap[fly][-1])

    def fw(name):
        s = log.get(name)
        tc = s.t_boot_s + off
        m = (tc >= lo - 2.0) & (tc <= hi + 2.0)
        return tc[m] - t0, s.values[m], s

    ck = summ["clock"]
    parts = [f"<h2>The firmware's own log ({html.escape(log.firmware)} {html.escape(log.version)})</h2>",
             f"<p>{html.escape(str(log.path))}. Clock: firmware + {ck['offset_ms']} ms = companion "
             f"(roll / pitch RMS difference {ck['rms_mrad']} mrad at that offset, {ck['rms_at_zero_mrad']} at 0; "
             f"{ck['samples']} samples"
             + ("" if ck["determined"] else f"; <b>not determined: {html.escape(ck['reason'])}</b>") + ").</p>",
             _table(["signal", "from", "unit", "samples", "rate (Hz)"],
                    [[k, v["source"], v["unit"], v["samples"], v["rate_hz"]] for k, v in summ["signals"].items()])]

    if log.has("rate_sp_frd_rad_s") or log.has("rate_frd_rad_s"):
        fig, ax = plt.subplots(3, 1, figsize=(12, 7), sharex=True)
        for j, a in enumerate("pqr"):
            ax[j].plot(tm[fly], cols[f"{a}_sp_rad_s"][fly], lw=0.8, label="companion: rate setpoint sent")
            if log.has("rate_sp_frd_rad_s"):
                x, v, _ = fw("rate_sp_frd_rad_s")
                ax[j].plot(x, v[:, j], lw=0.8, label="firmware: rate setpoint")
            if log.has("rate_frd_rad_s"):
                x, v, _ = fw("rate_frd_rad_s")
                ax[j].plot(x, v[:, j], lw=0.8, label="firmware: measured rate")
            ax[j].set_ylabel(f"{AXES[j]} (rad/s, FRD)")
        ax[0].legend(fontsize=7, ncol=3)
        ax[-1].set_xlabel("mission time (s)")
        fig.tight_layout()
        rows = [[AXES[j], f"{v:.4f}"] for j, v in enumerate(summ.get("rate_sp_rms_diff_rad_s", []))]
        note = ""
        if "rate_sp_sent_fraction" in summ:
            note = (f"<p>{100 * summ['rate_sp_sent_fraction']:.1f} % of the firmware's logged rate setpoints are a "
                    f"setpoint the companion sent"
                    + (f" (median {summ['rate_sp_delay_ms_p50']} ms after the companion's row)"
                       if "rate_sp_delay_ms_p50" in summ else "")
                    + (". ArduCopter logs its shaped rate target (acceleration limits, attitude-target "
                       "feedback), not the received setpoint." if log.firmware == "ardupilot" else ".") + "</p>")
        parts.append("<h3>Body rates</h3>" + png(fig) + note
                     + (_table(["axis", "RMS firmware setpoint - last sent (rad/s)"], rows) if rows else ""))

    if log.has("torque_sp_norm"):
        per_unit = (flight.get("firmware") or {}).get("torque_per_unit_nm")
        fig, ax = plt.subplots(3, 1, figsize=(12, 7), sharex=True)
        x, v, _ = fw("torque_sp_norm")
        for j, a in enumerate("xyz"):
            if per_unit and f"tau_ask_{a}_nm" in cols:
                ax[j].plot(tm[fly], cols[f"tau_ask_{a}_nm"][fly] / per_unit[j], lw=0.6, color="C1",
                           label=f"companion: torque asked / its mixer model ({per_unit[j]:.3g} N m per unit)")
            ax[j].plot(x, v[:, j], lw=1.0, color="C0", label="firmware: rate-loop output (mixer input)")
            ax[j].set_ylabel(f"{AXES[j]} torque (normalised)")
        ax[0].legend(fontsize=7)
        ax[-1].set_xlabel("mission time (s)")
        fig.tight_layout()
        rows = [[AXES[j], g, r] for j, (g, r) in enumerate(zip(summ.get("torque_gain_fw_over_model", []),
                                                                summ.get("torque_r2", [])))]
        parts.append("<h3>Torque</h3>" + png(fig)
                     + (_table(["axis", "gain firmware / companion's model", "R2"], rows) if rows else ""))

    if log.has("motor_norm"):
        n_sub = 2 if log.has("unallocated_norm") else 1
        fig, ax = plt.subplots(n_sub, 1, figsize=(12, 3.2 * n_sub), sharex=True, squeeze=False)
        x, v, s = fw("motor_norm")
        for j, lab in enumerate(s.labels):
            ax[0, 0].plot(x, v[:, j], lw=0.8, label=lab)
        ax[0, 0].set_ylabel("motor output (0..1)")
        ax[0, 0].legend(fontsize=7, ncol=len(s.labels))
        if n_sub == 2:
            x, v, _ = fw("unallocated_norm")
            for j in range(3):
                ax[1, 0].plot(x, v[:, j], lw=0.8, label=AXES[j])
            ax[1, 0].set_ylabel("unallocated torque (normalised)")
            ax[1, 0].legend(fontsize=7)
        ax[-1, 0].set_xlabel("mission time (s)")
        fig.tight_layout()
        rows = [[k, summ["motor_mean"][k], f"{100 * f:.2f} %"] for k, f in summ.get("motor_at_limit_fraction", {}).items()]
        parts.append("<h3>Motors and saturation</h3>" + png(fig)
                     + _table(["motor", "mean output", "samples at a limit (mission)"], rows))

    innov = [n for n in ("innov_vel_ned_m_s", "innov_pos_ned_m") if log.has(n)]
    if innov:
        fig, ax = plt.subplots(len(innov), 1, figsize=(12, 3 * len(innov)), sharex=True, squeeze=False)
        for i, n in enumerate(innov):
            x, v, s = fw(n)
            for j, lab in enumerate(s.labels):
                ax[i, 0].plot(x, v[:, j], lw=0.8, label=lab)
            ax[i, 0].set_ylabel(f"GNSS {'velocity' if 'vel' in n else 'position'} innovation ({s.unit})")
            ax[i, 0].legend(fontsize=7, ncol=3)
        ax[-1, 0].set_xlabel("mission time (s)")
        fig.tight_layout()
        rows = [[n, *[f"{x:.4f}" for x in v]] for n, v in summ.get("innovation_rms", {}).items()]
        parts.append("<h3>Estimator innovations</h3>" + png(fig) + _table(["signal", "RMS N", "E", "D"], rows))
    return "".join(parts), summ
