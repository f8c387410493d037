"""The control cycle as a pure function (companion/control_cycle.py): no I/O, no mutation of
its inputs, the same answer for the same inputs; and what it answers makes physical sense on
its own, with no autopilot or link: hover thrust at the hover state, a body rate that turns the
vehicle towards a displaced reference, learning held on the ground."""

import copy
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from aerial_common.measurements import JointMeasurement, VehicleMeasurement
from companion.app_config import load_companion_config
from companion.control.controller import Controller
from companion.control.setpoint import HoverThrustEstimate, RateLoopModel, RateLoopState
from companion.control.torque_id import TorqueIdMemory
from companion.control.types import ControllerFault, Reference
from companion.control_cycle import CycleInputs, CycleMemory, CycleParams, control_cycle
from companion.estimation.estimator import estimator_initial_memory
from companion.model.arm import build_vehicle_model
from companion.supervisor import Supervisor
from tests.conftest import ROOT

G = 9.81


def _setup(setpoint_mode="rates"):
    cfg = load_companion_config(ROOT / "configs/companion/sitl_px4.yaml")
    if setpoint_mode != "rates":
        import dataclasses

        cfg = dataclasses.replace(cfg, setpoint_mode=setpoint_mode)
    model = build_vehicle_model(cfg.vehicle)
    sup = Supervisor({n: Controller(n, prm, model) for n, prm in cfg.controllers.items()}, cfg.safety)
    # a PX4-like rate loop: P 0.15, I 0.2, K 1, 10 N m per unit torque
    rm = RateLoopModel(np.full(3, 0.15), np.full(3, 0.2), np.ones(3), np.full(3, 0.3), np.full(3, 10.0),
                       np.radians([220.0, 220.0, 200.0]))
    m, rot = model.mass_total_kg, cfg.vehicle.rotors
    hover0 = m * G / (rot.count * rot.max_thrust_per_rotor_n)
    mem = CycleMemory(estimator_initial_memory(cfg.vehicle.arm.n_joints), sup.initial("annb"),
                      HoverThrustEstimate(hover0, hover0), TorqueIdMemory.initial(cfg.torque_id), RateLoopState.zero())
    return cfg, sup, mem, CycleParams(cfg, rm, np.full(3, 4.5), m, G), hover0


def _inputs(ref_x=0.0, airborne=True):
    meas = VehicleMeasurement(10.0, np.array([0.0, 0.0, -1.0]), np.zeros(3), np.zeros(3), np.zeros(3),
                              np.array([0.0, 0.0, -G]))
    q0 = np.array([0.0, -0.002, -1.545, 0.0])  # the paper mission's start pose
    ref = Reference(np.array([ref_x, 0.0, -1.0]), np.zeros(3), np.zeros(3), 0.0, 0.0)
    return CycleInputs(meas, JointMeasurement(10.0, q0, np.zeros(4)), ref, 0.004, airborne, airborne, airborne)


def test_the_cycle_is_pure():
    cfg, sup, mem, p, _ = _setup()
    inp = _inputs(ref_x=0.1)
    before = copy.deepcopy((inp.meas.pos_ned_m, inp.joints.q_rad, mem.hover.hover_norm, mem.torque_id.gain))
    a, mem_a = control_cycle(inp, sup, mem, p)
    b, mem_b = control_cycle(inp, sup, mem, p)
    assert_array_equal(a.rates_sp_frd_rad_s, b.rates_sp_frd_rad_s)
    assert a.thrust_norm == b.thrust_norm and a.events == b.events
    assert_array_equal(mem_a.rate_loop.integ, mem_b.rate_loop.integ)
    # nothing it was given changed; the memory it returns is new
    assert_array_equal(inp.meas.pos_ned_m, before[0])
    assert_array_equal(inp.joints.q_rad, before[1])
    assert mem.hover.hover_norm == before[2]
    assert_array_equal(mem.torque_id.gain, before[3])
    assert mem_a is not mem and mem_a.supervised is not mem.supervised


