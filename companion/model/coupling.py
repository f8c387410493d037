"""Arm-to-UAV coupling wrench: the paper's closed form and the exact multibody form.

Definition (docs/model.md), for a UAV of mass m_b and inertia J_b carrying the arm,
total mass m_s, a_o the inertial acceleration of o and (F_prop, tau_prop) the propellers'
wrench::

    m_s a_o = F_prop + m_s g e3 + F_dis          (NED)
    J_b dw + w x (J_b w) = tau_prop + tau_dis    (body FRD, about o)

``coupling_wrench_paper`` is equation ``coupling_disturbance_model`` with these corrections:

* the rotation matrix entry (1, 2) (paper error 1 of docs/model.md), see :mod:`companion.model.frames`;
* the paper's velocity terms ``-m_s dr_oc x dr_o - m_man (dr_o x dr_omc + dr_o x (w x r_omc))``
  come from differentiating r_oc in the body frame where the inertial derivative
  ``dr_oc + w x r_oc`` belongs; done right, the three terms cancel exactly. That is Galilean
  invariance: the torque cannot depend on the UAV's velocity. They are therefore absent here;
  ``tests/companion/model/test_coupling.py`` checks that neither form depends on v_b
  (found in this work, beyond the paper errors listed in docs/model.md);
* the links' own angular momentum is lumped at the arm's centroid, as the paper does
  (paper error 4 of docs/model.md): the form is exact for a still arm and approximate for a moving one.

``coupling_wrench_exact`` runs Pinocchio's RNEA on the free-flyer model of UAV + arm: the
free-flyer joint's generalised force is the propellers' wrench in body axes; the definition
above then gives F_dis and tau_dis with nothing lumped.

Feeding forward the terms proportional to the UAV's own accelerations (``-I_man^o dw``,
``-m_s r_oc x a_o``, ``-m_man dw x r_omc``) from *measured* accelerations is an algebraic
loop (paper error 8 of docs/model.md). These functions evaluate them at whatever accelerations they are
given; the controller decides which accelerations those are.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from companion.model.arm import VehicleModel, check_joint_state
from companion.model.frames import R_frd2ned, quat_wxyz_from_rpy
from companion.model.inertia import variable_inertia_parameters
from companion.model.linalg import cross3
from companion.model.types import (
    ArmJointState,
    CouplingWrench,
    UavMotion,
    VariableInertiaParameters,
)


def coupling_wrench_paper_from_vip(
    model: VehicleModel, uav: UavMotion, vip: VariableInertiaParameters
) -> CouplingWrench:
    """Paper's closed form evaluated from precomputed variable inertia parameters."""
    R = R_frd2ned(uav.rpy_rad)
    w, dw, a = uav.rates_frd_rad_s, uav.ang_acc_frd_rad_s2, uav.acc_frd_m_s2
    m_man, m_s = model.mass_arm_kg, model.mass_total_kg
    r, dr, ddr = vip.r_omc_frd_m, vip.r_omc_dot_frd_m_s, vip.r_omc_ddot_frd_m_s2
    r_oc = vip.r_oc_frd_m
    I, dI = vip.inertia_man_o_frd_kgm2, vip.inertia_man_o_dot_frd_kgm2_s
    cross = cross3

    f_body = -m_man * (cross(w, cross(w, r)) + cross(dw, r) + 2.0 * cross(w, dr) + ddr)
    g_body = model.gravity_m_s2 * R[2, :]  # R^T g e3
    Iw = I @ w
    tau = (
        m_s * cross(r_oc, g_body - a)
        - m_man * (cross(w, cross(r, dr)) + cross(r, ddr))
        - dI @ w
        - cross(w, Iw)
        - I @ dw
    )
    return CouplingWrench(force_ned_n=R @ f_body, torque_frd_nm=tau)


def coupling_wrench_paper(model: VehicleModel, uav: UavMotion, arm: ArmJointState) -> CouplingWrench:
    """Coupling wrench from the paper's variable-inertia-parameter model (corrected)."""
    return coupling_wrench_paper_from_vip(model, uav, variable_inertia_parameters(model, arm))


def coupling_wrench_exact(model: VehicleModel, uav: UavMotion, arm: ArmJointState) -> CouplingWrench:
    """Coupling wrench from RNEA on the floating-base model of UAV + arm."""
    check_joint_state(model, arm)
    qw, qx, qy, qz = quat_wxyz_from_rpy(uav.rpy_rad).tolist()
    w, v = uav.rates_frd_rad_s, uav.vel_frd_m_s
    q = np.array([0.0, 0.0, 0.0, qx, qy, qz, qw, *arm.q_rad.tolist()])
    nu = np.concatenate((v, w, arm.dq_rad_s))
    # Free-flyer acceleration is d/dt of the body-axis velocity: a_b - w x v_b.
    dnu = np.concatenate((uav.acc_frd_m_s2 - cross3(w, v), uav.ang_acc_frd_rad_s2, arm.ddq_rad_s2))
    tau = pin.rnea(model.ff_model, model.ff_data, q, nu, dnu)
    f_prop_body, tau_prop = tau[:3], tau[3:6]
    R = R_frd2ned(uav.rpy_rad)
    m_s = model.mass_total_kg
    F_dis = R @ (m_s * uav.acc_frd_m_s2 - f_prop_body)
    F_dis[2] -= m_s * model.gravity_m_s2
    J = model.J_b_kgm2
    tau_dis = J @ uav.ang_acc_frd_rad_s2 + cross3(w, J @ w) - tau_prop
    return CouplingWrench(force_ned_n=F_dis, torque_frd_nm=tau_dis)
