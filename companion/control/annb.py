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
from functools import cached_property

import numpy as np

from aerial_common.frames import R_frd2ned, wrap_pi
from companion.control.rbfnn import RbfLayout, rbf_eval, rbf_step, rbf_weight_norms
from companion.control.shaping import (
    CommandFilterParams,
    command_filter_step,
    coupling_feedforward,
    thrust_and_tilt,
)
from companion.control.types import ControllerFault, ControlOutput, Reference, VehicleState
from companion.model.arm import VehicleModel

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

    @cached_property
    def gains_floats(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """(k_pos, k_vel, k_att, k_rate) as float lists, for the step's scalar algebra."""
        return self.k_pos.tolist(), self.k_vel.tolist(), self.k_att.tolist(), self.k_rate.tolist()

    @cached_property
    def input_scale_floats(self) -> list[list[float]]:
        return self.input_scale.tolist()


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
    # The 3-vector algebra is on plain floats (lists, per axis): at three elements numpy's
    # per-call cost is several times the arithmetic. The networks (6 channels x N nodes) stay
    # in numpy. Each expression keeps the operand order of the equations in the docstring.
    m = model.mass_total_kg
    g = model.gravity_m_s2
    kp, kv, ka, kr = p.gains_floats
    P, V = state.pos_ned_m.tolist(), state.vel_ned_m_s.tolist()
    RP, RV, RA = ref.pos_ned_m.tolist(), ref.vel_ned_m_s.tolist(), ref.acc_ned_m_s2.tolist()
    rpy, w = state.rpy_rad.tolist(), state.rates_frd_rad_s.tolist()

    # --- position loop -------------------------------------------------------------------
    z1 = [P[i] - RP[i] for i in range(3)]
    z2 = [V[i] - (-kp[i] * z1[i] + RV[i]) for i in range(3)]
    dalpha = [-kp[i] * (V[i] - RV[i]) + RA[i] for i in range(3)]

    # --- attitude errors need phi_c from the previous filter state ------------------------
    yaw_err = wrap_pi(rpy[2] - ref.yaw_rad)
    if not mem.started:
        mem = replace(mem, att_c=state.rpy_rad[:2].copy(), started=True)
    (c0, c1), (dc0, dc1) = mem.att_c.tolist(), mem.datt_c.tolist()

    # NN inputs: (z_odd, z_even) per channel, normalised. Attitude errors use the filter state
    # at the start of the step (the same phi_c the attitude loop below is built on).
    z7 = [rpy[0] - c0, rpy[1] - c1, yaw_err]
    rate_c0 = (dc0, dc1, ref.yaw_rate_rad_s)
    z8 = [w[i] - (-ka[i] * z7[i] + rate_c0[i]) for i in range(3)]
    # Saturate onto the centres' span: outside it every Gaussian dies and the network forgets
    # the very disturbance that drove the error out (seen: the z channel let a 3.75 N step go
    # once z_5 passed 0.2 m).
    sc = p.input_scale_floats
    X = np.array([(min(1.0, max(-1.0, a / sa)), min(1.0, max(-1.0, b / sb)))
                  for a, b, (sa, sb) in zip(z1 + z7, z2 + z8, sc, strict=True)])
    S, nn_out = rbf_eval(p.layout, mem.W, X)
    nn = nn_out.tolist()

    a_des = [-kv[i] * z2[i] + dalpha[i] - nn[i] - z1[i] for i in range(3)]  # NED, excluding gravity
    R = R_frd2ned(state.rpy_rad)
    ff = coupling_feedforward(model, p.coupling_model, state, np.array(a_des), R)
    # F_dis_hat at dw = 0: its dw term (-m_man R dw x r_omc) fed from the previous dw_des closes
    # a loop dw_des -> F_hat -> theta_d -> command filter (wn^2) -> dalpha -> dw_des of gain
    # ~ m_man |r_omc| wn^2 / (m_s g) = 0.7 * 0.2 * 1600 / 33 ~ 7: it diverges (seen in a run).
    F_hat = ff.w0.force_ned_n.tolist() if ff else [0.0, 0.0, 0.0]
    u = [m * a_des[0] - F_hat[0], m * a_des[1] - F_hat[1], m * (a_des[2] - g) - F_hat[2]]
    thrust, phi_d, theta_d = thrust_and_tilt(np.array(u), ref.yaw_rad, p.max_tilt_rad)
    # plus the NN's estimate of the additional acceleration (f_add of the paper's model):
    # an unknown force on the body (the 3.75 N step) changes the arm's inertial reaction too.
    # (realised_acc_ned on floats: the thrust along the current body z axis, R[:, 2])
    Rl = R.tolist()
    acc_pred = [(F_hat[i] - thrust * Rl[i][2]) / m for i in range(3)]
    acc_pred[2] += g
    acc_pred = [acc_pred[i] + nn[i] for i in range(3)]

    # --- command filter on (phi_d, theta_d) -----------------------------------------------
    att_c, datt_c, ddatt_c = command_filter_step(p.command_filter, mem.att_c, mem.datt_c,
                                                 np.array([phi_d, theta_d]), dt_s)
    (c0, c1), (dc0, dc1), (ddc0, ddc1) = att_c.tolist(), datt_c.tolist(), ddatt_c.tolist()
    att_ref = [c0, c1, ref.yaw_rad]
    datt_ref = (dc0, dc1, ref.yaw_rate_rad_s)
    ddatt_ref = (ddc0, ddc1, 0.0)

    # --- attitude loop ---------------------------------------------------------------------
    z7 = [rpy[0] - c0, rpy[1] - c1, yaw_err]
    alpha_att = [-ka[i] * z7[i] + datt_ref[i] for i in range(3)]
    z8 = [w[i] - alpha_att[i] for i in range(3)]
    dalpha_att = [-ka[i] * (w[i] - datt_ref[i]) + ddatt_ref[i] for i in range(3)]
    dw_des = [-kr[i] * z8[i] + dalpha_att[i] - nn[3 + i] - z7[i] for i in range(3)]
    if ff is not None:
        cw = ff.at(np.array(acc_pred), np.array(dw_des))
        tau_hat = cw.torque_frd_nm.tolist()
    else:
        cw, tau_hat = None, [0.0, 0.0, 0.0]
    J = model.J_b_kgm2.tolist()
    Jw = [J[i][0] * w[0] + J[i][1] * w[1] + J[i][2] * w[2] for i in range(3)]
    w_x_Jw = (w[1] * Jw[2] - w[2] * Jw[1], w[2] * Jw[0] - w[0] * Jw[2], w[0] * Jw[1] - w[1] * Jw[0])
    torque = [J[i][0] * dw_des[0] + J[i][1] * dw_des[1] + J[i][2] * dw_des[2] + w_x_Jw[i] - tau_hat[i]
              for i in range(3)]

    # --- NN update (online gradient descent, projection) ---------------------------------
    W, W_norm = mem.W, None
    if p.learn:
        A, D = state.acc_ned_m_s2.tolist(), state.ang_acc_frd_rad_s2.tolist()
        # dz2 = a - dalpha, dz8 = dw - dalpha_att
        E = [A[i] - dalpha[i] + z1[i] + kv[i] * z2[i] for i in range(3)] + \
            [D[i] - dalpha_att[i] + z7[i] + kr[i] * z8[i] for i in range(3)]
        W, W_norm = rbf_step(W, S, np.array(E), p.eta, dt_s, p.w_max)

    # NaN / Inf anywhere propagates into this sum; one check instead of three
    if not math.isfinite(torque[0] + torque[1] + torque[2] + thrust + float(W.sum())):
        raise ControllerFault(f"ANNB produced a non-finite command at t={state.t_s:.4f} s")
    out = ControlOutput(
        thrust_n=float(thrust),
        torque_frd_nm=np.array(torque),
        force_ned_n=np.array(u),
        rpy_desired_rad=np.array(att_ref),
        rates_desired_frd_rad_s=np.array(alpha_att),
        ang_acc_desired_frd_rad_s2=np.array(dw_des),
        coupling=cw,
        nn_output=np.array(nn),
        nn_weight_norm=rbf_weight_norms(W) if W_norm is None else W_norm,
        coupling_inertia_frd_kgm2=ff.inertia_o_frd_kgm2 if ff is not None else None,
    )
    return out, AnnbMemory(W, att_c, datt_c, True)
