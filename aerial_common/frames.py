"""Every frame conversion of the project, in one place.

Inertial frame NED, body frame FRD (origin at the UAV centroid o). Attitude as Z-Y-X Euler
angles (roll phi, pitch theta, yaw psi) or a scalar-first unit quaternion (w, x, y, z) rotating
body vectors into NED, as MAVLink's ATTITUDE_QUATERNION / SET_ATTITUDE_TARGET use it.

``R_frd2ned(rpy)`` is the paper's ``^I R_B``; the paper prints entry (1, 2) as
``-s(psi)c(phi) + c(psi)s(theta)s(psi)``: the last factor must be ``s(phi)`` (paper error 1 of docs/model.md).
"""

from __future__ import annotations

import math

import numpy as np


def skew(v: np.ndarray) -> np.ndarray:
    """(3,) -> (3, 3) with ``skew(a) @ b == cross(a, b)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def R_frd2ned(rpy_rad: np.ndarray) -> np.ndarray:
    """Rotation body FRD -> NED from Z-Y-X Euler angles ``(phi, theta, psi)`` in rad, (3, 3)."""
    phi, theta, psi = float(rpy_rad[0]), float(rpy_rad[1]), float(rpy_rad[2])
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * st * cf],
            [sp * ct, cp * cf + sp * st * sf, -cp * sf + sp * st * cf],
            [-st, ct * sf, ct * cf],
        ]
    )


def R_ned2frd(rpy_rad: np.ndarray) -> np.ndarray:
    """Inverse of :func:`R_frd2ned` (its transpose), (3, 3)."""
    return R_frd2ned(rpy_rad).T


def quat_wxyz_from_rpy(rpy_rad: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler (rad) -> unit quaternion (w, x, y, z), body -> NED."""
    hf, ht, hp = 0.5 * rpy_rad[0], 0.5 * rpy_rad[1], 0.5 * rpy_rad[2]
    cf, sf = math.cos(hf), math.sin(hf)
    ct, st = math.cos(ht), math.sin(ht)
    cp, sp = math.cos(hp), math.sin(hp)
    return np.array(
        [
            cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
        ]
    )


def quat_mul_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of scalar-first quaternions (4,): the rotation b, then a."""
    aw, ax, ay, az = a.tolist()
    bw, bx, by, bz = b.tolist()
    return np.array((aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw))


def quat_conj_wxyz(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), scalar first."""
    return np.array((q[0], -q[1], -q[2], -q[3]))


def R_from_quat_wxyz(q_wxyz: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> rotation matrix (3, 3). The quaternion is normalised."""
    q = np.asarray(q_wxyz, dtype=float)
    n = float(np.linalg.norm(q))
    if not n > 0.0:
        raise ValueError("quaternion has zero norm")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rpy_from_R(R: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) body -> NED -> Z-Y-X Euler (phi, theta, psi) in rad."""
    theta = -math.asin(max(-1.0, min(1.0, float(R[2, 0]))))
    phi = math.atan2(float(R[2, 1]), float(R[2, 2]))
    psi = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return np.array([phi, theta, psi])


def rpy_from_quat_wxyz(q_wxyz) -> np.ndarray:
    """Quaternion (w, x, y, z) body -> NED, normalised here -> Z-Y-X Euler (phi, theta, psi) rad:
    the entries of :func:`R_from_quat_wxyz` that :func:`rpy_from_R` reads, on floats (the
    state assembler does this for every attitude message)."""
    w, x, y, z = (float(v) for v in q_wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError("quaternion has zero norm")
    w, x, y, z = w / n, x / n, y / n, z / n
    theta = -math.asin(max(-1.0, min(1.0, 2 * (x * z - w * y))))
    phi = math.atan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    psi = math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return np.array([phi, theta, psi])


def wrap_pi(a):
    """Angles (rad; a float or an array of any shape) wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def tilt_rad(rpy_rad: np.ndarray) -> float:
    """Angle (rad) between body down (FRD z) and NED down for Z-Y-X Euler ``rpy_rad`` (3,):
    acos(cos(roll) cos(pitch)), heading-independent."""
    return math.acos(max(-1.0, min(1.0, math.cos(rpy_rad[0]) * math.cos(rpy_rad[1]))))


def rotvec_from_R(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad of the rotation matrix R (3, 3): axis x angle, angle in [0, pi)."""
    c = max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0))
    v = np.array((R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]))
    angle = math.acos(c)
    s = math.sin(angle)
    if s < 1e-9:  # identity (a half turn does not occur between an attitude and its target)
        return 0.5 * v
    return v * (angle / (2.0 * s))


#: a motion-capture lab's axes -> NED, for a lab whose X axis points north: NED vector =
#: ``LAB_AXES_TO_NED[axes] @ lab vector``. The same matrix takes a rigid body's axes as the lab
#: defines them (forward, left, up for ``z_up``; forward, up, right for ``y_up``) to FRD.
#: ``z_up``: Qualisys QTM's and Vicon's default global frame (X, Y on the floor, Z up);
#: ``y_up``: OptiTrack Motive's default (X, Z on the floor, Y up, right-handed: Z = X x Y).
LAB_AXES_TO_NED = {
    "z_up": np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]),
    "y_up": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
}


def pose_ned_from_lab(axes: str, lab_heading_rad: float, pos_lab_m: np.ndarray,
                      R_lab_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A rigid body's pose in a mocap lab -> (position NED m (3,), rotation body FRD -> NED (3, 3)).

    ``axes``: a key of :data:`LAB_AXES_TO_NED`; ``lab_heading_rad``: the heading of the lab's X
    axis from north (clockwise seen from above, as yaw); ``R_lab_body``: body -> lab in the
    lab's body axes (what the lab's 6-DOF stream reports)."""
    B = LAB_AXES_TO_NED[axes]
    c, s = math.cos(lab_heading_rad), math.sin(lab_heading_rad)
    C = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ B
    return C @ np.asarray(pos_lab_m, dtype=float), C @ np.asarray(R_lab_body, dtype=float) @ B.T


def quat_wxyz_from_R(R: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) -> unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method: the
    largest of the four squares first, so no division by a small number)."""
    m = np.asarray(R, dtype=float)
    tr = float(m[0, 0] + m[1, 1] + m[2, 2])
    cands = (tr, float(m[0, 0]), float(m[1, 1]), float(m[2, 2]))
    k = int(np.argmax(cands))
    if k == 0:
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        q = (w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w))
    elif k == 1:
        x = 0.5 * math.sqrt(max(1.0 + 2 * m[0, 0] - tr, 0.0))
        q = ((m[2, 1] - m[1, 2]) / (4 * x), x, (m[0, 1] + m[1, 0]) / (4 * x), (m[0, 2] + m[2, 0]) / (4 * x))
    elif k == 2:
        y = 0.5 * math.sqrt(max(1.0 + 2 * m[1, 1] - tr, 0.0))
        q = ((m[0, 2] - m[2, 0]) / (4 * y), (m[0, 1] + m[1, 0]) / (4 * y), y, (m[1, 2] + m[2, 1]) / (4 * y))
    else:
        z = 0.5 * math.sqrt(max(1.0 + 2 * m[2, 2] - tr, 0.0))
        q = ((m[1, 0] - m[0, 1]) / (4 * z), (m[0, 2] + m[2, 0]) / (4 * z), (m[1, 2] + m[2, 1]) / (4 * z), z)
    out = np.array(q, dtype=float)
    out /= np.linalg.norm(out)
    return -out if out[0] < 0 else out
