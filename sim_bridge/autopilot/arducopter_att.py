"""ArduCopter's attitude controller, rate PIDs and motor mixer, as pure functions.

Written from the firmware's source (ArduCopter 4.7.0-dev 90700977c553; the files named on each
function), not from the companion's model of it: nothing here is imported from, or shares a
constant with, ``companion/``. What a guided body-rate target goes through, once per main loop
(``SCHED_LOOP_RATE``, 400 Hz on a Copter):

1. ``AC_AttitudeControl::input_rate_bf_roll_pitch_yaw_rads``: the attitude target is rotated by
   the previous target rate (``update_attitude_target``), the new rate is shaped
   (``input_shaping_ang_vel``: ``ATC_ACCEL_*_MAX`` slew and a rate time constant, both off in the
   parameter files the bench flies) and kept as the feed-forward;
2. ``attitude_controller_run_quat``: the thrust-vector / heading error of the target against the
   estimated attitude (``thrust_heading_rotation_angles``, yaw error clipped to what the yaw rate
   loop can hold), ``ATC_ANG_*_P`` through ``sqrt_controller`` (linear when the accel limit is 0),
   rates limited to ``ATC_RATE_*_MAX``, plus the target rate rotated into the body;
3. ``AC_AttitudeControl_Multi::rate_controller_run_dt`` -> ``AC_PID::update_all`` per axis: target
   low-passed at ``FLTT``, error at ``FLTE``, derivative of the filtered error at ``FLTD``,
   ``P e + D de/dt + I`` with the integrator held while the mixer is at a limit, plus ``FF target``;
   on the gyro low-passed at ``INS_GYRO_FILTER`` (``AP_InertialSensor``, second-order);
4. ``AP_MotorsMatrix::output_armed_stabilizing``: roll and pitch factors, yaw limited to the
   motors' headroom around the best throttle (at least ``MOT_YAW_HEADROOM``/1000), roll-pitch-yaw
   scaled into the [0, 1] range, throttle added where it fits; all scaled by the battery and air
   density compensation gain.

5. ``AP_Motors_Thrust_Linearization::thrust_to_actuator``: each motor's thrust demand through
   the thrust curve (``MOT_THST_EXPO``) into the output range ``MOT_SPIN_MIN..MOT_SPIN_MAX``
   (:func:`thrust_to_actuator`).

Quaternions are (w, x, y, z), body FRD -> NED; rates rad/s; :func:`mix` gives the motors' thrust
demands (k,) in [0, 1], :func:`thrust_to_actuator` their outputs (0..1 of the PWM range), and
:func:`rotor_thrust_fraction` the bench's rotor thrust at an output (its ESC holds a speed in
proportion to the output: ``sim_bridge/physics/core.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from aerial_common.frames import quat_conj_wxyz, quat_mul_wxyz
from sim_bridge.autopilot.params import ParamStore

AXES = ("RLL", "PIT", "YAW")
#: AC_AttitudeControl.h
ACCEL_RP_CONTROLLER_MIN_RADSS, ACCEL_RP_CONTROLLER_MAX_RADSS = math.radians(40.0), math.radians(720.0)
ACCEL_Y_CONTROLLER_MIN_RADSS, ACCEL_Y_CONTROLLER_MAX_RADSS = math.radians(10.0), math.radians(120.0)
THRUST_ERROR_ANGLE_RAD = math.radians(30.0)
YAW_MAX_ERROR_ANGLE_RAD = math.radians(45.0)


# ---------------------------------------------------------------- quaternion algebra (AP_Math)
q_mul = quat_mul_wxyz  # AP_Math's Quaternion::operator*, the one product (aerial_common/frames.py)
q_inv = quat_conj_wxyz  # Quaternion::inverse of a unit quaternion


def q_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q * v``: v (3,) in the frame q maps from, expressed in the frame it maps to."""
    return q_mul(q_mul(q, np.concatenate(((0.0,), v))), q_inv(q))[1:]


