"""Rotor geometry, allocation (mixer), first-order motor lag and thrust saturation.

Geometry (body FRD, z down, rotors in the x-y plane through o), rotor i at azimuth
``az_i`` from the nose, clockwise seen from above (towards +y = right):

* ``quad_x``: az = 45, 135, 225, 315 deg; spin directions +1, -1, +1, -1;
* ``hexa_x``: az = 30, 90, 150, 210, 270, 330 deg; spin directions +1, -1, +1, -1, +1, -1.

``spin = +1`` means the rotor's reaction torque on the body is +z FRD (nose right). This is the
plant's own numbering; the autopilot emulators map their motor order onto it.

Rotor i at ``r_i = L (cos az, sin az, 0)`` pushes ``(0, 0, -T_i)``, so its torque about o is
``r_i x F_i = (-y_i T_i, x_i T_i, 0)`` plus the drag reaction ``spin_i (k_m / k_f) T_i`` about z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aerial_common.vehicle import RotorParams
from sim_bridge.plant.compiled import _plant_c

_LAYOUTS = {
    "quad_x": ((45.0, 135.0, 225.0, 315.0), (1, -1, 1, -1)),
    "hexa_x": ((30.0, 90.0, 150.0, 210.0, 270.0, 330.0), (1, -1, 1, -1, 1, -1)),
}


@dataclass(frozen=True, eq=False)
class RotorGeometry:
    """Allocation matrix A (4, k): ``[thrust_n, tau_x, tau_y, tau_z] = A @ T_rotor_n``."""

    params: RotorParams
    positions_frd_m: np.ndarray  # (k, 3)
    spin: np.ndarray  # (k,)
    allocation: np.ndarray  # (4, k)
    allocation_pinv: np.ndarray  # (k, 4)
    #: (6, k): body wrench [force_frd_n, torque_frd_nm] per squared rotor speed (rad/s)^2,
    #: the allocation rows with the thrust coefficient folded in (one matmul per plant step)
    wrench_per_speed2: np.ndarray

    @property
    def count(self) -> int:
        return self.params.count


def rotor_geometry(params: RotorParams, thrust_scale=None, torque_scale=None) -> RotorGeometry:
    """The rotors of ``params``; ``thrust_scale`` / ``torque_scale`` (k,) are each rotor's k_f /
    k_m over the file's (a built vehicle's props and motors differ from one another), so rotor
    i pushes ``s_i k_f w^2``; None: all alike."""
    az_deg, spin = _LAYOUTS[params.frame]
    L = params.arm_length_m
    az = np.radians(az_deg)
    pos = np.stack((L * np.cos(az), L * np.sin(az), np.zeros_like(az)), axis=1)
    spin_a = np.array(spin, dtype=float)
    km_kf = params.torque_coeff_nm_per_rad2_s2 / params.thrust_coeff_n_per_rad2_s2
    st = np.ones_like(az) if thrust_scale is None else np.asarray(thrust_scale, dtype=float)
    sq = np.ones_like(az) if torque_scale is None else np.asarray(torque_scale, dtype=float)
    if st.shape != az.shape or sq.shape != az.shape:
        raise ValueError(f"{params.frame} has {len(az)} rotors: thrust_scale {st.shape}, torque_scale {sq.shape}")
    # columns in units of the file's k_f: rotor i's thrust s_i T, its drag torque q_i (k_m / k_f) T
    A = np.vstack((st, -pos[:, 1] * st, pos[:, 0] * st, spin_a * km_kf * sq))
    W = np.zeros((6, len(az)))
    W[2], W[3:] = -A[0], A[1:]
    W *= params.thrust_coeff_n_per_rad2_s2
    return RotorGeometry(params, pos, spin_a, A, np.linalg.pinv(A), W)


def mix(geom: RotorGeometry, thrust_n: float, torque_frd_nm: np.ndarray) -> np.ndarray:
    """Rotor speed commands (k,) rad/s for a wanted collective thrust and body torque.

    Least-squares allocation, then each rotor clipped to [0, T_max] (the saturation a real
    mixer has; no priority scheme: saturation is rare in the scenarios and shows in the log).
    """
    T = geom.allocation_pinv @ np.array((thrust_n, *torque_frd_nm.tolist()))
    T = np.clip(T, 0.0, geom.params.max_thrust_per_rotor_n)
    return np.sqrt(T / geom.params.thrust_coeff_n_per_rad2_s2)


def motor_lag(geom: RotorGeometry, speed_rad_s: np.ndarray, cmd_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
    """Exact discretisation of ``d omega/dt = (omega_cmd - omega) / tau`` over dt (zero-order
    hold on the command), saturated to [0, max_speed]."""
    mx = geom.params.max_speed_rad_s
    tau = geom.params.time_constant_s
    # plain floats: at six rotors numpy's per-call cost (np.clip's most of all) is the step
    cmd = [mx if c > mx else (c if c > 0.0 else 0.0) for c in cmd_rad_s.tolist()]
    if tau <= 0.0:
        return np.array(cmd)
    a = 1.0 - math.exp(-dt_s / tau)
    return np.array([w + a * (c - w) for w, c in zip(speed_rad_s.tolist(), cmd, strict=True)])


def rotor_wrench_frd(geom: RotorGeometry, speed_rad_s: np.ndarray) -> np.ndarray:
    """Propeller wrench on the body at o, body axes: [force_frd_n (3), torque_frd_nm (3)]."""
    return geom.wrench_per_speed2 @ (speed_rad_s * speed_rad_s)


def rotor_step(geom: RotorGeometry, speed_rad_s: np.ndarray, cmd_rad_s: np.ndarray,
               dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """One plant step of the rotors: the propeller wrench (6,) at the current speeds
    (:func:`rotor_wrench_frd`) and the speeds (k,) after the motor lag (:func:`motor_lag`).
    One C call where the package's install built ``_plant_c`` (:mod:`.compiled`), else those
    two; the tests hold them equal."""
    if _plant_c is None:
        return rotor_wrench_frd(geom, speed_rad_s), motor_lag(geom, speed_rad_s, cmd_rad_s, dt_s)
    tau = geom.params.time_constant_s
    a = 1.0 - math.exp(-dt_s / tau) if tau > 0.0 else 1.0
    wrench, nxt = np.empty(6), np.empty(len(speed_rad_s))
    _plant_c.rotors(geom.wrench_per_speed2, np.ascontiguousarray(speed_rad_s, dtype=float),
                    np.ascontiguousarray(cmd_rad_s, dtype=float), float(geom.params.max_speed_rad_s), a, nxt, wrench)
    return wrench, nxt
