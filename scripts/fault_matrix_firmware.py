"""The fault matrix on the real firmware: each fault of a real flight (the companion killed or
hung, the pilot taking over, the companion started in the air, the firmware's own battery and
fence failsafes) flown through real PX4 and ArduCopter SITL with ``sim-bridge firmware-flight
--fault``, one table: what the firmware's source and parameters say must happen, what did
(the modes the firmware went through, the companion's outcome), the drift from the truth log,
whether it landed, whether that is as designed, and the records lost.

    python -m scripts.fault_matrix --firmware px4 arducopter [--only NAME ...] [--jobs N] [--docs]

``--docs`` writes the table into docs/faults.md between its markers.
"""

from __future__ import annotations

import json
import queue
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "configs/missions/paper_sim_short.yaml"
VEHICLE = {"px4": "paper_quad.yaml", "arducopter": "paper_hexa.yaml"}
FW_NAME = {"px4": "PX4 quad", "arducopter": "ArduCopter hexa"}
DOC = ROOT / "docs/faults.md"
BEGIN, END = "<!-- firmware-faults:begin -->", "<!-- firmware-faults:end -->"


@dataclass(frozen=True)
class Row:
    name: str
    fault: dict  # firmware -> --fault spec (absent: not flown there)
    expected: dict  # firmware -> what must happen, from its source and parameters
    hold_s: float = 8.0


def _after(rec: dict) -> list[str]:
    return [m for t, m, armed in rec["modes"] or [] if t >= 0.0 and armed]


def as_designed(row: Row, fw: str, rec: dict, flight: dict) -> bool:
    """The row's rule, on the fault record and the companion's flight.json."""
    after, name, outcome = _after(rec), row.name, flight.get("outcome", "-")
    ok = rec["error"] is None and rec["disarmed"]
    if name == "companion killed (SIGKILL)":
        first = after[0] if after else None
        return ok and (first == "AUTO.LAND" and not rec["pilot_landed_it"] if fw == "px4"
                       else first == "LAND" and rec["pilot_landed_it"])  # ArduCopter: nothing until the pilot
    if name == "companion hung 2 s (SIGSTOP)":
        if fw == "px4":
            # "companion stalled" or "link lost": which deadline saw the gap first is a race
            return ok and "; autopilot failsafe (PX4 AUTO.LAND)" in outcome
        return ok and "still in ArduCopter GUIDED_NOGPS" in outcome and "landed" in outcome \
            and not rec["pilot_landed_it"]
    if name == "pilot takes over":
        return ok and outcome.startswith(f"handed over ({'PX4 POSCTL' if fw == 'px4' else 'ArduCopter LOITER'})")
    if name == "companion started in the air":
        return ok and rec["companion_exit"] == 4 and outcome.startswith("held off")
    if name == "battery failsafe":
        if fw == "px4":  # Hold for COM_FAIL_ACT_T, then Land
            return ok and outcome.startswith(("handed over (PX4 AUTO.LOITER)", "handed over (PX4 AUTO.LAND)")) \
                and "AUTO.LAND" in after
        return ok and outcome.startswith("handed over (ArduCopter LAND)")
    if name == "geofence breach":
        return ok and outcome.startswith("handed over (PX4 AUTO.LOITER)")
    if name == "arm bus lost":
        froze = any("arm frozen" in e for _, e in flight.get("safety_events", []))
        return ok and froze and outcome == "landed and disarmed"
    if name == "a rotor at 70 %":  # flown on, or the mission's own abort bound and a landing
        return ok and outcome.endswith("landed and disarmed") and not rec["pilot_landed_it"]
    raise KeyError(name)


