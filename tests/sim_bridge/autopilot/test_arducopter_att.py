"""The emulated ArduCopter's attitude controller, rate PIDs and mixer against hand computations of
the firmware's formulas (AP_Math control.cpp, AC_PID.cpp, AC_AttitudeControl.cpp,
AP_MotorsMatrix.cpp), not against the module's own output."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sim_bridge.autopilot import arducopter_att as att
from sim_bridge.autopilot.params import ARDUCOPTER_PARAMS, ParamStore


def _gains(**over) -> att.AcGains:
    p = ParamStore(ARDUCOPTER_PARAMS)
    for k, v in over.items():
        p.set(k, v)
    return att.AcGains.from_params(p)


def test_sqrt_controller_linear_then_square_root_and_its_inverse():
    # p = 2, limit 8: linear out to 8 / 4 = 2; beyond, sqrt(2 * 8 * (e - 1))
    assert att.sqrt_controller(1.0, 2.0, 8.0, 0.0) == pytest.approx(2.0)
    assert att.sqrt_controller(3.0, 2.0, 8.0, 0.0) == pytest.approx(math.sqrt(32.0))
    assert att.sqrt_controller(-3.0, 2.0, 8.0, 0.0) == pytest.approx(-math.sqrt(32.0))
    assert att.sqrt_controller(3.0, 2.0, 0.0, 0.0) == pytest.approx(6.0)  # no limit: linear
    assert att.sqrt_controller(0.01, 2.0, 0.0, 0.1) == pytest.approx(0.02)
    assert att.sqrt_controller(0.01, 200.0, 0.0, 0.01) == pytest.approx(1.0)  # |e| / dt caps 2.0
    for out in (0.5, 3.0, 10.0):
        e = att.inv_sqrt_controller(out, 2.0, 8.0)
        assert att.sqrt_controller(e, 2.0, 8.0, 0.0) == pytest.approx(out)


def test_default_parameters_are_the_firmwares():
    g = _gains()
    assert_allclose(g.kp, [0.135, 0.135, 0.18])
    assert_allclose(g.ki, [0.135, 0.135, 0.018])
    assert_allclose(g.filt_t_hz, [20, 20, 20])
    assert_allclose(g.filt_e_hz, [0, 0, 2.5])
    assert g.loop_hz == 400 and g.gyro_filter_hz == 20 and g.yaw_headroom == pytest.approx(0.2)
    # 110000 / 27000 cdeg/s^2
    assert_allclose(g.accel_max_rad_s2, np.radians([1100.0, 1100.0, 270.0]))
    assert not np.isfinite(g.rate_limit_rad_s).any()


def test_compensation_gain_is_one_over_lift_max():
    g = _gains(MOT_BAT_VOLT_MAX=12.8, MOT_BAT_VOLT_MIN=9.6, SIM_BATT_VOLTAGE=12.6, MOT_THST_EXPO=1.0)
    v = 12.6 / 12.8
    assert g.compensation_gain == pytest.approx(1.0 / (v * v))  # MOT_THST_EXPO 1: lift = v^2
    g = _gains(MOT_BAT_VOLT_MAX=12.8, MOT_BAT_VOLT_MIN=9.6, SIM_BATT_VOLTAGE=12.6)
    # the default expo 0.65: lift = v (1 - e) + e v^2 (update_lift_max_from_batt_voltage)
    assert g.compensation_gain == pytest.approx(1.0 / (v * 0.35 + 0.65 * v * v))
    assert _gains().compensation_gain == 1.0  # MOT_BAT_VOLT_MAX 0: off
    assert _gains(SIM_AIR_DENSITY_RATIO=0.8).compensation_gain == pytest.approx(1.25)


def test_rate_pid_first_steps_follow_ac_pid():
    g = _gains(ATC_RAT_YAW_FLTE=0.0)
    dt = 1 / 400
    mem = att.ac_memory()
    tgt = np.array([1.0, -0.5, 0.2])
    out, mem = att.rate_pids(tgt, np.zeros(3), g, mem, dt)
    # first update resets the filters to the input: P e + I (I after one step of e ki dt)
    assert_allclose(out, g.kp * tgt + g.ki * tgt * dt)
    out2, mem2 = att.rate_pids(tgt, np.zeros(3), g, mem, dt)
    a_d = dt / (dt + 1 / (2 * math.pi * 20))
    # the target did not move: error and derivative unchanged at 0
    assert_allclose(out2, g.kp * tgt + 2 * g.ki * tgt * dt)
    gyro = np.array([0.1, 0.0, 0.0])
    out3, _ = att.rate_pids(tgt, gyro, g, mem2, dt)
    de = -0.1 / dt
    assert out3[0] == pytest.approx(g.kp[0] * 0.9 + g.kd[0] * a_d * de + 3 * g.ki[0] * dt - g.ki[0] * dt * 0.1
                                    + g.ki[0] * dt * 0.0, rel=1e-9)


def test_integrator_holds_at_a_mixer_limit_unless_it_unwinds():
    g = _gains(ATC_RAT_YAW_FLTE=0.0)
    mem = att.ac_memory()
    _, mem = att.rate_pids(np.ones(3), np.zeros(3), g, mem, 0.0025)
    i0 = mem.pid.integrator.copy()
    from dataclasses import replace
    held = replace(mem, limit=np.array([True, True, True]))
    _, m2 = att.rate_pids(np.ones(3), np.zeros(3), g, held, 0.0025)
    assert_allclose(m2.pid.integrator, i0)  # error would grow it: held
    _, m3 = att.rate_pids(np.ones(3), 5 * np.ones(3), g, held, 0.0025)  # gyro past the target
    assert (m3.pid.integrator < i0).all()  # the error unwinds it: allowed


def test_body_rate_input_feeds_forward_and_integrates_the_target():
    g = _gains(ATC_ACCEL_R_MAX=0, ATC_ACCEL_P_MAX=0, ATC_ACCEL_Y_MAX=0)
    dt = 1 / 400
    q = np.array([1.0, 0.0, 0.0, 0.0])
    mem = att.ac_memory()
    rate = np.array([0.0, 0.0, 0.4])
    out, _, _, mem = att.input_rate_bf(rate, q, np.zeros(3), g, mem, dt)
    assert_allclose(out, rate)  # no error yet: the feed-forward alone
    for _ in range(9):  # the vehicle does not turn: the target runs ahead by rate * dt per loop
        out, tgt, _, mem = att.input_rate_bf(rate, q, np.zeros(3), g, mem, dt)
    lead = 0.4 * 9 * dt
    assert_allclose(out[2], 0.4 + 4.5 * lead, rtol=1e-6)  # ATC_ANG_YAW_P times the lead
    assert_allclose(2 * math.atan2(tgt[3], tgt[0]), lead, rtol=1e-9)


def test_accel_limit_slews_the_rate_input():
    g = _gains(ATC_ACCEL_R_MAX=36000)  # 360 deg/s^2
    dt = 1 / 400
    out, _, _, mem = att.input_rate_bf(np.array([1.0, 0, 0]), np.array([1.0, 0, 0, 0]), np.zeros(3), g,
                                       att.ac_memory(), dt)
    assert mem.ang_vel_target[0] == pytest.approx(math.radians(360) * dt)


HEXA = np.array([[-0.25, 0.5, 0.5], [-0.5, 0.0, -0.5], [-0.25, -0.5, 0.5],
                 [0.25, -0.5, -0.5], [0.5, 0.0, 0.5], [0.25, 0.5, -0.5]])


def test_mixer_adds_roll_pitch_yaw_around_the_throttle():
    g = _gains()
    frac, lim = att.mix(np.array([0.1, -0.2, 0.05]), 0.45, HEXA, g, 0.45)
    assert_allclose(frac, 0.45 + HEXA @ np.array([0.1, -0.2, 0.05]))
    assert not lim.any()


def test_mixer_limits_yaw_to_the_headroom_and_scales_saturated_roll():
    g = _gains()
    # low throttle 0.1: yaw room is 0.1 / 0.5 = 0.2 (= the 0.2 headroom floor) on the motors it lowers
    frac, lim = att.mix(np.array([0.0, 0.0, 0.6]), 0.1, HEXA, g, 0.1)
    assert lim[2] and not lim[0]
    assert_allclose(frac, 0.1 + 0.2 * HEXA[:, 2])
    # roll 3 spans 3 of range: scaled to fit [0, 1], every axis marked limited
    frac, lim = att.mix(np.array([3.0, 0.0, 0.0]), 0.5, HEXA, g, 0.5)
    assert lim.all() and frac.min() == pytest.approx(0.0) and frac.max() == pytest.approx(1.0)
    assert_allclose(frac, 0.5 + HEXA[:, 0] * 3.0 / 3.0)


def test_the_bridge_runs_arducopter_at_its_loop_rate_and_delays_its_output():
    """SCHED_LOOP_RATE 400 Hz inside the 1 kHz physics: 400 loops in 1 s of simulated time; with
    SIM_OUT_DELAY_MS 30 the mixer's outputs wait 30 ms (12 loops) before reaching the rotors."""
    from aerial_common.vehicle import load_vehicle
    from sim_bridge.autopilot.bridge import BridgeConfig, SimBridge
    from tests.conftest import VEHICLES

    cfg = BridgeConfig(load_vehicle(VEHICLES / "paper_hexa.yaml"), dialect="ardupilot", mavlink_urls=(),
                       params=(("SIM_OUT_DELAY_MS", 30.0),))
    br = SimBridge(cfg)
    ap = br.autopilot
    calls = []
    real_control = ap.control
    ap.control = lambda t, st, dt: (calls.append((t, dt)), real_control(t, st, dt))[1]
    for _ in range(250):
        br.step()
    assert len(calls) == 400 and all(dt == pytest.approx(0.0025) for _, dt in calls)
    assert len(br._out_queue) == 12  # 30 ms of outputs in flight


