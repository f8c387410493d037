"""Vehicle-state assembly and the joint-state filter: measurements -> :class:`VehicleState`.

``estimate(vm, jm, params, memory, dt) -> (VehicleState, memory)``, pure.

* Inertial acceleration from the accelerometer: ``a_ned = R f + g e3`` (paper error 5 of docs/model.md: the
  NN error needs dz2/dt, which the IMU gives directly), then a first-order low-pass.
* Angular acceleration: no sensor measures it. Ideal sensors pass the truth (the paper's
  simulation); otherwise the gyro is low-passed and differentiated.
* Joints: Present Position is quantised (0.088 deg) and Present Velocity coarse (0.024 rad/s);
  a third-order kinematic observer (state q, dq, ddq; three poles at ``-joint_bandwidth``)
  on the position gives dq and ddq. A type-3 observer follows a constant joint acceleration
  with no steady-state error, so a slow sinusoid comes through with little lag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aerial_common.arm_types import ArmJointState
from aerial_common.frames import R_frd2ned
from aerial_common.measurements import JointMeasurement, VehicleMeasurement
from companion.control.shaping import lpf_gain
from companion.control.types import VehicleState


@dataclass(frozen=True)
class EstimatorParams:
    """mode: 'ideal' passes ideal sensors' extra truth (angular and joint acceleration)
    through; 'filtered' derives everything from real-sensor channels. ``gravity_m_s2``: the
    vehicle file's, always given (no default to differ from it silently)."""

    mode: str = "ideal"
    accel_cutoff_hz: float = 0.0  # 0 = unfiltered
    #: Accelerometer bias: low-pass of (accelerometer - d/dt velocity); 0 = no estimate.
    accel_bias_cutoff_hz: float = 0.0
    gyro_diff_cutoff_hz: float = 20.0
    joint_bandwidth_rad_s: float = 40.0
    gravity_m_s2: float = field(kw_only=True)

    def __post_init__(self):
        if self.mode not in ("ideal", "filtered"):
            raise ValueError(f"estimator mode must be 'ideal' or 'filtered', got {self.mode!r}")
        if self.joint_bandwidth_rad_s <= 0.0:
            raise ValueError("joint_bandwidth_rad_s must be > 0")


@dataclass(frozen=True, eq=False)
class EstimatorMemory:
    acc_f: np.ndarray  # (3,) filtered NED acceleration
    acc_bias: np.ndarray  # (3,) estimated accelerometer bias, NED
    vel_prev: np.ndarray  # (3,) last velocity measurement
    gyro_f: np.ndarray  # (3,) filtered gyro
    joint: np.ndarray  # (3, n) observer state: q, dq, ddq
    started: bool = False


def estimator_initial_memory(n_joints: int) -> EstimatorMemory:
    return EstimatorMemory(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
                           np.zeros((3, n_joints)), False)


def joint_observer_step(joint: np.ndarray, q_meas_rad: np.ndarray, bandwidth_rad_s: float,
                        dt_s: float) -> np.ndarray:
    """The joints' (q, dq, ddq) observer (3, n) advanced by ``dt_s`` on the measured angles
    (n,) rad: predict, then correct with the position innovation (poles at -w, -w, -w), in
    steps of at most ``0.2 / w`` with the measurement held. One step of the explicit form is
    stable only for ``w dt`` well below 1: across a 64 ms gap (a scheduling stall) at w = 30
    rad/s it multiplied the innovation by 5.8 and threw ddq, and the coupling torque, far out."""
    w = bandwidth_rad_s
    n = max(1, math.ceil(dt_s * w / 0.2 - 1e-9))
    h = dt_s / n
    # one step as matrices on the (3, n) state: x_p = A x, then x = x_p + L (q_meas - x_p[0])
    A = np.array(((1.0, h, 0.5 * h * h), (0.0, 1.0, h), (0.0, 0.0, 1.0)))
    L = np.array(((3.0 * w * h,), (3.0 * w * w * h,), (w * w * w * h,)))
    x = joint
    for _ in range(n):
        x_p = A @ x
        x = x_p + L * (q_meas_rad - x_p[0])
    return x


def estimate(vm: VehicleMeasurement, jm: JointMeasurement, p: EstimatorParams,
             mem: EstimatorMemory, dt_s: float) -> tuple[VehicleState, EstimatorMemory]:
    R = R_frd2ned(vm.rpy_rad)
    acc = R @ vm.specific_force_frd_m_s2
    acc[2] += p.gravity_m_s2
    if not mem.started:
        mem = EstimatorMemory(acc, np.zeros(3), vm.vel_ned_m_s, vm.rates_frd_rad_s.copy(),
                              np.stack((jm.q_rad, jm.dq_rad_s, np.zeros_like(jm.q_rad))), True)
    bias = mem.acc_bias
    if p.accel_bias_cutoff_hz > 0.0:
        # Complementary bias estimate: the low-frequency part of (accelerometer - dv/dt). The
        # differentiated velocity noise has almost no low-frequency content, so a 0.05 Hz
        # low-pass leaves ~sigma_v * 2 pi fc of it (3e-3 m/s^2 for sigma_v = 0.01 m/s).
        dv = (vm.vel_ned_m_s - mem.vel_prev) / dt_s
        bias = bias + lpf_gain(p.accel_bias_cutoff_hz, dt_s) * ((acc - dv) - bias)
    acc = acc - bias
    acc_f = mem.acc_f + lpf_gain(p.accel_cutoff_hz, dt_s) * (acc - mem.acc_f)

    if p.mode == "ideal" and vm.ang_acc_frd_rad_s2 is not None:
        ang_acc = vm.ang_acc_frd_rad_s2
        gyro_f = vm.rates_frd_rad_s
    else:
        gyro_f = mem.gyro_f + lpf_gain(p.gyro_diff_cutoff_hz, dt_s) * (vm.rates_frd_rad_s - mem.gyro_f)
        ang_acc = (gyro_f - mem.gyro_f) / dt_s

    if p.mode == "ideal" and jm.ddq_rad_s2 is not None:
        arm = ArmJointState(jm.q_rad, jm.dq_rad_s, jm.ddq_rad_s2)
        joint = mem.joint
    else:
        joint = joint_observer_step(mem.joint, jm.q_rad, p.joint_bandwidth_rad_s, dt_s)
        arm = ArmJointState(joint[0], joint[1], joint[2])
    vs = VehicleState(vm.t_s, vm.pos_ned_m, vm.vel_ned_m_s, vm.rpy_rad, vm.rates_frd_rad_s,
                      acc_f, ang_acc, arm)
    return vs, EstimatorMemory(acc_f, bias, vm.vel_ned_m_s, gyro_f, joint, True)