def q_from_axis_angle(v: np.ndarray) -> np.ndarray:
    """``Quaternion::from_axis_angle(Vector3f)``: rotation vector (rad)."""
    a = math.sqrt(float(v @ v))
    if a == 0.0:
        return np.array((1.0, 0.0, 0.0, 0.0))
    return np.concatenate(((math.cos(a / 2),), math.sin(a / 2) * v / a))


def q_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """``Quaternion::to_axis_angle``: rotation vector (rad), the short way (w >= 0 after the
    firmware's normalisation of the sign)."""
    l = math.sqrt(float(q[1:] @ q[1:]))
    if l == 0.0:
        return np.zeros(3)
    return q[1:] / l * (2.0 * math.atan2(l, q[0]))


def _normalised(q: np.ndarray) -> np.ndarray:
    return q / math.sqrt(float(q @ q))


# ---------------------------------------------------------------- AP_Math/control.cpp
def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error) if error else 0.0
    else:
        linear_dist = second_ord_lim / (p * p)
        if error > linear_dist:
            rate = math.sqrt(2.0 * second_ord_lim * (error - linear_dist / 2.0))
        elif error < -linear_dist:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - linear_dist / 2.0))
        else:
            rate = error * p
    if dt > 0.0:
        return min(max(rate, -abs(error) / dt), abs(error) / dt)
    return rate


def inv_sqrt_controller(output: float, p: float, d_max: float) -> float:
    if d_max > 0.0 and p == 0.0:
        return output * output / (2.0 * d_max)
    if d_max <= 0.0:
        return output / p if p != 0.0 else 0.0
    if abs(output) < d_max / p:
        return output / p
    stop = d_max / (p * p) * 0.5 + output * output / (2.0 * d_max)
    return stop if output > 0 else -stop


def _lowpass_alpha(dt: float, hz: float) -> float:
    """``calc_lowpass_alpha_dt``: 1 (no filter) at 0 Hz."""
    if hz <= 0.0 or dt <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * hz)
    return dt / (dt + rc)


# ---------------------------------------------------------------- gains and memory
@dataclass(frozen=True, eq=False)
class AcGains:
    """ArduCopter attitude/rate/motor parameters, per axis (3,) roll, pitch, yaw."""

    ang_p: np.ndarray  # ATC_ANG_*_P, (rad/s)/rad
    rate_limit_rad_s: np.ndarray  # ATC_RATE_*_MAX (0 = none -> inf)
    accel_max_rad_s2: np.ndarray  # ATC_ACCEL_*_MAX (0 = none)
    input_tc_s: float  # ATC_INPUT_TC
    rate_ff_enabled: bool  # ATC_RATE_FF_ENAB
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    kff: np.ndarray
    imax: np.ndarray
    filt_t_hz: np.ndarray
    filt_e_hz: np.ndarray
    filt_d_hz: np.ndarray
    gyro_filter_hz: float  # INS_GYRO_FILTER
    loop_hz: float  # SCHED_LOOP_RATE
    yaw_headroom: float  # MOT_YAW_HEADROOM / 1000
    compensation_gain: float  # battery voltage and air density (AP_Motors thr_lin)
    spin_min: float = 0.0  # MOT_SPIN_MIN: the output of zero thrust
    spin_max: float = 1.0  # MOT_SPIN_MAX: the output of full thrust
    thst_expo: float = 1.0  # MOT_THST_EXPO
    lift_max: float = 1.0  # thr_lin lift_max (battery voltage compensation; 1 when off)
    battery_scale: float = 1.0  # 1 / the filtered voltage ratio (1 when off)

    @staticmethod
    def from_params(p: ParamStore) -> AcGains:
        v = lambda fmt: np.array([p[fmt.format(a)] for a in AXES], dtype=float)  # noqa: E731
        rmax = np.array([p["ATC_RATE_R_MAX"], p["ATC_RATE_P_MAX"], p["ATC_RATE_Y_MAX"]], dtype=float)
        acc = np.array([p["ATC_ACCEL_R_MAX"], p["ATC_ACCEL_P_MAX"], p["ATC_ACCEL_Y_MAX"]], dtype=float)
        return AcGains(
            ang_p=v("ATC_ANG_{}_P"), rate_limit_rad_s=np.where(rmax > 0, np.radians(rmax), math.inf),
            accel_max_rad_s2=np.radians(acc / 100.0), input_tc_s=float(p["ATC_INPUT_TC"]),
            rate_ff_enabled=bool(int(p["ATC_RATE_FF_ENAB"])),
            kp=v("ATC_RAT_{}_P"), ki=v("ATC_RAT_{}_I"), kd=v("ATC_RAT_{}_D"), kff=v("ATC_RAT_{}_FF"),
            imax=v("ATC_RAT_{}_IMAX"), filt_t_hz=v("ATC_RAT_{}_FLTT"), filt_e_hz=v("ATC_RAT_{}_FLTE"),
            filt_d_hz=v("ATC_RAT_{}_FLTD"), gyro_filter_hz=float(p["INS_GYRO_FILTER"]),
            loop_hz=float(p["SCHED_LOOP_RATE"]), yaw_headroom=float(p["MOT_YAW_HEADROOM"]) / 1000.0,
            compensation_gain=compensation_gain(p), spin_min=float(p["MOT_SPIN_MIN"]),
            spin_max=float(p["MOT_SPIN_MAX"]), thst_expo=float(p["MOT_THST_EXPO"]),
            lift_max=_lift_max(p)[0], battery_scale=1.0 / _lift_max(p)[1])


