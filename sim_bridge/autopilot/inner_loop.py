"""The emulated autopilot's own loops, shaped like PX4's, as pure functions.

* attitude P on the quaternion error (PX4 ``AttitudeControl``: ``rate_sp = 2 K sign(q_e.w)
  q_e.xyz`` with ``q_e = q^-1 q_sp``), rates limited to ``MC_*RATE_MAX``;
* rate PID (PX4 ``RateControl``: ``out = K (P e + I int(e) - D d(rate)/dt)``, D on the
  measurement, integrator clamped to ``MC_*R_INT_LIM``), output a normalised torque in [-1, 1];
* the control allocator: the firmware's own normalisation of the rotor geometry (PX4's
  pseudo-inverse, ArduPilot's +-0.5 motor factors), normalised thrust x the rotors' total
  thrust (linear in thrust: ``THR_MDL_FAC 1`` / ``MOT_THST_EXPO 1`` on thrust-squared rotors);
* position hold (PX4 ``PositionControl``): position P -> velocity PID -> acceleration ->
  thrust vector scaled by the hover thrust ``MPC_THR_HOVER`` -> attitude and thrust.

Quaternions are (w, x, y, z), body FRD -> NED.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from aerial_common.frames import quat_conj_wxyz, quat_mul_wxyz
from sim_bridge.autopilot.params import ParamStore
from sim_bridge.plant.rotors import RotorGeometry

quat_mul = quat_mul_wxyz  # the one quaternion algebra (aerial_common/frames.py)
quat_conj = quat_conj_wxyz


def quat_from_z_axis_yaw(body_z_ned: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Attitude whose body z axis is ``body_z_ned`` (unit) with heading ``yaw_rad`` (PX4
    ``bodyzToAttitude``)."""
    z = body_z_ned / np.linalg.norm(body_z_ned)
    y_c = np.array((-math.sin(yaw_rad), math.cos(yaw_rad), 0.0))
    x = np.cross(y_c, z)
    if np.linalg.norm(x) < 1e-6:
        x = np.array((1.0, 0.0, 0.0))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack((x, y, z))
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    if w > 1e-6:
        return np.array((w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                         (R[1, 0] - R[0, 1]) / (4 * w)))
    # 180 deg about an axis in the x-y plane (not reachable with the tilt limit)
    return np.array((0.0, math.sqrt(max(0.0, (1 + R[0, 0]) / 2)), math.sqrt(max(0.0, (1 + R[1, 1]) / 2)), 0.0))


