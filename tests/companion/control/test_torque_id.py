"""Torque-path identification against synthetic paths of known gain, lag and offset."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from companion.control.torque_id import (
    TorqueIdConfigError,
    TorqueIdMemory,
    TorqueIdParams,
    realised_torque_nm,
    torque_id_report,
    torque_id_step,
)

DT = 0.004


def _fly(p: TorqueIdParams, gain, lag_cycles, offset, seconds=12.0, amp=0.3, noise=0.02, seed=3, closed=False):
    """Asked torques: the arm's slow coupling (sines) plus broadband; realised: the path's
    gain times the asked torque ``lag`` cycles back, plus an offset and measurement noise.
    ``closed``: the asked torque divides by the applied gain, as the companion does."""
    rng = np.random.default_rng(seed)
    mem = TorqueIdMemory.initial(p)
    n = int(seconds / DT)
    t = DT * np.arange(n)
    want = amp * np.stack([np.sin(2 * np.pi * f * t + ph) for f, ph in ((0.05, 0), (0.067, 1), (0.1, 2))], axis=1)
    want += 0.05 * rng.standard_normal((n, 3))
    sent = np.zeros((n, 3))
    gains = []
    for k in range(n):
        j = k - lag_cycles
        y = (np.asarray(gain) * sent[j] if j >= 0 else np.zeros(3)) + offset + noise * rng.standard_normal(3)
        u = want[k] / mem.gain if closed else want[k]
        mem = torque_id_step(p, mem, y, u, DT)
        sent[k] = u
        gains.append(mem.gain.copy())
    return mem, np.array(gains)


def test_identifies_gain_lag_and_offset_per_axis():
    p = TorqueIdParams(apply=False, max_lag_cycles=8)
    mem, _ = _fly(p, gain=(0.8, 1.0, 1.3), lag_cycles=(3), offset=np.array([0.05, -0.1, 0.0]))
    assert_allclose(mem.estimate, [0.8, 1.0, 1.3], rtol=0.03)
    assert mem.lag_cycles.tolist() == [3, 3, 3]
    assert_allclose(mem.offset_nm, [0.05, -0.1, 0.0], atol=0.01)
    assert mem.trusted.all()
    assert_allclose(mem.gain, 1.0)  # apply off: identified, not applied
    r = torque_id_report(p, mem, DT)
    assert r["lag_ms"] == [12.0, 12.0, 12.0] and r["applied"] is False


def test_applied_in_closed_loop_the_asked_torque_is_realised():
    """The companion divides by the gain it applies: the gain converges to the path's, and
    the torque the vehicle gets is then the torque wanted."""
    p = TorqueIdParams(apply=True)
    mem, gains = _fly(p, gain=(0.7, 1.25, 1.0), lag_cycles=2, offset=np.zeros(3), closed=True, seconds=25.0)
    assert_allclose(mem.gain, [0.7, 1.25, 1.0], rtol=0.03)
    # never a jump: the applied gain moves at the fit's pace (window_s), not in one step
    assert np.abs(np.diff(gains, axis=0)).max() <= 0.04 * (p.fit_every * DT / p.window_s) * 25


def test_one_lucky_window_is_not_trusted():
    """A fit that holds for less than trust_after_s is never applied."""
    p = TorqueIdParams(apply=True, trust_after_s=100.0)
    mem, gains = _fly(p, gain=(0.7, 0.7, 0.7), lag_cycles=1, offset=np.zeros(3), seconds=6.0)
    assert (mem.r2 > 0.9).all() and not mem.trusted.any()
    assert_allclose(gains, 1.0)


def test_without_excitation_nothing_is_trusted_and_the_gain_holds():
    """Only the 0.05 N m broadband part: below a 0.2 N m excitation bound nothing is applied."""
    p = TorqueIdParams(apply=True, min_excitation_nm=0.2)
    mem, gains = _fly(p, gain=(0.6, 0.6, 0.6), lag_cycles=1, offset=np.zeros(3), amp=0.0, seconds=3.0)
    assert not mem.trusted.any()
    assert_allclose(gains, 1.0)
    assert torque_id_report(p, mem, DT)["trusted_fraction"] == [0.0, 0.0, 0.0]


def test_a_gain_outside_the_bounds_is_clipped():
    p = TorqueIdParams(apply=True, gain_bounds=(0.8, 1.2))
    mem, _ = _fly(p, gain=(0.5, 2.0, 1.0), lag_cycles=1, offset=np.zeros(3), seconds=25.0)
    assert_allclose(mem.gain, [0.8, 1.2, 1.0], rtol=0.03)
    assert_allclose(mem.estimate[:2], [0.5, 2.0], rtol=0.05)  # the estimate itself is reported unclipped


def test_realised_torque_is_eulers_equation_with_the_coupling_at_the_measured_acceleration():
    J = np.diag([0.03, 0.04, 0.05])
    I_man = np.array([[0.01, 0.0, 0.002], [0.0, 0.012, 0.0], [0.002, 0.0, 0.004]])
    w = np.array([0.3, -0.2, 0.1])
    dw = np.array([1.0, -2.0, 0.5])
    dw_des = np.array([0.5, 0.5, 0.5])
    tau0 = np.array([0.2, -0.1, 0.05])  # coupling torque at zero angular acceleration
    cw_at_des = tau0 - I_man @ dw_des  # what the controller evaluated
    y = realised_torque_nm(J, I_man, w, dw, cw_at_des, dw_des)
    # rotors + arm reaction at the measured dw = J dw + w x J w
    want = J @ dw + np.cross(w, J @ w) - (tau0 - I_man @ dw)
    assert_allclose(y, want, rtol=1e-12)
    assert_allclose(realised_torque_nm(J, None, w, dw, None, dw_des), J @ dw + np.cross(w, J @ w))


@pytest.mark.parametrize("kw, word", [({"gain_bounds": (1.1, 2.0)}, "gain_bounds"), ({"window_s": 0.0}, "window_s"),
                                      ({"min_r2": 1.0}, "min_r2"), ({"max_lag_cycles": -1}, "max_lag_cycles")])
def test_settings_that_cannot_work_are_refused_by_name(kw, word):
    with pytest.raises(TorqueIdConfigError, match=word):
        TorqueIdParams(**kw)
