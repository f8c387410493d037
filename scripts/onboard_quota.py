"""The companion in a slower computer's CPU: real-firmware short missions with the companion alone
inside a kernel CPU quota (``sim-bridge firmware-flight --companion-cpu PCT``; the firmware and
the physics outside it), at 100, 50, 25 and 12 % of one core per 4 ms period.

Two kinds of row per firmware:

- **raw**: the before-arming check off, the loop flown at 250 Hz whatever it keeps: the loop
  rate, period p99 / max, stale cycles, compute p50 / p99, the companion's CPU share, the
  kernel's throttled periods and the ANNB X / Y RMSE on the truth log;
- **checked**: the check on with the onboard configs' fallback (125 Hz) and load limit (80 %),
  at 40, 25 and 12 %: what the companion decides before arming (fits, falls back, refuses) and
  how the flight it then flies holds, each flown ``--repeat`` times (3): near a loop's need the
  verdict depends on the machine's moment, and one flight's hold is one sample.

The README gets PX4's checked rows (what the product does onboard; each guarded by
tests/sim_bridge/firmware/test_onboard_quota.py); docs/performance.md gets the whole table. The
raw rows depend on the host's speed and load: a starved loop's rate and hold are this
machine's, measured, not a property to guard.

    python -m scripts.onboard_quota [--quick] [--repeat N] [--docs] [--out DIR]

Prints one JSON object (``scripts/bench onboard_quota`` is this); ``--docs`` writes the tables
into docs/performance.md and the README between their markers. Needs root for the cgroup (it
says so and skips otherwise) and the firmware binaries (``FIRMWARE_DIR``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "configs/missions/paper_sim_short.yaml"
VEHICLE = {"px4": "paper_quad.yaml", "arducopter": "paper_hexa.yaml"}
FW_NAME = {"px4": "PX4 quad", "arducopter": "ArduCopter hexa"}
SHARES = (1.0, 0.5, 0.25, 0.12)
CHECKED_SHARES = (0.4, 0.25, 0.12)
FALLBACK_HZ = 125
BEGIN, END = "<!-- onboard-quota:begin -->", "<!-- onboard-quota:end -->"
FULL_DOC, README = ROOT / "docs/performance.md", ROOT / "README.md"


def _xy_mm(out: Path) -> tuple[float | None, float | None]:
    try:
        res = json.loads((out / "flight/results.json").read_text())["controllers"]["annb"]["metrics"]["arm_motion"]
    except (OSError, KeyError, json.JSONDecodeError):
        return None, None
    return round(res["x"]["rmse"] * 1e3, 1), round(res["y"]["rmse"] * 1e3, 1)


def fly_row(fw: str, share: float, checked: bool, out: Path, fw_dir: Path, instance: int) -> dict:
    from sim_bridge.firmware.flight import FlightSpec, fly

    fly_args = ("--budget", "on", "--fallback-rate-hz", str(FALLBACK_HZ)) if checked else ("--budget", "off")
    spec = FlightSpec(fw, ROOT / "configs/vehicles" / VEHICLE[fw], "annb", MISSION, out, fw_dir, instance,
                      companion_cpu_share=None if share >= 1.0 else share, fly_args=fly_args, timeout_s=400.0)
    with contextlib.redirect_stdout(sys.stderr):  # the runner's progress; stdout is the JSON
        rc = asyncio.run(fly(spec))
    row = {"firmware": FW_NAME[fw], "share_pct": round(share * 100), "check": "on" if checked else "off",
           "companion_exit": rc}
    try:
        f = json.loads((out / "flight/flight.json").read_text())
        rec = json.loads((out / "firmware_flight.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        return {**row, "error": str(exc)}
    cycles = f.get("cycles") or 0
    row.update({
        "outcome": f["outcome"], "control_rate_hz": f.get("control_rate_hz"),
        "headroom": f.get("headroom"), "loop_rate_hz": _r(f.get("loop_rate_hz_mean"), 1),
        "period_ms_p99": f.get("period_ms_p99"), "period_ms_max": _r(f.get("period_ms_max"), 2),
        "stale_cycles": f.get("stale_cycles"),
        "stale_pct": round(100.0 * f["stale_cycles"] / (cycles + f["stale_cycles"]), 2) if cycles else None,
        "compute_ms_p50": f.get("compute_ms_p50"), "compute_ms_p99": f.get("compute_ms_p99"),
        "cpu_share_mission": _r(f.get("cpu_share_mission"), 3), "cpu_quota": rec.get("cpu_quota")})
    row["x_mm"], row["y_mm"] = _xy_mm(out)
    return row


def _r(v, n):
    return None if v is None else round(float(v), n)


HEAD = ("firmware", "CPU quota (% of a core)", "check", "decided", "loop rate (Hz)", "period p99 / max (ms)",
        "stale cycles", "compute p50 / p99 (ms)", "CPU share", "ANNB X / Y RMSE (mm)", "outcome")


def table(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
    for r in rows:
        lines.append("| " + " | ".join(_cells(r)) + " |")
    return "\n".join(lines)


def _cells(r: dict) -> list[str]:
    if "error" in r:
        return [r["firmware"], str(r["share_pct"]), r["check"], *["-"] * 7, r["error"]]
    flown = r["loop_rate_hz"] is not None and not r["outcome"].startswith("refused")
    dash = "-"
    return [r["firmware"], str(r["share_pct"]), r["check"], dash if r["check"] == "off" else _decided(r),
            str(r["loop_rate_hz"]) if flown else dash,
            f"{r['period_ms_p99']:.1f} / {r['period_ms_max']:.1f}" if flown else dash,
            f"{r['stale_cycles']} ({r['stale_pct']} %)" if flown and r["stale_pct"] is not None else dash,
            f"{r['compute_ms_p50']:.2f} / {r['compute_ms_p99']:.2f}" if flown else dash,
            str(r["cpu_share_mission"]) if flown else dash,
            f"{r['x_mm']} / {r['y_mm']}" if r["x_mm"] is not None else dash, r["outcome"].split(":")[0]]


def _decided(r: dict) -> str:
    h = r.get("headroom") or []
    if r["outcome"].startswith("refused"):
        said = "; ".join(f"{v['configured_rate_hz']:g} Hz: ran {v['rate_hz']:.0f} Hz on {100 * v['cpu_share']:.0f} % "
                         f"of {100 * v['available_share']:.0f} %" for v in h)
        return f"refused ({said})"
    if r.get("control_rate_hz") and len(h) > 1:
        return f"fell back to {r['control_rate_hz']:g} Hz"
    return f"fits at {r['control_rate_hz']:g} Hz" if r.get("control_rate_hz") else "-"


def readme_rows(rows: list[dict]) -> list[dict]:
    """The README's rows: PX4 with the check on."""
    return [r for r in rows if r["firmware"] == FW_NAME["px4"] and r["check"] == "on"]


