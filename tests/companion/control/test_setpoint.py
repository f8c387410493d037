"""The companion's torque -> setpoint mapping, checked against closed forms derived here from
the firmware's mixer definitions (PX4 ControlAllocationPseudoInverse, ArduPilot AP_MotorsMatrix)
and against a rate PID written in the test - never against the emulator's code."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from companion.control.setpoint import (
    HoverThrustEstimate,
    RateLoopModel,
    RateLoopState,
    attitude_for_rates,
)
from companion.control.torque_path import (
    TorquePathError,
    ardupilot_torque_per_unit_nm,
    px4_torque_per_unit_nm,
)

TMAX, KM = 18.0625, 0.016


def test_px4_quad_x_gains_are_the_normalised_pseudo_inverse():
    # symmetric quad X at arm L: pinv gives +-1/(4 l T) on roll/pitch (l = L/sqrt2) and
    # +-1/(4 km T) on yaw; roll/pitch normalised by sqrt(|col|^2 / 2) = 1/(2 sqrt2 l T),
    # yaw by its max 1/(4 km T): G = (2 sqrt2 l T, 2 sqrt2 l T, 4 km T)
    L = 0.275
    c = L / math.sqrt(2)
    pos = [[c, c], [-c, -c], [c, -c], [-c, c]]
    g = px4_torque_per_unit_nm(pos, [KM, KM, -KM, -KM], TMAX)
    assert_allclose(g, [2 * math.sqrt(2) * c * TMAX, 2 * math.sqrt(2) * c * TMAX, 4 * KM * TMAX], rtol=1e-9)
    # "half the rotors full, half off" (the old model): 2 l T and 2 km T - PX4 gives 1.41x and 2x
    assert_allclose(g / [2 * c * TMAX, 2 * c * TMAX, 2 * KM * TMAX], [math.sqrt(2), math.sqrt(2), 2.0], rtol=1e-9)


def test_px4_hexa_x_gains_and_the_firmware_vs_physical_moment_ratio():
    L, t = 0.275, 12.15
    ang = np.radians([90, -90, -30, 150, 30, -150])
    pos = np.column_stack((L * np.cos(ang), L * np.sin(ang)))
    spin = np.array([-1, 1, -1, 1, 1, -1])
    g = px4_torque_per_unit_nm(pos, spin * KM, t)
    # roll column of pinv: -y_i / sum(y^2) = -y_i / (3 L^2); 6 nonzero -> scale sqrt(|col|^2/3)
    # = 1/(3 L); pitch x_i / (3 L^2) with 4 nonzero -> sqrt(|col|^2/2) = 1/(sqrt6 L): the
    # larger (pitch) scales both: G_roll = G_pitch = sqrt6 L T; yaw 6 km T
    assert_allclose(g, [math.sqrt(6) * L * t, math.sqrt(6) * L * t, 6 * KM * t], rtol=1e-9)
    # against "half the rotors full" (roll 2 L T, pitch sqrt3 L T, yaw 3 km T): 1.22 / 1.41 / 2.0
    assert_allclose(g / [2 * L * t, math.sqrt(3) * L * t, 3 * KM * t], [math.sqrt(1.5), math.sqrt(2), 2.0], rtol=1e-9)
    # the firmware allocating with the iris's KM 0.05 while the rotors' ratio is 0.016
    g2 = px4_torque_per_unit_nm(pos, spin * 0.05, t, km_phys_m=KM)
    assert_allclose(g2[2], 6 * KM * t, rtol=1e-9)


def test_ardupilot_hexa_and_quad_gains_from_the_half_scaled_factors():
    L, t = 0.275, 12.15
    # hexa X: roll factors 0.5 on the two side motors (|y| = L), 0.25 on four (|y| = L/2)
    # -> 1.5 L T; pitch 0.5 on four at |x| = 0.866 L -> 1.732 L T; yaw 6 x 0.5 km T
    assert_allclose(ardupilot_torque_per_unit_nm(2, 1, L, KM, t),
                    [1.5 * L * t, 2 * math.sqrt(3) / 2 * L * t, 3 * KM * t], rtol=1e-9)
    # quad X: every factor 0.5 at |x| = |y| = L / sqrt2 -> 4 x 0.5 x L/sqrt2 T = sqrt2 L T
    assert_allclose(ardupilot_torque_per_unit_nm(1, 1, L, KM, TMAX),
                    [math.sqrt(2) * L * TMAX, math.sqrt(2) * L * TMAX, 2 * KM * TMAX], rtol=1e-9)
    with pytest.raises(TorquePathError, match="FRAME_CLASS 3"):
        ardupilot_torque_per_unit_nm(3, 1, L, KM, t)


def _pid(p, i, lim):
    """A rate PID as both firmwares document it (no D), written here."""
    state = {"i": np.zeros(3)}

    def step(target, w, dt):
        e = target - w
        out = p * e + state["i"]
        state["i"] = np.clip(state["i"] + i * e * dt, -lim, lim)
        return out

    return step


@pytest.mark.parametrize("angle_p", [np.zeros(3), np.array([4.5, 4.5, 4.5])])
def test_inverse_rate_loop_delivers_the_wanted_torque_every_cycle(angle_p):
    """PX4 (angle_p 0): the rate setpoint goes straight to the PID. ArduCopter: the setpoint is
    integrated into an attitude target whose lead over the vehicle, times ATC_ANG_*_P, adds to
    the PID's target - simulated here with its own attitude-lead state."""
    p, i, lim = np.array([0.15, 0.15, 0.2]), np.array([0.2, 0.2, 0.1]), np.array([0.3, 0.3, 0.3])
    G = np.array([8.18, 8.18, 1.17])
    model = RateLoopModel(p, i, np.ones(3), lim, G, np.radians([220.0, 220.0, 200.0]), angle_p)
    pid = _pid(p, i, lim)
    rng = np.random.default_rng(0)
    st, lead, dt = RateLoopState.zero(), np.zeros(3), 0.004
    for k in range(500):
        w = rng.normal(0, 0.2, 3)
        tau = np.array([0.15, -0.1, 0.02]) + 0.05 * np.sin(0.01 * k)
        w_sp, st = model.rates_for_torque(w, tau, st, dt)
        target = w_sp + angle_p * lead
        lead = lead + (w_sp - w) * dt
        assert_allclose(G * pid(target, w, dt), tau, atol=1e-9)


