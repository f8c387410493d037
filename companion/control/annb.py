"""ANNB: the paper's adaptive RBF-neural-network backstepping controller (section III).

``annb_step(state, ref, params, model, memory, dt) -> (ControlOutput, AnnbMemory)``, pure:
the NN weights and filter states live in the returned memory, never in ``self``.

Position loop (equation position_controller), per axis i = x, y, z with gains (k_{2i-1}, k_{2i}):
``z1 = x - x_d``, ``alpha = -k1 z1 + dx_d``, ``z2 = dx - alpha``,
``u = m (-k2 z2 + dalpha - W^T S - z1 - g e3) - F_dis_hat`` with m the controller's m_s.
``dalpha = -k1 (dx - dx_d) + ddx_d`` is computed from the measured velocity: exact, no filter.

Thrust and desired roll/pitch: equation desired_thrust_pitch_roll (:func:`thrust_and_tilt`).

Attitude loop (equation attitude_controller, gyroscopic terms corrected, paper error 2 of docs/model.md), per
axis with (k_{2i-1}, k_{2i}), i = phi, theta, psi, under the paper's Assumption 1 (body rates
~ Euler rates): ``z7 = phi - phi_c``, ``alpha = -k7 z7 + dphi_c``, ``z8 = p - alpha``,
``dw_des = -k8 z8 + dalpha - W^T S - z7``,
``tau = J_b dw_des + w x (J_b w) - tau_dis_hat(dw_des)``.
``phi_c, dphi_c, ddphi_c`` come from the command filter on phi_d (paper error 6 of docs/model.md); the paper
drops ``dalpha`` and lets the NN absorb it, we supply it and the NN only learns f_add.

NN updates (paper error 3 of docs/model.md, 5): ``E_i = dz_{2i} + z_{2i-1} + k_{2i} z_{2i}`` with
``dz_2 = a_measured - dalpha`` (IMU acceleration, not a differentiated velocity) and
``dz_8 = dw_measured - dalpha_att``. Under the control law E_i = f_add,i - W_i^T S_i.

Coupling feed-forward (paper error 8 of docs/model.md): F_dis_hat and tau_dis_hat are evaluated at the
accelerations this step commands - the translational acceleration the commanded thrust gives
along the current body axis (:func:`realised_acc_ned`) and ``dw_des`` - never at measured ones. ``tau_dis_hat`` is affine in dw, so ``tau = (J_b + I_man^o) dw_des -
tau_dis_hat(0) + ...``: the arm's inertia sits on the inertia side. F_dis_hat needs dw before
the attitude loop has run; it is evaluated at dw = 0 (see the comment in the code: the
previous step's dw_des would close a loop through the command filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from companion.control.rbfnn import RbfLayout, rbf_basis, rbf_output, rbf_update
from companion.control.shaping import (
    CommandFilterParams,
    command_filter_step,
    coupling_feedforward,
    realised_acc_ned,
    thrust_and_tilt,
    wrap_pi,
)
from companion.control.types import ControllerFault, ControlOutput, Reference, VehicleState
from companion.model.arm import VehicleModel
from companion.model.frames import R_frd2ned
from companion.model.linalg import cross3

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class AnnbParams:
    """k_pos (3,) = (k1, k3, k5); k_vel (3,) = (k2, k4, k6); k_att (3,) = (k7, k9, k11);
    k_rate (3,) = (k8, k10, k12); eta (6,) = learning rates of the x, y, z, phi, theta, psi
    channels; input_scale (6, 2): per channel, the error values that map to 1 in the NN's
    input (m, m/s for position; rad, rad/s for attitude); w_max (6,): weight-norm bounds."""

    k_pos: np.ndarray
    k_vel: np.ndarray
    k_att: np.ndarray
    k_rate: np.ndarray
    eta: np.ndarray
    layout: RbfLayout
    input_scale: np.ndarray
    w_max: np.ndarray
    coupling_model: str = "paper"
    command_filter: CommandFilterParams = CommandFilterParams()
    max_tilt_rad: float = 0.6
    learn: bool = True


@dataclass(frozen=True, eq=False)
class AnnbMemory:
    W: np.ndarray  # (6, N) NN weights, channels x, y, z, phi, theta, psi
    att_c: np.ndarray  # (2,) command-filtered (phi_d, theta_d)
    datt_c: np.ndarray  # (2,) their rates
    started: bool = False


def annb_initial_memory(p: AnnbParams) -> AnnbMemory:
    return AnnbMemory(np.zeros((6, p.layout.nodes)), np.zeros(2), np.zeros(2), False)


def annb_step(state: VehicleState, ref: Reference, p: AnnbParams, model: VehicleModel,
              mem: AnnbMemory, dt_s: float) -> tuple[ControlOutput, AnnbMemory]:
    m = model.mass_total_kg
    g = model.gravity_m_s2
    J = model.J_b_kgm2

    # --- position loop -------------------------------------------------------------------
    z1 = state.pos_ned_m - ref.pos_ned_m
    alpha = -p.k_pos * z1 + ref.vel_ned_m_s
    z2 = state.vel_ned_m_s - alpha
    dalpha = -p.k_pos * (state.vel_ned_m_s - ref.vel_ned_m_s) + ref.acc_ned_m_s2

    # --- attitude errors need phi_c from the previous filter state ------------------------
    yaw_err = float(wrap_pi(state.rpy_rad[2] - ref.yaw_rad))
    if not mem.started:
        mem = replace(mem, att_c=state.rpy_rad[:2].copy(), started=True)

    # NN inputs: (z_odd, z_even) per channel, normalised. Attitude errors use the filter state
    # at the start of the step (the same phi_c the attitude loop below is built on).
    z7 = np.array([state.rpy_rad[0] - mem.att_c[0], state.rpy_rad[1] - mem.att_c[1], yaw_err])
    att_rate_c0 = np.array([mem.datt_c[0], mem.datt_c[1], ref.yaw_rate_rad_s])
    alpha_att0 = -p.k_att * z7 + att_rate_c0
    z8 = state.rates_frd_rad_s - alpha_att0
    X = np.stack((np.concatenate((z1, z7)), np.concatenate((z2, z8))), axis=1) / p.input_scale
    # Saturate onto the centres' span: outside it every Gaussian dies and the network forgets
    # the very disturbance that drove the error out (seen: the z channel let a 3.75 N step go
    # once z_5 passed 0.2 m).
    X = np.clip(X, -1.0, 1.0)
    S = rbf_basis(p.layout, X)
    nn = rbf_output(mem.W, S)

    a_des = -p.k_vel * z2 + dalpha - nn[:3] - z1  # NED, excluding gravity
    R = R_frd2ned(state.rpy_rad)
    ff = coupling_feedforward(model, p.coupling_model, state, a_des, R)
    # F_dis_hat at dw = 0: its dw term (-m_man R dw x r_omc) fed from the previous dw_des closes
    # a loop dw_des -> F_hat -> theta_d -> command filter (wn^2) -> dalpha -> dw_des of gain
    # ~ m_man |r_omc| wn^2 / (m_s g) = 0.7 * 0.2 * 1600 / 33 ~ 7: it diverges (seen in a run).
    F_hat = ff.w0.force_ned_n if ff else np.zeros(3)
    u = m * (a_des - g * E3) - F_hat
    thrust, phi_d, theta_d = thrust_and_tilt(u, ref.yaw_rad, p.max_tilt_rad)
    # plus the NN's estimate of the additional acceleration (f_add of the paper's model):
    # an unknown force on the body (the 3.75 N step) changes the arm's inertial reaction too.
    acc_pred = realised_acc_ned(thrust, R, F_hat, m, g) + nn[:3]

    # --- command filter on (phi_d, theta_d) -----------------------------------------------
    att_c, datt_c, ddatt_c = command_filter_step(p.command_filter, mem.att_c, mem.datt_c,
                                                 np.array([phi_d, theta_d]), dt_s)
    att_ref = np.array([att_c[0], att_c[1], ref.yaw_rad])
    datt_ref = np.array([datt_c[0], datt_c[1], ref.yaw_rate_rad_s])
    ddatt_ref = np.array([ddatt_c[0], ddatt_c[1], 0.0])

    # --- attitude loop ---------------------------------------------------------------------
    z7 = np.array([state.rpy_rad[0] - att_c[0], state.rpy_rad[1] - att_c[1], yaw_err])
    alpha_att = -p.k_att * z7 + datt_ref
    w = state.rates_frd_rad_s
    z8 = w - alpha_att
    dalpha_att = -p.k_att * (w - datt_ref) + ddatt_ref
    dw_des = -p.k_rate * z8 + dalpha_att - nn[3:] - z7
    if ff is not None:
        cw = ff.at(acc_pred, dw_des)
        tau_hat = cw.torque_frd_nm
    else:
        cw, tau_hat = None, np.zeros(3)
    torque = J @ dw_des + cross3(w, J @ w) - tau_hat

    # --- NN update (online gradient descent, projection) ---------------------------------
    W = mem.W
    if p.learn:
        dz2 = state.acc_ned_m_s2 - dalpha
        dz8 = state.ang_acc_frd_rad_s2 - dalpha_att
        E = np.concatenate((dz2 + z1 + p.k_vel * z2, dz8 + z7 + p.k_rate * z8))
        W = rbf_update(W, S, E, p.eta, dt_s, p.w_max)

    out = ControlOutput(
        thrust_n=float(thrust),
        torque_frd_nm=torque,
        force_ned_n=u,
        rpy_desired_rad=att_ref,
        rates_desired_frd_rad_s=alpha_att,
        ang_acc_desired_frd_rad_s2=dw_des,
        coupling=cw,
        nn_output=nn,
        nn_weight_norm=np.sqrt(np.einsum("cn,cn->c", W, W)),
        coupling_inertia_frd_kgm2=ff.inertia_o_frd_kgm2 if ff is not None else None,
    )
    # NaN / Inf anywhere propagates into this sum; one check instead of three
    if not math.isfinite(float(torque.sum()) + thrust + float(W.sum())):
        raise ControllerFault(f"ANNB produced a non-finite command at t={state.t_s:.4f} s")
    return out, AnnbMemory(W, att_c, datt_c, True)