def _lift_max(p: ParamStore) -> tuple[float, float]:
    """``update_lift_max_from_batt_voltage``: (lift_max, v) with v the battery voltage over
    ``MOT_BAT_VOLT_MAX`` (its floor ``MOT_BAT_VOLT_MIN``, at least 0.6 of the max) and
    ``lift_max = v (1 - expo) + expo v^2``; (1, 1) when the scaling is off (``MOT_BAT_VOLT_MAX``
    0, or min >= max)."""
    vmax, vmin, volts = p["MOT_BAT_VOLT_MAX"], p["MOT_BAT_VOLT_MIN"], p["SIM_BATT_VOLTAGE"]
    expo = min(max(p["MOT_THST_EXPO"], -1.0), 1.0)
    if not (vmax > 0 and vmin < vmax and volts >= 0.25 * vmin):
        return 1.0, 1.0
    vmin = max(vmin, 0.6 * vmax)
    v = min(max(volts, vmin), vmax) / vmax
    return v * (1.0 - expo) + expo * v * v, v


def compensation_gain(p: ParamStore) -> float:
    """``AP_Motors_Thrust_Linearization::get_compensation_gain``: 1 / lift_max
    (:func:`_lift_max`), times 1 / the air density ratio. The bench's voltage and density come
    in as ``SIM_BATT_VOLTAGE`` and ``SIM_AIR_DENSITY_RATIO`` (the emulator's own entries)."""
    lift = _lift_max(p)[0]
    rho = p["SIM_AIR_DENSITY_RATIO"]
    dens = 1.0 / min(max(rho, 0.5), 1.25) if 0.3 < rho < 1.5 else 1.0
    return dens / lift if lift > 0 else 1.0


@dataclass(frozen=True, eq=False)
class PidMemory:
    """``AC_PID`` state per axis (3,); ``reset``: the next update re-initialises the filters."""

    target: np.ndarray
    error: np.ndarray
    derivative: np.ndarray
    integrator: np.ndarray
    reset: bool = True


@dataclass(frozen=True, eq=False)
class AcMemory:
    att_target: np.ndarray | None  # (4,) attitude target; None: take the vehicle's
    ang_vel_target: np.ndarray  # (3,) body-frame target rate (the feed-forward)
    pid: PidMemory
    gyro_delay: np.ndarray | None = None  # (2, 3) INS gyro filter state
    limit: np.ndarray = None  # (3,) bool: mixer at a roll / pitch / yaw limit last loop

    def __post_init__(self):
        if self.limit is None:
            object.__setattr__(self, "limit", np.zeros(3, dtype=bool))