def test_attitude_setpoint_gives_the_wanted_rates():
    """PX4 / ArduPilot attitude P: rate_sp = 2 K (q^-1 q_sp).xyz, computed here."""
    att_p = np.array([4.0, 4.0, 2.8])
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w_sp = rng.normal(0, 1.0, 3)
        q_sp = attitude_for_rates(q, w_sp, att_p)
        w0, x0, y0, z0 = q
        qc = np.array([w0, -x0, -y0, -z0])
        a, b = qc, q_sp
        qe = np.array([a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                       a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                       a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                       a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]])
        assert_allclose(2 * att_p * np.sign(qe[0]) * qe[1:], w_sp, atol=1e-9)


def test_static_coupling_is_the_frozen_arms_weight_whatever_the_joints_did(hexa_model):
    """coupling_model 'static' (the arm-fault twin): the weight of the arm at its measured pose,
    no joint motion. At rest and level that is no force beyond the weight (m_s g holds the arm's
    mass: the F_dis of docs/model.md) and the torque of the weight about o, r_omc x m_man g, computed
    here from the model's centre of mass alone."""
    from aerial_common.arm_types import ArmJointState
    from companion.control.shaping import coupling_feedforward
    from companion.control.types import VehicleState
    from companion.model.inertia import variable_inertia_parameters

    q = np.array([0.4, -0.3, -1.2, 0.5])
    moving = ArmJointState(q, np.array([1.0, -0.8, 0.6, 0.3]), np.array([3.0, 2.0, -1.0, 0.5]))
    z3 = np.zeros(3)
    st = VehicleState(0.0, z3, z3, z3, z3, z3, z3, moving)
    ff = coupling_feedforward(hexa_model, "static", st, z3)
    still = ArmJointState(q, np.zeros(4), np.zeros(4))
    r_omc = variable_inertia_parameters(hexa_model, still).r_omc_frd_m
    m, g = hexa_model.mass_arm_kg, hexa_model.gravity_m_s2
    weight = np.array([0.0, 0.0, m * g])  # FRD = NED when level
    assert_allclose(ff.w0.force_ned_n, z3, atol=1e-9)
    assert_allclose(ff.w0.torque_frd_nm, np.cross(r_omc, weight), atol=1e-9)
    # the paper form with the same joints moving differs by the motion terms
    moving_ff = coupling_feedforward(hexa_model, "paper", st, z3)
    assert np.linalg.norm(moving_ff.w0.torque_frd_nm - ff.w0.torque_frd_nm) > 1e-3


