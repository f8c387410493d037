"""Independent reference for the tests: Craig's Newton-Euler recursion written from the
textbook, with plain numpy and the raw DH table. It shares no code with companion.model
(no Pinocchio, no link_kinematics, no frames module).

Every link frame i carries: R (link -> body), origin o (body), absolute angular velocity w,
angular acceleration dw, origin velocity relative to the UAV and inertial acceleration, all
expressed in link axes (Craig, Introduction to Robotics, eq. 6.45-6.50).
"""

import math

import numpy as np


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def rpy_to_R(phi, theta, psi):
    # Z-Y-X: R = Rz(psi) Ry(theta) Rx(phi), written out as a product, not the paper's matrix.
    cy, sy = math.cos(theta), math.sin(theta)
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return rot_z(psi) @ Ry @ rot_x(phi)


def dh_transforms(vehicle, q):
    """List of (R_{i-1,i}, P_{i-1,i}) for the modified DH table at joint angles q."""
    out = []
    for row, qi in zip(vehicle.arm.dh, q):
        th = qi + row.theta_offset_rad
        Rx = rot_x(row.alpha_prev_rad)
        R = Rx @ rot_z(th)
        P = np.array([row.a_prev_m, 0.0, 0.0]) + Rx @ np.array([0.0, 0.0, row.d_m])
        out.append((R, P))
    return out


def links(vehicle, q, dq, ddq, w0, dw0, a0, v0_rel=None):
    """Outward recursion. w0, dw0, a0 are the body frame's absolute angular velocity,
    angular acceleration and the inertial acceleration of o (minus gravity, if wanted), body
    axes. Returns a list of dicts per link, quantities in body axes."""
    z = np.array([0.0, 0.0, 1.0])
    R_b = np.eye(3)
    o_b = np.zeros(3)
    v = np.zeros(3) if v0_rel is None else np.asarray(v0_rel, float).copy()
    w, dw, a = w0.copy(), dw0.copy(), a0.copy()  # link i-1 axes
    res = []
    for (R, P), link, dqi, ddqi in zip(dh_transforms(vehicle, q), vehicle.arm.links, dq, ddq):
        Rt = R.T
        a_new = Rt @ (np.cross(dw, P) + np.cross(w, np.cross(w, P)) + a)
        v_new = Rt @ (v + np.cross(w, P))
        w_new = Rt @ w + dqi * z
        dw_new = Rt @ dw + np.cross(Rt @ w, dqi * z) + ddqi * z
        o_b = o_b + R_b @ P
        R_b = R_b @ R
        w, dw, a, v = w_new, dw_new, a_new, v_new
        c = np.array(link.com_link_m)
        a_c = np.cross(dw, c) + np.cross(w, np.cross(w, c)) + a
        v_c = v + np.cross(w, c)
        Ic = np.array(link.inertia_com_link_kgm2)
        res.append(
            dict(
                m=link.mass_kg,
                R=R_b.copy(),
                p_c=o_b + R_b @ c,
                w=R_b @ w,
                dw=R_b @ dw,
                a_c=R_b @ a_c,
                v_c=R_b @ v_c,
                I_body=R_b @ Ic @ R_b.T,
                F=link.mass_kg * (R_b @ a_c),
                N=R_b @ (Ic @ dw + np.cross(w, Ic @ w)),
            )
        )
    return res


def coupling_wrench(vehicle, rpy, v_b, w_b, a_b, dw_b, q, dq, ddq):
    """Arm-to-UAV coupling wrench by summing Newton-Euler over the links.

    F_dis (NED) = m_man a_o - sum m_i a_ci ; tau_dis (body) = moment about o of the wrench
    the arm exerts on the UAV = -sum (p_ci x m_i (a_ci - g) + I_ci dw_i + w_i x I_ci w_i).
    """
    R = rpy_to_R(*rpy)
    g_b = R.T @ np.array([0.0, 0.0, vehicle.gravity_m_s2])
    L = links(vehicle, q, dq, ddq, np.asarray(w_b, float), np.asarray(dw_b, float),
              np.asarray(a_b, float) - g_b)
    # With the gravity trick, F_i = m_i (a_ci - g).
    tau = -sum(np.cross(l["p_c"], l["F"]) + l["N"] for l in L)
    m_man = sum(l["m"] for l in L)
    sum_ma = sum(l["F"] for l in L) + m_man * g_b  # sum m_i a_ci (inertial), body axes
    F_dis_b = m_man * np.asarray(a_b, float) - sum_ma
    return R @ F_dis_b, tau


def relative_links(vehicle, q, dq, ddq):
    """Link kinematics relative to the body frame (UAV at rest in an inertial frame)."""
    z3 = np.zeros(3)
    return links(vehicle, q, dq, ddq, z3, z3, z3)