def test_attitude_target_telemetry_is_the_target_not_the_vehicle():
    """ArduCopter's ATTITUDE_TARGET is its attitude target (GCS_MAVLINK_Copter::
    send_attitude_target: get_attitude_target_quat, get_attitude_target_ang_vel). On the body-rate
    path the companion reads its lead over the vehicle from it; the emulator once sent the
    vehicle's own attitude there, the companion saw no lead, and the emulated loop's angle P
    fought the arm by itself (ANNB 72 / 80 mm emulated against 7.4 / 7.4 real)."""
    from aerial_common.vehicle import load_vehicle
    from sim_bridge.autopilot.ardupilot import GUIDED_NOGPS
    from sim_bridge.autopilot.bridge import BridgeConfig, SimBridge
    from sim_bridge.autopilot.land_detector import LandState
    from sim_bridge.autopilot.setpoints import AttitudeSetpoint
    from tests.conftest import VEHICLES

    br = SimBridge(BridgeConfig(load_vehicle(VEHICLES / "paper_hexa.yaml"), dialect="ardupilot", mavlink_urls=()))
    ap = br.autopilot
    ap._arm_now()
    ap.land = LandState(airborne=True, landed_since_s=None)
    ap._enter(GUIDED_NOGPS)
    ap.params.set("GUID_OPTIONS", 8)
    ap.params.set("ATC_ACCEL_Y_MAX", 0.0)  # no slew of the rate input (as the bench's .parm)
    st = br.state  # the vehicle held still at yaw 0
    ap.setpoint = AttitudeSetpoint(0.0, None, np.array([0.0, 0.0, 0.4]), 0.45)
    for _ in range(40):  # 0.1 s of main loops
        ap.control(0.0, st, 0.0025)
    yaw_target = 2 * math.atan2(ap.last_q_sp[3], ap.last_q_sp[0])
    assert yaw_target == pytest.approx(0.4 * 39 * 0.0025, rel=1e-6)  # integrated, one loop behind
    assert_allclose(ap.last_rates_sp, [0.0, 0.0, 0.4])
    msg = br._telemetry("ATTITUDE_TARGET")
    assert_allclose(msg.q, ap.last_q_sp, atol=1e-7)
    assert msg.body_yaw_rate == pytest.approx(0.4)


