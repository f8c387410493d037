"""The emulated autopilot's parameters, by dialect: names, defaults and types as the firmware
has them (``docs/wire_protocols.md``), served over the PARAM protocol.

A :class:`ParamStore` refuses unknown names and values outside a parameter's range with a
:class:`ParamError` naming both; nothing is silently clamped.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    ptype: int
    lo: float
    hi: float
    doc: str


def _r(name, default, lo, hi, doc):
    return ParamDef(name, float(default), REAL32, float(lo), float(hi), doc)


def _i(name, default, lo, hi, doc):
    return ParamDef(name, float(default), INT32, float(lo), float(hi), doc)


#: PX4 (v1.14-1.16 defaults; reference sec. 5-6).
PX4_PARAMS = (
    _r("MC_ROLL_P", 4.0, 0.0, 12.0, "roll angle P, (rad/s)/rad"),
    _r("MC_PITCH_P", 4.0, 0.0, 12.0, "pitch angle P, (rad/s)/rad"),
    _r("MC_YAW_P", 2.8, 0.0, 5.0, "yaw angle P, (rad/s)/rad"),
    _r("MC_ROLLRATE_P", 0.15, 0.01, 0.5, "roll rate P, normalised torque per rad/s"),
    _r("MC_ROLLRATE_I", 0.2, 0.0, 1.0, "roll rate I"),
    _r("MC_ROLLRATE_D", 0.003, 0.0, 0.01, "roll rate D"),
    _r("MC_ROLLRATE_K", 1.0, 0.01, 5.0, "roll rate gain multiplier"),
    _r("MC_PITCHRATE_P", 0.15, 0.01, 0.6, "pitch rate P"),
    _r("MC_PITCHRATE_I", 0.2, 0.0, 1.0, "pitch rate I"),
    _r("MC_PITCHRATE_D", 0.003, 0.0, 0.01, "pitch rate D"),
    _r("MC_PITCHRATE_K", 1.0, 0.01, 5.0, "pitch rate gain multiplier"),
    _r("MC_YAWRATE_P", 0.2, 0.0, 0.6, "yaw rate P"),
    _r("MC_YAWRATE_I", 0.1, 0.0, 1.0, "yaw rate I"),
    _r("MC_YAWRATE_D", 0.0, 0.0, 0.01, "yaw rate D"),
    _r("MC_YAWRATE_K", 1.0, 0.0, 5.0, "yaw rate gain multiplier"),
    _r("MC_RR_INT_LIM", 0.3, 0.0, 1.0, "roll rate integrator limit"),
    _r("MC_PR_INT_LIM", 0.3, 0.0, 1.0, "pitch rate integrator limit"),
    _r("MC_YR_INT_LIM", 0.3, 0.0, 1.0, "yaw rate integrator limit"),
    _r("MC_ROLLRATE_MAX", 220.0, 0.0, 1800.0, "deg/s"),
    _r("MC_PITCHRATE_MAX", 220.0, 0.0, 1800.0, "deg/s"),
    _r("MC_YAWRATE_MAX", 200.0, 0.0, 1800.0, "deg/s"),
    _r("MPC_THR_HOVER", 0.5, 0.1, 0.8, "hover thrust, normalised"),
    _r("MPC_XY_P", 0.95, 0.0, 2.0, "position P, (m/s)/m"),
    _r("MPC_Z_P", 1.0, 0.1, 1.5, "altitude P, (m/s)/m"),
    _r("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5.0, "(m/s^2)/(m/s)"),
    _r("MPC_XY_VEL_I_ACC", 0.4, 0.0, 60.0, "(m/s^2)/m"),
    _r("MPC_XY_VEL_D_ACC", 0.2, 0.1, 2.0, "(m/s^2)/(m/s^2)"),
    _r("MPC_Z_VEL_P_ACC", 4.0, 2.0, 15.0, "(m/s^2)/(m/s)"),
    _r("MPC_Z_VEL_I_ACC", 2.0, 0.2, 3.0, "(m/s^2)/m"),
    _r("MPC_Z_VEL_D_ACC", 0.0, 0.0, 2.0, "(m/s^2)/(m/s^2)"),
    _r("MPC_LAND_SPEED", 0.7, 0.6, 3.0, "landing descent speed, m/s"),
    _r("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0, "deg"),
    _r("MIS_TAKEOFF_ALT", 2.5, 0.0, 100.0, "takeoff altitude, m"),
    _r("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "offboard loss timeout, s"),
    _i("COM_OBL_RC_ACT", 0, 0, 7, "offboard loss action: 0 Position, 1 Altitude, 2 Stabilized, "
       "3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm"),
    _r("COM_DISARM_LAND", 2.0, -1.0, 20.0, "disarm after landing, s (-1 off)"),
    _r("IMU_GYRO_CUTOFF", 40.0, 0.0, 1000.0, "Hz, low-pass on the gyro the rate loop uses (VehicleAngularVelocity)"),
    _r("IMU_DGYRO_CUTOFF", 20.0, 0.0, 1000.0, "Hz, low-pass on the gyro derivative (the D term); this build's default (ULog)"),
    _r("MC_YAW_TQ_CUTOFF", 0.0, 0.0, 0.0, "yaw torque low-pass, Hz; the emulator has none (PX4's default is 2)"),
    _i("CA_ROTOR_COUNT", 0, 0, 8, "rotors of the allocation geometry (set from the plant at start)"),
    *(_r(f"CA_ROTOR{j}_{c}", 0.0, -10.0, 10.0, f"rotor {j} {doc} (set from the plant at start)")
      for j in range(8) for c, doc in (("PX", "x, m FRD"), ("PY", "y, m FRD"), ("KM", "moment ratio, m; > 0 CCW"))),
    _r("COM_SPOOLUP_TIME", 1.0, 0.0, 30.0, "time after arming before lift-off is allowed, s (commander_params.c)"),
    _i("MAV_SYS_ID", 1, 1, 250, "system id"),
)


class ParamError(ValueError):
    pass


class ParamStore:
    """Ordered parameter table; index order is the PARAM_VALUE param_index."""

    def __init__(self, defs: tuple[ParamDef, ...]):
        self.defs = {d.name: d for d in defs}
        self.names = [d.name for d in defs]
        self.values = {d.name: d.default for d in defs}
        self.version = 0  # bumped by every set(): lets a caller cache what it derives

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def set(self, name: str, value: float) -> float:
        d = self.defs.get(name)
        if d is None:
            raise ParamError(f"unknown parameter {name!r}")
        if value != value or not d.lo <= value <= d.hi:
            raise ParamError(f"{name}: {value} outside [{d.lo}, {d.hi}]")
        if d.ptype == INT32:
            value = float(int(round(value)))
        self.values[name] = float(value)
        self.version += 1
        return self.values[name]


#: ArduCopter (4.5-4.7 defaults; reference sec. 4-6, 10). MOT_THST_HOVER is learned in flight by
#: ArduCopter (MOT_HOVER_LEARN = 2); the bridge seeds it with the vehicle's true hover thrust.
ARDUCOPTER_PARAMS = (
    _r("ATC_ANG_RLL_P", 4.5, 3.0, 12.0, "roll angle P, (rad/s)/rad"),
    _r("ATC_ANG_PIT_P", 4.5, 3.0, 12.0, "pitch angle P"),
    _r("ATC_ANG_YAW_P", 4.5, 3.0, 12.0, "yaw angle P"),
    _r("ATC_RAT_RLL_P", 0.135, 0.01, 0.5, "roll rate P"),
    _r("ATC_RAT_RLL_I", 0.135, 0.01, 2.0, "roll rate I"),
    _r("ATC_RAT_RLL_D", 0.0036, 0.0, 0.05, "roll rate D"),
    _r("ATC_RAT_RLL_IMAX", 0.5, 0.0, 1.0, "roll rate I limit"),
    _r("ATC_RAT_PIT_P", 0.135, 0.01, 0.5, "pitch rate P"),
    _r("ATC_RAT_PIT_I", 0.135, 0.01, 2.0, "pitch rate I"),
    _r("ATC_RAT_PIT_D", 0.0036, 0.0, 0.05, "pitch rate D"),
    _r("ATC_RAT_PIT_IMAX", 0.5, 0.0, 1.0, "pitch rate I limit"),
    _r("ATC_RAT_YAW_P", 0.18, 0.1, 2.5, "yaw rate P"),
    _r("ATC_RAT_YAW_I", 0.018, 0.01, 1.0, "yaw rate I"),
    _r("ATC_RAT_YAW_D", 0.0, 0.0, 0.02, "yaw rate D"),
    _r("ATC_RAT_YAW_IMAX", 0.5, 0.0, 1.0, "yaw rate I limit"),
    _r("ATC_RATE_R_MAX", 0.0, 0.0, 1080.0, "roll rate limit of the angle loop, deg/s (0: none)"),
    _r("ATC_RATE_P_MAX", 0.0, 0.0, 1080.0, "pitch rate limit of the angle loop, deg/s (0: none)"),
    _r("ATC_RATE_Y_MAX", 0.0, 0.0, 1080.0, "yaw rate limit of the angle loop, deg/s (0: none)"),
    _r("MOT_THST_HOVER", 0.35, 0.2, 0.8, "hover thrust, normalised"),
    _i("FRAME_CLASS", 0, 0, 2, "1 quad, 2 hexa (set from the plant at start)"),
    _i("FRAME_TYPE", 1, 1, 1, "1 X"),
    # AC_AttitudeControl.cpp var_info and AC_AttitudeControl_Multi.h (AC_PID defaults); AP_Motors*
    _r("ATC_ACCEL_R_MAX", 110000.0, 0.0, 180000.0, "roll accel limit of the input shaping, cdeg/s^2 (0: none)"),
    _r("ATC_ACCEL_P_MAX", 110000.0, 0.0, 180000.0, "pitch accel limit, cdeg/s^2 (0: none)"),
    _r("ATC_ACCEL_Y_MAX", 27000.0, 0.0, 72000.0, "yaw accel limit, cdeg/s^2 (0: none)"),
    _r("ATC_INPUT_TC", 0.15, 0.0, 1.0, "attitude input time constant, s"),
    _i("ATC_RATE_FF_ENAB", 1, 0, 1, "body-rate feed-forward enabled"),
    _r("ATC_RAT_RLL_FF", 0.0, 0.0, 0.5, "roll rate feed-forward"),
    _r("ATC_RAT_PIT_FF", 0.0, 0.0, 0.5, "pitch rate feed-forward"),
    _r("ATC_RAT_YAW_FF", 0.0, 0.0, 0.5, "yaw rate feed-forward"),
    _r("ATC_RAT_RLL_FLTT", 20.0, 0.0, 100.0, "roll rate target low-pass, Hz"),
    _r("ATC_RAT_PIT_FLTT", 20.0, 0.0, 100.0, "pitch rate target low-pass, Hz"),
    _r("ATC_RAT_YAW_FLTT", 20.0, 0.0, 100.0, "yaw rate target low-pass, Hz"),
    _r("ATC_RAT_RLL_FLTE", 0.0, 0.0, 100.0, "roll rate error low-pass, Hz"),
    _r("ATC_RAT_PIT_FLTE", 0.0, 0.0, 100.0, "pitch rate error low-pass, Hz"),
    _r("ATC_RAT_YAW_FLTE", 2.5, 0.0, 100.0, "yaw rate error low-pass, Hz"),
    _r("ATC_RAT_RLL_FLTD", 20.0, 0.0, 100.0, "roll rate derivative low-pass, Hz"),
    _r("ATC_RAT_PIT_FLTD", 20.0, 0.0, 100.0, "pitch rate derivative low-pass, Hz"),
    _r("ATC_RAT_YAW_FLTD", 20.0, 0.0, 100.0, "yaw rate derivative low-pass, Hz"),
    _r("INS_GYRO_FILTER", 20.0, 0.0, 256.0, "gyro low-pass, Hz (AP_InertialSensor DEFAULT_GYRO_FILTER)"),
    _i("SCHED_LOOP_RATE", 400, 50, 2000, "main loop rate, Hz (Copter default)"),
    _i("ATC_ANGLE_BOOST", 1, 0, 1, "throttle boosted by 1 / cos(lean)"),
    _r("ATC_THR_MIX_MIN", 0.1, 0.1, 0.25, "throttle-vs-attitude mix while landing"),
    _r("ATC_THR_MIX_MAX", 0.5, 0.5, 0.9, "throttle-vs-attitude mix in flight"),
    _r("MOT_YAW_HEADROOM", 200.0, 0.0, 500.0, "yaw headroom kept by the mixer, /1000 of the range"),
    _r("MOT_BAT_VOLT_MAX", 0.0, 0.0, 100.0, "battery voltage of full thrust, V (0: no compensation)"),
    _r("MOT_BAT_VOLT_MIN", 0.0, 0.0, 100.0, "battery voltage floor of the compensation, V"),
    _r("SIM_BATT_VOLTAGE", 12.6, 0.0, 100.0, "the simulated battery's voltage, V (SITL default)"),
    _r("SIM_OUT_DELAY_MS", 0.0, 0.0, 100.0, "emulator only: ms from the mixer's output to the rotors "
       "(the ArduCopter SITL bench measured 26-34 ms: conformance_ac's out_delay)"),
    _r("SIM_AIR_DENSITY_RATIO", 1.0, 0.3, 1.5, "emulator only: the barometer's air density ratio the "
       "mixer compensates (SITL's default home, 584 m AMSL: 0.945)"),
    _r("MOT_SPIN_ARM", 0.10, 0.0, 0.5, "output of an armed motor on the ground (AP_MotorsMulticopter.cpp)"),
    _r("MOT_SPIN_MIN", 0.15, 0.0, 0.5, "output of zero thrust (AP_Motors_Thrust_Linearization.cpp)"),
    _r("MOT_SPIN_MAX", 0.95, 0.5, 1.0, "output of full thrust"),
    _r("MOT_THST_EXPO", 0.65, -1.0, 1.0, "thrust-curve expo (0: linear, 1: second order)"),
    _r("MOT_SPOOL_TIME", 0.5, 0.05, 2.0, "spool-up time, s (AP_MotorsMulticopter.cpp SPOOL_TIME)"),
    _r("PSC_POSXY_P", 1.0, 0.5, 2.0, "(m/s)/m"),
    _r("PSC_VELXY_P", 2.0, 0.1, 6.0, "(m/s^2)/(m/s)"),
    _r("PSC_VELXY_I", 1.0, 0.02, 1.0, "(m/s^2)/m"),
    _r("PSC_VELXY_D", 0.5, 0.0, 1.0, "(m/s^2)/(m/s^2)"),
    _r("PSC_POSZ_P", 1.0, 1.0, 3.0, "(m/s)/m"),
    _r("PSC_VELZ_P", 5.0, 1.0, 8.0, "(m/s^2)/(m/s)"),
    _r("PSC_VELZ_I", 1.0, 0.0, 10.0, "(m/s^2)/m"),
    _i("GUID_OPTIONS", 0, 0, 1023, "bit 3 (8): SET_ATTITUDE_TARGET thrust is thrust, not climb rate"),
    _r("GUID_TIMEOUT", 3.0, 0.1, 5.0, "guided attitude-target timeout, s"),
    _r("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "climb speed for thrust 1, cm/s"),
    _r("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "descent speed for thrust 0, cm/s"),
    _r("LAND_SPEED", 50.0, 30.0, 200.0, "final descent speed, cm/s"),
    _r("ANGLE_MAX", 3000.0, 1000.0, 8000.0, "lean angle limit, cdeg"),
    _i("SYSID_THISMAV", 1, 1, 255, "system id"),
    _i("SYSID_MYGCS", 255, 1, 255, "ground station system id"),
)
