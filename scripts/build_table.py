"""The paper mission on real firmware on built vehicles: the plant flies the aircraft as built
(``configs/builds/*.yaml``), the firmware's parameters and the companion's model stay the
nominal vehicle file's. Per firmware and frame, per plant (the nominal file, the workshop
build, the heavy build, the workshop build grasping an undeclared 375 g at 9 s), per
controller (ANNB with the paper's gains and with the stiffer ``annb_stiff``, the PID with the same
coupling feed-forward ``pid_ff``, the companion's PID, and the firmware's own position hold): one
flight each.

Per row: X / Y RMSE on the truth log over the arm motion, and the outcome. The README's rows
(those a test bounds) are flown three times and give the worst X and the worst Y. Which missions are
which: ``annb_stiff``'s gains were chosen on ``conformance_excite_short.yaml`` flown on the builds
(training); the paper missions and the grasp are held out from that choice. The other
controllers' gains come from the paper or the nominal vehicle's flights.

    python -m scripts.build_table [--quick] [--firmware px4|arducopter] [--mission FILE] [--docs] [--out DIR] [--resume]

Each flight's row is kept beside its folder (``OUT/<row>.row.json``); ``--resume`` takes the rows
already flown for this mission from there and flies only the rest, so a run cut off goes on where
it stopped. Prints one JSON object; ``--docs`` writes the table into docs/builds.md and the README's rows (the
ones the tests guard) between their markers.
``--quick``: PX4 quad and ArduCopter hexa, the nominal file, the two builds and the grasp; both ANNBs,
``pid_ff`` and the PID.
Needs the firmware binaries (``FIRMWARE_DIR``); skips, saying so, without them.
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
FRAMES = (("px4", "quad"), ("arducopter", "hexa"), ("px4", "hexa"), ("arducopter", "quad"))
FW_NAME = {"px4": "PX4", "arducopter": "ArduCopter"}
#: (row name, build file stem or None for the nominal file)
PLANTS = (("nominal", None), ("workshop build", "workshop"), ("heavy build", "heavy"),
          ("workshop + 375 g grasp", "workshop_grasp"))
CONTROLLERS = ("annb_stiff", "annb", "pid_ff", "pid", "autopilot")
BEGIN, END = "<!-- build-table:begin -->", "<!-- build-table:end -->"
DOC, README = ROOT / "docs/builds.md", ROOT / "README.md"
#: the README's rows, (firmware, plant, controller): those a test bounds at twice their figure
#: (tests/sim_bridge/firmware/test_built_flight.py); docs/builds.md has them all
README_ROWS = {("PX4 quad", "workshop build", "annb_stiff"), ("ArduCopter hexa", "workshop build", "annb_stiff")}
#: the README's rows are flown this many times and give the worst X and Y: one flight's figure,
#: bounded at twice itself, is one lucky flight's
README_REPEATS = 3


def fly_row(fw: str, frame: str, plant: tuple, controller: str, mission: Path, out: Path, fw_dir: Path) -> dict:
    from sim_bridge.firmware.flight import FlightSpec, fly

    name, stem = plant
    build = ROOT / "configs/builds" / f"paper_{frame}_{stem}.yaml" if stem else None
    spec = FlightSpec(fw, ROOT / "configs/vehicles" / f"paper_{frame}.yaml", controller, mission, out, fw_dir,
                      instance=7, timeout_s=600.0, build=build)
    with contextlib.redirect_stdout(sys.stderr):  # the runner's progress; stdout is the JSON
        rc = asyncio.run(fly(spec))
    row = {"firmware": f"{FW_NAME[fw]} {frame}", "plant": name, "controller": controller, "companion_exit": rc}
    try:
        f = json.loads((out / "flight/flight.json").read_text())
        res = json.loads((out / "flight/results.json").read_text())["controllers"][controller]
    except (OSError, KeyError, json.JSONDecodeError) as exc:
        return {**row, "error": f"no result: {exc}"}
    m = res["metrics"].get("arm_motion") or next(iter(res["metrics"].values()))  # the mission's window
    row.update({"outcome": f["outcome"], "x_mm": _mm(m["x"]["rmse"]), "y_mm": _mm(m["y"]["rmse"])})
    return row


def _mm(v):
    return None if v is None else round(1000.0 * float(v), 1)


def table(rows: list[dict]) -> str:
    """One line per firmware and plant, one column per controller (X / Y mm)."""
    ctrls = [c for c in CONTROLLERS if any(r["controller"] == c for r in rows)]
    lines = ["| firmware | plant | " + " | ".join(f"{c} X / Y (mm)" for c in ctrls) + " |",
             "|" + "---|" * (2 + len(ctrls))]
    keys = list(dict.fromkeys((r["firmware"], r["plant"]) for r in rows))
    for fw, plant in keys:
        cells = []
        for c in ctrls:
            r = next((r for r in rows if (r["firmware"], r["plant"], r["controller"]) == (fw, plant, c)), None)
            if r is None:
                cells.append("-")
            elif "error" in r:
                cells.append(r["error"])
            else:
                cells.append(f"{r['x_mm']} / {r['y_mm']}" + _outcome_note(r["outcome"]) + _worst_note(r))
        lines.append(f"| {fw} | {plant} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _outcome_note(outcome: str) -> str:
    """Nothing for a flight that flew its mission and landed; else what stopped it, short."""
    if outcome == "landed and disarmed":
        return ""
    if outcome.startswith("mission aborted"):
        m = re.search(r"step \d+ \((\w+)", outcome)
        return f" (aborted in {m.group(1)})" if m else " (aborted)"
    return f" ({outcome.split(';')[0]})"


def _worst_note(row: dict) -> str:
    return f" (worst of {len(row['flights'])})" if "flights" in row else ""


def readme_table(rows: list[dict]) -> str:
    """The README's rows, the figures the tests guard."""
    lines = ["| firmware | plant | controller | X / Y RMSE (mm) | outcome |", "|---|---|---|---|---|"]
    lines += [f"| {r['firmware']} | {r['plant']} | {r['controller']} | {r['x_mm']} / {r['y_mm']}{_worst_note(r)} "
              f"| {r['outcome']} |"
              for r in rows if (r["firmware"], r["plant"], r["controller"]) in README_ROWS and "error" not in r]
    return "\n".join(lines)


