"""Variable inertia parameters (paper, equation ``variable_inertia_parameters``).

All quantities are in the body frame FRD, relative to the UAV centroid o, and their time
derivatives are taken in the body frame (the derivative of the body-axis components).
"""

from __future__ import annotations

import numpy as np

from companion.model.arm import VehicleModel, link_kinematics
from companion.model.types import ArmJointState, LinkKinematics, VariableInertiaParameters

_EYE3 = np.eye(3)


def _skew_stack(w: np.ndarray) -> np.ndarray:
    """(n, 3) -> (n, 3, 3) skew matrices."""
    S = np.zeros(w.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S


def variable_inertia_parameters_from_links(
    model: VehicleModel, kin: LinkKinematics
) -> VariableInertiaParameters:
    m = model.link_mass_kg
    m_man, m_s = model.mass_arm_kg, model.mass_total_kg
    p, v, a, w, R = (kin.pos_frd_m, kin.vel_frd_m_s, kin.acc_frd_m_s2, kin.rates_frd_rad_s,
                     kin.R_frd_link)
    r_omc = m @ p / m_man
    r_omc_d = m @ v / m_man
    r_omc_dd = m @ a / m_man
    k = m_man / m_s  # r_oc = (m_man / m_s) r_omc: the UAV's own centroid sits at o

    I_body = np.einsum("nij,njk,nlk->nil", R, model.link_inertia_kgm2, R)  # R I R^T
    pp = np.einsum("n,ni,ni->", m, p, p)
    I_man = I_body.sum(axis=0) + pp * _EYE3 - np.einsum("n,ni,nj->ij", m, p, p)

    S = _skew_stack(w)
    SI = np.einsum("nij,njk->ik", S, I_body)
    pv = np.einsum("n,ni,ni->", m, p, v)
    vpT = np.einsum("n,ni,nj->ij", m, v, p)
    I_man_dot = SI - SI.T + 2.0 * pv * _EYE3 - vpT - vpT.T
    # S(w) R I R^T - R I R^T S(w) = S I_B + (S I_B)^T since S^T = -S and I_B is symmetric.

    dp = p - r_omc
    dv = v - r_omc_d
    spread = np.einsum("nij,nj->i", I_body, w) + m @ np.cross(dp, dv)

    return VariableInertiaParameters(
        r_oc_frd_m=k * r_omc,
        r_oc_dot_frd_m_s=k * r_omc_d,
        r_oc_ddot_frd_m_s2=k * r_omc_dd,
        r_omc_frd_m=r_omc,
        r_omc_dot_frd_m_s=r_omc_d,
        r_omc_ddot_frd_m_s2=r_omc_dd,
        inertia_man_o_frd_kgm2=I_man,
        inertia_man_o_dot_frd_kgm2_s=I_man_dot,
        spread_momentum_frd_nms=spread,
    )


def variable_inertia_parameters(model: VehicleModel, arm: ArmJointState) -> VariableInertiaParameters:
    """r_oc, r_omc and their first and second derivatives, I_man^o and its derivative."""
    return variable_inertia_parameters_from_links(model, link_kinematics(model, arm))
