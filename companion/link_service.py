"""The vehicle's side of the MAVLink link for one flight, over an open
:class:`companion.link.mav.MavLink`: the autopilot's heartbeat (mode, armed), the streams the
companion asks for, the wait for fresh state with its stale and lost deadlines, what the
firmware says of its own land state and attitude target, and the setpoints out.

The control loop is triggered by fresh state (one cycle per new ATTITUDE_QUATERNION, asked at
the control rate): against a lockstep bridge that makes one setpoint per simulated period. State
older than ``link_stale_periods`` periods is stale: nothing is computed from it and nothing is
sent; none for ``link_lost_s`` while flying and the link is lost.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

import numpy as np

from aerial_common.frames import R_frd2ned, R_from_quat_wxyz, rotvec_from_R
from aerial_common.modes import CopterMode, Px4Main, copter_mode_name, px4_mode_name, px4_mode_of
from companion.app_config import CompanionConfig
from companion.flight_record import FlightSummary
from companion.link.mav import LinkError, MavLink, mavlink
from companion.link.state import StaleState, StateAssembler
from companion.phases import FlightAborted, Phase

#: the state messages, each asked at the control rate
STATE_MSGS = (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
              mavlink.MAVLINK_MSG_ID_HIGHRES_IMU)
#: every message the flight reads (the state, the autopilot's word, the answers to its commands
#: and parameter reads, the clock): the link files these and skips the rest unparsed
FLIGHT_MSG_IDS = frozenset((*STATE_MSGS, mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET,
                            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, mavlink.MAVLINK_MSG_ID_STATUSTEXT,
                            mavlink.MAVLINK_MSG_ID_COMMAND_ACK, mavlink.MAVLINK_MSG_ID_PARAM_VALUE,
                            mavlink.MAVLINK_MSG_ID_TIMESYNC))
#: asyncio's epoll wait takes whole milliseconds, rounded up (selectors.EpollSelector), so a wake-up
#: comes up to 1 ms after its deadline, plus the scheduler's delay: the stale deadline is set 1 ms
#: + 0.5 ms early, so that stale state is declared within ``link_stale_periods`` periods
WAKE_MARGIN_S = 1.5e-3
#: the slowest autopilot clock (its seconds per local second) the stale deadline stretches for:
#: a simulator at 0.5x sends state every 8 ms of wall time, and a 3-period deadline of wall time
#: then called it stale 27-721 times a flight (the more, the more loaded the machine)
MIN_CLOCK_RATE = 0.25
#: EXTENDED_SYS_STATE rate asked for (Hz): the firmware's land state gates the rate-integrator model
LAND_STATE_RATE_HZ = 20.0
#: heartbeat rate asked for (Hz): an operator's mode switch shows in 0.1 s, not 1 s
HEARTBEAT_RATE_HZ = 10.0
#: s without any state before the flight: the autopilot is not streaming
NO_STATE_BEFORE_FLIGHT_S = 5.0
#: how long the companion watches for the firmware's failsafe after giving up control (s)
LOSS_WATCH_S = 10.0
#: after a loss, heartbeats read within this of its start are taken for the backlog (s)
BACKLOG_SETTLE_S = 0.1
#: a heartbeat younger than this says the link is up (s; heartbeats are asked at 10 Hz)
HEARTBEAT_FRESH_S = 0.5
#: s between two idle setpoints while waiting for state before the flight (a lockstep bridge
#: waits for one before it produces the next state)
NUDGE_EVERY_S = 0.1


async def wait_event(ev: asyncio.Event, timeout_s: float) -> None:
    """``ev.wait()`` for at most ``timeout_s``; the timeout sets the event (the waiter re-checks
    what it waits for). Not ``asyncio.wait_for``: that makes a task per call (a few a cycle,
    1-2 % of the process) and before Python 3.12 can swallow a cancellation."""
    h = asyncio.get_running_loop().call_later(timeout_s, ev.set)
    try:
        await ev.wait()
    finally:
        h.cancel()


class VehicleLink:
    """``on_event(text)`` and ``on_safety(autopilot_t_s, text)`` report; the stale counters go
    to ``summary``. ``assembler``: the state assembler to fill (default: a new one)."""

    def __init__(self, link: MavLink, cfg: CompanionConfig, clock: Callable[[], float], summary: FlightSummary,
                 on_event: Callable[[str], None], on_safety: Callable[[float, str], None],
                 assembler: StateAssembler | None = None):
        self.link, self.cfg, self.clock, self.summary = link, cfg, clock, summary
        self._event, self._safety = on_event, on_safety
        self.assembler = assembler if assembler is not None else StateAssembler(cfg.state_timeout_s)
        self.custom_mode: int | None = None
        self.hb_t = -1.0  # local time of the newest autopilot heartbeat
        self.armed = False
        self._stale_said_t = -math.inf
        link.add_listener(self._on_message)
        link.add_listener(self.assembler.on_message)
        #: set when the assembler takes a new attitude (a new state): what :meth:`wait_state`
        #: waits on, so the loop wakes once a state, not once a message
        self.fresh = asyncio.Event()
        self._updates_seen = self.assembler.updates
        link.add_listener(self._after_state)

    # ------------------------------------------------------------------ the autopilot's word
    def _on_message(self, m, t: float) -> None:
        if m.get_type() == "HEARTBEAT":
            self.hb_t = t
            self.custom_mode = m.custom_mode
            self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def _after_state(self, m, t: float) -> None:
        if self.assembler.updates != self._updates_seen:
            self._updates_seen = self.assembler.updates
            self.fresh.set()

    def in_control_mode(self) -> bool:
        """PX4 OFFBOARD, ArduCopter GUIDED_NOGPS: the companion's setpoints fly."""
        if self.custom_mode is None:
            return False
        if self.cfg.dialect == "px4":
            return px4_mode_of(self.custom_mode)[0] == Px4Main.OFFBOARD
        return self.custom_mode == CopterMode.GUIDED_NOGPS

    def mode_name(self) -> str:
        m = self.custom_mode
        if m is None:
            return "mode unknown"
        if self.cfg.dialect == "px4":
            return f"PX4 {px4_mode_name(m)}"
        return f"ArduCopter {copter_mode_name(m)}"

    def firmware_said(self, within_s: float) -> str:
        """The firmware's STATUSTEXTs of the last ``within_s`` s, as "; the firmware said: ..."
        ("" if none): a failsafe names its reason there ("Low battery level!")."""
        now = self.clock()
        said = [t.strip() for ts, t in self.link.statustexts if now - ts <= within_s]
        return f"; the firmware said: {' / '.join(said[-3:])}" if said else ""

    def autopilot_time_s(self) -> float:
        return self.assembler.autopilot_time_s()

    def deadline_clock_rate(self) -> float:
        """The autopilot's clock rate the stale deadlines count with: the measured one, held to
        [``MIN_CLOCK_RATE``, 1] (a deadline never shorter than real time, never 4x past it)."""
        return min(1.0, max(MIN_CLOCK_RATE, self.assembler.clock_rate()))

    def period_local_s(self, rate: float | None = None) -> float:
        """One control period of the autopilot's time, in local seconds (at ``rate``, default
        :meth:`deadline_clock_rate`): the stale deadlines count the autopilot's periods, which
        stretch when its clock runs slow (a simulator below real time)."""
        return 1.0 / (self.cfg.control_rate_hz * (self.deadline_clock_rate() if rate is None else rate))

    def latest_measurement(self, now: float):
        """The newest complete state, or None (none yet, or stale)."""
        try:
            return self.assembler.measurement(now)
        except StaleState:
            return None

    def firmware_integrates(self, airborne: bool) -> bool:
        """Whether the firmware's rate integrators run now, by its own rule: PX4 integrates
        unless its land detector says landed or maybe-landed (``MulticopterRateControl.cpp``:
        ``_rate_control.update(..., _maybe_landed || _landed)``, ``rate_control.cpp``: "update
        integral only if we are not landed"); ArduCopter resets its rate I terms while
        ``land_complete`` (``make_safe_ground_handling``). Both report that state as
        EXTENDED_SYS_STATE ``landed_state``. Measured on real PX4: its land detector let go 12 ms
        after the mission started, 1.2 s before the vehicle was 5 cm up; a model held until then
        missed 0.02 of normalised pitch torque (0.2 N m) that PX4 integrated against the ground,
        for the whole flight. Without the message: the companion's own airborne test."""
        ess = self.link.latest.get("EXTENDED_SYS_STATE")
        if ess is None:
            return airborne
        return int(ess[1].landed_state) not in (mavlink.MAV_LANDED_STATE_UNDEFINED, mavlink.MAV_LANDED_STATE_ON_GROUND)

    def attitude_target_lead(self, now: float, rpy_rad: np.ndarray) -> np.ndarray | None:
        """ArduCopter's attitude target's lead over the vehicle (FRD rotation vector, rad) as
        the firmware reports it (ATTITUDE_TARGET, ``AC_AttitudeControl::get_attitude_target_quat``),
        not the companion's integral of it (which drifts with the gyro bias the EKF removes);
        None when no fresh one has come (within ``link_stale_periods`` periods)."""
        at = self.link.latest.get("ATTITUDE_TARGET")
        if at is None or now - at[0] >= self.cfg.safety.link_stale_periods * self.period_local_s():
            return None
        R_t = R_from_quat_wxyz(np.array(at[1].q, dtype=float))
        return rotvec_from_R(R_frd2ned(rpy_rad).T @ R_t)

    # ------------------------------------------------------------------ set-up
    async def configure(self) -> None:
        """Check the autopilot is the configured one; ask for the state, heartbeat and land-state
        streams (and ArduCopter's attitude target); set ArduCopter's ``GUID_OPTIONS`` bit 3
        (thrust is thrust) where the config says so. Raises :class:`FlightAborted`."""
        link, cfg = self.link, self.cfg
        hb = await link.wait_heartbeat()
        want = mavlink.MAV_AUTOPILOT_PX4 if cfg.dialect == "px4" else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        if hb.autopilot != want:
            raise FlightAborted(f"autopilot type {hb.autopilot}, config {cfg.path} says {cfg.dialect}")
        await self.request_state_streams()
        try:
            await link.set_message_interval(mavlink.MAVLINK_MSG_ID_HEARTBEAT, HEARTBEAT_RATE_HZ)
        except LinkError as exc:
            self._event(f"heartbeat stays at the autopilot's rate ({exc})")
        try:  # the firmware's own land detector: its rate integrators run while it says "not on the ground"
            await link.set_message_interval(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, LAND_STATE_RATE_HZ)
        except LinkError as exc:
            self._event(f"EXTENDED_SYS_STATE stays at the autopilot's rate ({exc})")

    async def request_state_streams(self) -> None:
        """The state streams at the control rate (and ArduCopter's attitude target)."""
        link, cfg = self.link, self.cfg
        for mid in STATE_MSGS:
            await link.set_message_interval(mid, cfg.control_rate_hz)
        if cfg.dialect == "ardupilot":  # its attitude target, for the rate mapping (RateLoopState)
            try:
                await link.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, cfg.control_rate_hz)
            except LinkError as exc:
                self._event(f"no ATTITUDE_TARGET stream ({exc}): the attitude target's lead is integrated")

    async def set_guided_options(self) -> None:
        """ArduCopter ``GUID_OPTIONS`` bit 3: SET_ATTITUDE_TARGET's thrust is thrust, not a
        climb rate. Raises :class:`FlightAborted` when the parameter does not take it."""
        link = self.link
        link.send(link.mav.param_set_encode(link.target_system, link.target_component, b"GUID_OPTIONS", 8,
                                            mavlink.MAV_PARAM_TYPE_INT32))
        if int(await link.read_param("GUID_OPTIONS")) & 8 == 0:
            raise FlightAborted("GUID_OPTIONS bit 3 (thrust is thrust) could not be set")

    # ------------------------------------------------------------------ state in
    async def wait_state(self, n_seen: int, phase: str) -> str:
        """Until a new ATTITUDE_QUATERNION: 'fresh'; or 'lost' once no state has come for
        ``link_lost_s`` while the companion flies (``phase`` mission). Past
        ``link_stale_periods`` periods without state nothing is sent (there is nothing fresh to
        compute it from). Before the flight, :class:`FlightAborted` after
        ``NO_STATE_BEFORE_FLIGHT_S`` without any."""
        sf, assembler, summary = self.cfg.safety, self.assembler, self.summary
        rate = self.deadline_clock_rate()
        period_s = self.period_local_s(rate)
        stale_s = max(sf.link_stale_periods * period_s - WAKE_MARGIN_S, 0.5 * sf.link_stale_periods * period_s)
        t_wait = t_nudge = self.clock()
        stale_said = False
        while assembler.updates == n_seen:
            now = self.clock()
            # stale: age of the newest state. Lost: from the later of the newest state and the
            # start of this wait - our own compute time is not the link's fault (in lockstep no
            # state can come while we compute)
            last = assembler.last_rx if assembler.last_rx >= 0 else t_wait
            since = now - last
            since_lost = now - max(last, t_wait)
            if phase == Phase.MISSION:
                if since > stale_s and not stale_said:
                    stale_said = True
                    summary.stale_cycles += 1
                    summary.stale_episodes += 1
                    summary.stale_detections.append((round(assembler.autopilot_time_s(), 4), round(since * 1e3, 2),
                                                     round(stale_s * 1e3, 2), round(rate, 4)))
                    if now - self._stale_said_t > 1.0:  # at most one report a second; all counted
                        self._stale_said_t = now
                        slow = f" (the autopilot's clock at {rate:.2f}x)" if rate < 0.99 else ""
                        self._safety(assembler.autopilot_time_s(), f"state stale: none for {since * 1e3:.0f} ms{slow}, "
                                     "no setpoint sent")
                if since_lost > sf.link_lost_s:
                    return "lost"
            elif now - t_wait > NO_STATE_BEFORE_FLIGHT_S:
                raise FlightAborted(f"no vehicle state for {NO_STATE_BEFORE_FLIGHT_S:.0f} s")
            if phase == Phase.STREAM and now - t_nudge > NUDGE_EVERY_S:
                # before offboard an idle setpoint is harmless, and a lockstep bridge
                # waits for one before it produces the next state
                t_nudge = now
                self.send_idle(0.0)
            self.fresh.clear()
            # wake at the next deadline (stale, lost) or in 50 ms, whichever is first
            due = [last + stale_s - now] if not stale_said else []
            due.append(max(last, t_wait) + sf.link_lost_s - now)
            await wait_event(self.fresh, max(0.0005, min([0.05, *due])))
        return "fresh"

    async def after_link_loss(self, why: str = "link lost") -> tuple[str, bool]:
        """Control is given up for this flight. Watch (send nothing) until a heartbeat says who
        has the vehicle, at most ``LOSS_WATCH_S``; returns (what took over, whether the firmware
        still flies the companion's mode). The second is true when the link is up again but no
        failsafe of the firmware's changed the mode: the companion itself stalled (hung,
        descheduled), or ArduCopter, whose guided timeout levels the vehicle in GUIDED_NOGPS and
        holds its altitude but keeps the mode; the caller then lands it."""
        t0 = self.clock()
        # a companion that stood still reads the messages queued meanwhile in one go, each
        # stamped as it is read: a heartbeat from before the firmware's failsafe would read
        # as new. Only one that comes after that backlog says what the firmware does now
        hb0 = max(self.hb_t, t0 + BACKLOG_SETTLE_S)
        while self.clock() - t0 < LOSS_WATCH_S:
            if self.hb_t > hb0:
                if not self.in_control_mode():
                    outcome = f"{why}; autopilot failsafe ({self.mode_name()})"
                    self._event(outcome)
                    await asyncio.sleep(3.0)  # keep the link up a while: the failsafe's flight is logged
                    return outcome, False
                if self.clock() - self.hb_t < HEARTBEAT_FRESH_S:
                    outcome = f"{why}; heartbeat back with the vehicle still in {self.mode_name()}"
                    self._event(outcome)
                    return outcome, True
            await asyncio.sleep(0.05)
        outcome = f"{why}; no heartbeat since (the autopilot's failsafe has the vehicle)"
        self._event(outcome)
        return outcome, False

    # ------------------------------------------------------------------ setpoints out
    def send_idle(self, t_ap_s: float, thrust_norm: float = 0.0) -> None:
        """Zero rates and a fixed thrust (0 unless told): what the companion streams before it
        flies (PX4 wants the stream before OFFBOARD; a lockstep bridge advances one period per
        setpoint). Nothing in it is computed from the vehicle state."""
        self.send_rates(t_ap_s, (0.0, 0.0, 0.0), thrust_norm)

    def send_rates(self, t_ap_s: float, rates_frd_rad_s, thrust_norm: float) -> None:
        """SET_ATTITUDE_TARGET with body rates (FRD, rad/s) and normalised thrust; attitude ignored."""
        link = self.link
        r = rates_frd_rad_s.tolist() if isinstance(rates_frd_rad_s, np.ndarray) else list(rates_frd_rad_s)
        link.send_fields(mavlink.MAVLink_set_attitude_target_message,
                         int(t_ap_s * 1000), link.target_system, link.target_component,
                         mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE, [1.0, 0.0, 0.0, 0.0], *r, thrust_norm)

    def send_attitude(self, t_ap_s: float, q_wxyz: np.ndarray, thrust_norm: float) -> None:
        """SET_ATTITUDE_TARGET with an attitude (w, x, y, z, NED to FRD) and normalised thrust;
        body rates ignored."""
        link = self.link
        ignore_rates = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                        | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                        | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
        link.send_fields(mavlink.MAVLink_set_attitude_target_message,
                         int(t_ap_s * 1000), link.target_system, link.target_component, ignore_rates,
                         q_wxyz.tolist(), 0.0, 0.0, 0.0, thrust_norm)
