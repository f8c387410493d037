"""Estimator and sensor models against closed-form signals."""

import math

import numpy as np
from numpy.testing import assert_allclose

from aerial_common.measurements import JointMeasurement, VehicleMeasurement
from companion.estimation.estimator import EstimatorParams, estimate, estimator_initial_memory
from sim_bridge.plant.sensors import ENCODER_QUANTUM_RAD, Channel, _Line


def _vm(t, vel=None, f=None):
    z = np.zeros(3)
    vel = z if vel is None else vel
    f = np.array([0.0, 0.0, -9.81]) if f is None else f
    return VehicleMeasurement(t, z, vel, z, z, f)


def test_joint_observer_recovers_velocity_and_acceleration_of_a_quantised_sine():
    p = EstimatorParams(mode="filtered", joint_bandwidth_rad_s=30.0, gravity_m_s2=9.81)
    mem = estimator_initial_memory(4)
    dt = 0.004
    A, w = math.pi / 3, 2 * math.pi / 15  # the paper's q2
    errs = []
    for k in range(2500):
        t = k * dt
        q_true = np.array([0.0, A * math.sin(w * t), -1.57, 0.0])
        q_meas = np.round(q_true / ENCODER_QUANTUM_RAD) * ENCODER_QUANTUM_RAD
        vs, mem = estimate(_vm(t), JointMeasurement(t, q_meas, np.zeros(4)), p, mem, dt)
        if t > 2.0:
            errs.append((vs.arm.dq_rad_s[1] - A * w * math.cos(w * t),
                         vs.arm.ddq_rad_s2[1] + A * w * w * math.sin(w * t)))
    e = np.array(errs)
    assert np.sqrt((e[:, 0] ** 2).mean()) < 0.02 * A * w  # 2 % of the peak joint rate
    # ddq from 0.088 deg steps at 250 Hz is noisy: quantisation noise dominates it
    assert np.sqrt((e[:, 1] ** 2).mean()) < 0.5 * A * w * w


def test_accelerometer_bias_is_estimated_from_velocity():
    p = EstimatorParams(mode="filtered", accel_bias_cutoff_hz=0.05, gravity_m_s2=9.81)
    mem = estimator_initial_memory(4)
    rng = np.random.default_rng(0)
    dt = 0.004
    bias = np.array([0.02, -0.03, 0.01])
    a_true = np.array([0.1, 0.0, 0.0])  # constant acceleration north
    for k in range(int(60 / dt)):
        t = k * dt
        vel = a_true * t + rng.normal(0, 0.01, 3)
        f = a_true - np.array([0, 0, 9.81]) + bias + rng.normal(0, 0.05, 3)
        vs, mem = estimate(_vm(t, vel, f), JointMeasurement(t, np.zeros(4), np.zeros(4)), p, mem, dt)
    # white accel noise 0.05 and velocity noise 0.01 leave ~3e-3 of estimate noise
    assert_allclose(mem.acc_bias, bias, atol=0.008)


def test_sensor_channel_delay_rate_quantum():
    rng = np.random.default_rng(0)
    line = _Line(Channel(delay_s=0.01, rate_hz=100.0, quantum=0.5))
    out = {}
    for k in range(100):
        t = k * 0.001
        out[k] = float(line.sample(t, np.array([t * 100.0]), rng)[0])
    # at t = 0.05 s the newest sample at least 10 ms old is t = 0.04 s -> 4.0, quantised 4.0
    assert out[50] == 4.0
    # sample-and-hold at 100 Hz: unchanged until 0.06 s
    assert out[55] == out[50]
    assert out[60] == 5.0
    assert all(v % 0.5 == 0 for v in out.values())


def test_joint_observer_across_a_long_gap_follows_the_continuous_observer():
    """The observer's continuous form (poles -w, -w, -w, the measurement held) from the same
    state, integrated exactly by the matrix exponential: one 64 ms cycle must land near it.
    The old single explicit step multiplied the innovation by 3 w dt = 5.8 there."""
    from scipy.linalg import expm

    from companion.estimation.estimator import joint_observer_step

    w, q_meas = 30.0, 0.02
    A = np.array([[-3 * w, 1.0, 0.0], [-3 * w * w, 0.0, 1.0], [-w ** 3, 0.0, 0.0]])
    b = np.array([3 * w, 3 * w * w, w ** 3])
    x0 = np.array([0.0, 0.1, 0.0])
    for dt in (0.004, 0.064, 0.1):
        M = expm(np.block([[A, b[:, None]], [np.zeros((1, 4))]]) * dt)
        exact = M[:3, :3] @ x0 + M[:3, 3] * q_meas
        got = joint_observer_step(x0[:, None].copy(), np.array([q_meas]), w, dt)[:, 0]
        # a bounded, small error against the exact response; never the explicit step's blow-up
        assert abs(got[0] - exact[0]) < 0.3 * abs(q_meas) + 1e-3, (dt, got, exact)
        assert abs(got[2]) < 5.0 * max(abs(exact[2]), 1.0), (dt, got, exact)