def write_docs(rows: list[dict], mission: Path, quick: bool = False) -> None:
    rel = mission.relative_to(ROOT)
    head = (f"`python -m scripts.build_table{' --quick' if quick else ''} --mission {rel}`, one flight per row "
            f"(the README's rows: the worst of {README_REPEATS}).\n\n")
    for p, text in ((DOC, head + table(rows)), (README, head + readme_table(rows))):
        doc = p.read_text()
        if BEGIN not in doc:
            raise SystemExit(f"{p}: no {BEGIN} marker")
        block = f"{BEGIN}\n{text}\n{END}"
        p.write_text(re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _, b=block: b, doc, flags=re.S))


def plan(quick: bool, firmware: str | None = None) -> list[tuple]:
    frames = [f for f in (FRAMES[:2] if quick else FRAMES) if firmware in (None, f[0])]
    return [(fw, fr, p, c) for fw, fr in frames for p in PLANTS for c in (CONTROLLERS[:4] if quick else CONTROLLERS)]


def _kept_row(path: Path, mission: Path) -> dict | None:
    """A row flown before for this mission, or None (none kept, unreadable, or another mission)."""
    try:
        kept = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return kept["row"] if isinstance(kept, dict) and kept.get("mission") == str(mission) and "row" in kept else None


def worst_of(flights: list[dict]) -> dict:
    """One row from the flights of one row: the first's, with the worst X and the worst Y of
    them all and each flight's figures (``flights``); a flight with no result or one that did
    not land stands for the row."""
    if len(flights) == 1:
        return flights[0]
    bad = next((f for f in flights if "error" in f or f["outcome"] != "landed and disarmed"), None)
    if bad is not None:
        return bad
    return {**flights[0], "x_mm": max(f["x_mm"] for f in flights), "y_mm": max(f["y_mm"] for f in flights),
            "flights": [[f["x_mm"], f["y_mm"]] for f in flights]}


def run(quick: bool, mission: Path, out: Path, docs: bool = False, firmware: str | None = None,
        resume: bool = False) -> dict:
    from sim_bridge.firmware.sitl import FirmwareError, find_firmware_dir

    try:
        fw_dir = find_firmware_dir(os.environ.get("FIRMWARE_DIR"))
    except FirmwareError as exc:
        return {"skipped": str(exc)}
    rows, todo = [], plan(quick, firmware)
    for n, (fw, frame, plant, c) in enumerate(todo):
        print(f"[build_table] {n + 1}/{len(todo)}: {FW_NAME[fw]} {frame}, {plant[0]}, {c}", file=sys.stderr, flush=True)
        slug = re.sub(r"[^a-z0-9]+", "_", f"{fw}_{frame}_{plant[0]}_{c}".lower()).strip("_")
        guarded = (f"{FW_NAME[fw]} {frame}", plant[0], c) in README_ROWS
        flights = []
        for k in range(README_REPEATS if guarded else 1):
            name = slug if k == 0 else f"{slug}_{k + 1}"
            kept = _kept_row(out / f"{name}.row.json", mission) if resume else None
            if kept is None:
                kept = fly_row(fw, frame, plant, c, mission, out / name, fw_dir)
                out.mkdir(parents=True, exist_ok=True)
                (out / f"{name}.row.json").write_text(json.dumps({"mission": str(mission), "row": kept}))
            flights.append(kept)
            print(f"[build_table]   {kept}", file=sys.stderr, flush=True)
        rows.append(worst_of(flights))
    if docs:
        write_docs(rows, mission, quick)
    return {"mission": str(mission), "rows": rows, "table_md": table(rows)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/build_table", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="PX4 quad and ArduCopter hexa, builds only, no firmware hold")
    ap.add_argument("--mission", default=str(MISSION), help="mission file (default the paper mission)")
    ap.add_argument("--docs", action="store_true", help="write the table into docs/builds.md")
    ap.add_argument("--firmware", choices=("px4", "arducopter"), default=None, help="one firmware's rows only")
    ap.add_argument("--out", default=str(ROOT / "results/build_table"), help="flight folders (replaced)")
    ap.add_argument("--resume", action="store_true", help="keep the rows already flown into --out for this mission")
    args = ap.parse_args(argv)
    print(json.dumps(run(args.quick, Path(args.mission).resolve(), Path(args.out), args.docs, args.firmware,
                         args.resume), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
