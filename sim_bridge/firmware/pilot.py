"""The pilot on the bench: a second MAVLink client of the real firmware, on its ground-station
link, doing what a pilot with a ground station and sticks does - take off with the firmware's
own modes, switch the mode away from the companion, hold the sticks centred, land.

It is the simulator's, not the product's: it shares nothing with the companion but the mode
numbers (:mod:`aerial_common.modes`). It runs pymavlink in a thread of its own (a blocking
client, as a ground station is) and keeps every mode the firmware reported, with the
CLOCK_MONOTONIC time it came, so a fault row can say what the firmware did when.

Links (checked on the shared builds): PX4 instance N's GCS link listens on UDP 18570 + N
(``etc/init.d-posix/px4-rc.mavlink``) and answers whoever sends to it. ArduCopter instance N
waits for a client on SERIAL0 (TCP 5760 + 10 N) before it opens SERIAL1 (TCP 5762 + 10 N) or
starts its loop, so the pilot takes SERIAL0 and the companion SERIAL1 (on an aircraft the two
are two telemetry ports as well). Sticks: PX4 takes MANUAL_CONTROL from a ground station as a
joystick (POSCTL holds position with the sticks centred, z = 500 of 0-1000); ArduCopter takes
RC_CHANNELS_OVERRIDE from the ground station's system id (255 by default), throttle 1500 us
at mid stick (LOITER holds altitude there).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

from aerial_common.modes import (
    CopterMode,
    Px4Auto,
    Px4Main,
    copter_mode_name,
    px4_custom_mode,
    px4_mode_name,
)

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402  (MAVLink 2 chosen before the import)

mavlink = mavutil.mavlink
#: the pilot's system and component id: a ground station's
PILOT_SYSID, PILOT_COMPID = 255, mavlink.MAV_COMP_ID_MISSIONPLANNER
#: how often the sticks are sent (Hz)
STICKS_HZ = 20.0


class PilotError(RuntimeError):
    """The firmware did not do what the pilot asked, in time; named."""


def pilot_url(firmware: str, instance: int) -> str:
    """The ground-station endpoint of a firmware instance (pymavlink form)."""
    if firmware == "arducopter":
        return f"tcp:127.0.0.1:{5760 + 10 * instance}"
    return f"udpout:127.0.0.1:{18570 + instance}"


def companion_url_beside_pilot(firmware: str, instance: int, default: str) -> str:
    """The companion's endpoint when the pilot is connected: ArduCopter's SERIAL1."""
    return f"tcp:127.0.0.1:{5762 + 10 * instance}" if firmware == "arducopter" else default


@dataclass
class ModeChange:
    t_mono_s: float  # when the heartbeat that first showed it came (CLOCK_MONOTONIC)
    mode: str
    armed: bool


@dataclass
class Pilot:
    """``with Pilot(firmware, url, sysid) as p:`` connects and watches; nothing in the
    constructor does I/O."""

    firmware: str
    url: str
    target_system: int
    modes: list[ModeChange] = field(default_factory=list)
    custom_mode: int | None = None
    armed: bool = False
    sticks: bool = False  # send centred sticks (a pilot holding them)
    relative_alt_m: float | None = None  # GLOBAL_POSITION_INT's, above home

    def __enter__(self) -> Pilot:
        self._conn = mavutil.mavlink_connection(self.url, source_system=PILOT_SYSID, source_component=PILOT_COMPID,
                                                autoreconnect=True)
        self._lock = threading.Lock()
        self._acks: dict[int, int] = {}
        self._texts: list[str] = []
        self._param_echo: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pilot", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        try:
            self._conn.close()
        except (OSError, AttributeError):  # a TCP link pymavlink is still reconnecting has no socket
            pass

    # ------------------------------------------------------------------ the link
    def _run(self) -> None:
        t_hb = t_sticks = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - t_hb >= 1.0:
                t_hb = now
                self._send(self._conn.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                           mavlink.MAV_STATE_ACTIVE))
                if self.relative_alt_m is None:  # ask for the altitude until it comes (10 Hz)
                    self._send(self._conn.mav.command_long_encode(
                        self.target_system, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000, 0, 0, 0, 0, 0))
            if self.sticks and now - t_sticks >= 1.0 / STICKS_HZ:
                t_sticks = now
                self._send_sticks()
            try:
                m = self._conn.recv_match(blocking=True, timeout=0.02)
            except (OSError, ConnectionError):
                time.sleep(0.05)
                continue
            if m is not None and m.get_srcSystem() == self.target_system and m.get_srcComponent() == 1:
                self._file(m, time.monotonic())

    def _send(self, msg) -> None:
        with self._lock:
            try:
                self._conn.mav.send(msg)
            except (OSError, ConnectionError):
                pass  # the firmware gone at the end of a run

    def _send_sticks(self) -> None:
        if self.firmware == "px4":
            self._send(self._conn.mav.manual_control_encode(self.target_system, 0, 0, 500, 0, 0))
        else:  # roll, pitch, throttle, yaw at mid; the rest untouched (0 = release)
            self._send(self._conn.mav.rc_channels_override_encode(self.target_system, 1, 1500, 1500, 1500, 1500,
                                                                  0, 0, 0, 0))

    def _file(self, m, t: float) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT":
            armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if m.custom_mode != self.custom_mode or armed != self.armed:
                self.modes.append(ModeChange(t, self.mode_name(m.custom_mode), armed))
            self.custom_mode, self.armed = m.custom_mode, armed
        elif kind == "COMMAND_ACK":
            self._acks[m.command] = m.result
        elif kind == "STATUSTEXT":
            self._texts.append(m.text)
        elif kind == "PARAM_VALUE":
            self._param_echo[m.param_id] = float(m.param_value)
        elif kind == "GLOBAL_POSITION_INT":
            self.relative_alt_m = m.relative_alt * 1e-3

    def mode_name(self, custom_mode: int | None = None) -> str:
        cm = self.custom_mode if custom_mode is None else custom_mode
        if cm is None:
            return "unknown"
        return px4_mode_name(cm) if self.firmware == "px4" else copter_mode_name(cm)

    # ------------------------------------------------------------------ commands
    def wait(self, pred, timeout_s: float, what: str) -> None:
        t0 = time.monotonic()
        while not pred():
            if time.monotonic() - t0 > timeout_s:
                raise PilotError(f"pilot: no {what} within {timeout_s:.0f} s (mode {self.mode_name()}, "
                                 f"armed {self.armed}; firmware said: {self._texts[-3:]})")
            time.sleep(0.02)

    def command(self, cmd: int, *params: float, timeout_s: float = 2.0) -> int:
        """COMMAND_LONG, resent once a second until acknowledged; returns MAV_RESULT."""
        p = [*params, *[0.0] * (7 - len(params))]
        self._acks.pop(cmd, None)
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < timeout_s:
            self._send(self._conn.mav.command_long_encode(self.target_system, 1, cmd, k, *p))
            k += 1
            t1 = time.monotonic()
            while time.monotonic() - t1 < 1.0:
                if cmd in self._acks:
                    return self._acks[cmd]
                time.sleep(0.01)
        raise PilotError(f"pilot: no COMMAND_ACK for command {cmd} within {timeout_s:.0f} s")

    def send_setup_signing(self, key: bytes, initial_timestamp: int) -> None:
        """SETUP_SIGNING to the firmware (a ground station's, on its own link); sent three
        times, as there is no acknowledgement."""
        for _ in range(3):
            self._send(self._conn.mav.setup_signing_encode(self.target_system, 1, key, initial_timestamp))
            time.sleep(0.1)

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> None:
        """PARAM_SET (as REAL32, how both SITLs take these floats), resent until PARAM_VALUE
        echoes the value."""
        self._param_echo.pop(name, None)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            self._send(self._conn.mav.param_set_encode(self.target_system, 1, name.encode(), value,
                                                       mavlink.MAV_PARAM_TYPE_REAL32))
            t1 = time.monotonic()
            while time.monotonic() - t1 < 1.0:
                got = self._param_echo.get(name)
                if got is not None and abs(got - value) <= 1e-4 * max(1.0, abs(value)):
                    return
                time.sleep(0.01)
        raise PilotError(f"pilot: {name} = {value:g} not taken within {timeout_s:.0f} s (echo {self._param_echo.get(name)})")

    def set_mode(self, mode: str) -> None:
        """A mode by name: PX4 'POSCTL', 'LOITER' (AUTO.LOITER), 'LAND' (AUTO.LAND); ArduCopter
        a :class:`CopterMode` name. Waits until the heartbeat shows it."""
        if self.firmware == "px4":
            main, sub = {"POSCTL": (Px4Main.POSCTL, 0), "LOITER": (Px4Main.AUTO, Px4Auto.LOITER),
                         "LAND": (Px4Main.AUTO, Px4Auto.LAND)}[mode]
            want = px4_custom_mode(main, sub)
            self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, main, sub)
        else:
            want = int(CopterMode[mode])
            self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, want)
        self.wait(lambda: self.custom_mode == want, 5.0, f"mode {mode}")

    def take_off(self, alt_m: float, timeout_s: float = 150.0) -> None:
        """The firmware's own take-off to ``alt_m`` and hold (PX4 AUTO.TAKEOFF, ArduCopter
        GUIDED + NAV_TAKEOFF), retrying the arming while the firmware still refuses it (its
        estimator settling); returns once the vehicle is 80 % of the way up."""
        t0 = time.monotonic()
        if self.firmware == "px4":
            self._send(self._conn.mav.param_set_encode(self.target_system, 1, b"MIS_TAKEOFF_ALT", alt_m,
                                                       mavlink.MAV_PARAM_TYPE_REAL32))
        while not self.armed:
            if time.monotonic() - t0 > timeout_s:
                raise PilotError(f"pilot: not armed within {timeout_s:.0f} s (firmware said: {self._texts[-3:]})")
            if self.firmware != "px4" and self.custom_mode != CopterMode.GUIDED:
                self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED)
            if self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) != mavlink.MAV_RESULT_ACCEPTED:
                time.sleep(2.0)
                continue
            self.wait(lambda: self.armed, 5.0, "armed heartbeat")
        nan = float("nan")
        if self.firmware == "px4":
            self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan)
        else:
            self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)
        self.wait(lambda: (self.relative_alt_m or 0.0) > 0.8 * alt_m, 60.0, f"climb to {0.8 * alt_m:.1f} m")

    def land(self, timeout_s: float = 90.0) -> None:
        """LAND unless the firmware is landing already, then wait for the disarm."""
        if not self.armed:
            return
        landing = "LAND" in self.mode_name()
        if not landing:
            self.set_mode("LAND")
        self.wait(lambda: not self.armed, timeout_s, "disarm after LAND")
