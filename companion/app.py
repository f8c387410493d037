"""``companion fly``: the offboard app. Connects to the autopilot over MAVLink and to the arm
over the Dynamixel bus, enters offboard (PX4) or GUIDED_NOGPS (ArduPilot), flies the mission
with the chosen controller from :mod:`companion.control` (unchanged), streams the mission's
joint trajectory to the servos, lands, and writes the flight log.

Phases: connect -> configure (message rates, the autopilot's rate-loop parameters, the arm's
profiles and start pose) -> stream -> mode -> arm -> spool -> mission -> land -> disarmed. Every
command waits for its COMMAND_ACK with timeout and bounded retries; a refusal stops the flight
with its reason. An operator switching the mode away during the mission ends the companion's
control at once (no more setpoints, no land command: the operator has the vehicle). A vehicle
already armed when the companion starts (a pilot flying it, a companion restarted in the air)
is never taken: the companion sends nothing and watches until it is disarmed
(:data:`HELD_OFF`).

This module is the thin owner that sits the pieces together, one per module:
:mod:`companion.phases` (the phases before the mission and the disarm rule after LAND, pure),
:mod:`companion.link_service` (heartbeat, streams, the wait for fresh state, setpoints out),
:mod:`companion.arm_service` (the arm's bus beside the loop, its fault rule),
:mod:`companion.control_cycle` (one cycle: estimate, control, supervise, map to the firmware,
pure) and :mod:`companion.flight_record` (the log rows and ``flight.json``).
"""

from __future__ import annotations

import asyncio
import contextlib
import copy
import dataclasses
import json
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerial_common.frames import tilt_rad
from aerial_common.signing import SigningKeyError, fingerprint, load_signing_key
from arm_driver.bus import DxlError
from arm_driver.manipulator import ArmFaultError, JointLimitError
from arm_driver.transport import TransportError
from companion import commander, phases
from companion.app_config import CompanionConfig
from companion.arm_service import ArmService, joint_measurement
from companion.control.controller import Controller
from companion.control.setpoint import HoverThrustEstimate, RateLoopModel, RateLoopState
from companion.control.torque_id import TorqueIdMemory, torque_id_report
from companion.control.types import ControllerFault, Reference
from companion.control_cycle import CycleInputs, CycleMemory, CycleParams, control_cycle
from companion.estimation.estimator import estimator_initial_memory
from companion.firmware_params import FirmwareParamsError, read_torque_path
from companion.flight_log import LogWriterError, ParquetFlightLog
from companion.flight_record import (
    LOG_COLUMNS,
    FlightSummary,
    flight_json,
    flight_metadata,
    log_row,
)
from companion.headroom import (
    Headroom,
    ProbeMemory,
    available_cpu_share,
    judge,
    probe_done,
    probe_step,
)
from companion.heap import frozen_heap
from companion.link.mav import CommandRefused, LinkError, MavLink, mavlink
from companion.link.state import StaleState
from companion.link_service import FLIGHT_MSG_IDS, VehicleLink
from companion.mission.payload import with_payload
from companion.mission.plan import MissionPlan, RunnerState, runner_step
from companion.mocap.forward import global_origin, vision_sender
from companion.mocap.service import MocapError, MocapService
from companion.mocap.track import SettleState, settle_step
from companion.model.arm import build_vehicle_model
from companion.phases import WAIT_PROGRESS_S, FlightAborted, Phase, PhaseMemory
from companion.supervisor import SupervisedMemory, Supervisor

log = logging.getLogger(__name__)

AUTOPILOT_BASELINE = "autopilot"
#: SET_GPS_GLOBAL_ORIGIN sent this many times, once a second (the EKF takes it once it is ready)
ORIGIN_REPEATS = 30


async def _repeat(fn, period_s: float, times: int) -> None:
    for _ in range(times):
        fn()
        await asyncio.sleep(period_s)


async def _cancelled(task: asyncio.Task) -> None:
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


class RateDoesNotFit(FlightAborted):
    """The before-arming probe found the loop does not fit the computer at this rate."""

    def __init__(self, headroom: Headroom):
        self.headroom = headroom
        super().__init__(headroom.describe())
#: fault drills the companion can run on itself (``companion fly --drill KIND:T``)
DRILLS = ("nn_nan", "arm_silent")
#: the vehicle counts as airborne once it is this far above its start point (m); before that
#: the controllers' integrators and network weights are held (a ground reaction is not a
#: disturbance to learn)
AIRBORNE_HEIGHT_M = 0.05
#: the hover-thrust estimate learns from this long after the take-off step ends (s)
HOVER_LEARN_AFTER_TAKEOFF_S = 2.0

#: the outcome's first words when the vehicle was armed before the companion started
HELD_OFF = "held off"
#: the outcome's first words when the before-arming probe found the loop does not fit the computer
REFUSED = "refused before arming"
#: s (autopilot time) the firmware's estimate may take to settle on the lab before the flight is refused
SETTLE_TIMEOUT_S = 60.0
#: the outcome's first words when the mode was switched away from the companion's
HANDED_OVER = "handed over"
#: the firmware's messages of the last this many seconds go with a hand-over (why it switched)
HANDOVER_TEXT_S = 3.0
#: after a mission abort, at most this long (s) for a heartbeat that says whether the vehicle
#: is still the companion's before it commands LAND (PX4 sends them at 1 Hz)
ABORT_CONFIRM_S = 1.5
#: flight.json's outcome while the flight goes on (what a killed companion leaves)
IN_FLIGHT = "in flight (the companion has not ended this flight)"
#: how often the hands-off watch reports the vehicle's state (s)
HANDS_OFF_REPORT_S = 5.0
#: no heartbeat for this long during the hands-off watch: the link is gone, stop watching (s)
HANDS_OFF_LINK_LOST_S = 5.0