@pytest.mark.parametrize("spin_min,spin_max,expo", [(0.15, 0.95, 0.65), (0.0, 1.0, 1.0), (0.1, 0.9, 0.0), (0.15, 0.95, -0.3)])
def test_the_thrust_curve_puts_each_demand_on_the_output_its_polynomial_says(spin_min, spin_max, expo):
    # the output x of thrust_to_actuator solves (1 - e) x + e x^2 = t (AP_Motors_Thrust_Linearization.cpp)
    g = _gains(MOT_SPIN_MIN=spin_min, MOT_SPIN_MAX=spin_max, MOT_THST_EXPO=expo)
    t = np.linspace(0.0, 1.0, 11)
    a = att.thrust_to_actuator(t, g)
    x = (a - spin_min) / (spin_max - spin_min)
    assert_allclose((1.0 - expo) * x + expo * x * x, t, atol=1e-12)
    assert a[0] == pytest.approx(spin_min) and a[-1] == pytest.approx(spin_max)


def test_on_the_default_curve_the_bench_rotor_gets_its_thrust_within_three_per_cent():
    # the bench's rotor (thrust = output^2 of full) through the firmware's default curve: the
    # thrust over the thrust at spin_max tracks the demand (the curve is the rotor's, fitted)
    g = _gains(MOT_SPIN_MIN=0.15, MOT_SPIN_MAX=0.95, MOT_THST_EXPO=0.65)
    t = np.linspace(0.0, 1.0, 101)
    got = att.rotor_thrust_fraction(att.thrust_to_actuator(t, g)) / 0.95 ** 2
    assert np.abs(got - t).max() < 0.03
    # the curve the emulator flew before (spin 0..1, expo 1) gives the demand exactly
    g1 = _gains(MOT_SPIN_MIN=0.0, MOT_SPIN_MAX=1.0, MOT_THST_EXPO=1.0)
    assert_allclose(att.rotor_thrust_fraction(att.thrust_to_actuator(t, g1)), t, atol=1e-12)


