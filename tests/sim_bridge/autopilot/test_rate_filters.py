"""The emulated PX4 rate loop's gyro filters against an independent Butterworth design
(scipy.signal), and the D term on the filtered derivative of the raw gyro."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sim_bridge.autopilot.inner_loop import InnerGains, _lp2p, rate_control, rate_memory
from sim_bridge.autopilot.params import PX4_PARAMS, ParamStore

signal = pytest.importorskip("scipy.signal")


def test_the_gyro_low_pass_is_a_second_order_butterworth_started_at_the_first_sample():
    fs, fc = 250.0, 40.0
    rng = np.random.default_rng(2)
    x = 0.3 + 0.1 * rng.standard_normal((400, 3))
    y, d = [], None
    for s in x:
        o, d = _lp2p(s, d, fs, fc)
        y.append(o)
    b, a = signal.butter(2, fc, fs=fs)  # bilinear transform with prewarping, as PX4's filter
    zi = signal.lfilter_zi(b, a)
    want = np.stack([signal.lfilter(b, a, x[:, i], zi=zi * x[0, i])[0] for i in range(3)], axis=1)
    assert_allclose(np.array(y), want, rtol=1e-9, atol=1e-12)


def test_a_cutoff_of_zero_or_past_nyquist_passes_the_gyro_through():
    x = np.array([0.1, -0.2, 0.3])
    for fc in (0.0, 125.0, 400.0):
        assert_allclose(_lp2p(x, None, 250.0, fc)[0], x)


def test_the_d_term_acts_on_the_filtered_derivative_of_the_raw_gyro():
    g = InnerGains.from_params(ParamStore(PX4_PARAMS))
    assert (g.gyro_cutoff_hz, g.dgyro_cutoff_hz) == (40.0, 20.0)
    dt = 0.004
    mem = rate_memory()
    ramp = 2.0  # rad/s^2 on every axis, from rest
    outs = []
    for k in range(300):
        w = np.full(3, ramp * k * dt)
        u, mem = rate_control(w.copy(), w, g, mem, dt, integrate=False)
        outs.append(u)
    # setpoint = measured rate at every sample: what is left is -K D dw/dt once the filters
    # settle, plus P times the gyro filter's lag on a ramp (its group delay at DC, from scipy)
    b, a = signal.butter(2, g.gyro_cutoff_hz, fs=1.0 / dt)
    lag_s = float(signal.group_delay((b, a), w=[1e-6], fs=1.0 / dt)[1][0]) * dt
    want = g.rate_k * (g.rate_p * ramp * lag_s - g.rate_d * ramp)
    assert_allclose(outs[-1], want, rtol=1e-3)