__all__ = ["AUTOPILOT_BASELINE", "DRILLS", "HELD_OFF", "FlightAborted", "OffboardApp"]


@dataclass(frozen=True)
class MissionFrame:
    """Where and when the mission started: the vehicle's position (NED, m) and heading (rad; the
    mission's yaw is relative to it), autopilot time (s), and the process's CPU and wall clocks
    (s) for its CPU share."""

    start_pos_ned_m: np.ndarray
    yaw_start_rad: float
    t_start_ap_s: float
    cpu_start_s: float
    wall_start_s: float


def _held(plan_s):
    """The plan's state frozen where it is: no velocity, the arm still."""
    return dataclasses.replace(plan_s, vel_ned_m_s=np.zeros(3), dq_rad_s=np.zeros_like(plan_s.dq_rad_s))


class OffboardApp:
    """One flight: ``await OffboardApp(...).run()`` returns its :class:`FlightSummary` and
    leaves ``flight_log.parquet`` and ``flight.json`` in ``out_dir``. ``clock``: wall seconds
    (monotonic); ``cpu_clock``: this process's CPU seconds; ``drills``: (kind, mission s)."""

    def __init__(self, cfg: CompanionConfig, mission: MissionPlan, controller: str, out_dir: Path,
                 clock=time.monotonic, drills: tuple[tuple[str, float], ...] = (),
                 cpu_clock=time.process_time):
        #: "autopilot" = the baseline: the autopilot's own position hold flies, the companion only
        #: moves the arm and logs ("what the autopilot does alone")
        self.baseline = controller == AUTOPILOT_BASELINE
        if not self.baseline and controller not in cfg.controllers:
            raise ValueError(f"controller {controller!r} not in {sorted(cfg.controllers)} ({cfg.path})")
        if cfg.safety is None:
            raise ValueError(f"{cfg.path}: the companion needs a safety section to fly")
        for kind, _ in drills:
            if kind not in DRILLS:
                raise ValueError(f"unknown drill {kind!r} (known: {DRILLS})")
        self.cfg, self.mission, self.out = cfg, mission, Path(out_dir)
        self.clock = clock
        self._available: float | None = None  # the CPU share measured before arming (companion/headroom.py)
        self.cpu_clock = cpu_clock  # this process's CPU seconds (all threads), for its CPU share
        self.drills = tuple(sorted(drills, key=lambda d: d[1]))
        self.model = build_vehicle_model(cfg.vehicle)
        first = next(iter(cfg.controllers))
        self.controllers = {n: Controller(n, prm, self.model) for n, prm in cfg.controllers.items()}
        self.supervisor = Supervisor(self.controllers, cfg.safety)
        self._supervisors = {0.0: self.supervisor}  # one per declared payload (grasp steps)
        self.controller = self.controllers[first if self.baseline else controller]
        self.summary = FlightSummary(controller, cfg.dialect)
        self.log: ParquetFlightLog | None = None
        self.vlink: VehicleLink | None = None
        self.timesync = {"samples": 0}
        self.link_stats = None
        #: what the companion read about the firmware's torque path (flight.json)
        self.firmware_facts: dict = {}
        self._drills_done: set[int] = set()
        self._frame: MissionFrame | None = None
        self._t_took_over = math.inf  # wall time the mode and arming were accepted
        self.mocap: MocapService | None = None  # the lab's motion capture, when the config has one
        self._settle, self._settle_said_s = SettleState(), -math.inf  # the estimate on the lab, before the take-over

    # ------------------------------------------------------------------ reports
    def _event(self, text: str) -> None:
        log.info(text)
        self.summary.events.append(text)

    def _safety(self, t_ap_s: float, text: str) -> None:
        """A safety event: logged, kept with its autopilot time, sent to the ground station."""
        log.warning(text)
        self.summary.events.append(text)
        self.summary.safety_events.append((round(t_ap_s, 4), text))
        if self.vlink is not None:
            link = self.vlink.link
            link.send(link.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING, f"companion: {text}".encode()[:50]))

    def _drill_due(self, kind: str, tm: float) -> bool:
        for k, (d, t) in enumerate(self.drills):
            if d == kind and tm >= t and k not in self._drills_done:
                self._drills_done.add(k)
                return True
        return False

    # ------------------------------------------------------------------ set-up
    async def _torque_path(self, link: MavLink):
        """The firmware's rate loop and mixer, from its own parameters
        (:func:`companion.firmware_params.read_torque_path`), with its facts and cautions kept."""
        try:
            tp = await read_torque_path(link, self.cfg)
        except FirmwareParamsError as exc:
            raise FlightAborted(str(exc)) from exc
        self.firmware_facts.update(tp.facts)
        m = tp.rate_model
        self._event(f"rate-loop model from the autopilot's parameters: P {np.round(m.p, 4).tolist()} I "
                    f"{np.round(m.i, 4).tolist()} K {m.k.tolist()}; {tp.facts['mixer']}: "
                    f"{np.round(m.torque_per_unit_nm, 3).tolist()} N m per unit torque; "
                    f"{tp.hover_param} = {tp.autopilot_hover:.3f}")
        for c in tp.cautions:
            self._event(f"caution: {c}")
        if tp.attitude_p is not None:
            self._event(f"attitude P from the autopilot: {tp.attitude_p.tolist()}")
        return tp

    def _supervisor_for(self, payload_kg: float) -> Supervisor:
        """The controllers with the companion's model carrying the declared payload."""
        key = round(payload_kg, 6)
        if key not in self._supervisors:
            model = build_vehicle_model(with_payload(self.cfg.vehicle, key))
            ctrls = {n: Controller(n, prm, model) for n, prm in self.cfg.controllers.items()}
            self._supervisors[key] = Supervisor(ctrls, self.cfg.safety)
        return self._supervisors[key]

    # ------------------------------------------------------------------ flight
    async def run(self) -> FlightSummary:
        self.out.mkdir(parents=True, exist_ok=True)
        key = None
        try:
            if self.cfg.safety.signing_key_file:
                key = load_signing_key(self.cfg.safety.signing_key_file)
                self._event(f"MAVLink signing on (key {fingerprint(key)})")
            with ParquetFlightLog(self.out / "flight_log.parquet", LOG_COLUMNS, ("phase", "controller"),
                                  flight_metadata(self.cfg, self.mission, self.summary.controller)) as self.log:
                async with MavLink(self.cfg.mavlink, target_system=self.cfg.target_system, clock=self.clock,
                                   signing_key=key, accept_ids=FLIGHT_MSG_IDS) as link:
                    self.vlink = VehicleLink(link, self.cfg, self.clock, self.summary, self._event, self._safety)
                    try:
                        await self._fly(self.vlink)
                    finally:
                        self.timesync = link.stats.timesync_summary()
                        self.link_stats = link.stats
        except (LinkError, FlightAborted, ControllerFault, TransportError, DxlError, ArmFaultError,
                JointLimitError, SigningKeyError, LogWriterError) as exc:
            self.summary.outcome = str(exc) if str(exc).startswith(REFUSED) else f"aborted: {exc}"
            self._event(self.summary.outcome)
        finally:
            rejected = dict(self.vlink.assembler.rejected) if self.vlink is not None else None
            self.vlink = None
            if self.mocap is not None:
                self.summary.counters.update({f"mocap_{k}": v for k, v in self.mocap.summary().items()
                                              if isinstance(v, int | float)})
            if self.log is not None:
                self.summary.log_rows = self.log.rows_written
                self.summary.counters["log_rows_dropped"] = self.log.rows_dropped
            self._write_flight_json(self._flight_meta(rejected))
        return self.summary

    def _flight_meta(self, rejected: dict | None = None) -> dict:
        return flight_json(self.summary, self.link_stats, rejected, timesync=self.timesync,
                           firmware=self.firmware_facts, config=self.cfg.path, mission=self.mission.path,
                           coupling_model=self.controller.coupling_model, mission_name=self.mission.name,
                           metrics_windows={k: list(w) for k, w in self.mission.windows.items()})

    def _write_flight_json(self, meta: dict) -> None:
        """``flight.json`` whole or not at all (written beside, then renamed over)."""
        tmp = self.out / "flight.json.tmp"
        tmp.write_text(json.dumps(meta, indent=2) + "\n")
        tmp.replace(self.out / "flight.json")

    async def _fly(self, vl: VehicleLink) -> None:
        hb = await vl.link.wait_heartbeat()
        async with contextlib.AsyncExitStack() as lab:
            if self.cfg.mocap is not None:  # before anything else: the firmware navigates on it, armed or not
                await self._open_mocap(vl, lab)
            if hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                await self._hands_off(vl)
                return
            await self._fly_disarmed(vl)

    async def _open_mocap(self, vl: VehicleLink, lab: contextlib.AsyncExitStack) -> None:
        """The lab's motion capture forwarded to the autopilot for as long as the flight runs
        (:mod:`companion.mocap.service`); ArduPilot also told where the lab is (its EKF3 has no
        origin without GNSS)."""
        p, link = self.cfg.mocap, vl.link
        svc = MocapService(p, vision_sender(link, p.position_std_m, p.rotation_std_rad), self.clock, self._event)
        try:
            self.mocap = await lab.enter_async_context(svc)
        except MocapError as exc:
            raise FlightAborted(str(exc)) from exc
        self._event(f"mocap: streaming body {p.body!r} from {p.host}:{p.port} ({p.lab_axes}, lab X at "
                    f"{p.lab_heading_deg:g} deg), forwarding at {p.track.forward_rate_hz:g} Hz")
        if self.cfg.dialect == "ardupilot" and p.origin_lat_lon_alt is not None:
            origin = global_origin(link.mav, self.cfg.target_system, *p.origin_lat_lon_alt)
            task = asyncio.create_task(_repeat(lambda: link.send(origin), 1.0, ORIGIN_REPEATS), name="mocap-origin")
            lab.push_async_callback(_cancelled, task)

    async def _fly_disarmed(self, vl: VehicleLink) -> None:
        await vl.configure()
        tp = await self._torque_path(vl.link)
        if self.cfg.dialect == "ardupilot" and self.cfg.set_guided_options:
            await vl.set_guided_options()
        async with contextlib.AsyncExitStack() as stack:
            # the vehicle's clock held for one period of the rate flown (a fallback changes it)
            arm = ArmService(self.cfg, self.clock, self._event, lambda tm: self._drill_due("arm_silent", tm),
                             vehicle_clock=lambda: vl.assembler.vehicle_time_s(self.clock(),
                                                                               1.0 / self.cfg.control_rate_hz))
            await arm.open(stack)
            heap = stack.enter_context(frozen_heap())
            self._event(f"heap frozen before the flight: {heap.objects} objects")
            self._available = available_cpu_share(self.cpu_clock) if self.cfg.budget.enabled else None
            while True:
                self.summary.control_rate_hz = self.cfg.control_rate_hz
                try:
                    await self._control(vl, tp, arm)
                    break
                except RateDoesNotFit as exc:  # before arming: nothing taken, nothing to land
                    await self._fall_back(vl, arm, exc.headroom)
            self.summary.counters.update(arm.counters())
            self.summary.counters.update({f"gc_{k}_collections": n for k, n in heap.collections_since().items()})

    async def _fall_back(self, vl: VehicleLink, arm: ArmService, h: Headroom) -> None:
        """The loop did not fit at the configured rate: fly the budget's fallback rate (its
        streams asked again, the probe run again) or refuse, naming what was measured."""
        fb = self.cfg.budget.fallback_rate_hz
        if fb is None or self.cfg.control_rate_hz <= fb:
            tail = ("" if fb is None else f" (the fallback {fb:g} Hz did not fit either)") + (
                "; a faster computer, fewer other processes, or budget.fallback_rate_hz in the config")
            raise FlightAborted(f"{REFUSED}: the control loop does not fit this computer: {h.describe()}{tail}")
        self._event(f"{h.configured_rate_hz:g} Hz does not fit; flying at the fallback rate {fb:g} Hz")
        # one frozen config for the whole flight: the link and the arm read the rate from it
        self.cfg = vl.cfg = arm.cfg = dataclasses.replace(self.cfg, control_rate_hz=fb)
        await vl.request_state_streams()

    async def _hands_off(self, vl: VehicleLink) -> None:
        """The vehicle was armed before the companion started: someone else flies it (a pilot,
        or the firmware's failsafe after this companion died). Nothing is sent to it - no stream
        requests, no parameters, no setpoints - and the state is reported until it is disarmed
        (or its heartbeat stops). The next flight needs an explicit start by the operator."""
        link = vl.link
        self.summary.outcome = (f"{HELD_OFF}: the vehicle was armed ({vl.mode_name()}) before the companion "
                                "started; control not taken")
        self._safety(vl.autopilot_time_s(), self.summary.outcome)
        t0 = t_said = self.clock()
        while vl.armed:
            now = self.clock()
            if now - vl.hb_t > HANDS_OFF_LINK_LOST_S:
                self._event(f"{HELD_OFF}: no heartbeat for {HANDS_OFF_LINK_LOST_S:.0f} s; stopped watching")
                return
            if now - t_said >= HANDS_OFF_REPORT_S:
                t_said = now
                pos = link.latest.get("LOCAL_POSITION_NED")
                where = (f", at NED ({pos[1].x:.2f}, {pos[1].y:.2f}, {pos[1].z:.2f}) m" if pos is not None else "")
                self._event(f"{HELD_OFF}: still armed in {vl.mode_name()}{where}, {now - t0:.0f} s")
            await asyncio.sleep(0.1)
        self.summary.outcome += "; the vehicle was disarmed by its pilot"
        self._event(self.summary.outcome)

    async def _take_over(self, vl: VehicleLink) -> None:
        """Mode and arming (raises CommandRefused while the firmware refuses). The companion's
        controllers: PX4 OFFBOARD / ArduCopter GUIDED_NOGPS, then arm. The baseline: the
        firmware's own take-off and position hold at the take-off point - PX4 AUTO.TAKEOFF to
        MIS_TAKEOFF_ALT, ArduCopter GUIDED + MAV_CMD_NAV_TAKEOFF (param 7 = altitude)."""
        ms, link = self.mission, vl.link
        if self.baseline:
            alt = float(-ms.takeoff.p1[2]) if ms.takeoff is not None else 1.0
            try:
                self._event(await commander.baseline_takeoff(link, self.cfg.dialect, alt))
            except commander.CommanderError as exc:
                raise FlightAborted(str(exc)) from exc
            return
        self._event(f"{await commander.take_over(link, self.cfg.dialect)} accepted")
        await commander.arm(link)

    def _on_the_lab(self, t_s: float, pos_ned_m: np.ndarray) -> bool:
        """Whether the firmware's estimate has settled on the lab's pose (always, with no lab):
        the take-over waits for it (:func:`companion.mocap.track.settle_step`)."""
        if self.mocap is None or self._settle.settled:
            return True
        fix = self.mocap.state.last_fix
        err = math.dist(pos_ned_m, fix.pos_ned_m) if fix is not None else math.nan
        p = self.cfg.mocap.settle
        self._settle = settle_step(self._settle, t_s, err, p)
        if not self._settle.settled and t_s - self._settle.first_s > SETTLE_TIMEOUT_S:
            raise FlightAborted(f"{REFUSED}: the firmware's estimate did not settle on the lab in {SETTLE_TIMEOUT_S:g} s "
                                f"({100 * err:.2f} cm off the lab's fix, want {100 * p.within_m:g} cm for {p.for_s:g} s):"
                                " check `companion preflight --mocap`")
        if self._settle.settled:
            self._event(f"mocap: the firmware's estimate within {100 * p.within_m:g} cm of the lab for "
                        f"{p.for_s:g} s ({100 * err:.2f} cm now)")
        elif t_s - self._settle_said_s >= WAIT_PROGRESS_S:
            self._settle_said_s = t_s
            self._event(f"mocap: waiting for the firmware's estimate to settle on the lab: "
                        f"{100 * err:.2f} cm off (want {100 * p.within_m:g} cm for {p.for_s:g} s)")
        return self._settle.settled

    async def _before_mission(self, vl: VehicleLink, arm: ArmService, pm: PhaseMemory, t_s: float,
                              t_stream0_s: float, spool_s: float, judged: bool) -> tuple[PhaseMemory, bool]:
        """One cycle of the phases before the mission (:mod:`companion.phases`): the idle stream,
        the arm to its start pose, the take-over (once the headroom is ``judged``), the spool-up.
        Returns the phase memory and whether the mission starts in this very cycle."""
        ms, sf = self.mission, self.cfg.safety
        if pm.phase == Phase.STREAM:
            pm = phases.streamed(pm)
            if arm.present and not arm.ready:
                if not await arm.approach_start_pose(np.array(ms.arm_start_q_rad), t_s, t_stream0_s, WAIT_PROGRESS_S):
                    vl.send_idle(t_s)
                    return pm, False
            if judged and phases.take_over_due(pm, t_s, arm.ready, self.cfg.control_rate_hz):
                # > 1 s of setpoints. A firmware still settling (EKF, sensors) refuses the
                # mode or the arming with its reason: keep streaming and try again each second
                pm = phases.trying(pm, t_s)
                try:
                    await self._take_over(vl)
                except CommandRefused as exc:
                    pm, said = phases.refused(pm, t_s, str(exc))
                    if said is not None:
                        self._event(said)
                    vl.send_idle(t_s)
                    return pm, False
                self._t_took_over = self.clock()
                pm = phases.taken_over(pm, t_s, self.baseline)
                if self.baseline:  # the firmware flies its own take-off and hold from here
                    return pm, False
                self._event(f"armed {t_s - pm.t_first_try_s:.1f} s after the first try; waiting "
                            f"{spool_s:.1f} s for the motors to spool up")
            vl.send_idle(t_s)
            return pm, False
        # spool: the firmware's arming delay and spool-up, no mission clock, no control yet. A
        # small positive thrust (below hover: no lift-off) is what starts ArduCopter's spool-up
        # in GUIDED; PX4 idles its motors the same
        pm = phases.spooled(pm, t_s, spool_s)
        if pm.phase != Phase.MISSION:
            vl.send_idle(t_s, sf.thrust_norm_min)
            return pm, False
        return pm, True

    async def _probe_cycle(self, probe: ProbeMemory, vl: VehicleLink, arm: ArmService, meas, cmem: CycleMemory,
                           cparams: CycleParams, t0: float) -> ProbeMemory | None:
        """One dry cycle of the before-arming probe, costing what a flight's cycle costs: the
        arm's start pose posted, the mission runner's step, the whole control cycle on the live
        state as if airborne (integrators, learning, the torque-path identification) with the
        hold here as its reference, and its log row built; the setpoint is not sent, the memory
        and the row are dropped. Once the probe is long enough: judged; None when the loop fits,
        :class:`RateDoesNotFit` when not."""
        cfg = self.cfg
        q0 = np.array(self.mission.arm_start_q_rad)
        froze = await arm.step(q0, 0.0, meas.t_s)
        if froze is not None:
            raise FlightAborted(f"arm fault before arming ({froze})")
        runner_step(self.mission, RunnerState(), 0.0, np.zeros(3), meas.vel_ned_m_s, tilt_rad(meas.rpy_rad))
        jm = joint_measurement(arm.health, meas.t_s, q0, np.zeros_like(q0), arm.present)
        ref = Reference(meas.pos_ned_m.copy(), np.zeros(3), np.zeros(3), float(meas.rpy_rad[2]), 0.0)
        cin = CycleInputs(meas, jm, ref, 1.0 / cfg.control_rate_hz, True, True, True, 0.0, None, None)
        res, mem = control_cycle(cin, self._supervisor_for(0.0), cmem, cparams)  # dry: both dropped
        log_row(meas, 0.0, Phase.STREAM.value, mem.supervised.active, ref, res.output, res.thrust_norm,
                res.rates_sp_frd_rad_s, jm.q_rad, q0, mem.hover.hover_norm, int(res.saturation), 0.0, 0.0,
                mem.torque_id.gain, res.realised_frd_nm, res.asked_frd_nm, mem.rate_loop, (0.0, 0.0, 0.0), 0.0)
        probe = probe_step(probe, meas.t_s, self.clock(), self.cpu_clock(), (self.clock() - t0) * 1e3)
        if not probe_done(probe, cfg.budget):
            return probe
        h = judge(probe, cfg.control_rate_hz, self._available, cfg.budget)
        self.summary.headroom.append(h.as_dict())
        if not h.fits:
            raise RateDoesNotFit(h)
        self._event(f"the loop fits: {h.describe()}")
        return None

    def _start_mission(self, meas) -> MissionFrame:
        if os.environ.get("COMPANION_TRACEMALLOC"):  # diagnosis: what grows during the mission
            import tracemalloc

            tracemalloc.start(4)
        fr = MissionFrame(meas.pos_ned_m.copy(), float(meas.rpy_rad[2]), meas.t_s, self.cpu_clock(), self.clock())
        self.summary.mission_start_ap_s = meas.t_s
        self._event(f"mission start at autopilot t = {meas.t_s:.3f} s, heading {fr.yaw_start_rad:.3f} rad")
        # what a companion killed in the air leaves: the flight so far, its outcome "in flight".
        # Built here (a copy), written off the loop's thread
        meta = copy.deepcopy(self._flight_meta())
        meta["outcome"] = IN_FLIGHT
        asyncio.get_running_loop().run_in_executor(None, self._write_flight_json, meta)
        return fr

    def _end_mission(self, t_ap_s: float) -> None:
        self.summary.mission_end_ap_s = t_ap_s
        fr = self._frame
        wall = self.clock() - fr.wall_start_s
        if wall > 0:  # a core's share: what an onboard computer must have spare
            self.summary.cpu_share_mission = (self.cpu_clock() - fr.cpu_start_s) / wall
            self.summary.autopilot_clock_rate_mission = round((t_ap_s - fr.t_start_ap_s) / wall, 4)

    async def _control(self, vl: VehicleLink, tp, arm: ArmService) -> None:
        cfg, ms, sf = self.cfg, self.mission, self.cfg.safety
        rate_model: RateLoopModel = tp.rate_model
        m_model, g = self.model.mass_total_kg, self.model.gravity_m_s2
        rot = cfg.vehicle.rotors
        hover0 = m_model * g / (rot.count * rot.max_thrust_per_rotor_n)  # thrust model of the airframe
        period = 1.0 / cfg.control_rate_hz
        assembler = vl.assembler
        pm = PhaseMemory()
        n_seen = -1
        t_prev_cycle = None
        t_prev_wall = t_fresh_wall = self.clock()  # the last mission cycle's, the last fresh state's
        t_fresh_ap = math.inf  # the autopilot time of the last fresh state
        rs = RunnerState()
        payload = 0.0
        t_learn_hover = (ms.takeoff.t1_s if ms.takeoff is not None else 0.0) + HOVER_LEARN_AFTER_TAKEOFF_S
        land_now = None  # reason to end the mission early and land
        held = None  # after land_now: (the plan held, heartbeat time then, wall time then)
        airborne = False
        # every state the control cycle carries (companion/control_cycle.py): the estimator's, the
        # supervised controller's, the hover thrust's, the torque path's gain and lag identified in
        # flight, and the companion's model of the firmware's rate-loop states
        cmem = CycleMemory(estimator_initial_memory(cfg.vehicle.arm.n_joints),
                           self.supervisor.initial(self.controller.name), HoverThrustEstimate(hover0, hover0),
                           TorqueIdMemory.initial(cfg.torque_id), RateLoopState.zero())
        cparams = CycleParams(cfg, rate_model, tp.attitude_p, m_model, g)
        t_stream0 = None
        t_wait0, t_wait_said = None, -math.inf  # the wait for a complete state, and its last word
        # the before-arming probe (companion/headroom.py); None once judged (or switched off)
        probe = ProbeMemory() if cfg.budget.enabled and not self.baseline else None
        vl.send_idle(0.0)  # bootstrap: one setpoint so a lockstep bridge produces the first state
        while True:
            # ---- wait for fresh state
            if await vl.wait_state(n_seen, pm.phase) == "lost":
                self._safety(vl.autopilot_time_s(),
                             f"link lost: no state for {sf.link_lost_s} s; control given up for this flight")
                await self._after_loss(vl)
                return
            n_seen = assembler.updates
            now = self.clock()
            try:
                meas = assembler.measurement(now)
            except StaleState as exc:
                if pm.phase == Phase.STREAM:  # idle setpoints carry nothing computed from the state;
                    # a firmware whose estimator has no position yet (ArduCopter before GPS) lands here
                    self.summary.stale_before_flight += 1
                    t_w = self.clock()
                    t_wait0 = t_w if t_wait0 is None else t_wait0
                    if t_w - t_wait_said >= WAIT_PROGRESS_S:  # a long wait says what it waits for
                        t_wait_said = t_w
                        self._event(f"waiting for the autopilot's estimate ({t_w - t_wait0:.0f} s): {exc}")
                    vl.send_idle(0.0)
                    continue
                self.summary.stale_cycles += 1
                if self.summary.stale_cycles % 50 == 1:
                    self._event(f"stale state, no setpoint sent: {exc}")
                continue
            t0 = self.clock()
            if pm.phase == Phase.MISSION and self._stalled(now - t_fresh_wall, meas.t_s - t_fresh_ap):
                await self._after_loss(vl, "companion stalled")
                return
            t_fresh_wall, t_fresh_ap = now, meas.t_s
            if t_stream0 is None:
                t_stream0 = meas.t_s
            # ---- the phases before the mission
            if probe is not None and pm.phase == Phase.STREAM and arm.ready:
                probe = await self._probe_cycle(probe, vl, arm, meas, cmem, cparams, t0)
            if pm.phase != Phase.MISSION:
                judged = probe is None and self._on_the_lab(meas.t_s, meas.pos_ned_m)
                pm, go = await self._before_mission(vl, arm, pm, meas.t_s, t_stream0, tp.spool_s, judged)
                if not go:
                    continue
            if self._frame is None:
                self._frame = self._start_mission(meas)
            fr = self._frame
            start = fr.start_pos_ned_m
            tm = meas.t_s - fr.t_start_ap_s
            if held is None:
                plan_s, rs, pev = runner_step(ms, rs, tm, meas.pos_ned_m - start, meas.vel_ned_m_s,
                                              tilt_rad(meas.rpy_rad))
                for e in pev:
                    (self._safety(meas.t_s, e) if e.startswith("mission aborted") else self._event(e))
            if rs.aborted and not land_now:
                land_now = rs.aborted
            if rs.done:
                self._end_mission(meas.t_s)
                break
            if land_now and held is None:
                # before LAND, a heartbeat newer than the decision: the error that ended the
                # mission may be the firmware's own doing (a fence's hold descends, a failsafe
                # took over; PX4 says so at 1 Hz), and a vehicle that is no longer the
                # companion's is handed over, not landed. Meanwhile: hold where the plan was
                held = (_held(plan_s), vl.hb_t, self.clock())
            if held is not None:
                plan_s = held[0]
                if (vl.hb_t > held[1] and vl.in_control_mode()) or self.clock() - held[2] > ABORT_CONFIRM_S:
                    self._end_mission(meas.t_s)
                    break
            if plan_s.payload_kg != payload:  # a grasp or a release step began
                closed = plan_s.payload_kg > payload
                payload = plan_s.payload_kg
                sm = cmem.supervised
                cmem = dataclasses.replace(cmem, supervised=self._supervisor_for(payload).switch(
                    SupervisedMemory(sm.active, sm.mem), sm.active))
                self._event(f"{'grasp' if closed else 'release'}: model payload {payload:.3f} kg")
                failed = await arm.gripper(closed)
                if failed is not None:
                    self._safety(meas.t_s, failed)
            # the pilot, a ground station or the firmware's own failsafe (battery, fence)
            # switched the mode away: hands off at once. Judged only on a heartbeat newer than
            # our own mode change (PX4 sends them at 1 Hz, ArduCopter at the 10 Hz asked)
            if not self.baseline and vl.hb_t > self._t_took_over and not vl.in_control_mode():
                self.summary.outcome = f"{HANDED_OVER} ({vl.mode_name()}){vl.firmware_said(HANDOVER_TEXT_S)}"
                self._safety(meas.t_s, self.summary.outcome)
                if sf.on_hand_over == "stow" and arm.present:
                    self._event(await arm.stow(np.array(ms.arm_start_q_rad), tm, vl.autopilot_time_s))
                return
            # ---- arm: this cycle's goal out, the completed bus cycles in
            goal_q, goal_dq = plan_s.q_rad, plan_s.dq_rad_s
            froze = await arm.step(goal_q, tm, meas.t_s)
            if froze is not None:
                before = cmem.supervised.active
                if not self.baseline:
                    cmem = dataclasses.replace(cmem, supervised=self.supervisor.without_feedforward(cmem.supervised))
                self._safety(meas.t_s, f"arm fault ({froze}): arm frozen at its last goal, "
                                       f"controller {before} -> {cmem.supervised.active}")
                if sf.on_arm_fault == "land":
                    land_now = "arm fault"
            if self.mocap is not None and not land_now:
                lost = self.mocap.lost_for_s(now)
                if lost > cfg.mocap.land_after_lost_s:
                    land_now = f"mocap {self.mocap.status.value} for {lost:.1f} s"
            jm = joint_measurement(arm.health, meas.t_s, goal_q, goal_dq, arm.present)
            # ---- estimate, control, map
            dt = period if t_prev_cycle is None else max(1e-4, min(0.05, meas.t_s - t_prev_cycle))
            ref = Reference(start + plan_s.pos_ned_m, plan_s.vel_ned_m_s, np.zeros(3), fr.yaw_start_rad + plan_s.yaw_rad, 0.0)
            if not airborne and start[2] - meas.pos_ned_m[2] > AIRBORNE_HEIGHT_M:
                airborne = True
                self.summary.airborne_mission_s = round(tm, 4)
                self._event(f"airborne at mission t = {tm:.2f} s: integrators and learning from now on")
            p_ms = (meas.t_s - t_prev_cycle) * 1e3 if t_prev_cycle is not None else None
            if self.baseline:  # log only: the autopilot flies
                self.summary.add_cycle(p_ms)
                t_prev_cycle = meas.t_s
                self.log.write(log_row(meas, tm, AUTOPILOT_BASELINE, AUTOPILOT_BASELINE, ref, None, 0.0, np.zeros(3),
                                       jm.q_rad, goal_q, cmem.hover.hover_norm, 0, p_ms or 0.0,
                                       (self.clock() - t0) * 1e3))
                continue
            if self._drill_due("nn_nan", tm) and hasattr(cmem.supervised.mem, "W"):
                # fault drill: poison the network's weights, as an overflow would
                sm = cmem.supervised
                cmem = dataclasses.replace(cmem, supervised=SupervisedMemory(
                    sm.active, dataclasses.replace(sm.mem, W=sm.mem.W * math.nan)))
            # ArduCopter: its attitude target's lead as the firmware reports it
            lead = vl.attitude_target_lead(now, meas.rpy_rad) if rate_model.angle_p.any() else None
            excitation = plan_s.torque_excitation_frd_nm
            cin = CycleInputs(meas, jm, ref, dt, airborne, tm > t_learn_hover, vl.firmware_integrates(airborne),
                              payload, excitation, lead)
            try:
                res, cmem = control_cycle(cin, self._supervisor_for(payload), cmem, cparams)
            except ControllerFault as exc:
                raise ControllerFault(f"{exc} at mission t = {tm:.3f} s") from exc
            for e in res.events:
                self._safety(meas.t_s, e)
            if res.mode == "attitude":
                vl.send_attitude(meas.t_s, res.q_sp_wxyz, res.thrust_norm)
            else:
                vl.send_rates(meas.t_s, res.rates_sp_frd_rad_s, res.thrust_norm)
            t_sent = self.clock()
            compute_ms = (t_sent - t0) * 1e3
            self.summary.add_cycle(p_ms, (now - t_prev_wall) * 1e3, compute_ms, int(res.saturation))
            t_prev_wall = now
            t_prev_cycle = meas.t_s
            if res.nn_weight_bound_ratio is not None:  # |W_c| / bound_c: <= 1 while the projection holds
                self.summary.nn_weight_bound_ratio_max = max(self.summary.nn_weight_bound_ratio_max,
                                                             res.nn_weight_bound_ratio)
            self.log.write(log_row(meas, tm, pm.phase.value, cmem.supervised.active, ref, res.output, res.thrust_norm,
                                   res.rates_sp_frd_rad_s, jm.q_rad, goal_q, cmem.hover.hover_norm, int(res.saturation),
                                   p_ms or 0.0, compute_ms, cmem.torque_id.gain, res.realised_frd_nm,
                                   res.asked_frd_nm, cmem.rate_loop, excitation, t_sent))
        self.summary.torque_id = torque_id_report(cfg.torque_id, cmem.torque_id, period)
        self._tracemalloc_report()
        if land_now:
            self._safety(meas.t_s, f"landing: {land_now}")
        await self._land(vl, land_now)

    def _stalled(self, wall_gap_s: float, autopilot_gap_s: float) -> bool:
        """Whether the companion itself stood still (hung, stopped, descheduled) for longer than
        a lost link, on both clocks: a lockstep simulator's clock stops with a starved
        companion, a flying vehicle's does not. Whatever the firmware did meanwhile is its own,
        so control is given up, never resumed."""
        lost_s = self.cfg.safety.link_lost_s
        if min(wall_gap_s, autopilot_gap_s) <= lost_s:
            return False
        self._safety(self.vlink.autopilot_time_s(), f"companion stalled: no cycle for {wall_gap_s:.1f} s "
                                                    f"({autopilot_gap_s:.1f} s of the autopilot's); control given up")
        return True

    async def _after_loss(self, vl: VehicleLink, why: str = "link lost") -> None:
        """After control was given up in the mission (``why``): yield to the firmware's
        failsafe; if the firmware still flies the companion's mode with nobody sending, land it."""
        self.summary.outcome, still_ours = await vl.after_link_loss(why)
        if still_ours and vl.armed:
            self._safety(vl.autopilot_time_s(), f"no failsafe took the vehicle ({vl.mode_name()}): landing it")
            outcome = self.summary.outcome
            await self._land(vl, "control given up")
            self.summary.outcome = f"{outcome}; {self.summary.outcome}"

    def _tracemalloc_report(self) -> None:
        import tracemalloc

        if not tracemalloc.is_tracing():
            return
        snap = tracemalloc.take_snapshot()
        top = snap.statistics("traceback")[:15]
        lines = [f"{st.size / 1e6:8.2f} MB {st.count:8d} blocks\n" + "\n".join(st.traceback.format()[-6:]) for st in top]
        (self.out / "tracemalloc.txt").write_text("\n\n".join(lines) + "\n")
        tracemalloc.stop()

    async def _land(self, vl: VehicleLink, aborted: str | None = None) -> None:
        """LAND and wait for the disarm. ``aborted``: why the mission ended before its last
        step (a mission check, an arm fault), which the outcome then leads with: a flight that
        landed early is not a flown mission."""
        if not self.mission.land and aborted is None:
            self.summary.outcome = "mission done, left in the air (land: false)"
            return
        early = f"mission aborted ({aborted}); " if aborted else ""
        await commander.land(vl.link, self.cfg.dialect)
        self._event("LAND accepted")
        t0 = self.clock()
        t_down = None  # since when the vehicle has been still on the ground, armed
        start = self._frame.start_pos_ned_m if self._frame is not None else None
        landed = "landed and disarmed"
        while vl.armed:
            now = self.clock()
            t_down, why = phases.disarm_due(t_down, vl.latest_measurement(now), start, now - t0)
            if why is not None:
                landed = await self._force_disarm(vl, why)
                break
            await asyncio.sleep(0.05)
        self.summary.outcome = early + landed
        self._event(self.summary.outcome)

    async def _force_disarm(self, vl: VehicleLink, why: str) -> str:
        """A crashed vehicle or a LAND the firmware never finishes: disarm, forced if refused
        (a firmware that does not think it has landed refuses a plain disarm). Returns how it
        ended, for the outcome."""
        self.summary.forced_disarm = why
        self._safety(vl.autopilot_time_s(), f"disarming: {why}")
        try:
            await commander.disarm(vl.link)
            how = "disarmed"
        except LinkError as exc:
            self._event(f"disarm refused ({exc}); forcing it")
            await commander.disarm(vl.link, force=True)
            how = "force-disarmed"
        t0 = self.clock()
        while vl.armed and self.clock() - t0 < 3.0:
            await asyncio.sleep(0.05)
        if vl.armed:
            raise FlightAborted(f"{how} ({why}), but the heartbeat still says armed")
        return f"landed and {how} by the companion: {why}"