def write_docs(rows: list[dict]) -> None:
    for p, text in ((FULL_DOC, table(rows)), (README, table(readme_rows(rows)))):
        doc = p.read_text()
        if BEGIN not in doc:
            raise SystemExit(f"{p}: no {BEGIN} marker")
        block = f"{BEGIN}\n{text}\n{END}"
        new = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _, b=block: b, doc, flags=re.S)
        p.write_text(new)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/onboard_quota", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="PX4 only: 100 and 25 %% raw, 40 and 12 %% checked")
    ap.add_argument("--docs", action="store_true", help="write the table into docs/performance.md and the README")
    ap.add_argument("--repeat", type=int, default=None, help="flights per checked row (default 3; --quick: 1)")
    ap.add_argument("--out", default=str(ROOT / "results/onboard_quota"), help="flight folders (replaced)")
    args = ap.parse_args(argv)
    repeat = args.repeat if args.repeat is not None else (1 if args.quick else 3)
    if repeat < 1:
        ap.error(f"--repeat {repeat}: at least 1")
    print(json.dumps(run(args.quick, Path(args.out), args.docs, repeat), indent=2))
    return 0


def run(quick: bool, out: Path, docs: bool = False, repeat: int = 1) -> dict:
    from sim_bridge.firmware.cpu_quota import available
    from sim_bridge.firmware.sitl import FirmwareError, find_firmware_dir

    why = available()
    if why is not None:
        return {"skipped": why}
    try:
        fw_dir = find_firmware_dir(os.environ.get("FIRMWARE_DIR"))
    except FirmwareError as exc:
        return {"skipped": str(exc)}
    plan = ([("px4", 1.0, False), ("px4", 0.25, False), ("px4", 0.4, True), ("px4", 0.12, True)] if quick else
            [(fw, s, False) for fw in VEHICLE for s in SHARES] + [(fw, s, True) for fw in VEHICLE for s in CHECKED_SHARES])
    flights = [(fw, share, checked, k) for fw, share, checked in plan for k in range(repeat if checked else 1)]
    rows = []
    for n, (fw, share, checked, k) in enumerate(flights):
        print(f"[onboard_quota] {n + 1}/{len(flights)}: {fw} in {share * 100:.0f} % of a core, check "
              f"{'on' if checked else 'off'}", file=sys.stderr, flush=True)
        name = f"{fw}_{round(share * 100)}_{'on' if checked else 'off'}" + (f"_{k + 1}" if k else "")
        rows.append(fly_row(fw, share, checked, out / name, fw_dir, instance=5))
    if docs:
        write_docs(rows)
    return {"rows": rows, "table_md": table(rows),
            "targets": {"quota_25_loop_rate_hz_min": 245, "quota_25_period_ms_p99_max": 8.0,
                        "quota_25_stale_pct_max": 0.5}}


if __name__ == "__main__":
    sys.exit(main())