ROWS = [
    Row("companion killed (SIGKILL)", {"px4": "kill:8", "arducopter": "kill:8"},
        {"px4": "offboard lost after COM_OF_LOSS_T (0.5 s), COM_OBL_RC_ACT 4: AUTO.LAND, lands by itself",
         "arducopter": "GUID_TIMEOUT (0.5 s): level, heading and altitude held in GUIDED_NOGPS, no horizontal "
                       "hold, no mode change: the pilot must land it"}),
    Row("companion hung 2 s (SIGSTOP)", {"px4": "hang:8:2", "arducopter": "hang:8:2"},
        {"px4": "AUTO.LAND after 0.5 s; the resumed companion sees the new mode and sends nothing more",
         "arducopter": "levelled after 0.5 s; the resumed companion finds GUIDED_NOGPS still on, gives up "
                       "control and lands it"}),
    Row("pilot takes over", {"px4": "pilot:8", "arducopter": "pilot:8"},
        {"px4": "POSCTL with the sticks centred: the companion stops on the heartbeat that shows it (1 Hz) "
                "and never takes it back",
         "arducopter": "LOITER at mid throttle: the companion stops on the heartbeat that shows it (10 Hz)"}),
    Row("companion started in the air", {"px4": "airborne", "arducopter": "airborne"},
        {"px4": "the pilot's AUTO.TAKEOFF hold: no command or setpoint from the companion, status 4",
         "arducopter": "the pilot's GUIDED take-off hold: no command or setpoint from the companion, status 4"}),
    Row("battery failsafe", {"px4": "param:2:SIM_BAT_DRAIN=10,SIM_BAT_MIN_PCT=0",
                             "arducopter": "param:1:SIM_BATT_VOLTAGE=10.0"},
        {"px4": "the simulated battery drains (10 %/s from here) to BAT_CRIT_THR (7 %): COM_LOW_BAT_ACT 2, "
                "AUTO.LOITER for COM_FAIL_ACT_T (5 s), then AUTO.LAND; the companion hands over",
         "arducopter": "10.0 V < BATT_LOW_VOLT (10.5 V) for BATT_LOW_TIMER (10 s): BATT_FS_LOW_ACT 1, LAND; "
                       "the companion hands over"}, hold_s=20.0),
    Row("arm bus lost", {"px4": "plant:dxl_silent", "arducopter": "plant:dxl_silent"},
        {fw: "servo 13 silent from mission t = 10 s (a cut cable): arm fault after arm_fault_cycles, the arm "
             "frozen, ANNB's frozen-arm twin; the mission flown on and landed" for fw in ("px4", "arducopter")}),
    Row("a rotor at 70 %", {"px4": "plant:rotor_loss", "arducopter": "plant:rotor_loss"},
        {fw: "rotor 1 at 70 % of its thrust from mission t = 10 s: the firmware's rate loop takes the torque; the "
             "companion flies on, or ends the mission at its 0.5 m abort bound, and lands" for fw in ("px4", "arducopter")}),
    Row("geofence breach", {"px4": "param:8:GF_MAX_VER_DIST=0.5"},
        {"px4": "1 m up, a 0.5 m height fence: GF_ACTION 2 (default), AUTO.LOITER (which descends inside the "
                "fence); the companion hands over, and lands nothing it no longer flies",
         "arducopter": "not flown: ArduCopter's fences are 10 m high and 30 m wide at the least "
                       "(FENCE_ALT_MAX, FENCE_RADIUS), beyond a lab mission"}),
]


