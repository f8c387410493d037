"""Faults of a real flight, flown on the real firmware: the companion killed or hung in the air,
the pilot taking the vehicle over, the companion started on a vehicle already flying. The
harness (:func:`sim_bridge.firmware.flight.fly`) runs the flight; this module does the fault
at its time, has the pilot (:class:`sim_bridge.firmware.pilot.Pilot`) land the vehicle where
nobody else will, and measures what happened from the physics' truth log.

Kinds, ``--fault KIND:T[:D]``, ``param:T:NAME=VALUE`` or ``plant:NAME``. T and D are seconds
of the flight's ``--speed`` after the companion reports its mission's start (wall seconds times
the speed: an autopilot clock that runs slow under load reaches a little less mission time):
- ``kill``: SIGKILL to the companion at T;
- ``hang``: SIGSTOP at T, SIGCONT D s later (default 2);
- ``pilot``: at T the pilot switches to a position mode (PX4 POSCTL, ArduCopter LOITER) with the
  sticks centred;
- ``airborne``: before the companion starts, the pilot takes off with the firmware's own
  take-off and hold; the companion is started on the flying vehicle (T unused);
- ``plant:NAME``: a plant fault file (``configs/faults/NAME.yaml`` or a path: the arm bus lost,
  a rotor weakened) whose clock starts at the mission's start: ``sim-bridge physics
  --faults-start signal`` gets SIGUSR1 then, so its ``start_s`` are mission seconds;
- ``param``: at T the ground station sets a firmware parameter, which is how both SITLs are
  told of a failing battery (PX4 ``SIM_BAT_MIN_PCT``, ArduCopter ``SIM_BATT_VOLTAGE``) or given
  a fence the vehicle is outside of (PX4 ``GF_MAX_VER_DIST``).
After the fault the pilot waits for the companion to end (it lands, yields, or is dead), then
``hold_s`` (default ``HOLD_S``) of simulated time, then lands the vehicle if it is still armed
and not landing, and waits for the disarm.
"""

from __future__ import annotations

import asyncio
import json
import signal
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sim_bridge.firmware.pilot import Pilot, PilotError

ROOT = Path(__file__).resolve().parents[2]
KINDS = ("kill", "hang", "pilot", "airborne", "param", "plant")
#: simulated s the pilot watches after the fault before landing what still flies
HOLD_S = 8.0
#: the pilot's mode for taking over, per firmware
TAKE_OVER_MODE = {"px4": "POSCTL", "arducopter": "LOITER"}
#: the take-off height of the airborne start (m)
AIRBORNE_ALT_M = 1.0


@dataclass(frozen=True)
class FirmwareFault:
    kind: str
    at_mission_s: float = 8.0
    duration_s: float = 2.0
    params: tuple[tuple[str, float], ...] = ()  # kind "param": (NAME, VALUE) each, set in order
    plant_faults: Path | None = None  # kind "plant": the fault file
    hold_s: float = HOLD_S

    @staticmethod
    def parse(text: str, hold_s: float = HOLD_S) -> FirmwareFault:
        """``KIND[:T[:D]]`` or ``param:T:NAME=VALUE[,NAME=VALUE...]``; raises ValueError naming
        what is wrong."""
        parts = text.split(":")
        if parts[0] not in KINDS:
            raise ValueError(f"--fault {text!r}: kind must be one of {KINDS}")
        if parts[0] == "plant":
            return FirmwareFault._plant(text, ":".join(parts[1:]), hold_s)
        params: tuple[tuple[str, float], ...] = ()
        if parts[0] == "param":
            for item in (parts[2] if len(parts) == 3 else "").split(","):
                name, eq, value = item.partition("=")
                try:
                    params += ((name, float(value)),)
                except ValueError:
                    raise ValueError(f"--fault {text!r}: expected param:T:NAME=VALUE[,NAME=VALUE]") from None
                if not (eq and name.replace("_", "").isalnum()):
                    raise ValueError(f"--fault {text!r}: expected param:T:NAME=VALUE[,NAME=VALUE]")
            parts = parts[:2]
        try:
            nums = [float(x) for x in parts[1:]]
        except ValueError:
            raise ValueError(f"--fault {text!r}: expected KIND[:T[:D]] with T and D in seconds") from None
        if len(nums) > 2 or any(not v > 0 for v in nums):
            raise ValueError(f"--fault {text!r}: expected KIND[:T[:D]], T and D > 0")
        if not hold_s > 0:
            raise ValueError(f"--hold {hold_s}: must be > 0 s")
        return FirmwareFault(parts[0], *nums, params=params, hold_s=hold_s)


    @staticmethod
    def _plant(text: str, name: str, hold_s: float) -> FirmwareFault:
        from sim_bridge.faults.schedule import load_faults

        path = Path(name) if name.endswith((".yaml", ".yml")) else ROOT / "configs/faults" / f"{name}.yaml"
        if not path.is_file():
            raise ValueError(f"--fault {text!r}: no fault file {path}")
        first = load_faults(path).first_start_s  # a bad file is named here, before anything starts
        return FirmwareFault("plant", first, plant_faults=path, hold_s=hold_s)


