"""The fault matrix: every fault of configs/faults/ (plus the companion's own drills) flown
in SITL - bridge and companion as two processes, lockstep, realistic sensors - and one table:
fault, outcome, max position error after the fault, time to detect, records lost.

    python -m scripts.fault_matrix [--out DIR] [--only NAME ...] [--jobs N]
    python -m scripts.fault_matrix --soak MINUTES     # one long flight with random recoverable faults
    python -m scripts.fault_matrix --firmware px4 arducopter [--docs]   # the real firmware's rows
                                                  # (scripts/fault_matrix_firmware.py)

Outcome: ``recovered`` (flew the mission on and landed), ``failsafe`` (the companion gave up
control and the autopilot's failsafe took over), ``operator`` (a mode switch ended the
companion's control), ``landed`` (the companion landed on a fault), or the flight's outcome
text. Max position error: |truth - reference| (3-D) from the fault's start to the end of the
truth log. Time to detect: first matching companion event minus the fault's start, both on the
autopilot clock. Records lost: companion log rows short of its cycles, plus truth rows short
of the bridge's periods (must be 0).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from sim_bridge.scenario.flight_score import (
    read_truth_csv as _read_csv,  # the truth CSV, read as columns
)

ROOT = Path(__file__).resolve().parents[1]
MISSION = "configs/missions/paper_sim_short.yaml"

#: name, fault file (or None), companion options, what detection looks like (event prefix)[,
#: bridge options]
MATRIX = [
    ("none", None, "", None),
    ("mavlink_outage", "mavlink_outage", "", "stale"),
    ("mavlink_outage, COM_OF_LOSS_T 0.3 s", "mavlink_outage", "", "stale", "--param COM_OF_LOSS_T=0.3"),
    ("mavlink_stall (0.1 s)", "mavlink_stall", "", None),
    ("mavlink_loss", "mavlink_loss", "", None),
    ("mavlink_delay", "mavlink_delay", "", None),
    ("mavlink_dup_reorder", "mavlink_dup_reorder", "", None),
    ("dxl_drop", "dxl_drop", "", None),
    ("dxl_corrupt", "dxl_corrupt", "", None),
    ("dxl_silent", "dxl_silent", "", "arm fault"),
    ("dxl_overload", "dxl_overload", "", "arm fault"),
    ("imu_noise_bias", "imu_noise_bias", "", None),
    ("wind_gust", "wind_gust", "", None),
    ("payload_heavy", "payload_heavy", "", None),
    ("rotor_loss", "rotor_loss", "", None),
    ("mode_switch", "mode_switch_px4", "", "handed over"),
    ("nn_nan (drill)", None, "--drill nn_nan:8", "controller fault"),
]
DRILL_START_MISSION_S = 8.0


def fault_start_s(fault: str | None) -> float | None:
    if fault is None:
        return None
    from sim_bridge.faults.schedule import load_faults

    return load_faults(ROOT / f"configs/faults/{fault}.yaml").first_start_s


def fly(name: str, fault: str | None, fly_args: str, out: Path, port: int, mission: str = MISSION,
        bridge_args: str = "", env_extra: dict | None = None) -> int:
    env = dict(os.environ, BRIDGE_ARGS=bridge_args, **(env_extra or {}))
    if fault:
        env["FAULTS"] = str(ROOT / f"configs/faults/{fault}.yaml") if not fault.startswith("/") else fault
    env["FLY_ARGS"] = fly_args
    return subprocess.call([str(ROOT / "scripts/sitl_flight"), "px4", "annb", mission, str(out), str(port)],
                           cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def analyse(name: str, out: Path, t_fault: float | None, detect: str | None) -> dict:
    from companion.flight_log import read_flight_log

    meta = json.loads((out / "flight/flight.json").read_text())
    tr = _read_csv(out / "truth.csv", ("t_s", "x_ned_m", "y_ned_m", "z_ned_m"))
    t0 = meta["mission_start_autopilot_s"]
    if t_fault is None and name.endswith("(drill)") and t0 is not None:
        t_fault = t0 + DRILL_START_MISSION_S
    outcome = meta["outcome"]
    arm_frozen = any("arm frozen" in e for _, e in meta["safety_events"])
    fell_back = any(e.startswith("controller fault") for _, e in meta["safety_events"])
    if outcome.startswith(("landed", "mission aborted")):
        kind = "landed" if any("landing:" in e for _, e in meta["safety_events"]) else "recovered"
        kind += " (arm frozen)" if arm_frozen else " (PID fallback)" if fell_back else ""
    elif outcome.startswith("link lost"):
        kind = "failsafe"
    elif outcome.startswith("handed over"):
        kind = "operator"
    else:
        kind = outcome
    err_max = None
    fl, _ = read_flight_log(out / "flight/flight_log.parquet", ("t_ap_s", "ref_x_m", "ref_y_m", "ref_z_m"))
    if t0 is not None and len(tr["t_s"]) and len(fl["t_ap_s"]):
        pos = np.stack([tr["x_ned_m"], tr["y_ned_m"], tr["z_ned_m"]], axis=1)
        # the reference the companion flew; after its last cycle (a failsafe, an operator) the last one
        k = np.clip(np.searchsorted(fl["t_ap_s"], tr["t_s"], side="right") - 1, 0, len(fl["t_ap_s"]) - 1)
        ref = np.stack([fl["ref_x_m"][k], fl["ref_y_m"][k], fl["ref_z_m"][k]], axis=1)
        a = t_fault if t_fault is not None else t0 + 5.0  # no fault: after the take-off transient
        end = meta["mission_end_autopilot_s"] or tr["t_s"][-1]
        m = (tr["t_s"] >= a) & (tr["t_s"] <= (end if kind.startswith(("recovered", "landed")) else tr["t_s"][-1]))
        m &= tr["z_ned_m"] < pos[0, 2] - 0.2  # airborne
        if m.any():
            err_max = float(np.linalg.norm(pos[m] - ref[m], axis=1).max())
    detect_ms = None
    if detect is not None and t_fault is not None:
        if detect == "stale":
            det = [(t, ms, *rest) for t, ms, *rest in meta.get("stale_detections", []) if t >= t_fault - 1e-3]
            if det:  # the last state came at t; declared stale ms later of local time, which is the
                # autopilot's at its clock rate (the bridge runs on in an outage)
                rate = det[0][3] if len(det[0]) > 3 else 1.0
                detect_ms = det[0][0] - t_fault + det[0][1] * rate / 1e3
        else:
            ts = [t for t, e in meta["safety_events"] if e.startswith(detect) and t >= t_fault - 1e-3]
            if ts:
                detect_ms = ts[0] - t_fault
        detect_ms = None if detect_ms is None else max(0.0, detect_ms) * 1e3
    bridge = (out / "bridge.txt").read_text()
    mt = re.search(r"truth rows (\d+) of (\d+) periods", bridge)
    truth_lost = int(mt.group(2)) - int(mt.group(1)) if mt else None
    log_lost = meta["cycles"] - meta["log_rows"]
    lost = None if truth_lost is None else truth_lost + log_lost
    return {"fault": name, "outcome": kind, "max_pos_err_m": err_max, "detect_ms": detect_ms,
            "records_lost": lost, "nn_weight_bound_ratio_max": meta.get("nn_weight_bound_ratio_max"),
            "saturated_cycles": meta.get("saturated_cycles"), "events": [e for _, e in meta["safety_events"]][-4:]}


def table(rows: list[dict]) -> str:
    lines = ["| fault | outcome | max position error after the fault (m) | time to detect (ms) | records lost | NN max abs(W)/bound |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        e = "-" if r["max_pos_err_m"] is None else f"{r['max_pos_err_m']:.3f}"
        d = "-" if r["detect_ms"] is None else f"{r['detect_ms']:.0f}"
        lost = "?" if r["records_lost"] is None else str(r["records_lost"])
        w = "-" if r["nn_weight_bound_ratio_max"] is None else f"{r['nn_weight_bound_ratio_max']:.2f}"
        lines.append(f"| {r['fault']} | {r['outcome']} | {e} | {d} | {lost} | {w} |")
    return "\n".join(lines)


def soak(minutes: float, out: Path, seed: int = 7) -> dict:
    """One flight of ``minutes`` (simulated, lockstep) with recoverable faults at random times;
    reports the companion's and the bridge's peak memory against their first minute."""
    import yaml

    rng = random.Random(seed)
    dur = minutes * 60.0
    faults, t = [], 6.0
    kinds = [("mavlink_loss", {"percent": 5.0}), ("mavlink_duplicate", {"percent": 5.0}),
             ("mavlink_delay", {"delay_s": 0.002, "jitter_s": 0.002}), ("dxl_drop", {"percent": 3.0}),
             ("dxl_corrupt", {"percent": 3.0}), ("imu_noise", {"gyro_std_rad_s": 0.005, "accel_std_m_s2": 0.1}),
             ("wind_gust", {"peak_ned_m_s": [1.5, -1.0, 0.0]})]
    while t < dur - 10.0:
        k, p = rng.choice(kinds)
        faults.append({"kind": k, "start_s": round(t, 2), "duration_s": round(rng.uniform(1.0, 4.0), 2), **p})
        t += rng.uniform(5.0, 20.0)
    out.mkdir(parents=True, exist_ok=True)
    fpath = out / "soak_faults.yaml"
    fpath.write_text(yaml.safe_dump({"name": f"soak_{minutes:g}min", "seed": seed, "faults": faults}))
    mission = out / "soak_mission.yaml"
    mission.write_text(yaml.safe_dump({
        "name": f"soak_{minutes:g}min",
        "arm_start_q_rad": [0.0, 0.0, -1.5707963267948966, 0.0],
        "metrics_windows": {"soak": [6.0, dur]},
        "steps": [{"step": "takeoff", "alt_m": 1.0, "at_s": 1.0},
                  {"step": "hover", "duration_s": 5.0},
                  {"step": "arm_joints", "duration_s": dur - 6.0,
                   "sines": [{"joint": 1, "amplitude_rad": 0.8, "period_s": 20.0},
                             {"joint": 2, "amplitude_rad": 0.6, "period_s": 15.0}]},
                  {"step": "land"}]}))
    env = dict(os.environ, FAULTS=str(fpath), FLY_ARGS="")
    port = 20000 + rng.randrange(20000)
    proc = subprocess.Popen([str(ROOT / "scripts/sitl_flight"), "px4", "annb", str(mission), str(out / "flight"),
                             str(port)], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # (wall s, simulated s, process, RSS MB, phase): "flight" until the companion has written
    # flight.json (landed), then "after landing" (its error tables read both logs)
    rss: list[tuple[float, float, str, float, str]] = []
    wall0 = time.monotonic()
    landed = out / "flight" / "flight" / "flight.json"
    pids: dict[str, list[int]] = {}
    while proc.poll() is None:
        time.sleep(RSS_SAMPLE_S)
        done = _progress(out / "flight" / "truth.csv")
        phase = "after landing" if landed.exists() else "flight"
        for who, pat in (("companion", "companion fly"), ("bridge", "sim-bridge run")):
            if not pids.get(who):
                pids[who] = _pids(pat, str(out / "flight"))
            for pid in pids[who]:
                kb = _rss_kb(pid)
                if kb:
                    rss.append((time.monotonic() - wall0, done, who, kb / 1024.0, phase))
        print(f"\rsoak: {done:7.1f} / {dur:.0f} s simulated, {time.monotonic() - wall0:6.0f} s wall",
              end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    res = analyse(f"soak {minutes:g} min", out / "flight", None, None)
    fly_txt = (out / "flight" / "fly.txt").read_text()
    res["unhandled_exceptions"] = fly_txt.count("Traceback") + (out / "flight/bridge.txt").read_text().count("Traceback")
    res["faults_injected"] = len(faults)
    meta = json.loads(landed.read_text())
    res["saturation_cycles"] = meta.get("saturation_cycles")
    res["cycles"] = meta["cycles"]
    res.update(rss_summary(rss, minutes))
    with (out / "rss.csv").open("w") as f:
        f.write("wall_s,simulated_s,process,rss_mb,phase\n")
        f.writelines(f"{w:.1f},{t:.1f},{who},{m:.1f},{ph}\n" for w, t, who, m, ph in rss)
    _plot_rss(rss, res, out / "rss.png")
    return res


RSS_SAMPLE_S = 1.0
RSS_BOUND_MB_PER_MIN = 1.0  # the stated bound: first minute's RSS + this per simulated minute


def rss_summary(rss: list[tuple[float, float, str, float, str]], minutes: float) -> dict:
    """First-minute (simulated), in-flight peak and after-landing peak RSS per process, and
    whether the in-flight peak is within first minute + RSS_BOUND_MB_PER_MIN per minute."""
    res: dict = {}
    for who in ("companion", "bridge"):
        s = [(t, m, ph) for _, t, w, m, ph in rss if w == who]
        if not s:
            continue
        first = [m for t, m, ph in s if t <= 60.0 and ph == "flight"] or [s[0][1]]
        flight = [m for _, m, ph in s if ph == "flight"] or [s[0][1]]
        after = [m for _, m, ph in s if ph != "flight"]
        bound = max(first) + RSS_BOUND_MB_PER_MIN * minutes
        res[f"{who}_rss_mb_first_minute"] = round(max(first), 1)
        res[f"{who}_rss_mb_peak_in_flight"] = round(max(flight), 1)
        res[f"{who}_rss_mb_bound"] = round(bound, 1)
        res[f"{who}_rss_within_bound"] = max(flight) <= bound
        res[f"{who}_rss_mb_peak_after_landing"] = round(max(after), 1) if after else None
    return res


def _plot_rss(rss, res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4))
    for who, c in (("companion", "C0"), ("bridge", "C1")):
        s = [(t, m, ph) for _, t, w, m, ph in rss if w == who]
        if not s:
            continue
        fl = [(t, m) for t, m, ph in s if ph == "flight"]
        if fl:
            ax.plot(*zip(*fl), color=c, label=f"{who} (flight)")
        if f"{who}_rss_mb_bound" in res:
            ax.axhline(res[f"{who}_rss_mb_bound"], color=c, ls="--", lw=0.8, label=f"{who} bound")
        after = [m for _, m, ph in s if ph != "flight"]
        if after:
            ax.scatter([s[-1][0]] * len(after), after, color=c, marker="x", label=f"{who} after landing")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("RSS (MB)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pids(pattern: str, marker: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if pattern in cmd and marker in cmd:
                out.append(int(d.name))
    return out


def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _progress(truth: Path) -> float:
    try:
        with truth.open("rb") as f:
            f.seek(max(0, truth.stat().st_size - 400))
            last = f.read().splitlines()[-1].decode()
        return float(last.split(",")[0])
    except (OSError, ValueError, IndexError):
        return 0.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/faults")
    ap.add_argument("--only", nargs="*", default=None, help="names from the matrix")
    ap.add_argument("--jobs", type=int, default=2, help="flights at once (each is two processes)")
    ap.add_argument("--soak", type=float, default=None, metavar="MINUTES", help="run the soak flight instead")
    ap.add_argument("--firmware", nargs="+", choices=("px4", "arducopter"), default=None,
                    help="fly the real firmware's rows instead (FIRMWARE_DIR names the binaries)")
    ap.add_argument("--docs", action="store_true", help="with --firmware: write the table into docs/faults.md")
    args = ap.parse_args()
    out = Path(args.out)
    if args.firmware:
        from scripts.fault_matrix_firmware import run

        return run(args.firmware, args.only, args.jobs, out / "firmware", args.docs)
    if args.soak is not None:
        res = soak(args.soak, out / f"soak_{args.soak:g}min")
        print(json.dumps(res, indent=2))
        ok = (res["records_lost"] == 0 and res["unhandled_exceptions"] == 0 and res["outcome"].startswith("recovered")
              and all(res.get(f"{w}_rss_within_bound", False) for w in ("companion", "bridge")))
        return 0 if ok else 1
    rows = [r for r in MATRIX if args.only is None or r[0] in args.only]
    t0 = time.monotonic()

    def one(k_row):
        k, (name, fault, fly_args, detect, *extra) = k_row
        d = out / re.sub(r"[^a-z0-9_]+", "_", name)
        fly(name, fault, fly_args, d, 21000 + 97 * k + random.randrange(50), bridge_args=extra[0] if extra else "")
        r = analyse(name, d, fault_start_s(fault), detect)
        print(f"[{time.monotonic() - t0:5.0f} s] {name}: {r['outcome']}", file=sys.stderr, flush=True)
        return r

    with ThreadPoolExecutor(args.jobs) as ex:
        results = list(ex.map(one, enumerate(rows)))
    md = table(results)
    out.mkdir(parents=True, exist_ok=True)
    (out / "faults.md").write_text(md + "\n")
    (out / "faults.json").write_text(json.dumps(results, indent=2) + "\n")
    print(md)
    bad = [r["fault"] for r in results if r["records_lost"] not in (0,)]
    if bad:
        print(f"records lost in: {bad}", file=sys.stderr)
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
