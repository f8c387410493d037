"""The cascade PID the paper compares against, and PID_ff (the same plus the coupling
feed-forward). ``pid_step(state, ref, params, model, memory, dt) -> (ControlOutput, memory)``.

Cascade: position P -> velocity PID -> (thrust, roll/pitch via equation
desired_thrust_pitch_roll) -> attitude P -> rate PID -> torque. Units: the position P gives
m/s per m, the velocity PID gives m/s^2 per m/s (then force = m_s (a - g e3)), the attitude P
gives rad/s per rad, the rate PID gives N m per rad/s. These readings of the paper's table are
ours (it gives no units); they give a stable, well-shaped cascade with the paper's numbers.

D terms (paper error 9 of docs/model.md): on the measurement, not the error (no set-point kick), through a
first-order low-pass. Unfiltered at 1 kHz the velocity D term differentiates the velocity that
the previous command just changed: an algebraic loop of gain kd = 1.0 on the commanded
acceleration, marginal rather than divergent in this formulation - the command alternates at
half the loop rate (measured, 3 s of the paper scenario: thrust step-to-step std 28 N against
1.3 N filtered; tests/companion/control/test_control.py). Cut-offs as
PX4's defaults: velocity D 5 Hz (MPC_VELD_LP), rate D 30 Hz (IMU_DGYRO_CUTOFF). Integrators
are clamped (anti-windup) to ``i_limit``.

PID_ff: ``u = m_s (a - g e3) - F_dis_hat``, ``tau = tau_pid - tau_dis_hat(a, dw)`` where dw is
the acceleration the PID asks for, ``J_b^-1 tau_pid``, and a the one the thrust gives along the
current body axis (paper error 8 of docs/model.md: never measured ones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aerial_common.frames import R_frd2ned, wrap_pi
from aerial_common.linalg import solve3
from companion.control.shaping import (
    coupling_feedforward,
    lpf_gain,
    realised_acc_ned,
    thrust_and_tilt,
)
from companion.control.types import ControllerFault, ControlOutput, Reference, VehicleState
from companion.model.arm import VehicleModel

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class PidParams:
    """Gains per axis (3,) in the order (x, y, z) or (roll, pitch, yaw)."""

    kp_pos: np.ndarray
    kp_vel: np.ndarray
    ki_vel: np.ndarray
    kd_vel: np.ndarray
    kp_att: np.ndarray
    kp_rate: np.ndarray
    ki_rate: np.ndarray
    kd_rate: np.ndarray
    vel_d_cutoff_hz: float = 5.0
    rate_d_cutoff_hz: float = 30.0
    i_limit_vel_m_s2: float = 3.0
    i_limit_rate_nm: float = 0.5
    max_tilt_rad: float = 0.6
    coupling_model: str = "none"  # "none" = PID, "paper" | "exact" = PID_ff


@dataclass(frozen=True, eq=False)
class PidMemory:
    i_vel: np.ndarray  # (3,) integral of the velocity error, m
    i_rate: np.ndarray  # (3,) integral of the rate error, rad
    vel_prev: np.ndarray  # (3,)
    dvel_f: np.ndarray  # (3,) filtered d/dt of measured velocity
    rate_prev: np.ndarray
    drate_f: np.ndarray
    started: bool = False


def pid_initial_memory(p: PidParams) -> PidMemory:
    z = np.zeros(3)
    return PidMemory(z, z, z, z, z, z, False)


def pid_step(state: VehicleState, ref: Reference, p: PidParams, model: VehicleModel,
             mem: PidMemory, dt_s: float) -> tuple[ControlOutput, PidMemory]:
    m, g, J = model.mass_total_kg, model.gravity_m_s2, model.J_b_kgm2
    v, w = state.vel_ned_m_s, state.rates_frd_rad_s
    vel_prev = mem.vel_prev if mem.started else v
    rate_prev = mem.rate_prev if mem.started else w

    vel_sp = p.kp_pos * (ref.pos_ned_m - state.pos_ned_m) + ref.vel_ned_m_s
    e_v = vel_sp - v
    i_vel = np.clip(mem.i_vel + e_v * dt_s, -p.i_limit_vel_m_s2 / np.maximum(p.ki_vel, 1e-12),
                    p.i_limit_vel_m_s2 / np.maximum(p.ki_vel, 1e-12))
    dvel_f = mem.dvel_f + lpf_gain(p.vel_d_cutoff_hz, dt_s) * ((v - vel_prev) / dt_s - mem.dvel_f)
    a_sp = p.kp_vel * e_v + p.ki_vel * i_vel - p.kd_vel * dvel_f + ref.acc_ned_m_s2

    R = R_frd2ned(state.rpy_rad)
    ff = coupling_feedforward(model, p.coupling_model, state, a_sp, R)
    u = m * (a_sp - g * E3)
    F_hat = ff.w0.force_ned_n if ff is not None else np.zeros(3)
    u = u - F_hat
    thrust, phi_d, theta_d = thrust_and_tilt(u, ref.yaw_rad, p.max_tilt_rad)

    att_d = np.array([phi_d, theta_d, ref.yaw_rad])
    att_err = wrap_pi(att_d - state.rpy_rad)
    rate_sp = p.kp_att * att_err
    rate_sp[2] += ref.yaw_rate_rad_s
    e_r = rate_sp - w
    i_rate = np.clip(mem.i_rate + e_r * dt_s, -p.i_limit_rate_nm / np.maximum(p.ki_rate, 1e-12),
                     p.i_limit_rate_nm / np.maximum(p.ki_rate, 1e-12))
    drate_f = mem.drate_f + lpf_gain(p.rate_d_cutoff_hz, dt_s) * ((w - rate_prev) / dt_s - mem.drate_f)
    tau_pid = p.kp_rate * e_r + p.ki_rate * i_rate - p.kd_rate * drate_f

    dw_cmd = solve3(J, tau_pid)
    cw = None
    torque = tau_pid
    if ff is not None:
        cw = ff.at(realised_acc_ned(thrust, R, F_hat, m, g), dw_cmd)
        torque = tau_pid - cw.torque_frd_nm
    if not (np.isfinite(torque).all() and np.isfinite(thrust)):
        raise ControllerFault(f"PID produced a non-finite command at t={state.t_s:.4f} s")
    out = ControlOutput(
        thrust_n=float(thrust), torque_frd_nm=torque, force_ned_n=u, rpy_desired_rad=att_d,
        rates_desired_frd_rad_s=rate_sp, ang_acc_desired_frd_rad_s2=dw_cmd, coupling=cw,
        nn_output=np.zeros(6), nn_weight_norm=np.zeros(6),
        coupling_inertia_frd_kgm2=ff.inertia_o_frd_kgm2 if ff is not None else None,
    )
    return out, PidMemory(i_vel, i_rate, v, dvel_f, w, drate_f, True)