@dataclass
class FaultRecord:
    """What the fault did (``fault.json``): times are CLOCK_MONOTONIC s unless named."""

    kind: str
    at_mission_s: float
    duration_s: float
    t_fault_mono_s: float | None = None
    #: (s after the fault, mode, armed) of every mode change the pilot saw, from before the fault
    modes: list | None = None
    pilot_landed_it: bool = False
    disarmed: bool = False
    companion_exit: int | None = None
    error: str | None = None
    #: from the truth log: max horizontal distance from the position at the fault, until disarmed (m)
    drift_max_m: float | None = None
    #: the companion's setpoints sent after the pilot saw the new mode (pilot), and the last one's delay (s)
    setpoints_after_take_over: int | None = None
    last_setpoint_after_take_over_s: float | None = None


class FaultRun:
    """One fault over one flight. ``on_line`` takes the companion's output lines (the pump);
    ``run`` does the fault and the pilot's landing."""

    def __init__(self, fault: FirmwareFault, firmware: str, pilot: Pilot, speed: float, say):
        self.fault, self.firmware, self.pilot, self.speed, self._say = fault, firmware, pilot, speed, say
        self.rec = FaultRecord(fault.kind, fault.at_mission_s, fault.duration_s)
        self.mission_started = asyncio.Event()
        self.held_off = asyncio.Event()

    def on_line(self, text: str) -> None:
        if "mission start at autopilot t" in text:
            self.mission_started.set()
        elif "held off:" in text:
            self.held_off.set()

    async def before_companion(self) -> None:
        # PX4 offers POSCTL only with manual control present ("Switching to Position is currently
        # not available"): its pilot holds the sticks from the start. ArduCopter refuses to arm
        # with the throttle stick off its bottom ("Throttle (RC3) is not neutral"): its pilot
        # takes the sticks at the take-over
        self.pilot.sticks = self.fault.kind == "pilot" and self.firmware == "px4"
        if self.fault.kind == "airborne":
            self._say(f"pilot: firmware take-off to {AIRBORNE_ALT_M:.1f} m before the companion starts")
            await asyncio.to_thread(self.pilot.take_off, AIRBORNE_ALT_M)
            self.rec.t_fault_mono_s = time.monotonic()

    async def _sim_sleep(self, s: float) -> None:
        await asyncio.sleep(s / self.speed)

    async def run(self, companion: asyncio.subprocess.Process, physics: asyncio.subprocess.Process | None = None) -> None:
        """The fault, then the landing; errors are kept in the record, not raised. ``physics``:
        the physics backend, told when the mission starts (kind plant)."""
        f, pilot = self.fault, self.pilot
        try:
            if f.kind == "airborne":
                await _first(self.held_off.wait(), companion.wait())
            else:
                await _first(self.mission_started.wait(), companion.wait())
                if companion.returncode is not None:
                    raise PilotError("the companion ended before its mission started")
                if f.kind == "plant":  # the schedule's clock starts now: its start_s are mission seconds
                    physics.send_signal(signal.SIGUSR1)
                await self._sim_sleep(f.at_mission_s)
                self.rec.t_fault_mono_s = time.monotonic()
                self._say(f"fault: {f.kind} at mission t = {f.at_mission_s:g} s")
                if f.kind == "kill":
                    companion.send_signal(signal.SIGKILL)
                elif f.kind == "hang":
                    companion.send_signal(signal.SIGSTOP)
                    await self._sim_sleep(f.duration_s)
                    companion.send_signal(signal.SIGCONT)
                elif f.kind == "plant":
                    pass  # the physics does it, on its own clock
                elif f.kind == "param":
                    for name, value in f.params:
                        await asyncio.to_thread(pilot.set_param, name, value)
                else:
                    pilot.sticks = True
                    await asyncio.to_thread(pilot.set_mode, TAKE_OVER_MODE[self.firmware])
            if f.kind != "airborne":  # the companion first lands, yields or is dead (an airborne
                # start's companion ends only once the pilot has disarmed)
                await companion.wait()
            await self._sim_sleep(f.hold_s)
            if pilot.armed and "LAND" not in pilot.mode_name():
                self._say(f"pilot: landing the vehicle ({pilot.mode_name()})")
                self.rec.pilot_landed_it = True
            await asyncio.to_thread(pilot.land)
        except (PilotError, ProcessLookupError) as exc:
            self.rec.error = str(exc)
            self._say(f"fault run: {exc}")
        self.rec.disarmed = not pilot.armed
        t0 = self.rec.t_fault_mono_s or 0.0
        self.rec.modes = [(round(m.t_mono_s - t0, 3), m.mode, m.armed) for m in pilot.modes]

    def finish(self, out: Path, companion_exit: int | None) -> dict:
        """The record with the truth log's figures, written to ``out/fault.json``."""
        self.rec.companion_exit = companion_exit
        try:
            self._measure(out)
        except (OSError, KeyError, ValueError) as exc:
            self.rec.error = self.rec.error or f"not measured: {exc}"
        d = asdict(self.rec)
        (out / "fault.json").write_text(json.dumps(d, indent=2) + "\n")
        return d

    def _measure(self, out: Path) -> None:
        from sim_bridge.scenario.flight_score import read_truth_csv

        t_f = self.rec.t_fault_mono_s
        if t_f is None:
            return
        tr = read_truth_csv(out / "truth.csv", ("t_act_mono_s", "x_ned_m", "y_ned_m", "armed"))
        t, armed = np.asarray(tr["t_act_mono_s"]), np.asarray(tr["armed"]) > 0.5
        k0 = int(np.searchsorted(t, t_f))
        after = np.arange(len(t)) >= k0
        disarmed = np.flatnonzero(after & ~armed)
        end = disarmed[0] if len(disarmed) else len(t)
        if k0 >= end:
            return
        xy = np.stack((tr["x_ned_m"], tr["y_ned_m"]), axis=1)
        self.rec.drift_max_m = round(float(np.linalg.norm(xy[k0:end] - xy[k0], axis=1).max()), 4)
        if self.fault.kind == "pilot":
            self._setpoints_after_take_over(out)

    def _setpoints_after_take_over(self, out: Path) -> None:
        import pyarrow.parquet as pq

        seen = [m.t_mono_s for m in self.pilot.modes if m.mode != "OFFBOARD" and "GUIDED" not in m.mode
                and m.t_mono_s >= self.rec.t_fault_mono_s]
        if not seen:
            return
        sent = pq.read_table(out / "flight" / "flight_log.parquet", columns=["t_sent_mono_s"]).column(0).to_numpy()
        late = sent[sent > seen[0]]
        self.rec.setpoints_after_take_over = int(len(late))
        self.rec.last_setpoint_after_take_over_s = round(float(late.max() - seen[0]), 4) if len(late) else 0.0


async def _first(*aws) -> None:
    """Until the first of ``aws`` is done; the others are cancelled."""
    tasks = [asyncio.ensure_future(a) for a in aws]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
