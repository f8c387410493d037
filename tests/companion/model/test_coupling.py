"""Coupling wrench: exact form against an independent Newton-Euler sum, paper form against
exact, and the physics both must obey."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from companion.model import (
    ArmJointState,
    UavMotion,
    coupling_wrench_exact,
    coupling_wrench_paper,
    variable_inertia_parameters,
)
from tests.companion.model import reference_newton_euler as ref


def random_uav(rng, scale=1.0):
    return UavMotion(
        rpy_rad=rng.uniform(-0.6, 0.6, 3) * [1, 1, 5],
        vel_frd_m_s=rng.normal(size=3) * 2 * scale,
        rates_frd_rad_s=rng.normal(size=3) * scale,
        acc_frd_m_s2=rng.normal(size=3) * 3 * scale,
        ang_acc_frd_rad_s2=rng.normal(size=3) * 3 * scale,
    )


def random_arm(rng, moving=True):
    q = rng.uniform(-1.5, 1.5, 4)
    if not moving:
        return ArmJointState.still(q)
    return ArmJointState(q, rng.normal(size=4), rng.normal(size=4) * 3)


def ref_wrench(vehicle, uav, arm):
    return ref.coupling_wrench(
        vehicle, uav.rpy_rad, uav.vel_frd_m_s, uav.rates_frd_rad_s, uav.acc_frd_m_s2,
        uav.ang_acc_frd_rad_s2, arm.q_rad, arm.dq_rad_s, arm.ddq_rad_s2,
    )


@pytest.mark.parametrize("seed", range(25))
def test_exact_matches_independent_newton_euler(hexa_model, hexa_vehicle, seed):
    rng = np.random.default_rng(seed)
    uav, arm = random_uav(rng), random_arm(rng)
    w = coupling_wrench_exact(hexa_model, uav, arm)
    F_ref, tau_ref = ref_wrench(hexa_vehicle, uav, arm)
    assert_allclose(w.force_ned_n, F_ref, atol=1e-9, rtol=0)
    assert_allclose(w.torque_frd_nm, tau_ref, atol=1e-9, rtol=0)
    # The check has teeth: the torque is far from zero on these states.
    assert np.linalg.norm(tau_ref) > 1e-2


@pytest.mark.parametrize("seed", range(25))
def test_paper_equals_exact_for_still_arm(hexa_model, seed):
    rng = np.random.default_rng(100 + seed)
    uav, arm = random_uav(rng, scale=2.0), random_arm(rng, moving=False)
    p = coupling_wrench_paper(hexa_model, uav, arm)
    e = coupling_wrench_exact(hexa_model, uav, arm)
    assert_allclose(p.force_ned_n, e.force_ned_n, atol=1e-9, rtol=0)
    assert_allclose(p.torque_frd_nm, e.torque_frd_nm, atol=1e-9, rtol=0)


def test_paper_force_is_exact_even_for_moving_arm(hexa_model):
    # Translational coupling involves only the arm's centroid, which the paper has exactly.
    rng = np.random.default_rng(7)
    for _ in range(10):
        uav, arm = random_uav(rng), random_arm(rng)
        assert_allclose(
            coupling_wrench_paper(hexa_model, uav, arm).force_ned_n,
            coupling_wrench_exact(hexa_model, uav, arm).force_ned_n,
            atol=1e-9,
        )


def test_neither_form_depends_on_uav_velocity(hexa_model):
    # Galilean invariance; the paper's printed velocity terms violate it (see coupling.py).
    rng = np.random.default_rng(3)
    uav, arm = random_uav(rng), random_arm(rng)
    uav2 = UavMotion(uav.rpy_rad, uav.vel_frd_m_s + [3.0, -2.0, 1.0], uav.rates_frd_rad_s,
                     uav.acc_frd_m_s2, uav.ang_acc_frd_rad_s2)
    for f in (coupling_wrench_paper, coupling_wrench_exact):
        a, b = f(hexa_model, uav, arm), f(hexa_model, uav2, arm)
        assert_allclose(a.torque_frd_nm, b.torque_frd_nm, atol=1e-12)
        assert_allclose(a.force_ned_n, b.force_ned_n, atol=1e-12)
    # ...while the printed term -m_man v x (w x r_omc) would change the torque by this much:
    vip = variable_inertia_parameters(hexa_model, arm)
    dv = np.array([3.0, -2.0, 1.0])
    printed = hexa_model.mass_arm_kg * np.cross(dv, np.cross(uav.rates_frd_rad_s, vip.r_omc_frd_m))
    assert np.linalg.norm(printed) > 1e-2


def spread_momentum_ref(vehicle, q, dq):
    """sum I_ci w_i + m_i (p_ci - r_omc) x (v_ci - v_omc), body axes, from the reference."""
    L = ref.relative_links(vehicle, q, dq, np.zeros(4))
    m = np.array([l["m"] for l in L])
    p = np.array([l["p_c"] for l in L])
    v = np.array([l["v_c"] for l in L])
    r, vr = m @ p / m.sum(), m @ v / m.sum()
    return sum(l["I_body"] @ l["w"] for l in L) + sum(
        mi * np.cross(pi - r, vi - vr) for mi, pi, vi in zip(m, p, v)
    )


def smooth_traj(t):
    A = np.array([0.9, 0.7, 0.5, 0.8])
    om = np.array([1.1, 1.7, 0.9, 2.3])
    ph = np.array([0.2, -0.4, 1.0, 0.3])
    b = np.array([0.0, 0.1, -1.2, 0.2])
    q = b + A * np.sin(om * t + ph)
    dq = A * om * np.cos(om * t + ph)
    ddq = -A * om**2 * np.sin(om * t + ph)
    return ArmJointState(q, dq, ddq)


@pytest.mark.parametrize("t", [0.3, 1.1, 2.7])
def test_paper_minus_exact_is_the_dropped_link_momentum(hexa_model, hexa_vehicle, t):
    """Design note 4: exact - paper = -(d/dt h_spread + w x h_spread), h_spread computed
    independently and differentiated numerically along the trajectory."""
    rng = np.random.default_rng(11)
    uav = random_uav(rng)
    arm = smooth_traj(t)
    p = coupling_wrench_paper(hexa_model, uav, arm)
    e = coupling_wrench_exact(hexa_model, uav, arm)
    h = 1e-5
    hs = lambda tt: spread_momentum_ref(hexa_vehicle, smooth_traj(tt).q_rad, smooth_traj(tt).dq_rad_s)  # noqa: E731
    dh = (hs(t + h) - hs(t - h)) / (2 * h)
    expected = -(dh + np.cross(uav.rates_frd_rad_s, hs(t)))
    diff = e.torque_frd_nm - p.torque_frd_nm
    assert_allclose(diff, expected, atol=1e-8)
    assert np.linalg.norm(diff) > 1e-4  # the dropped term is really there


def test_static_hover_is_gravity_moment_of_arm_centroid(hexa_model, hexa_vehicle):
    arm = ArmJointState.still([0.0, 0.0, -math.pi / 2, 0.0])
    L = ref.relative_links(hexa_vehicle, arm.q_rad, arm.dq_rad_s, arm.ddq_rad_s2)
    m = sum(l["m"] for l in L)
    r_omc = sum(l["m"] * l["p_c"] for l in L) / m
    expected_tau = np.cross(r_omc, m * np.array([0.0, 0.0, 9.81]))
    for f in (coupling_wrench_paper, coupling_wrench_exact):
        w = f(hexa_model, UavMotion.hover(), arm)
        assert_allclose(w.force_ned_n, 0.0, atol=1e-12)
        assert_allclose(w.torque_frd_nm, expected_tau, atol=1e-12)
    # The arm hangs ahead of o: gravity pitches the nose down (negative pitch torque).
    assert expected_tau[1] < -0.1


def test_motion_induced_torque_gap_matches_design_note(hexa_model):
    """Design note 4 claims the paper form misses a large share of the motion-induced torque
    at dq ~ 1 rad/s, ddq ~ 3 rad/s^2. Measure it rather than trust it."""
    rng = np.random.default_rng(5)
    miss, gap = [], []
    for _ in range(400):
        q = rng.uniform(-1.4, 1.4, 4)
        still = ArmJointState.still(q)
        moving = ArmJointState(q, rng.choice([-1, 1], 4) * 1.0, rng.choice([-1, 1], 4) * 3.0)
        hover = UavMotion.hover()
        base = coupling_wrench_exact(hexa_model, hover, still).torque_frd_nm
        e = coupling_wrench_exact(hexa_model, hover, moving).torque_frd_nm - base
        p = coupling_wrench_paper(hexa_model, hover, moving).torque_frd_nm - base
        miss.append(np.linalg.norm(e - p) / np.linalg.norm(e))
        gap.append(np.linalg.norm(e - p))
    # paper error 4 of docs/model.md: "roughly 40 %, median 0.03 N m"; measured 0.397 and 0.032 N m (2000 samples)
    assert 0.3 < float(np.median(miss)) < 0.5
    assert 0.02 < float(np.median(gap)) < 0.045
