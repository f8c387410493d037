"""Pieces shared by the controllers: force -> thrust and tilt, angle wrapping, first-order
filters, the command filter, and the coupling feed-forward. All pure."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aerial_common.arm_types import ArmJointState, CouplingWrench, UavMotion
from aerial_common.frames import R_frd2ned
from companion.control.types import VehicleState
from companion.model.arm import VehicleModel
from companion.model.coupling import coupling_wrench_exact, paper_wrench_floats
from companion.model.inertia import variable_inertia_parameters

#: "static": the paper's form with the joints held still (dq = ddq = 0) at their measured angles:
#: for an arm frozen after a bus fault, whose servos hold their last goal - its weight and
#: offset centre of mass still act on the vehicle, but no joint motion can be trusted
COUPLING_MODELS = ("paper", "exact", "static", "none")


def thrust_and_tilt(u_ned_n: np.ndarray, yaw_rad: float, max_tilt_rad: float) -> tuple[float, float, float]:
    """Paper equation desired_thrust_pitch_roll: ``u_m = |u|``,
    ``phi_d = asin((u_y cos psi - u_x sin psi) / u_m)``,
    ``theta_d = atan((u_x cos psi + u_y sin psi) / u_z)`` (written with atan2 for u_z < 0,
    which is the same angle and stays defined if a transient asks for u_z >= 0).
    Both angles are clipped to ``max_tilt_rad``. Returns (thrust_n, phi_d, theta_d)."""
    ux, uy, uz = u_ned_n.tolist()
    um = math.sqrt(ux * ux + uy * uy + uz * uz)
    if um < 1e-9:
        return 0.0, 0.0, 0.0
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    phi = math.asin(max(-1.0, min(1.0, (uy * c - ux * s) / um)))
    theta = math.atan2(-(ux * c + uy * s), -uz)
    phi = max(-max_tilt_rad, min(max_tilt_rad, phi))
    theta = max(-max_tilt_rad, min(max_tilt_rad, theta))
    return um, phi, theta


def lpf_gain(cutoff_hz: float, dt_s: float) -> float:
    """Discrete first-order low-pass gain ``1 - exp(-2 pi fc dt)``; cutoff 0 = no filter."""
    if cutoff_hz <= 0.0:
        return 1.0
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)


@dataclass(frozen=True)
class CommandFilterParams:
    """Second-order command filter (Farrell et al., command-filtered backstepping):
    ``x_c'' = wn^2 (x_d - x_c) - 2 zeta wn x_c'``. It supplies the derivatives of the virtual
    controls phi_d, theta_d that the paper leaves out (paper error 6 of docs/model.md). wn must sit well above
    the attitude loop's bandwidth (the paper's k7, k8 give ~3.3 rad/s) and well below the
    control rate."""

    natural_freq_rad_s: float = 40.0
    damping: float = 1.0

    def __post_init__(self):
        if not self.natural_freq_rad_s > 0.0 or not self.damping > 0.0:
            raise ValueError("command filter: natural_freq_rad_s and damping must be > 0")


def command_filter_step(p: CommandFilterParams, x: np.ndarray, dx: np.ndarray, x_d: np.ndarray,
                        dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Semi-implicit Euler steps of at most ``0.25 / wn`` each across ``dt_s`` (x_d held).
    Returns (x_c, dx_c, ddx_c) after it; ddx_c is the mean acceleration over ``dt_s``.

    One Euler step is stable only for ``wn dt`` below ~2: a 64 ms gap between cycles (a
    scheduling stall, wn = 40 rad/s: ``wn dt`` 2.6) threw the filter 6.5x past its input and
    ANNB asked for -50 N m (real PX4 SITL, a loaded machine). At the nominal period one step."""
    wn, z = p.natural_freq_rad_s, p.damping
    n = max(1, math.ceil(dt_s * wn / 0.25 - 1e-9))
    h = dt_s / n
    x_n, dx_n = x, dx
    for _ in range(n):
        ddx = wn * wn * (x_d - x_n) - 2.0 * z * wn * dx_n
        dx_n = dx_n + ddx * h
        x_n = x_n + dx_n * h
    return x_n, dx_n, (dx_n - dx) / dt_s if n > 1 else ddx


