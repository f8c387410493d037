"""How much body torque a unit of the firmware's normalised torque is, per axis, from the
firmware's own definition of its mixer (not from ours).

A rate controller in the firmware turns a rate error into a normalised torque ``u`` per axis
(roll, pitch, yaw; FRD); its mixer turns ``u`` into per-rotor thrust changes; the rotors turn
those into newton-metres. The companion needs the last two as one number per axis,
``G = d tau / d u`` (N m), to ask for a torque through a rate setpoint
(:mod:`companion.control.setpoint`).

* PX4 (``src/modules/control_allocator/VehicleActuatorEffectiveness/ActuatorEffectivenessRotors.cpp``
  ``computeEffectivenessMatrix``; ``src/lib/control_allocation/control_allocation/
  ControlAllocationPseudoInverse.cpp`` ``updateControlAllocationMatrixScale`` /
  ``normalizeControlAllocationMatrix``): the effectiveness ``B`` (6 x n) has per rotor
  ``moment = ct p x a - ct km a``, ``thrust = ct a`` with ``a = (0, 0, -1)``; the mix is
  ``pinv(B)``, roll and pitch columns divided by the larger of
  ``sqrt(|col|^2 / (n_nonzero / 2))`` of the two, the yaw column by its largest element. With
  ``THR_MDL_FAC = 1`` an actuator value is the rotor's fraction of its full thrust, so
  ``G = diag(B_phys mix_normalised)`` with ``B_phys`` built with ``ct = T_max``. The geometry
  is the firmware's: ``CA_ROTORn_PX / PY / KM`` read from it.
* ArduPilot (``libraries/AP_Motors/AP_MotorsMatrix.cpp`` ``add_motor_raw`` via
  ``add_motors``, ``normalise_rpy_factors``; ``output_armed_stabilizing``): each motor at
  ``angle`` (deg from the nose, clockwise) gets ``roll_factor = cos(angle + 90)``,
  ``pitch_factor = cos(angle)``, ``yaw_factor = +1 CCW / -1 CW``, each axis scaled so its
  largest factor is 0.5; a motor's thrust (0..1 of full) moves by ``u * factor``. So
  ``G_roll = sum(roll_factor_i * (-y_i)) T_max``, ``G_pitch = sum(pitch_factor_i x_i) T_max``,
  ``G_yaw = sum(yaw_factor_i km) T_max``, times the thrust curve's slope at hover
  (:func:`ardupilot_thrust_slope`): the firmware turns a motor's thrust demand ``t`` into an
  output ``spin_min + (spin_max - spin_min) x`` with ``(1 - e) x + e x^2 = t`` (``MOT_SPIN_MIN``,
  ``MOT_SPIN_MAX``, ``MOT_THST_EXPO``; ``AP_Motors_Thrust_Linearization.cpp``
  ``thrust_to_actuator``), and the vehicle file's rotor turns an output ``a`` into
  ``T_max a^2`` (speed in proportion to the output). The motor angles come from the firmware's
  ``FRAME_CLASS`` / ``FRAME_TYPE`` (read from it) and the vehicle file's arm length.

What "half the rotors full, half off" (the companion's model before) missed: PX4 gives the
quad X 1.41 / 1.41 / 2.0 times that per unit (roll / pitch / yaw) and the hexa X 1.22 / 1.41 /
2.0; ArduPilot's hexa X 0.75 / 1.0 / 1.0.
"""

from __future__ import annotations

import math

import numpy as np

#: ArduPilot AP_MotorsMatrix.cpp setup_motors: (FRAME_CLASS, FRAME_TYPE) -> (angle deg, yaw factor)
ARDUPILOT_FRAMES: dict[tuple[int, int], tuple[tuple[float, float], ...]] = {
    (1, 1): ((45, 1), (-135, 1), (-45, -1), (135, -1)),  # QUAD X
    (2, 1): ((90, -1), (-90, 1), (-30, -1), (150, 1), (30, 1), (-150, -1)),  # HEXA X
}


class TorquePathError(ValueError):
    """A firmware geometry the companion cannot turn into torque gains, named."""


