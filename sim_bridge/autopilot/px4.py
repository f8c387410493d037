"""An emulated PX4 multicopter: modes, arming, offboard semantics, commands, parameters.

What it reproduces (``shared/reference/mavlink-offboard.md``): the heartbeat PX4 sends
(``autopilot=12``, custom mode ``main << 16 | sub << 24``); COMMAND_LONG / COMMAND_INT with
COMMAND_ACK for arm/disarm (force magic 21196), DO_SET_MODE, NAV_TAKEOFF, NAV_LAND,
SET_MESSAGE_INTERVAL, REQUEST_MESSAGE and REQUEST_AUTOPILOT_CAPABILITIES; every other command
answered ``MAV_RESULT_UNSUPPORTED``; the PARAM protocol; TIMESYNC; SET_ATTITUDE_TARGET
(type_mask honoured) applied only in OFFBOARD; OFFBOARD refused (TEMPORARILY_REJECTED plus a
STATUSTEXT) unless setpoints have been streaming at > 2 Hz for about 1 s; after
``COM_OF_LOSS_T`` without setpoints the ``COM_OBL_RC_ACT`` failsafe (position hold, land,
hold or disarm) and no automatic return to offboard; arming refused with a reason when the
pre-arm checks fail; auto-disarm ``COM_DISARM_LAND`` seconds after landing.

What it does not: RC input, missions, geofence, EKF behaviour (states are the plant's truth
through the sensor models), RTL (treated as land), the full commander state machine.

This object owns the emulated vehicle's state (mode, armed, setpoints, loop memories) and is
stepped explicitly: ``on_message(msg, t)`` and ``control(t, plant_state, dt)``. It never does
I/O; the bridge hands it messages and sends what it returns.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.autopilot.inner_loop import (
    Allocator,
    InnerGains,
    PosGains,
    attitude_to_rates,
    pos_memory,
    position_control,
    rate_control,
    rate_memory,
)
from sim_bridge.autopilot.params import PX4_PARAMS, ParamError, ParamStore
from sim_bridge.plant.plant import PlantState

FORCE_MAGIC = 21196
# PX4 main modes (reference sec. 1)
MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, STABILIZED = 1, 2, 3, 4, 5, 6, 7
# AUTO sub modes
AUTO_READY, AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = 1, 2, 3, 4, 5, 6
MODE_NAMES = {(POSCTL, 0): "POSCTL", (ALTCTL, 0): "ALTCTL", (OFFBOARD, 0): "OFFBOARD",
              (AUTO, AUTO_TAKEOFF): "AUTO.TAKEOFF", (AUTO, AUTO_LOITER): "AUTO.LOITER",
              (AUTO, AUTO_LAND): "AUTO.LAND", (AUTO, AUTO_RTL): "AUTO.RTL"}
SUPPORTED_MODES = set(MODE_NAMES)

ACK = mavlink.MAV_RESULT_ACCEPTED
TEMP_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED

#: Telemetry the autopilot streams by default, Hz (PX4's onboard-link defaults, reference sec. 3)
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 5.0, "ATTITUDE": 100.0, "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 30.0, "HIGHRES_IMU": 50.0, "ATTITUDE_TARGET": 10.0,
    "EXTENDED_SYS_STATE": 5.0, "BATTERY_STATUS": 0.5, "TIMESYNC": 0.0,
}
MSG_ID_TO_NAME = {mavlink.MAVLINK_MSG_ID_HEARTBEAT: "HEARTBEAT", mavlink.MAVLINK_MSG_ID_SYS_STATUS: "SYS_STATUS",
                  mavlink.MAVLINK_MSG_ID_ATTITUDE: "ATTITUDE",
                  mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: "ATTITUDE_QUATERNION",
                  mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "LOCAL_POSITION_NED",
                  mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: "HIGHRES_IMU",
                  mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: "ATTITUDE_TARGET",
                  mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "EXTENDED_SYS_STATE",
                  mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: "BATTERY_STATUS",
                  mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION",
                  mavlink.MAVLINK_MSG_ID_HOME_POSITION: "HOME_POSITION"}
ONE_SHOT_ONLY = {"AUTOPILOT_VERSION", "HOME_POSITION"}


@dataclass(frozen=True, eq=False)
class AttitudeSetpoint:
    """A decoded SET_ATTITUDE_TARGET."""

    t_s: float
    q_wxyz: np.ndarray | None  # None when the attitude is ignored (type_mask bit 128)
    rates_frd_rad_s: np.ndarray  # NaN where ignored
    thrust_norm: float | None  # None when ignored (bit 64)


def _as_int(x: float, default: int = -1) -> int:
    """Command parameters arrive as floats and may be NaN ("unused"): never crash on them."""
    return int(round(x)) if math.isfinite(x) else default


class Px4Autopilot:
    def __init__(self, allocator: Allocator, gravity_m_s2: float, sysid: int = 1, compid: int = 1,
                 mav_type: int = mavlink.MAV_TYPE_HEXAROTOR):
        self.params = ParamStore(PX4_PARAMS)
        self.params.set("MAV_SYS_ID", sysid)
        self.alloc = allocator
        self.g = gravity_m_s2
        self.sysid, self.compid, self.mav_type = sysid, compid, mav_type
        self.mav = mavlink.MAVLink(None, sysid, compid)  # encoder only, never sends
        self.mode = (POSCTL, 0)
        self.armed = False
        self.airborne = False
        self.landed_since: float | None = 0.0
        self.setpoint: AttitudeSetpoint | None = None
        self.sp_times: deque[float] = deque(maxlen=64)
        self.failsafe: str | None = None
        self.hold_pos: np.ndarray | None = None
        self.hold_yaw = 0.0
        self.takeoff_z: float | None = None
        self.home = np.zeros(3)
        self.rate_mem = rate_memory()
        self.pos_mem = pos_memory()
        self.rates_hz = dict(DEFAULT_RATES_HZ)
        self.counters = {"setpoints": 0, "setpoints_ignored_mode": 0, "setpoints_wrong_target": 0,
                         "setpoints_invalid": 0, "commands": 0, "commands_unsupported": 0,
                         "param_errors": 0, "handler_errors": 0}
        self.last_thrust_norm = 0.0
        self.last_q_sp = np.array([1.0, 0.0, 0.0, 0.0])
        self.last_rates_sp = np.zeros(3)
        self.pending: list = []  # messages produced outside on_message (failsafe texts)

    # ------------------------------------------------------------------ identity / state
    @property
    def custom_mode(self) -> int:
        main, sub = self.mode
        return (main << 16) | (sub << 24)

    @property
    def base_mode(self) -> int:
        m = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            m |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return m

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, f"{self.mode}")

    def heartbeat(self):
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(self.mav_type, mavlink.MAV_AUTOPILOT_PX4, self.base_mode,
                                         self.custom_mode, state)

    def landed_state(self) -> int:
        if not self.airborne:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.mode == (AUTO, AUTO_TAKEOFF):
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.mode == (AUTO, AUTO_LAND):
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def _text(self, severity: int, text: str):
        return self.mav.statustext_encode(severity, text.encode()[:50])

    # ------------------------------------------------------------------ offboard stream
    def streaming(self, t: float) -> bool:
        """PX4 wants the setpoint stream alive before OFFBOARD: > 2 Hz over the last second
        and the newest setpoint fresh."""
        recent = [s for s in self.sp_times if t - s <= 1.0]
        return len(recent) >= 3 and t - recent[-1] < 0.5 if recent else False

    # ------------------------------------------------------------------ messages in
    def on_message(self, msg, t: float) -> list:
        """Replies to one message. A handler that fails answers FAILED (commands) or is
        counted; it never takes the vehicle down."""
        try:
            return self._dispatch(msg, t)
        except Exception as exc:  # noqa: BLE001 - bad input must not stop the autopilot
            self.counters["handler_errors"] = self.counters.get("handler_errors", 0) + 1
            text = self._text(mavlink.MAV_SEVERITY_ERROR, f"{msg.get_type()}: {type(exc).__name__}")
            if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
                return [self.mav.command_ack_encode(msg.command, FAILED), text]
            return [text]

    def _dispatch(self, msg, t: float) -> list:
        kind = msg.get_type()
        if kind == "SET_ATTITUDE_TARGET":
            return self._on_attitude_target(msg, t)
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self._on_command(msg, t)
        if kind == "PARAM_REQUEST_LIST":
            return [self._param_value(n) for n in self.params.names] if self._for_me(msg) else []
        if kind == "PARAM_REQUEST_READ":
            return self._on_param_read(msg)
        if kind == "PARAM_SET":
            return self._on_param_set(msg)
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                return [self.mav.timesync_encode(int(t * 1e9), msg.ts1)]
            return []
        return []

    def _for_me(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def _on_attitude_target(self, msg, t: float) -> list:
        if not self._for_me(msg):
            self.counters["setpoints_wrong_target"] += 1
            return []
        m = msg.type_mask
        q = None
        if not m & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            qa = np.array(msg.q, dtype=float)
            n = float(np.linalg.norm(qa))
            if not (math.isfinite(n) and abs(n - 1.0) < 1e-2):
                self.counters["setpoints_invalid"] += 1
                return [self._text(mavlink.MAV_SEVERITY_WARNING, "SET_ATTITUDE_TARGET: q not unit, dropped")]
            q = qa / n
        rates = np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate], dtype=float)
        for bit, i in ((mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE, 0),
                       (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE, 1),
                       (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE, 2)):
            if m & bit:
                rates[i] = math.nan
        if not m & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE and not math.isfinite(msg.thrust):
            self.counters["setpoints_invalid"] += 1
            return [self._text(mavlink.MAV_SEVERITY_WARNING, "SET_ATTITUDE_TARGET: thrust not finite, dropped")]
        thrust = None if m & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE else float(np.clip(msg.thrust, 0.0, 1.0))
        self.setpoint = AttitudeSetpoint(t, q, rates, thrust)
        self.sp_times.append(t)
        self.counters["setpoints"] += 1
        if self.mode != (OFFBOARD, 0):
            self.counters["setpoints_ignored_mode"] += 1
        return []

    def _ack(self, cmd: int, result: int, reason: str | None = None) -> list:
        out = [self.mav.command_ack_encode(cmd, result)]
        if reason:
            sev = mavlink.MAV_SEVERITY_INFO if result == ACK else mavlink.MAV_SEVERITY_CRITICAL
            out.append(self._text(sev, reason))
        return out

    def _on_command(self, msg, t: float) -> list:
        if not self._for_me(msg):
            return []
        self.counters["commands"] += 1
        cmd = msg.command
        if msg.get_type() == "COMMAND_INT":
            p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
        else:
            p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p, t)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not _as_int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return self._ack(cmd, DENIED, "Mode change denied: custom mode flag not set")
            return self._set_mode((_as_int(p[1]), _as_int(p[2])), t, cmd)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return self._ack(cmd, DENIED, "Takeoff denied: disarmed")
            return self._set_mode((AUTO, AUTO_TAKEOFF), t, cmd)
        if cmd in (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return self._set_mode((AUTO, AUTO_LAND), t, cmd)
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = MSG_ID_TO_NAME.get(_as_int(p[0]))
            if name is None or name in ONE_SHOT_ONLY:
                return self._ack(cmd, DENIED, f"no stream for message id {_as_int(p[0])}")
            us = p[1] if math.isfinite(p[1]) else 0.0
            self.rates_hz[name] = (0.0 if us < 0 else DEFAULT_RATES_HZ.get(name, 0.0) if us == 0 else 1e6 / us)
            return self._ack(cmd, ACK)
        if cmd in (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = _as_int(p[0]) if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE else mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            name = MSG_ID_TO_NAME.get(mid)
            if name is None:
                return self._ack(cmd, DENIED, f"message id {mid} not available")
            self.pending.append(("once", name))
            return self._ack(cmd, ACK)
        self.counters["commands_unsupported"] += 1
        return self._ack(cmd, UNSUPPORTED)

    def _arm_disarm(self, p, t: float) -> list:
        cmd = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
        force = _as_int(p[1]) == FORCE_MAGIC
        if not math.isfinite(p[0]):
            return self._ack(cmd, DENIED, "arm/disarm: param1 must be 0 or 1")
        if p[0] > 0.5:
            if self.armed:
                return self._ack(cmd, ACK)
            if not force:
                if self.airborne:
                    return self._ack(cmd, DENIED, "Arming denied: not landed")
                if self.mode == (OFFBOARD, 0) and not self.streaming(t):
                    return self._ack(cmd, DENIED, "Arming denied: no offboard signal")
                if self._tilt_rad > math.radians(30.0):
                    return self._ack(cmd, DENIED, "Arming denied: vehicle not level")
            self.armed = True
            self.rate_mem, self.pos_mem = rate_memory(), pos_memory()
            self.home = self._pos.copy()
            self.hold_pos, self.hold_yaw = self._pos.copy(), self._yaw
            return self._ack(cmd, ACK, "Armed by external command")
        if not self.armed:
            return self._ack(cmd, ACK)
        if self.airborne and not force:
            return self._ack(cmd, DENIED, "Disarming denied: not landed")
        self._disarm()
        return self._ack(cmd, ACK, "Disarmed by external command")

    def _disarm(self) -> None:
        self.armed = False
        self.takeoff_z = None
        self.rate_mem, self.pos_mem = rate_memory(), pos_memory()

    def _set_mode(self, mode: tuple[int, int], t: float, cmd: int) -> list:
        if mode[0] != AUTO:
            mode = (mode[0], 0)
        if mode == (AUTO, AUTO_RTL):
            mode = (AUTO, AUTO_LAND)  # no RTL here: land in place (documented)
        if mode not in SUPPORTED_MODES:
            return self._ack(cmd, DENIED, f"Mode {mode} not available in this emulator")
        if mode == (OFFBOARD, 0) and not self.streaming(t):
            return self._ack(cmd, TEMP_REJECTED, "Switching to Offboard is currently not available")
        self._enter(mode)
        return self._ack(cmd, ACK)

    def _enter(self, mode: tuple[int, int]) -> None:
        if mode != self.mode:
            self.pos_mem = pos_memory()
        self.mode = mode
        self.failsafe = None
        self.hold_pos, self.hold_yaw = self._pos.copy(), self._yaw
        if mode == (AUTO, AUTO_TAKEOFF):
            self.takeoff_z = self.home[2] - self.params["MIS_TAKEOFF_ALT"]

    def _param_value(self, name: str):
        d = self.params.defs[name]
        return self.mav.param_value_encode(name.encode(), self.params[name], d.ptype,
                                           len(self.params.names), self.params.index(name))

    def _on_param_read(self, msg) -> list:
        if not self._for_me(msg):
            return []
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
        if msg.param_index >= 0:
            if msg.param_index >= len(self.params.names):
                self.counters["param_errors"] += 1
                return [self._text(mavlink.MAV_SEVERITY_WARNING, f"param index {msg.param_index} out of range")]
            name = self.params.names[msg.param_index]
        if name not in self.params.defs:
            self.counters["param_errors"] += 1
            return [self._text(mavlink.MAV_SEVERITY_WARNING, f"unknown parameter {name}")]
        return [self._param_value(name)]

    def _on_param_set(self, msg) -> list:
        if not self._for_me(msg):
            return []
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
        try:
            self.params.set(name, float(msg.param_value))
        except ParamError as exc:
            self.counters["param_errors"] += 1
            out = [self._text(mavlink.MAV_SEVERITY_WARNING, str(exc))]
            if name in self.params.defs:
                out.append(self._param_value(name))  # the unchanged value, as PX4 replies
            return out
        return [self._param_value(name)]

    # ------------------------------------------------------------------ control
    def observe(self, st: PlantState, on_ground: bool, t: float) -> None:
        """Latch the plant state the commands refer to, and run the land detector."""
        R = st.R_frd2ned
        self._pos = st.rigid.pos_ned_m.copy()
        self._vel = R @ st.rigid.vel_frd_m_s
        self._yaw = math.atan2(R[1, 0], R[0, 0])
        self._tilt_rad = math.acos(max(-1.0, min(1.0, R[2, 2])))
        self._on_ground = on_ground
        if not on_ground:
            self.airborne = True
            self.landed_since = None
        elif self.airborne and self.last_thrust_norm < 0.9 * self.params["MPC_THR_HOVER"]:
            self.airborne = False
            self.landed_since = t
        if (self.armed and not self.airborne and self.landed_since is not None
                and self.params["COM_DISARM_LAND"] >= 0 and self.mode == (AUTO, AUTO_LAND)
                and t - self.landed_since >= self.params["COM_DISARM_LAND"]):
            self._disarm()
            self.pending.append(self._text(mavlink.MAV_SEVERITY_INFO, "Disarmed by landing"))

    def _offboard_lost(self, t: float) -> None:
        act = int(self.params["COM_OBL_RC_ACT"])
        self.pending.append(self._text(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: offboard control lost"))
        if act == 7:
            self._disarm()
            self.mode = (POSCTL, 0)
        elif act in (3, 4):
            self._enter((AUTO, AUTO_LAND))
        elif act == 5:
            self._enter((AUTO, AUTO_LOITER))
        else:
            self._enter((POSCTL, 0))
        self.failsafe = "offboard_lost"
        self.failsafe_t = t

    def control(self, t: float, st: PlantState, dt_s: float) -> tuple[float, np.ndarray]:
        """Thrust (N) and body torque (N m) for the next control period."""
        if not self.armed:
            self.last_thrust_norm = 0.0
            return 0.0, np.zeros(3)
        if self.mode == (OFFBOARD, 0):
            sp = self.setpoint
            if sp is None or t - sp.t_s > self.params["COM_OF_LOSS_T"]:
                self._offboard_lost(t)
        rates = st.rigid.rates_frd_rad_s
        q = st.rigid.quat_wxyz
        gains = InnerGains.from_params(self.params)
        if self.mode == (OFFBOARD, 0):
            sp = self.setpoint
            thrust = sp.thrust_norm if sp.thrust_norm is not None else self.last_thrust_norm
            if sp.q_wxyz is not None:
                rate_sp = attitude_to_rates(sp.q_wxyz, q, gains)
                if math.isfinite(sp.rates_frd_rad_s[2]):
                    rate_sp[2] += sp.rates_frd_rad_s[2]
                self.last_q_sp = sp.q_wxyz
            else:
                rate_sp = np.where(np.isfinite(sp.rates_frd_rad_s), sp.rates_frd_rad_s, 0.0)
        else:
            q_sp, thrust = self._auto(t, dt_s)
            rate_sp = attitude_to_rates(q_sp, q, gains)
            self.last_q_sp = q_sp
        torque_norm, self.rate_mem = rate_control(rate_sp, rates, gains, self.rate_mem, dt_s,
                                                  integrate=self.airborne)
        self.last_rates_sp = rate_sp
        self.last_thrust_norm = float(thrust)
        return self.alloc.physical(thrust, torque_norm)

    def _auto(self, t: float, dt_s: float) -> tuple[np.ndarray, float]:
        pg = PosGains.from_params(self.params)
        vel_ff = np.zeros(3)
        target = self.hold_pos.copy() if self.hold_pos is not None else self._pos.copy()
        if self.mode == (AUTO, AUTO_TAKEOFF) and self.takeoff_z is not None:
            target[2] = self.takeoff_z
            if abs(self._pos[2] - self.takeoff_z) < 0.2:
                self._enter((AUTO, AUTO_LOITER))
                self.hold_pos[2] = self.takeoff_z
        elif self.mode == (AUTO, AUTO_LAND):
            target[2] = math.nan
            vel_ff[2] = self.params["MPC_LAND_SPEED"]
        q_sp, thrust, self.pos_mem = position_control(target, vel_ff, self._pos, self._vel, self.hold_yaw,
                                                      pg, self.pos_mem, dt_s, self.g)
        if not self.airborne and self.mode != (AUTO, AUTO_TAKEOFF):
            # landed: PX4 idles the motors until a takeoff (or a stick) asks for more
            return np.array([math.cos(self.hold_yaw / 2), 0.0, 0.0, math.sin(self.hold_yaw / 2)]), 0.0
        return q_sp, thrust