def fly_row(row: Row, fw: str, out: Path, instance: int) -> dict:
    d = out / f"{fw}_{re.sub(r'[^a-z0-9]+', '_', row.name.lower()).strip('_')}"
    cmd = [str(Path(sys.executable).parent / "sim-bridge"), "firmware-flight", fw,
           str(ROOT / "configs/vehicles" / VEHICLE[fw]), "annb", str(MISSION), str(d), "--instance", str(instance),
           "--timeout", "600", "--fault", row.fault[fw], "--hold", str(row.hold_s)]
    with open(out / f"{d.name}.txt", "w") as log:
        rc = subprocess.call(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    return analyse(row, fw, d, rc)


def analyse(row: Row, fw: str, d: Path, rc: int) -> dict:
    res = {"firmware": fw, "fault": row.name, "spec": row.fault[fw], "expected": row.expected[fw], "rc": rc}
    try:
        rec = json.loads((d / "fault.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        return {**res, "outcome": f"no fault record ({exc})", "as_designed": False}
    fl = json.loads((d / "flight" / "flight.json").read_text()) if (d / "flight" / "flight.json").exists() else {}
    outcome = fl.get("outcome", "-")
    res.update(modes=_after(rec), outcome=outcome, drift_max_m=rec["drift_max_m"], landed=rec["disarmed"],
               pilot_landed_it=rec["pilot_landed_it"], error=rec["error"], companion_exit=rec["companion_exit"],
               as_designed=as_designed(row, fw, rec, fl), records=records(d, fl))
    return res


def records(d: Path, fl: dict) -> str:
    """Log rows short of the companion's cycles; a killed companion's log read from its
    journal, to its last whole batch (1000 rows, 4 s, by design)."""
    from companion.flight_log import read_flight_log

    try:
        cols, meta = read_flight_log(d / "flight" / "flight_log.parquet", ("t_mission_s",))
    except (OSError, ValueError) as exc:
        return f"log unreadable ({exc})"
    if meta.get("recovered_from_journal"):
        return f"killed: {len(cols['t_mission_s'])} rows from the journal"
    return str(fl["cycles"] - len(cols["t_mission_s"]))


def table(rows: list[dict]) -> str:
    lines = ["| firmware | fault | expected (the firmware's source and parameters) | firmware's modes after the fault "
             "| companion's outcome | max drift (m) | landed | as designed | records lost |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        drift = "-" if r.get("drift_max_m") is None else f"{r['drift_max_m']:.3f}"
        landed = {True: "yes" + (" (the pilot)" if r.get("pilot_landed_it") else ""), False: "no"}.get(r.get("landed"), "-")
        modes = " -> ".join(dict.fromkeys(r.get("modes") or [])) or "-"
        lines.append(f"| {FW_NAME[r['firmware']]} | {r['fault']} (`{r['spec']}`) | {r['expected']} | {modes} | "
                     f"{r['outcome']} | {drift} | {landed} | {'yes' if r['as_designed'] else 'NO'} | "
                     f"{r.get('records', '-')} |")
    return "\n".join(lines)


def write_docs(md: str) -> None:
    text = DOC.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{DOC}: no {BEGIN} / {END} markers")
    head, rest = text.split(BEGIN, 1)
    DOC.write_text(f"{head}{BEGIN}\n{md}\n{END}{rest.split(END, 1)[1]}")


def run(firmwares: list[str], only: list[str] | None, jobs: int, out: Path, docs: bool) -> int:
    out.mkdir(parents=True, exist_ok=True)
    todo = [(row, fw) for fw in firmwares for row in ROWS
            if fw in row.fault and (only is None or row.name in only)]
    t0 = time.monotonic()
    free = queue.Queue()  # firmware instances (ports) for the flights at once; PX4 takes 0-9
    for i in range(jobs):
        free.put(1 + i)

    def one(k_item):
        _, (row, fw) = k_item
        instance = free.get()
        try:
            r = fly_row(row, fw, out, instance=instance)
        finally:
            free.put(instance)
        print(f"[{time.monotonic() - t0:5.0f} s] {fw} {row.name}: {r['outcome']} "
              f"({'as designed' if r['as_designed'] else 'NOT as designed'})", file=sys.stderr, flush=True)
        return r

    with ThreadPoolExecutor(jobs) as ex:
        results = list(ex.map(one, enumerate(todo)))
    not_flown = [{"firmware": fw, "fault": row.name, "spec": "-", "expected": row.expected[fw], "outcome": "not flown",
                  "as_designed": True} for fw in firmwares for row in ROWS
                 if fw not in row.fault and fw in row.expected and (only is None or row.name in only)]
    md = table(results + not_flown)
    (out / "faults_firmware.md").write_text(md + "\n")
    (out / "faults_firmware.json").write_text(json.dumps(results, indent=2) + "\n")
    print(md)
    if docs:
        write_docs(md)
    bad = [f"{r['firmware']} {r['fault']}" for r in results if not r["as_designed"]]
    if bad:
        print(f"not as designed: {bad}", file=sys.stderr)
    return 1 if bad else 0