def test_at_the_hover_state_it_asks_hover_thrust_and_no_rates():
    _, sup, mem, p, hover0 = _setup()
    res, _ = control_cycle(_inputs(), sup, mem, p)
    assert res.mode == "rates" and res.q_sp_wxyz is None and res.saturation == 0
    assert res.thrust_norm == pytest.approx(hover0, rel=0.05)
    # the arm's weight is fed forward as torque: the rates stay small
    assert np.abs(res.rates_sp_frd_rad_s).max() < 0.5


def test_a_reference_ahead_pitches_the_nose_down():
    """NED / FRD: a reference 0.2 m north (ahead, at zero heading) needs a forward force, so a
    nose-down pitch: a desired pitch below the hover answer's, and a nose-down torque."""
    _, sup, mem, p, _ = _setup()
    hov, _ = control_cycle(_inputs(0.0), sup, mem, p)
    # a few cycles, so the command filter on the desired attitude moves
    m, inp = mem, _inputs(0.2)
    for _ in range(25):
        fwd, m = control_cycle(inp, sup, m, p)
    assert fwd.output.rpy_desired_rad[1] < hov.output.rpy_desired_rad[1] - 1e-3
    assert fwd.output.torque_frd_nm[1] < hov.output.torque_frd_nm[1]


def test_on_the_ground_the_firmware_integrator_model_and_identification_hold():
    _, sup, mem, p, _ = _setup()
    res, nxt = control_cycle(_inputs(0.2, airborne=False), sup, mem, p)
    assert_array_equal(nxt.rate_loop.integ, mem.rate_loop.integ)  # the firmware does not integrate
    assert_array_equal(res.realised_frd_nm, np.zeros(3))  # no identification before lift-off
    assert nxt.hover.hover_norm == mem.hover.hover_norm


def test_the_attitude_setpoint_path_and_a_non_finite_state():
    _, sup, mem, p, _ = _setup("attitude")
    res, _ = control_cycle(_inputs(), sup, mem, p)
    assert res.mode == "attitude"
    assert_allclose(np.linalg.norm(res.q_sp_wxyz), 1.0, atol=1e-12)
    bad = _inputs()
    bad = CycleInputs(VehicleMeasurement(10.0, np.array([math.nan, 0.0, -1.0]), np.zeros(3), np.zeros(3),
                                         np.zeros(3), np.array([0.0, 0.0, -G])),
                      bad.joints, bad.ref, bad.dt_s, True, True, True)
    with pytest.raises(ControllerFault, match="non-finite"):
        control_cycle(bad, sup, mem, p)


def _on_ground_climb_inputs(ref_up_m: float):
    inp = _inputs(0.2, airborne=False)
    ref = Reference(np.array([0.2, 0.0, -1.0 - ref_up_m]), np.zeros(3), np.zeros(3), 0.0, 0.0)
    return CycleInputs(inp.meas, inp.joints, ref, inp.dt_s, False, False, False)


def test_on_the_ground_only_the_vertical_channel_learns_and_only_when_told_to_climb():
    _, sup, mem, p, _ = _setup()
    m = mem
    for _ in range(50):
        _, m = control_cycle(_on_ground_climb_inputs(0.3), sup, m, p)
    W0, W = mem.supervised.mem.W, m.supervised.mem.W
    assert np.abs(W[2] - W0[2]).max() > 0  # z learned the thrust the ground still carries
    assert_array_equal(np.delete(W, 2, axis=0), np.delete(W0, 2, axis=0))  # x, y, attitude held
    m = mem
    for _ in range(50):  # the reference at the vehicle (within the margin): all held
        _, m = control_cycle(_on_ground_climb_inputs(0.01), sup, m, p)
    assert_array_equal(m.supervised.mem.W, W0)


def test_the_pid_held_on_the_ground_keeps_its_vertical_integrator_when_climbing():
    from companion.control.pid import PidMemory

    _, sup, _, _, _ = _setup()
    pid = sup.controllers["pid"]
    z = np.zeros(3)
    before = PidMemory(z, z, z, z, z, z, True)
    after = PidMemory(np.array([0.1, 0.2, 0.3]), np.array([0.4, 0.5, 0.6]), z, z, z, z, True)
    assert_array_equal(pid.held(before, after).i_vel, z)
    climb = pid.held(before, after, climbing=True)
    assert_array_equal(climb.i_vel, [0.0, 0.0, 0.3])
    assert_array_equal(climb.i_rate, z)  # the rate integrators stay held