def test_hover_thrust_estimate_converges_to_the_thrust_the_vehicle_needed():
    """A vehicle that hovers (a_z = 0, level) on 0.50 of throttle when the seed says 0.45: the
    estimate goes to 0.50 with its time constant, stays within its band, and ignores what says
    nothing (motors idle, free fall)."""
    g, dt = 9.81, 0.004
    h = HoverThrustEstimate(0.45, 0.45, range_norm=0.2, tau_s=2.0)
    for _ in range(int(2.0 / dt)):  # one time constant
        h = h.update(0.50, 0.0, 0.0, g, dt)
    assert h.hover_norm == pytest.approx(0.50 - 0.05 * math.exp(-1.0), abs=1e-3)
    for _ in range(int(20.0 / dt)):
        h = h.update(0.50, 0.0, 0.0, g, dt)
    assert h.hover_norm == pytest.approx(0.50, abs=1e-4)
    # climbing at 1 m/s^2 (NED: -1) on 0.55 needs (g + 1) / g of the hover thrust: 0.55 g / (g + 1)
    for _ in range(int(30.0 / dt)):
        h = h.update(0.55, -1.0, 0.0, g, dt)
    assert h.hover_norm == pytest.approx(0.55 * g / (g + 1.0), abs=1e-4)
    assert h.update(0.02, 0.0, 0.0, g, dt) is h  # motors idle: nothing learned
    assert h.update(0.5, 8.0, 0.0, g, dt) is h  # near free fall: nothing learned
    lo = HoverThrustEstimate(0.45, 0.45, range_norm=0.1)
    for _ in range(int(60.0 / dt)):
        lo = lo.update(0.9, 0.0, 0.0, g, dt)
    assert lo.hover_norm == pytest.approx(0.55)  # the band's edge, not 0.9
    assert HoverThrustEstimate(0.5, 0.5).normalised(2.0 * 9.81, 1.0, g) == 1.0  # twice hover: clipped


def test_the_rate_mapping_clips_at_the_rate_limit_and_the_integrator_at_its_limit():
    """The branches a nominal flight never reaches: a torque beyond what the rate limit allows
    gives the limit, and the modelled integrator stops at its limit as the firmware's does."""
    p, i, lim = np.full(3, 0.15), np.full(3, 0.2), np.full(3, 0.05)
    rmax = np.radians([220.0, 220.0, 200.0])
    model = RateLoopModel(p, i, np.ones(3), lim, np.full(3, 8.0), rmax)
    w_sp, st = model.rates_for_torque(np.zeros(3), np.array([50.0, -50.0, 50.0]), RateLoopState.zero(), 0.004)
    assert_allclose(w_sp, [rmax[0], -rmax[1], rmax[2]])
    for _ in range(2000):  # a steady torque at the limit: the integrator winds to its limit, no further
        w_sp, st = model.rates_for_torque(np.zeros(3), np.array([50.0, -50.0, 50.0]), st, 0.004)
    assert_allclose(st.integ, [lim[0], -lim[1], lim[2]])


@pytest.mark.parametrize("spin_min,spin_max,expo,hover", [(0.15, 0.95, 0.65, 0.50), (0.0, 1.0, 1.0, 0.45),
                                                          (0.1, 0.9, 0.3, 0.6), (0.15, 0.95, 0.0, 0.4)])
def test_the_thrust_curve_slope_at_hover_is_the_rotors_thrust_per_unit_of_demand(spin_min, spin_max, expo, hover):
    from companion.control.torque_path import ardupilot_thrust_slope

    def rotor_thrust(t):  # the demand through the firmware's curve, solved by bisection, onto T = a^2
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if (1.0 - expo) * mid + expo * mid * mid < t else (lo, mid)
        a = spin_min + (spin_max - spin_min) * 0.5 * (lo + hi)
        return a * a

    h = 1e-5
    want = (rotor_thrust(hover + h) - rotor_thrust(hover - h)) / (2 * h)
    assert ardupilot_thrust_slope(spin_min, spin_max, expo, hover) == pytest.approx(want, rel=1e-6)


def test_a_thrust_curve_with_no_range_is_refused():
    from companion.control.torque_path import TorquePathError, ardupilot_thrust_slope

    with pytest.raises(TorquePathError, match="MOT_SPIN_MIN 0.5 / MOT_SPIN_MAX 0.4"):
        ardupilot_thrust_slope(0.5, 0.4, 0.65, 0.5)