def ac_memory() -> AcMemory:
    z = np.zeros(3)
    return AcMemory(None, z, PidMemory(z, z, z, z, True))


def relax(mem: AcMemory, q_body: np.ndarray) -> AcMemory:
    """``relax_attitude_controllers``: target = vehicle, target rate 0, integrators zeroed
    (on the ground, ``reset_rate_controller_I_terms``)."""
    z = np.zeros(3)
    return replace(mem, att_target=q_body.copy(), ang_vel_target=z, pid=PidMemory(z, z, z, z, True))


# ---------------------------------------------------------------- attitude controller
def _thrust_heading_error(att_target: np.ndarray, q_body: np.ndarray, g: AcGains
                          ) -> tuple[np.ndarray, np.ndarray, float]:
    """``thrust_heading_rotation_angles``: (error rotation (3,) rad, the possibly clipped target,
    thrust error angle rad)."""
    up = np.array((0.0, 0.0, -1.0))
    t_vec, b_vec = q_rotate(att_target, up), q_rotate(q_body, up)
    cross = np.cross(b_vec, t_vec)
    thrust_err = math.acos(min(max(float(b_vec @ t_vec), -1.0), 1.0))
    n = math.sqrt(float(cross @ cross))
    axis = up if n == 0.0 or thrust_err == 0.0 else cross / n
    axis = q_rotate(q_inv(q_body), axis)
    corr = q_from_axis_angle(axis * thrust_err)
    rot = q_to_axis_angle(corr)
    head = q_mul(q_mul(q_inv(corr), q_inv(q_body)), att_target)
    err = np.array((rot[0], rot[1], q_to_axis_angle(head)[2]))
    accel_y = min(max(g.accel_max_rad_s2[2] / 2.0, ACCEL_Y_CONTROLLER_MIN_RADSS), ACCEL_Y_CONTROLLER_MAX_RADSS)
    if g.kp[2] != 0.0:
        err_max = min(inv_sqrt_controller(1.0 / g.kp[2], g.ang_p[2], accel_y), YAW_MAX_ERROR_ANGLE_RAD)
        if g.ang_p[2] != 0.0 and abs(err[2]) > err_max:
            err[2] = min(max(math.remainder(err[2], 2 * math.pi), -err_max), err_max)
            att_target = q_mul(q_mul(q_body, corr), q_from_axis_angle(np.array((0.0, 0.0, err[2]))))
    return err, att_target, thrust_err