@dataclass(frozen=True, eq=False)
class FeedForward:
    """Coupling wrench evaluated once per step at (acc0, dw = 0), with the coefficients of its
    exactly affine dependence on the UAV's accelerations (both forms):
    ``F(dw) = F0 - m_man R (dw x r_omc)`` and
    ``tau(a, dw) = tau0 - m_man r_omc x R^T (a - a0) - I_man^o dw``."""

    w0: CouplingWrench
    acc0_ned_m_s2: np.ndarray  # (3,)
    m_r_frd_kgm: np.ndarray  # (3,) m_man r_omc, body
    inertia_o_frd_kgm2: np.ndarray  # (3, 3) I_man^o
    R_frd2ned: np.ndarray  # (3, 3) attitude it was evaluated at

    def at(self, acc_ned_m_s2: np.ndarray, ang_acc_frd: np.ndarray) -> CouplingWrench:
        # plain floats: a dozen 3-vector operations, each dearer in numpy than its arithmetic
        R = self.R_frd2ned.tolist()
        a, a0 = acc_ned_m_s2.tolist(), self.acc0_ned_m_s2.tolist()
        dw, mr = ang_acc_frd.tolist(), self.m_r_frd_kgm.tolist()
        d0, d1, d2 = a[0] - a0[0], a[1] - a0[1], a[2] - a0[2]
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        da0, da1, da2 = r00 * d0 + r10 * d1 + r20 * d2, r01 * d0 + r11 * d1 + r21 * d2, r02 * d0 + r12 * d1 + r22 * d2
        w0, w1, w2 = dw
        m0, m1, m2 = mr
        c0, c1, c2 = w1 * m2 - w2 * m1, w2 * m0 - w0 * m2, w0 * m1 - w1 * m0  # dw x m_r
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = self.inertia_o_frd_kgm2.tolist()
        F0, T0 = self.w0.force_ned_n.tolist(), self.w0.torque_frd_nm.tolist()
        return CouplingWrench(
            force_ned_n=np.array((F0[0] - (r00 * c0 + r01 * c1 + r02 * c2), F0[1] - (r10 * c0 + r11 * c1 + r12 * c2),
                                  F0[2] - (r20 * c0 + r21 * c1 + r22 * c2))),
            torque_frd_nm=np.array((T0[0] - (m1 * da2 - m2 * da1) - (i00 * w0 + i01 * w1 + i02 * w2),
                                    T0[1] - (m2 * da0 - m0 * da2) - (i10 * w0 + i11 * w1 + i12 * w2),
                                    T0[2] - (m0 * da1 - m1 * da0) - (i20 * w0 + i21 * w1 + i22 * w2))))


def coupling_feedforward(model: VehicleModel, mode: str, state: VehicleState,
                         acc0_ned_m_s2: np.ndarray, R: np.ndarray | None = None) -> FeedForward | None:
    """The feed-forward of ``mode`` ('paper', 'exact', 'static'; None for 'none') for the current
    measured attitude, rates and joints. Which accelerations it is then evaluated at is the
    controller's choice (paper error 8 of docs/model.md): never measured ones, see :meth:`FeedForward.at`."""
    if mode == "none":
        return None
    if mode not in COUPLING_MODELS:
        raise ValueError(f"coupling model must be one of {COUPLING_MODELS}, got {mode!r}")
    if R is None:
        R = R_frd2ned(state.rpy_rad)
    acc0 = np.asarray(acc0_ned_m_s2, dtype=float)
    arm = state.arm
    if mode == "static":
        z = np.zeros_like(arm.q_rad)
        arm = ArmJointState(arm.q_rad, z, z)
    vip = variable_inertia_parameters(model, arm)
    if mode == "exact":
        uav = UavMotion(state.rpy_rad, R.T @ state.vel_ned_m_s, state.rates_frd_rad_s, R.T @ acc0, np.zeros(3))
        w0 = coupling_wrench_exact(model, uav, state.arm)
    else:  # the paper's form, on floats (it does not depend on the velocity: Galilean invariance)
        Rt = R.tolist()
        x, y, z = acc0.tolist()
        a_b = (Rt[0][0] * x + Rt[1][0] * y + Rt[2][0] * z, Rt[0][1] * x + Rt[1][1] * y + Rt[2][1] * z,
               Rt[0][2] * x + Rt[1][2] * y + Rt[2][2] * z)  # R^T a0
        f, tau = paper_wrench_floats(model, Rt, state.rates_frd_rad_s.tolist(), a_b, (0.0, 0.0, 0.0), vip)
        w0 = CouplingWrench(np.array(f), np.array(tau))
    return FeedForward(w0, acc0, model.mass_arm_kg * vip.r_omc_frd_m, vip.inertia_man_o_frd_kgm2, R)


def realised_acc_ned(thrust_n: float, R_frd2ned: np.ndarray, force_dis_ned_n: np.ndarray,
                     mass_kg: float, g: float) -> np.ndarray:
    """Translational acceleration the commanded thrust produces along the *current* body axis
    (plus gravity and the modelled coupling force). Design note 8: the -m_s r_oc x a_o term
    must use this, not the position loop's wish; with the wish, a tilt error makes a lateral
    acceleration the feed-forward does not see, whose pendulum torque
    (m_man |r_omc,z| g ~ 1.4 N m/rad) beats the paper gains' attitude stiffness
    ((J_b + I_man^o)(1 + k7 k8) ~ 1.2 N m/rad): a loop that diverged in the paper scenario."""
    a = (force_dis_ned_n - thrust_n * R_frd2ned[:, 2]) / mass_kg
    a[2] += g
    return a