def px4_torque_per_unit_nm(pos_xy_m: np.ndarray, km_m: np.ndarray, max_thrust_n: float,
                           km_phys_m: float | None = None) -> np.ndarray:
    """(3,) N m per unit normalised torque for PX4's pseudo-inverse allocator. ``pos_xy_m``
    (n, 2): ``CA_ROTORn_PX, PY`` (FRD, m); ``km_m`` (n,): ``CA_ROTORn_KM`` (> 0 CCW), what the
    firmware allocates with; ``km_phys_m``: the rotors' real drag-to-thrust ratio (m) if it
    differs (the mix is the firmware's, the torque the rotors')."""
    pos_xy_m = np.asarray(pos_xy_m, dtype=float)
    km_m = np.asarray(km_m, dtype=float)
    n = len(km_m)
    if n < 4 or pos_xy_m.shape != (n, 2):
        raise TorquePathError(f"PX4 geometry needs >= 4 rotors with (x, y) each, got {pos_xy_m.shape} / {n}")
    a = np.array([0.0, 0.0, -1.0])
    B = np.zeros((6, n))
    for i in range(n):
        p = np.array([pos_xy_m[i, 0], pos_xy_m[i, 1], 0.0])
        B[:3, i] = max_thrust_n * (np.cross(p, a) - km_m[i] * a)
        B[3:, i] = max_thrust_n * a
    mix = np.linalg.pinv(B)  # (n, 6)
    nz_r = int(np.count_nonzero(np.abs(mix[:, 0]) > 1e-3 / max_thrust_n))
    nz_p = int(np.count_nonzero(np.abs(mix[:, 1]) > 1e-3 / max_thrust_n))
    s_r = math.sqrt(float(mix[:, 0] @ mix[:, 0]) / (nz_r / 2.0)) if nz_r else 1.0
    s_p = math.sqrt(float(mix[:, 1] @ mix[:, 1]) / (nz_p / 2.0)) if nz_p else 1.0
    s_rp = max(s_r, s_p)
    s_y = float(mix[:, 2].max())
    if not (s_rp > 0 and s_y > 0):
        raise TorquePathError("PX4 geometry gives no roll/pitch or no yaw authority")
    mix_n = mix[:, :3] / np.array([s_rp, s_rp, s_y])
    B_phys = B[:3].copy()
    if km_phys_m is not None:
        B_phys[2] = max_thrust_n * np.sign(km_m) * km_phys_m
    return np.diag(B_phys @ mix_n).copy()


def ardupilot_thrust_slope(spin_min: float, spin_max: float, expo: float, hover_thrust: float) -> float:
    """d(rotor thrust / T_max) / d(thrust demand) at the hover demand ``hover_thrust``
    (``MOT_THST_HOVER``), for ArduPilot's thrust curve on a rotor whose thrust is ``T_max a^2``
    at output ``a``: ``2 a (spin_max - spin_min) / ((1 - e) + 2 e x)``. 1 for the curve that is
    the rotor's (spin 0..1, expo 1); 0.90 for the firmware's defaults (0.15, 0.95, 0.65)."""
    if not 0.0 <= spin_min < spin_max <= 1.0:
        raise TorquePathError(f"MOT_SPIN_MIN {spin_min:g} / MOT_SPIN_MAX {spin_max:g}: need 0 <= min < max <= 1")
    e = min(max(float(expo), -1.0), 1.0)
    t = min(max(float(hover_thrust), 0.0), 1.0)
    x = t if e == 0.0 else ((e - 1.0) + math.sqrt(max((1.0 - e) ** 2 + 4.0 * e * t, 0.0))) / (2.0 * e)
    a = spin_min + (spin_max - spin_min) * min(max(x, 0.0), 1.0)
    return 2.0 * a * (spin_max - spin_min) / ((1.0 - e) + 2.0 * e * x)


def ardupilot_torque_per_unit_nm(frame_class: int, frame_type: int, arm_length_m: float, km_m: float,
                                 max_thrust_n: float) -> np.ndarray:
    """(3,) N m per unit normalised torque for ArduPilot's matrix mixer."""
    motors = ARDUPILOT_FRAMES.get((int(frame_class), int(frame_type)))
    if motors is None:
        raise TorquePathError(f"FRAME_CLASS {frame_class} / FRAME_TYPE {frame_type}: not a frame the companion "
                              f"knows ({sorted(ARDUPILOT_FRAMES)})")
    ang = np.radians([m[0] for m in motors])
    yaw = np.array([m[1] for m in motors], dtype=float)
    roll_f, pitch_f = np.cos(ang + math.pi / 2), np.cos(ang)
    roll_f = 0.5 * roll_f / np.abs(roll_f).max()
    pitch_f = 0.5 * pitch_f / np.abs(pitch_f).max()
    yaw_f = 0.5 * yaw / np.abs(yaw).max()
    x, y = arm_length_m * np.cos(ang), arm_length_m * np.sin(ang)  # FRD: angle clockwise from the nose
    # a CCW rotor (yaw factor +1) pushes the body's yaw +z (nose right) by km per newton
    return max_thrust_n * np.array([float(roll_f @ -y), float(pitch_f @ x), float(yaw_f @ (yaw * km_m))])