@dataclass(frozen=True, eq=False)
class InnerGains:
    """Rate-loop gains per axis (3,); ``gyro_cutoff_hz`` / ``dgyro_cutoff_hz``: the
    second-order Butterworth low-passes on the gyro the rate loop uses and on its derivative
    (PX4 ``IMU_GYRO_CUTOFF`` / ``IMU_DGYRO_CUTOFF``; 0 = none)."""

    att_p: np.ndarray  # (3,) (rad/s)/rad
    rate_p: np.ndarray
    rate_i: np.ndarray
    rate_d: np.ndarray
    rate_k: np.ndarray
    int_limit: np.ndarray
    rate_limit_rad_s: np.ndarray
    gyro_cutoff_hz: float = 0.0
    dgyro_cutoff_hz: float = 0.0

    @staticmethod
    def from_params(p: ParamStore) -> InnerGains:
        ax = ("ROLL", "PITCH", "YAW")
        v = lambda fmt: np.array([p[fmt.format(a)] for a in ax])  # noqa: E731
        return InnerGains(
            att_p=v("MC_{}_P"), rate_p=v("MC_{}RATE_P"), rate_i=v("MC_{}RATE_I"),
            rate_d=v("MC_{}RATE_D"), rate_k=v("MC_{}RATE_K"),
            int_limit=np.array([p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"]]),
            rate_limit_rad_s=np.radians(v("MC_{}RATE_MAX")),
            gyro_cutoff_hz=p["IMU_GYRO_CUTOFF"], dgyro_cutoff_hz=p["IMU_DGYRO_CUTOFF"])


@functools.lru_cache(maxsize=16)  # called every rate-loop step with the same few (fs, fc)
def _lp2p_coeffs(fs_hz: float, fc_hz: float) -> tuple[float, float, float, float, float]:
    """PX4 ``math::LowPassFilter2p::set_cutoff_frequency`` (second-order Butterworth, direct
    form II): (b0, b1, b2, a1, a2)."""
    ohm = math.tan(math.pi * fc_hz / fs_hz)
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    return b0, 2.0 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c


def _lp2p(x: np.ndarray, delay: np.ndarray | None, fs_hz: float, fc_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """One sample through ``LowPassFilter2p::apply``; ``delay`` (2, 3) or None (first sample:
    ``reset(x)``, the output starts at x). A cutoff at or past Nyquist passes x through."""
    if fc_hz <= 0.0 or fc_hz >= 0.5 * fs_hz:
        return x, np.zeros((2, 3))
    b0, b1, b2, a1, a2 = _lp2p_coeffs(fs_hz, fc_hz)
    if delay is None:
        v = x / (b0 + b1 + b2)
        delay = np.stack((v, v))
    d0 = x - delay[0] * a1 - delay[1] * a2
    return d0 * b0 + delay[0] * b1 + delay[1] * b2, np.stack((d0, delay[0]))


@dataclass(frozen=True, eq=False)
class RateMemory:
    i_rate: np.ndarray  # (3,)
    rate_prev: np.ndarray  # (3,) the previous raw gyro sample (for the derivative)
    gyro_delay: np.ndarray | None = None  # (2, 3) filter states; None until the first sample
    dgyro_delay: np.ndarray | None = None


def rate_memory() -> RateMemory:
    return RateMemory(np.zeros(3), np.zeros(3))


def attitude_to_rates(q_sp: np.ndarray, q: np.ndarray, g: InnerGains) -> np.ndarray:
    qe = quat_mul(quat_conj(q), q_sp)
    s = 1.0 if qe[0] >= 0.0 else -1.0
    return np.clip(2.0 * g.att_p * s * qe[1:], -g.rate_limit_rad_s, g.rate_limit_rad_s)


def rate_control(rate_sp: np.ndarray, rate: np.ndarray, g: InnerGains, mem: RateMemory,
                 dt_s: float, integrate: bool = True) -> tuple[np.ndarray, RateMemory]:
    """Normalised torque (3,) in [-1, 1]; ``integrate=False`` on the ground (PX4 resets the
    integrator while landed). ``rate``: the raw gyro. As PX4's ``VehicleAngularVelocity``, the
    loop runs on the gyro low-passed at ``IMU_GYRO_CUTOFF`` and on the derivative of the raw
    gyro low-passed at ``IMU_DGYRO_CUTOFF``. Measured against real PX4 (``sim_bridge.firmware.
    conformance``, open-loop replay of a real flight): roll / pitch torque RMS error 8.2 / 7.4 %
    without the filters, 4.2 / 3.7 % with them."""
    fs = 1.0 / dt_s
    first = mem.gyro_delay is None
    w, gyro_delay = _lp2p(rate, mem.gyro_delay, fs, g.gyro_cutoff_hz)
    d_raw = np.zeros(3) if first else (rate - mem.rate_prev) / dt_s
    d, dgyro_delay = _lp2p(d_raw, mem.dgyro_delay, fs, g.dgyro_cutoff_hz)
    e = rate_sp - w
    # PX4 RateControl::update order: the output uses the integral so far, then it integrates
    i_prev = mem.i_rate if integrate else np.zeros(3)
    out = g.rate_k * (g.rate_p * e + i_prev - g.rate_d * d)
    i = np.clip(i_prev + g.rate_i * e * dt_s, -g.int_limit, g.int_limit) if integrate else np.zeros(3)
    return np.clip(out, -1.0, 1.0), RateMemory(i, rate.copy(), gyro_delay, dgyro_delay)


@dataclass(frozen=True, eq=False)
class Allocator:
    """Normalised commands -> physical thrust (N) and torque (N m) for the airframe, as the
    firmware's mixer does it: ``torque = M @ torque_norm`` with M (3, 3) from the firmware's
    normalisation of the rotor geometry (:meth:`for_firmware`); thrust is the normalised thrust
    times all rotors' full thrust (linear: PX4 ``THR_MDL_FAC 1`` / ArduPilot ``MOT_THST_EXPO 1``
    on the plant's thrust-squared rotors)."""

    max_thrust_n: float
    torque_map_nm: np.ndarray  # (3, 3): N m per unit normalised torque

    @staticmethod
    def for_firmware(firmware: str, geom: RotorGeometry) -> Allocator:
        """``firmware`` "px4": ``ControlAllocationPseudoInverse`` - mix = pinv(effectiveness),
        the roll and pitch columns divided by the larger of sqrt(|col|^2 / (nonzero / 2)), the yaw
        column by its largest entry (``updateControlAllocationMatrixScale``,
        ``normalizeControlAllocationMatrix``). "ardupilot": ``AP_MotorsMatrix`` - each rotor's
        roll / pitch / yaw factor (``cos(angle + 90)``, ``cos(angle)``, +-1) scaled so each
        axis's largest is 0.5 (``normalise_rpy_factors``); a rotor's thrust fraction moves by
        ``torque_norm . factors``."""
        tmax = geom.params.max_thrust_per_rotor_n
        A = geom.allocation  # (4, k): thrust, tau_x, tau_y, tau_z per newton of each rotor
        per_rotor = A[1:4] * tmax  # N m per unit thrust fraction of each rotor
        if firmware == "px4":
            eff = np.vstack((per_rotor, np.zeros((2, geom.count)), -A[0:1] * tmax))  # rows tau(3), F_xyz(3)
            mix = np.linalg.pinv(eff)[:, :3]
            nz = [int(np.count_nonzero(np.abs(mix[:, j]) > 1e-3 / tmax)) for j in range(2)]
            sc = [math.sqrt(float(mix[:, j] @ mix[:, j]) / (nz[j] / 2.0)) if nz[j] else 1.0 for j in range(2)]
            scale = np.array([max(sc), max(sc), float(mix[:, 2].max())])
            factors = mix / scale
        elif firmware == "ardupilot":
            x, y = geom.positions_frd_m[:, 0], geom.positions_frd_m[:, 1]
            L = float(np.hypot(x, y).max())
            raw = np.column_stack((-y / L, x / L, geom.spin.astype(float)))  # cos(angle+90), cos(angle), yaw
            factors = 0.5 * raw / np.abs(raw).max(axis=0)
        else:
            raise ValueError(f"firmware must be px4 or ardupilot, got {firmware!r}")
        return Allocator(tmax * geom.count, per_rotor @ factors)

    def physical(self, thrust_norm: float, torque_norm: np.ndarray) -> tuple[float, np.ndarray]:
        return float(np.clip(thrust_norm, 0.0, 1.0)) * self.max_thrust_n, self.torque_map_nm @ torque_norm


@dataclass(frozen=True, eq=False)
class PosGains:
    pos_p: np.ndarray  # (3,)
    vel_p: np.ndarray
    vel_i: np.ndarray
    vel_d: np.ndarray
    hover_thrust: float
    tilt_max_rad: float

    @staticmethod
    def from_params(p: ParamStore) -> PosGains:
        xyz = lambda xy, z: np.array([p[xy], p[xy], p[z]])  # noqa: E731
        return PosGains(xyz("MPC_XY_P", "MPC_Z_P"), xyz("MPC_XY_VEL_P_ACC", "MPC_Z_VEL_P_ACC"),
                        xyz("MPC_XY_VEL_I_ACC", "MPC_Z_VEL_I_ACC"), xyz("MPC_XY_VEL_D_ACC", "MPC_Z_VEL_D_ACC"),
                        p["MPC_THR_HOVER"], math.radians(p["MPC_TILTMAX_AIR"]))


@dataclass(frozen=True, eq=False)
class PosMemory:
    i_vel: np.ndarray
    vel_prev: np.ndarray


def pos_memory() -> PosMemory:
    return PosMemory(np.zeros(3), np.zeros(3))


def position_control(pos_sp: np.ndarray | None, vel_sp_ff: np.ndarray, pos: np.ndarray,
                     vel: np.ndarray, yaw_sp: float, g: PosGains, mem: PosMemory, dt_s: float,
                     gravity: float) -> tuple[np.ndarray, float, PosMemory]:
    """PX4-shaped position hold. ``pos_sp`` None (per axis NaN) = velocity control only.
    Returns (q_sp (4,), thrust_norm, memory)."""
    vel_sp = vel_sp_ff.copy()
    if pos_sp is not None:
        have = np.isfinite(pos_sp)
        vel_sp[have] += (g.pos_p * (pos_sp - pos))[have]
    e = vel_sp - vel
    i_vel = np.clip(mem.i_vel + e * dt_s, -5.0, 5.0)
    acc = g.vel_p * e + g.vel_i * i_vel - g.vel_d * (vel - mem.vel_prev) / dt_s
    thr = (acc - np.array([0.0, 0.0, gravity])) * (g.hover_thrust / gravity)
    # tilt limit: keep the vertical component, shrink the horizontal one
    horiz = math.hypot(thr[0], thr[1])
    max_h = -thr[2] * math.tan(g.tilt_max_rad) if thr[2] < 0 else 0.0
    if horiz > max_h and horiz > 0:
        thr[:2] *= max_h / horiz
    if thr[2] > -0.05 * g.hover_thrust:  # never ask for thrust pointing down
        thr[2] = -0.05 * g.hover_thrust
    thrust = float(np.linalg.norm(thr))
    q_sp = quat_from_z_axis_yaw(-thr / thrust, yaw_sp)
    return q_sp, thrust, PosMemory(i_vel, vel.copy())