def _run_quat(att_target: np.ndarray, ang_vel_target: np.ndarray, q_body: np.ndarray, gyro: np.ndarray,
              g: AcGains, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    """``attitude_controller_run_quat``: (body rate target (3,), target, feed-forward scalar)."""
    err, att_target, thrust_err = _thrust_heading_error(att_target, q_body, g)
    out = np.empty(3)
    lim = (ACCEL_RP_CONTROLLER_MIN_RADSS, ACCEL_RP_CONTROLLER_MAX_RADSS)
    for i in range(3):
        if i == 2:
            lim = (ACCEL_Y_CONTROLLER_MIN_RADSS, ACCEL_Y_CONTROLLER_MAX_RADSS)
        a = g.accel_max_rad_s2[i]
        if a != 0.0:
            out[i] = sqrt_controller(err[i], g.ang_p[i], min(max(a / 2.0, lim[0]), lim[1]), dt)
        else:
            out[i] = g.ang_p[i] * err[i]
    out = np.clip(out, -g.rate_limit_rad_s, g.rate_limit_rad_s)  # ang_vel_limit (per axis)
    ff = q_rotate(q_mul(q_inv(q_body), att_target), ang_vel_target)
    scalar = 1.0
    if thrust_err > 2.0 * THRUST_ERROR_ANGLE_RAD:
        out[2] = gyro[2]
    elif thrust_err > THRUST_ERROR_ANGLE_RAD:
        scalar = 1.0 - (thrust_err - THRUST_ERROR_ANGLE_RAD) / THRUST_ERROR_ANGLE_RAD
        out[0] += ff[0] * scalar
        out[1] += ff[1] * scalar
        out[2] += ff[2]
        out[2] = gyro[2] * (1.0 - scalar) + out[2] * scalar
    else:
        out += ff
    return out, att_target, scalar


def _shape_ang_vel(target: float, desired: float, accel_max: float, dt: float, tc: float) -> float:
    """``input_shaping_ang_vel``."""
    if tc > 0.0:
        desired = target + sqrt_controller(desired - target, 1.0 / max(tc, 0.01), 0.0, dt) * dt
    if accel_max > 0.0:
        d = accel_max * dt
        return min(max(desired, target - d), target + d)
    return desired


def input_rate_bf(rate_in: np.ndarray, q_body: np.ndarray, gyro: np.ndarray, g: AcGains, mem: AcMemory,
                  dt: float) -> tuple[np.ndarray, np.ndarray, float, AcMemory]:
    """A body-rate target (3,) rad/s -> (body rate target for the PIDs (3,), attitude target,
    feed-forward scalar, memory). The roll-pitch / yaw rate time constants are 0 outside ACRO."""
    tgt = q_body.copy() if mem.att_target is None else mem.att_target
    tgt = _normalised(q_mul(tgt, q_from_axis_angle(mem.ang_vel_target * dt)))  # update_attitude_target
    if g.rate_ff_enabled:
        avt = np.array([_shape_ang_vel(mem.ang_vel_target[i], rate_in[i], g.accel_max_rad_s2[i], dt, 0.0)
                        for i in range(3)])
    else:
        tgt = _normalised(q_mul(tgt, q_from_axis_angle(rate_in * dt)))
        avt = np.zeros(3)
    out, tgt, scalar = _run_quat(tgt, avt, q_body, gyro, g, dt)
    return out, tgt, scalar, replace(mem, att_target=tgt, ang_vel_target=avt)


def input_quaternion(q_sp: np.ndarray, rate_ff_body: np.ndarray, q_body: np.ndarray, gyro: np.ndarray,
                     g: AcGains, mem: AcMemory, dt: float) -> tuple[np.ndarray, np.ndarray, float, AcMemory]:
    """``input_quaternion``: an attitude (4,) and body-rate feed-forward (3,) -> as
    :func:`input_rate_bf`. The target approaches ``q_sp`` with ``ATC_INPUT_TC``."""
    tgt = q_body.copy() if mem.att_target is None else mem.att_target
    tgt = _normalised(q_mul(tgt, q_from_axis_angle(mem.ang_vel_target * dt)))
    ff = np.clip(rate_ff_body, -g.rate_limit_rad_s, g.rate_limit_rad_s)
    avt_in = q_rotate(q_sp, ff)
    if g.rate_ff_enabled:
        e = q_to_axis_angle(q_mul(q_inv(tgt), q_sp))
        avt = np.empty(3)
        for i in range(3):
            want = avt_in[i] + sqrt_controller(math.remainder(e[i], 2 * math.pi), 1.0 / max(g.input_tc_s, 0.01),
                                               g.accel_max_rad_s2[i], dt)
            if math.isfinite(g.rate_limit_rad_s[i]):
                want = min(max(want, -g.rate_limit_rad_s[i]), g.rate_limit_rad_s[i])
            avt[i] = _shape_ang_vel(mem.ang_vel_target[i], want, g.accel_max_rad_s2[i], dt, 0.0)
    else:
        tgt, avt = q_sp.copy(), avt_in
    out, tgt, scalar = _run_quat(tgt, avt, q_body, gyro, g, dt)
    return out, tgt, scalar, replace(mem, att_target=tgt, ang_vel_target=avt)


# ---------------------------------------------------------------- rate loop
def gyro_filter(gyro: np.ndarray, g: AcGains, mem: AcMemory, fs_hz: float) -> tuple[np.ndarray, AcMemory]:
    """``INS_GYRO_FILTER``: ``LowPassFilter2pVector`` at the gyro's sample rate ``fs_hz``."""
    fc = g.gyro_filter_hz
    if fc <= 0.0 or fc >= 0.5 * fs_hz:
        return gyro, mem
    ohm = math.tan(math.pi * fc / fs_hz)
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    a1, a2 = 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
    d = mem.gyro_delay
    if d is None:
        v = gyro / (4.0 * b0)
        d = np.stack((v, v))
    d0 = gyro - d[0] * a1 - d[1] * a2
    return d0 * b0 + d[0] * 2.0 * b0 + d[1] * b0, replace(mem, gyro_delay=np.stack((d0, d[0])))


def rate_pids(target: np.ndarray, gyro: np.ndarray, g: AcGains, mem: AcMemory, dt: float, ff_scalar: float = 1.0
              ) -> tuple[np.ndarray, AcMemory]:
    """``AC_PID::update_all`` on each axis plus its ``FF`` (the yaw FF times the feed-forward
    scalar): the motors' roll / pitch / yaw inputs (3,), unclipped (the mixer limits them)."""
    pm = mem.pid
    if pm.reset:
        t = target.copy()
        e = t - gyro
        d = np.zeros(3)
    else:
        t = pm.target + np.array([_lowpass_alpha(dt, h) for h in g.filt_t_hz]) * (target - pm.target)
        e = pm.error + np.array([_lowpass_alpha(dt, h) for h in g.filt_e_hz]) * ((t - gyro) - pm.error)
        de = (e - pm.error) / dt
        d = pm.derivative + np.array([_lowpass_alpha(dt, h) for h in g.filt_d_hz]) * (de - pm.derivative)
    i = pm.integrator.copy()
    for k in range(3):  # update_i: grows only while the mixer is not at that axis's limit
        if g.ki[k] == 0.0:
            i[k] = 0.0
        elif not mem.limit[k] or (i[k] > 0 and e[k] < 0) or (i[k] < 0 and e[k] > 0):
            i[k] = min(max(i[k] + e[k] * g.ki[k] * dt, -g.imax[k]), g.imax[k])
    out = g.kp * e + g.kd * d + i
    ff = t * g.kff
    ff[2] *= ff_scalar
    return out + ff, replace(mem, pid=PidMemory(t, e, d, i, False))


# ---------------------------------------------------------------- mixer
def motor_factors(allocation: np.ndarray) -> np.ndarray:
    """``AP_MotorsMatrix::add_motor`` + ``normalise_rpy_factors``: (k, 3) roll / pitch / yaw
    factors, each axis's largest magnitude 0.5, from the airframe's allocation (4, k) (thrust,
    tau_x, tau_y, tau_z per newton of each rotor): a motor at bearing a has roll cos(a + 90),
    pitch cos(a) and the sign of its reaction torque as yaw, as the firmware's tables set them."""
    A = allocation[1:4]
    return 0.5 * A.T / np.abs(A).max(axis=1)


def boosted_throttle(thrust_norm: float, q_body: np.ndarray) -> float:
    """``AC_AttitudeControl_Multi::get_throttle_boosted``: the throttle over the cosine of the
    vehicle's lean (>= 0.1), faded out past 60 deg of tilt (``inverted_factor``)."""
    w, x, y, z = q_body.tolist()
    cos_lean = 1.0 - 2.0 * (x * x + y * y)  # body z against the vertical
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    inverted = min(max(10.0 * math.cos(roll) * math.cos(pitch), 0.0), 1.0)
    return float(thrust_norm) * inverted / min(max(cos_lean, 0.1), 1.0)


def throttle_avg_max(throttle: float, rpy_mix: float, hover: float) -> float:
    """``AC_AttitudeControl_Multi::get_throttle_avg_max``: the average throttle the mixer may
    raise to for attitude (``rpy_mix`` the throttle-rpy mix, ``hover`` MOT_THST_HOVER)."""
    t = min(max(throttle, 0.0), 1.0)
    return max(t, t * max(0.0, 1.0 - rpy_mix) + hover * rpy_mix)


def thrust_to_actuator(thrust: np.ndarray, g: AcGains) -> np.ndarray:
    """``Thrust_Linearization::thrust_to_actuator``: each motor's thrust demand (k,) in [0, 1]
    -> its output (k,) 0..1, ``spin_min + (spin_max - spin_min) x`` with x from
    ``apply_thrust_curve_and_volt_scaling``: the root of ``(1 - e) x + e x^2 = lift_max t``
    times the battery scale, clipped to [0, 1]."""
    t = np.clip(thrust, 0.0, 1.0)
    e = min(max(g.thst_expo, -1.0), 1.0)
    if e == 0.0:
        x = g.lift_max * t * g.battery_scale
    else:
        root = np.sqrt(np.maximum((1.0 - e) * (1.0 - e) + 4.0 * e * g.lift_max * t, 0.0))
        x = np.clip(((e - 1.0) + root) / (2.0 * e) * g.battery_scale, 0.0, 1.0)
    return g.spin_min + (g.spin_max - g.spin_min) * x


def actuator_to_thrust(actuator: float, g: AcGains) -> float:
    """``Thrust_Linearization::actuator_to_thrust``: the inverse of :func:`thrust_to_actuator`
    (``remove_thrust_curve_and_volt_scaling``), clipped to [0, 1]."""
    x = (actuator - g.spin_min) / (g.spin_max - g.spin_min)
    e = min(max(g.thst_expo, -1.0), 1.0)
    if e == 0.0:
        return min(max(x / (g.lift_max * g.battery_scale), 0.0), 1.0)
    t = (x / g.battery_scale) * (2.0 * e) - (e - 1.0)
    t = (t * t - (1.0 - e) * (1.0 - e)) / (4.0 * e * g.lift_max)
    return min(max(t, 0.0), 1.0)


def rotor_thrust_fraction(actuator: np.ndarray) -> np.ndarray:
    """The bench's rotor at an output (k,) 0..1: its ESC holds a speed in proportion to the
    output, so its thrust is that output squared, of full thrust (``sim_bridge/physics/core.py``)."""
    return actuator * actuator


def mix(rpy_in: np.ndarray, throttle: float, factors: np.ndarray, g: AcGains, throttle_avg_max: float
        ) -> tuple[np.ndarray, np.ndarray]:
    """``output_armed_stabilizing`` (no motor lost, no thrust boost): (thrust fraction per motor
    (k,), limit flags roll / pitch / yaw (3,) bool)."""
    c = g.compensation_gain
    roll, pitch, yaw = (rpy_in * c).tolist()
    thr = min(max(throttle * c, 0.0), 1.0)
    avg_max = min(max(throttle_avg_max * c, thr), 1.0)
    best = min(0.5, avg_max)
    limit = np.zeros(3, dtype=bool)
    rp = roll * factors[:, 0] + pitch * factors[:, 1]
    yaw_allowed = 1.0
    for k in range(len(rp)):
        if factors[k, 2] != 0.0:
            room = 1.0 - (best + rp[k]) if yaw * factors[k, 2] > 0 else best + rp[k]
            yaw_allowed = min(yaw_allowed, max(room, 0.0) / abs(factors[k, 2]))
    yaw_allowed = max(yaw_allowed, g.yaw_headroom)
    if abs(yaw) > yaw_allowed:
        yaw = min(max(yaw, -yaw_allowed), yaw_allowed)
        limit[2] = True
    out = rp + yaw * factors[:, 2]
    lo, hi = float(out.min()), float(out.max())
    scale = 1.0
    if hi - lo > 1.0:
        scale = 1.0 / (hi - lo)
    if avg_max + lo < 0:
        scale = min(scale, -avg_max / lo)
    hi, lo = hi * scale, lo * scale
    best = -lo
    adj = thr - best
    if scale < 1.0:
        limit[:] = True
        adj = 0.0
    elif adj < 0.0:
        adj = 0.0
    elif adj > 1.0 - (best + hi):
        adj = 1.0 - (best + hi)
    return np.clip(best + adj + scale * out, 0.0, 1.0), limit
