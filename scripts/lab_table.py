"""The paper mission on real firmware under each sensing profile: the bench's GNSS fix, the
motion-capture lab (``configs/mocap/lab_default.yaml``, through the companion's mocap service,
no GNSS), the lab losing the body for 0.5 s and for 3 s, and an RTK receiver outdoors
(``configs/gnss/rtk.yaml``). PX4 quad and ArduCopter hexa, ANNB, one flight per row.

Per row: ANNB X / Y RMSE on the truth log over the arm motion, the firmware's own estimate
error (X / Y RMSE against the truth), for an outage the vehicle's largest distance from where
the lab lost it (during the outage / until 2 s after), and the outcome.

    python -m scripts.lab_table [--quick] [--docs] [--out DIR]

Prints one JSON object; ``--docs`` writes the table into docs/mocap.md and the README's rows
(the lab on both firmwares and PX4 on RTK: the rows the tests guard) between their markers. ``--quick``: PX4 only. Needs the
firmware binaries (``FIRMWARE_DIR``); skips, saying so, without them.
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
MISSION = ROOT / "configs/missions/paper_sim.yaml"
VEHICLE = {"px4": "paper_quad.yaml", "arducopter": "paper_hexa.yaml"}
FW_NAME = {"px4": "PX4 quad", "arducopter": "ArduCopter hexa"}
#: (name, what the row flies, mocap profile, GNSS profile)
PROFILES = (("bench GNSS", "the bench's fix: 5 mm, 10 Hz (PX4) / 5 Hz (ArduCopter SITL), no delay", None, None),
            ("mocap lab", "QTM 240 Hz, 10 ms, 1 mm, occlusions; no GNSS", "lab_default.yaml", None),
            ("mocap, body lost 0.5 s", "the lab, the body lost 10 s into the mission", "lab_lost_half_second.yaml", None),
            ("mocap, body lost 3 s", "the lab, the body lost 10 s into the mission", "lab_lost_three_seconds.yaml", None),
            ("RTK GNSS", "15 mm, 5 Hz, 150 ms; the firmware's own GNSS fusion", None, "rtk.yaml"))
#: the README's rows, (firmware, sensing): those a test bounds at twice their figure
#: (tests/sim_bridge/firmware/test_mocap_flight.py, test_rtk_flight.py); docs/mocap.md has them all
README_ROWS = {(FW_NAME["px4"], "mocap lab"), (FW_NAME["arducopter"], "mocap lab"), (FW_NAME["px4"], "RTK GNSS")}
BEGIN, END = "<!-- lab-table:begin -->", "<!-- lab-table:end -->"
DOC, README = ROOT / "docs/mocap.md", ROOT / "README.md"


def fly_row(fw: str, profile: tuple, out: Path, fw_dir: Path, instance: int) -> dict:
    from sim_bridge.firmware.flight import FlightSpec, fly

    name, what, mocap, gnss = profile
    spec = FlightSpec(fw, ROOT / "configs/vehicles" / VEHICLE[fw], "annb", MISSION, out, fw_dir, instance,
                      timeout_s=600.0, mocap=ROOT / "configs/mocap" / mocap if mocap else None,
                      gnss=ROOT / "configs/gnss" / gnss if gnss else None)
    with contextlib.redirect_stdout(sys.stderr):  # the runner's progress; stdout is the JSON
        rc = asyncio.run(fly(spec))
    row = {"firmware": FW_NAME[fw], "sensing": name, "what": what, "companion_exit": rc}
    try:
        f = json.loads((out / "flight/flight.json").read_text())
        rec = json.loads((out / "firmware_flight.json").read_text())
        res = json.loads((out / "flight/results.json").read_text())["controllers"]["annb"]
    except (OSError, KeyError, json.JSONDecodeError) as exc:
        return {**row, "error": str(exc)}
    m, est = res["metrics"]["arm_motion"], res["estimate_error"]["arm_motion"]
    row.update({"outcome": f["outcome"], "x_mm": _mm(m["x"]["rmse"]), "y_mm": _mm(m["y"]["rmse"]),
                "est_x_mm": _mm(est["x"]["rmse"]), "est_y_mm": _mm(est["y"]["rmse"]),
                "loop_rate_hz": round(f["loop_rate_hz_mean"], 1) if f.get("loop_rate_hz_mean") else None})
    outages = (rec.get("mocap") or {}).get("outages") or []
    if outages:
        row["drift_during_mm"] = _mm(outages[0].get("drift_during_m"))
        row["drift_max_mm"] = _mm(outages[0].get("drift_max_m"))
    return row


def _mm(v):
    return None if v is None else round(1000.0 * float(v), 1)


HEAD = ("firmware", "sensing", "ANNB X / Y RMSE (mm)", "firmware's estimate X / Y error (mm)",
        "outage drift during / 2 s after (mm)", "outcome")


def table(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['firmware']} | {r['sensing']} | - | - | - | {r['error']} |")
            continue
        drift = f"{r['drift_during_mm']} / {r['drift_max_mm']}" if "drift_max_mm" in r else "-"
        lines.append(f"| {r['firmware']} | {r['sensing']} | {r['x_mm']} / {r['y_mm']} | "
                     f"{r['est_x_mm']} / {r['est_y_mm']} | {drift} | {r['outcome']} |")
    return "\n".join(lines)


def readme_table(rows: list[dict]) -> str:
    """The README's rows, with the figures the tests guard: the hold and the outcome."""
    lines = ["| firmware | sensing | ANNB X / Y RMSE (mm) | outcome |", "|---|---|---|---|"]
    lines += [f"| {r['firmware']} | {r['sensing']} | {r['x_mm']} / {r['y_mm']} | {r['outcome']} |"
              for r in rows if (r["firmware"], r["sensing"]) in README_ROWS and "error" not in r]
    return "\n".join(lines)


def write_docs(rows: list[dict]) -> None:
    for p, text in ((DOC, table(rows)), (README, readme_table(rows))):
        doc = p.read_text()
        if BEGIN not in doc:
            raise SystemExit(f"{p}: no {BEGIN} marker")
        block = f"{BEGIN}\n{text}\n{END}"
        p.write_text(re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _, b=block: b, doc, flags=re.S))


def run(quick: bool, out: Path, docs: bool = False) -> dict:
    from sim_bridge.firmware.sitl import FirmwareError, find_firmware_dir

    try:
        fw_dir = find_firmware_dir(os.environ.get("FIRMWARE_DIR"))
    except FirmwareError as exc:
        return {"skipped": str(exc)}
    plan = [(fw, p) for fw in (("px4",) if quick else VEHICLE) for p in PROFILES]
    rows = []
    for n, (fw, p) in enumerate(plan):
        print(f"[lab_table] {n + 1}/{len(plan)}: {FW_NAME[fw]}, {p[0]}", file=sys.stderr, flush=True)
        slug = re.sub(r"[^a-z0-9]+", "_", p[0].lower()).strip("_")
        rows.append(fly_row(fw, p, out / f"{fw}_{slug}", fw_dir, instance=6))
    if docs:
        write_docs(rows)
    return {"rows": rows, "table_md": table(rows)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/lab_table", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="PX4 only")
    ap.add_argument("--docs", action="store_true", help="write the table into docs/mocap.md and the README")
    ap.add_argument("--out", default=str(ROOT / "results/lab_table"), help="flight folders (replaced)")
    args = ap.parse_args(argv)
    print(json.dumps(run(args.quick, Path(args.out), args.docs), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