def test_battery_compensation_lifts_the_demand_and_scales_the_output_back():
    # with the scaling on, the rotor's thrust is t / v^2 (on the bench rotor's own curve, lift_max
    # cancels the gain)
    g = _gains(MOT_BAT_VOLT_MAX=12.8, MOT_BAT_VOLT_MIN=9.6, SIM_BATT_VOLTAGE=12.6, MOT_THST_EXPO=1.0,
               MOT_SPIN_MIN=0.0, MOT_SPIN_MAX=1.0)
    v = 12.6 / 12.8
    t = np.array([0.2, 0.45, 0.7])
    thrust = att.rotor_thrust_fraction(att.thrust_to_actuator(t * g.compensation_gain, g))
    assert_allclose(thrust, t / v ** 2, rtol=1e-12)


@pytest.mark.parametrize("expo", [0.65, 1.0, 0.0, -0.3])
def test_actuator_to_thrust_inverts_the_curve(expo):
    # remove_thrust_curve_and_volt_scaling undoes apply_thrust_curve_and_volt_scaling
    g = _gains(MOT_THST_EXPO=expo, MOT_BAT_VOLT_MAX=12.8, MOT_BAT_VOLT_MIN=9.6, SIM_BATT_VOLTAGE=12.2)
    for t in (0.05, 0.3, 0.5, 0.9):
        a = float(att.thrust_to_actuator(np.array([t]), g)[0])
        assert att.actuator_to_thrust(a, g) == pytest.approx(t, abs=1e-9)
    assert att.actuator_to_thrust(g.spin_min, g) == pytest.approx(0.0, abs=1e-12)
    assert att.actuator_to_thrust(1.0, g) <= 1.0
