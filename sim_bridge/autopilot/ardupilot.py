"""An emulated ArduCopter: the GUIDED_NOGPS path a companion uses without GPS.

Reproduced (``docs/wire_protocols.md``): heartbeat
``autopilot=3``, ``custom_mode`` = mode number, base_mode 89 disarmed / 217 armed; boots in
STABILIZE; DO_SET_MODE (p1 = 1, p2 = mode) and the SET_MODE message for STABILIZE, ALT_HOLD,
GUIDED, LOITER, RTL (lands in place here), LAND, GUIDED_NOGPS; arming refused with a
``PreArm:`` STATUSTEXT and ``MAV_RESULT_FAILED``; disarm in flight refused; SET_ATTITUDE_TARGET
acted on only in GUIDED / GUIDED_NOGPS, never acknowledged; a non-unit quaternion or an
ignored throttle (type_mask bit 64) is rejected and counted; thrust is a climb rate
(0.5 holds, 1 climbs at WPNAV_SPEED_UP, 0 descends at WPNAV_SPEED_DN) unless GUID_OPTIONS bit 3
makes it thrust; after GUID_TIMEOUT without targets the vehicle levels and holds altitude,
still armed and in the mode; LAND descends at LAND_SPEED and disarms 2 s after touchdown;
nothing streams by default but the heartbeat (SET_MESSAGE_INTERVAL turns streams on).

Not reproduced: the EKF start-up window in which arming is refused, RC, GPS modes with a GPS,
the "ArduPilot Ready" boot quirk.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from aerial_common.modes import CopterMode
from sim_bridge.autopilot import arducopter_att as att
from sim_bridge.autopilot.commands import ACK, FAILED, as_int
from sim_bridge.autopilot.common import AutopilotBase
from sim_bridge.autopilot.inner_loop import (
    Allocator,
    PosGains,
    pos_memory,
    position_control,
    quat_from_z_axis_yaw,
)
from sim_bridge.autopilot.params import ARDUCOPTER_PARAMS, ParamStore
from sim_bridge.plant.plant import PlantState
from sim_bridge.plant.rotors import RotorGeometry

STABILIZE, ALT_HOLD, GUIDED, LOITER, RTL, LAND, GUIDED_NOGPS = (  # aerial_common/modes.py: the one table
    CopterMode.STABILIZE, CopterMode.ALT_HOLD, CopterMode.GUIDED, CopterMode.LOITER, CopterMode.RTL,
    CopterMode.LAND, CopterMode.GUIDED_NOGPS)
MODE_NAMES = {STABILIZE: "STABILIZE", ALT_HOLD: "ALT_HOLD", GUIDED: "GUIDED", LOITER: "LOITER",
              RTL: "RTL", LAND: "LAND", GUIDED_NOGPS: "GUIDED_NOGPS"}
GUIDED_MODES = (GUIDED, GUIDED_NOGPS)
DEFAULT_RATES_HZ = {"HEARTBEAT": 1.0}  # "almost nothing streams by default" (reference sec. 10)
GUID_OPT_THRUST = 8
LAND_DISARM_DELAY_S = 2.0  # observed on ArduCopter SITL (reference sec. 10)


def _pos_gains(p: ParamStore) -> PosGains:
    xyz = lambda xy, z: np.array([p[xy], p[xy], p[z]])  # noqa: E731
    pos = PosGains(xyz("PSC_POSXY_P", "PSC_POSZ_P"), xyz("PSC_VELXY_P", "PSC_VELZ_P"),
                   xyz("PSC_VELXY_I", "PSC_VELZ_I"), np.array([p["PSC_VELXY_D"], p["PSC_VELXY_D"], 0.0]),
                   p["MOT_THST_HOVER"], math.radians(p["ANGLE_MAX"] / 100.0))
    return pos


class ArduCopterAutopilot(AutopilotBase):
    AUTOPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    HOVER_PARAM = "MOT_THST_HOVER"

    def __init__(self, allocator: Allocator, gravity_m_s2: float, sysid: int = 1, compid: int = 1,
                 mav_type: int = mavlink.MAV_TYPE_HEXAROTOR, hover_thrust: float | None = None,
                 rotors: RotorGeometry | None = None):
        """``rotors``: the airframe the mixer drives (AP_MotorsMatrix: one thrust fraction per
        motor); without it the loops still answer, through ``allocator``'s linear map."""
        super().__init__(ARDUCOPTER_PARAMS, DEFAULT_RATES_HZ, allocator, gravity_m_s2, sysid, compid, mav_type)
        self.rotors = rotors
        if rotors is not None:
            self._factors = att.motor_factors(rotors.allocation)
        self.ac_mem = att.ac_memory()
        self._ac_gains: tuple[int, att.AcGains] | None = None
        #: the INS-filtered gyro of the last loop: ArduCopter's ATTITUDE rates (AP_AHRS::get_gyro)
        self.reported_gyro_frd_rad_s: np.ndarray | None = None
        self.throttle_rpy_mix = 0.1  # AC_AttitudeControl_Multi: slews to THR_MIX_MAX in flight
        self.params.set("SYSID_THISMAV", sysid)
        if hover_thrust is not None:
            self.params.set("MOT_THST_HOVER", hover_thrust)
        self.mode = STABILIZE
        self.takeoff_z: float | None = None
        self.vz_hold_i = 0.0

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    def heartbeat(self):
        base = 89 | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(self.mav_type, self.AUTOPILOT, base, self.mode, state)

    def _setpoint_in_use(self) -> bool:
        return self.mode in GUIDED_MODES

    def _guided_position(self) -> bool:
        """GUIDED flying its own position target (a take-off, then holding where it ended) because
        no attitude target ever came: ModeGuided's position sub-mode (mode_guided.cpp pos_control_run)."""
        return self.mode == GUIDED and self.setpoint is None

    def runs_autonomously(self) -> bool:
        return (self.mode in (LAND, LOITER, RTL) or (self.mode == ALT_HOLD and self.failsafe is not None)
                or self._guided_position())

    def _auto_disarm_due(self, t: float) -> bool:
        return self.mode == LAND and t - self.landed_since >= LAND_DISARM_DELAY_S

    # ------------------------------------------------------------------ commands
    def _on_attitude_target(self, msg, t: float) -> list:
        if msg.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            self.counters["setpoints_invalid"] += 1  # ArduCopter rejects a target without thrust
            return []
        out = super()._on_attitude_target(msg, t)
        if out and self.mode in GUIDED_MODES:  # invalid q: dropped, guided re-initialised
            self._enter(self.mode)
        return out

    def _on_set_mode_message(self, msg, t: float) -> list:
        if msg.target_system not in (0, self.sysid):
            return []
        return self._set_mode(int(msg.custom_mode), mavlink.MAV_CMD_DO_SET_MODE)[1:]  # no ack for SET_MODE

    def _command(self, cmd: int, p: list[float], t: float) -> list | None:
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p, t)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            return self._set_mode(as_int(p[1]), cmd)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            if not self.armed or self.mode != GUIDED:
                return self._ack(cmd, FAILED, "Takeoff: needs GUIDED and armed")
            alt = p[6] if math.isfinite(p[6]) and p[6] > 0 else 2.5
            self.takeoff_z = self.home[2] - alt
            return self._ack(cmd, ACK)
        if cmd in (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return self._set_mode(LAND, cmd)
        return None

    ARM_REFUSED = FAILED
    ARM_TEXTS = {"param": "Arm: param1 must be 0 or 1", "disarm_in_air": "Disarm: vehicle in flight"}

    def _arming_refusal(self, t: float) -> str | None:
        if self._tilt_rad > math.radians(25.0):
            return "PreArm: Leaning"
        if self.airborne:
            return "Arm: vehicle in flight"
        return None

    def _arm_now(self) -> None:
        super()._arm_now()
        self.ac_mem, self.throttle_rpy_mix = att.ac_memory(), 0.1

    def _disarm(self) -> None:
        super()._disarm()
        self.ac_mem = att.ac_memory()
        self.reported_gyro_frd_rad_s = None  # telemetry back to the IMU's own samples

    def _set_mode(self, mode: int, cmd: int) -> list:
        if mode not in MODE_NAMES:
            return self._ack(cmd, FAILED, f"Mode change to {mode} failed")
        self._enter(LAND if mode == RTL else mode)
        return self._ack(cmd, ACK)

    def operator_mode(self, name: str, t: float) -> None:
        for mode, n in MODE_NAMES.items():
            if n == name:
                self._enter(LAND if mode == RTL else mode)
                self.failsafe = "operator"  # not a client's command: the vehicle is the operator's
                return
        raise ValueError(f"ArduCopter mode {name!r} is not one of {sorted(MODE_NAMES.values())}")

    def _enter(self, mode: int) -> None:
        self.failsafe = None
        if mode != self.mode:
            self.setpoint = None  # a new mode starts without the old mode's targets (ModeGuided::init)
        if mode != self.mode:
            self.pos_mem = pos_memory()
            self.vz_hold_i = 0.0
        self.mode = mode
        self.hold_pos, self.hold_yaw = self._pos.copy(), self._yaw
        self.takeoff_z = None

    # ------------------------------------------------------------------ control
    def loop_period_s(self) -> float:
        """The firmware runs its attitude and rate loops once per main loop (SCHED_LOOP_RATE)."""
        return 1.0 / self.params["SCHED_LOOP_RATE"]

    def output_delay_s(self) -> float:
        return self.params["SIM_OUT_DELAY_MS"] * 1e-3

    def _att_gains(self) -> att.AcGains:
        if self._ac_gains is None or self._ac_gains[0] != self.params.version:
            self._ac_gains = (self.params.version, att.AcGains.from_params(self.params))
        return self._ac_gains[1]

    def control(self, t: float, st: PlantState, dt_s: float) -> tuple[float, np.ndarray]:
        """Thrust (N) and body torque (N m) for the next ``dt_s`` (one main loop)."""
        if not self.armed:
            self.last_thrust_norm = 0.0
            return 0.0, np.zeros(3)
        posg = _pos_gains(self.params)
        q = self.attitude_wxyz(st)
        sp = self.setpoint
        fresh = sp is not None and t - sp.t_s <= self.params["GUID_TIMEOUT"]
        rate_in = ff = None
        if self.mode in GUIDED_MODES and self.takeoff_z is None and fresh:
            q_sp = sp.q_wxyz if sp.q_wxyz is not None else q
            if int(self.params["GUID_OPTIONS"]) & GUID_OPT_THRUST:
                thrust = sp.thrust_norm
            else:
                thrust = self._climb_rate_thrust(sp.thrust_norm, q_sp, posg, dt_s)
            rates_ok = np.isfinite(sp.rates_frd_rad_s).all()
            if sp.q_wxyz is None and rates_ok:
                rate_in = sp.rates_frd_rad_s  # ModeGuided::angle_control_run: input_rate_bf_roll_pitch_yaw_rads
            else:
                ff = sp.rates_frd_rad_s if rates_ok else np.zeros(3)  # input_quaternion
        elif self.mode in GUIDED_MODES and self.takeoff_z is None and not self._guided_position():
            # GUID_TIMEOUT: level, hold the altitude (climb rate 0), stay in the mode
            q_sp = quat_from_z_axis_yaw(np.array([0.0, 0.0, 1.0]), self._yaw)
            thrust = self._climb_rate_thrust(0.5, q_sp, posg, dt_s)
        else:
            q_sp, thrust = self._position_modes(posg, dt_s)
        self.last_q_sp = q_sp
        return self._attitude_and_motors(q, self.gyro_frd_rad_s(st), rate_in, q_sp, ff, thrust, dt_s)

    def _attitude_and_motors(self, q: np.ndarray, gyro_raw: np.ndarray, rate_in: np.ndarray | None,
                             q_sp: np.ndarray, ff: np.ndarray | None, thrust_norm: float, dt_s: float
                             ) -> tuple[float, np.ndarray]:
        """One main loop of AC_AttitudeControl_Multi and AP_MotorsMatrix
        (:mod:`sim_bridge.autopilot.arducopter_att`): thrust (N), torque (N m)."""
        g = self._att_gains()
        gyro, mem = att.gyro_filter(gyro_raw, g, self.ac_mem, 1.0 / dt_s)
        self.reported_gyro_frd_rad_s = gyro
        if not self.airborne:  # landed: relax_attitude_controllers, I terms reset
            mem = att.relax(mem, q)
        if rate_in is not None:
            rate_tgt, _, ff_scalar, mem = att.input_rate_bf(rate_in, q, gyro, g, mem, dt_s)
        else:
            rate_tgt, _, ff_scalar, mem = att.input_quaternion(q_sp, np.zeros(3) if ff is None else ff,
                                                               q, gyro, g, mem, dt_s)
        rpy, mem = att.rate_pids(rate_tgt, gyro, g, mem, dt_s, ff_scalar)
        # ATTITUDE_TARGET reports the attitude target the loop pulls towards, as ArduCopter's does
        # (GCS_MAVLINK_Copter::send_attitude_target: get_attitude_target_quat), not the setpoint:
        # on the rate path the companion reads its lead over the vehicle from it
        self.last_q_sp = mem.att_target.copy()
        self.last_rates_sp = mem.ang_vel_target.copy()  # get_attitude_target_ang_vel
        # AC_AttitudeControl_Multi::set_throttle_out(thrust, apply_angle_boost=ATC_ANGLE_BOOST)
        throttle = att.boosted_throttle(thrust_norm, q) if int(self.params["ATC_ANGLE_BOOST"]) else float(thrust_norm)
        # update_throttle_rpy_mix: towards THR_MIX_MAX in flight, THR_MIX_MIN landed
        want = self.params["ATC_THR_MIX_MAX"] if self.airborne else self.params["ATC_THR_MIX_MIN"]
        if self.throttle_rpy_mix < want:
            self.throttle_rpy_mix = min(self.throttle_rpy_mix + 2.0 * dt_s, want)
        else:
            self.throttle_rpy_mix = max(self.throttle_rpy_mix - 0.5 * dt_s, want)
        avg_max = att.throttle_avg_max(throttle, self.throttle_rpy_mix, self.params["MOT_THST_HOVER"])
        self.last_thrust_norm = float(thrust_norm)
        if self.rotors is None:
            self.ac_mem = mem
            return self.alloc.physical(throttle, np.clip(rpy, -1.0, 1.0))
        frac, limit = att.mix(rpy, throttle, self._factors, g, avg_max)
        self.ac_mem = replace(mem, limit=limit)
        T = att.rotor_thrust_fraction(att.thrust_to_actuator(frac, g)) * self.rotors.params.max_thrust_per_rotor_n
        return float(T.sum()), self.rotors.allocation[1:4] @ T

    def _climb_rate_thrust(self, stick: float, q_sp: np.ndarray, g: PosGains, dt_s: float) -> float:
        """ArduCopter's reading of the thrust field without GUID_OPTIONS bit 3: a climb-rate
        stick (0.5 holds) closed by its own vertical velocity loop around the hover thrust."""
        if stick >= 0.5:
            vz_up = (stick - 0.5) * 2.0 * self.params["WPNAV_SPEED_UP"] / 100.0
        else:
            vz_up = (stick - 0.5) * 2.0 * self.params["WPNAV_SPEED_DN"] / 100.0
        e = -vz_up - self._vel[2]  # NED: up is -z
        self.vz_hold_i = float(np.clip(self.vz_hold_i + e * dt_s, -2.0, 2.0))
        a_down = g.vel_p[2] * e + g.vel_i[2] * self.vz_hold_i
        w, x, y, _ = q_sp.tolist()
        cos_tilt = max(0.5, 1.0 - 2.0 * (x * x + y * y))
        if not self.airborne and vz_up <= 0.0:
            return 0.0  # on the ground and not asked to climb: motors at idle
        return float(np.clip(g.hover_thrust * (1.0 - a_down / self.gravity_m_s2) / cos_tilt, 0.0, 1.0))

    def _position_modes(self, g: PosGains, dt_s: float) -> tuple[np.ndarray, float]:
        vel_ff = np.zeros(3)
        target = self.hold_pos.copy() if self.hold_pos is not None else self._pos.copy()
        if self.mode == STABILIZE:
            target[:2] = math.nan  # no RC here: hold attitude level and altitude
        if self.mode in GUIDED_MODES and self.takeoff_z is not None:
            target[2] = self.takeoff_z
            if abs(self._pos[2] - self.takeoff_z) < 0.2:
                self.hold_pos = target.copy()
                self.takeoff_z = None
        elif self.mode == LAND:
            target[2] = math.nan
            vel_ff[2] = self.params["LAND_SPEED"] / 100.0
        if not self.airborne and not (self.mode in GUIDED_MODES and self.takeoff_z is not None):
            return np.array([math.cos(self.hold_yaw / 2), 0.0, 0.0, math.sin(self.hold_yaw / 2)]), 0.0
        q_sp, thrust, self.pos_mem = position_control(target, vel_ff, self._pos, self._vel, self.hold_yaw,
                                                      g, self.pos_mem, dt_s, self.gravity_m_s2)
        return q_sp, thrust
