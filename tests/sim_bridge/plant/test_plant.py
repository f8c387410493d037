"""Truth plant: checked against closed-form mechanics and against the companion's independent
exact coupling model (separate code path: RNEA on companion.model's own Pinocchio model)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aerial_common.frames import R_from_quat_wxyz, rpy_from_R
from companion.model import ArmJointState, UavMotion, build_vehicle_model, coupling_wrench_exact
from sim_bridge.plant.disturbances import Disturbances, PayloadGrasp, StepForce
from sim_bridge.plant.multibody import RigidState, accelerations, build_truth_model
from sim_bridge.plant.plant import (
    PlantInputs,
    PlantParams,
    RotorCommand,
    WrenchCommand,
    initial_state,
    plant_step,
)
from sim_bridge.plant.rotors import mix, rotor_geometry, rotor_wrench_frd


def _random_state(rng):
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    return RigidState.make(rng.normal(size=3), quat, rng.normal(size=3), rng.normal(size=3),
                      rng.normal(size=4), rng.normal(size=4))


def test_mount_torque_equals_independent_exact_coupling(hexa_vehicle):
    tm = build_truth_model(hexa_vehicle)
    model = build_vehicle_model(hexa_vehicle)
    rng = np.random.default_rng(3)
    for _ in range(20):
        s = _random_state(rng)
        ddq = rng.normal(size=4)
        acc = accelerations(tm, s, rng.normal(size=6), ddq_prescribed=ddq)
        rpy = rpy_from_R(R_from_quat_wxyz(s.quat_wxyz))
        uav = UavMotion(rpy, s.vel_frd_m_s, s.rates_frd_rad_s, acc.acc_frd_m_s2, acc.ang_acc_frd_rad_s2)
        w = coupling_wrench_exact(model, uav, ArmJointState(s.q_rad, s.dq_rad_s, ddq))
        assert_allclose(acc.mount_torque_frd_nm, w.torque_frd_nm, atol=1e-9)


def test_free_fall_and_still_arm_hover(hexa_vehicle):
    p = PlantParams(hexa_vehicle)
    st = initial_state(p, [0, 0, 0], 0.0, [0.0, 0.0, 0.0, 0.0])
    still = ArmJointState.still(np.zeros(4))
    zero = WrenchCommand(0.0, np.zeros(3))
    for _ in range(1000):  # 1 s of free fall
        st = plant_step(st, PlantInputs(zero, still), p, 1e-3)
    # semi-implicit Euler: z = g dt^2 n (n+1)/2 ; closed form 0.5 g t^2 = 4.905 m
    assert_allclose(st.rigid.pos_ned_m[2], 0.5 * 9.81 * 1.0**2, rtol=2e-3)
    assert_allclose(st.rigid.rates_frd_rad_s, 0.0, atol=1e-12)  # gravity exerts no torque


def test_known_torque_gives_expected_angular_acceleration(hexa_vehicle):
    """A known torque on the hovering vehicle: the UAV body obeys J_b dw = tau + tau_dis with
    tau_dis the mount torque, and for a still arm that torque is the paper form's at the
    realised accelerations (exact for a still arm)."""
    p = PlantParams(hexa_vehicle)
    q = np.array([0.0, 0.0, -math.pi / 2, 0.0])
    st = initial_state(p, [0, 0, -1], 0.0, q)
    m_s = p.model(0.0).mass_total_kg
    tau = np.array([0.05, -0.02, 0.01])
    st = plant_step(st, PlantInputs(WrenchCommand(m_s * 9.81, tau), ArmJointState.still(q)), p, 1e-3)
    model = build_vehicle_model(hexa_vehicle)
    dw = st.last.ang_acc_frd_rad_s2
    assert_allclose(model.J_b_kgm2 @ dw, tau + st.last.mount_torque_frd_nm, atol=1e-10)
    # and tau_dis matches the paper form for a still arm at the realised accelerations
    from companion.model import coupling_wrench_paper
    uav = UavMotion(np.zeros(3), np.zeros(3), np.zeros(3), st.last.acc_frd_m_s2, dw)
    w = coupling_wrench_paper(model, uav, ArmJointState.still(q))
    assert_allclose(st.last.mount_torque_frd_nm, w.torque_frd_nm, atol=1e-9)


def test_payload_changes_plant_mass_and_step_force(hexa_vehicle):
    dist = Disturbances(steps=(StepForce((0.0, 0.0, 3.75), 0.5),),
                        payloads=(PayloadGrasp(0.375, 0.2),))
    p = PlantParams(hexa_vehicle, disturbances=dist)
    assert_allclose(p.model(0.375).mass_total_kg - p.model(0.0).mass_total_kg, 0.375)
    q = np.zeros(4)
    st = initial_state(p, [0, 0, -1], 0.0, q)
    m0 = p.model(0.0).mass_total_kg
    cmd = PlantInputs(WrenchCommand(m0 * 9.81, np.zeros(3)), ArmJointState.still(q))
    import pinocchio as pin
    checked = 0
    for _ in range(700):
        prev = st
        st = plant_step(st, cmd, p, 1e-3)
        if round(prev.t_s, 3) in (0.1, 0.4, 0.6):
            # Newton for the whole system: m_total a_com = thrust + weight + external force
            tm = p.model(st.payload_kg)
            pin.centerOfMass(tm.model, tm.data, prev.rigid.pin_q(), prev.rigid.pin_v(), st.last.dv)
            R = R_from_quat_wxyz(prev.rigid.quat_wxyz)
            f_expected = R @ np.array([0, 0, -m0 * 9.81]) + np.array([0, 0, tm.mass_total_kg * 9.81])
            f_expected = f_expected + st.ext_force_ned_n
            assert_allclose(tm.mass_total_kg * tm.data.acom[0], f_expected, atol=1e-9)
            checked += 1
    assert checked == 3
    assert_allclose(st.ext_force_ned_n, [0, 0, 3.75])
    assert st.payload_kg == 0.375


@pytest.mark.parametrize("path", ["hexa_path", "quad_path"])
def test_rotor_allocation_signs_and_mix_roundtrip(path, request):
    from aerial_common.vehicle import load_vehicle
    veh = load_vehicle(request.getfixturevalue(path))
    g = rotor_geometry(veh.rotors)
    hover = np.full(g.count, 600.0)
    base = rotor_wrench_frd(g, hover)
    assert base[2] < 0 and abs(base[3]) < 1e-12 and abs(base[4]) < 1e-12 and abs(base[5]) < 1e-9
    for i in range(g.count):
        w = hover.copy()
        w[i] += 50.0
        d = rotor_wrench_frd(g, w) - base
        x, y = g.positions_frd_m[i, :2]
        assert np.sign(d[3]) == -np.sign(y)  # rotor on the right lifts the right: roll left (-)
        if abs(x) > 1e-9:
            assert np.sign(d[4]) == np.sign(x)  # rotor in front lifts the nose: pitch up (+)
        assert np.sign(d[5]) == g.spin[i]
    thrust, tau = 30.0, np.array([0.2, -0.1, 0.05])
    wr = rotor_wrench_frd(g, mix(g, thrust, tau))
    assert_allclose(wr[2:], [-thrust, *tau], atol=1e-9)


def test_rotor_lag_first_order(hexa_vehicle):
    p = PlantParams(hexa_vehicle, actuator_mode="rotors")
    st = initial_state(p, [0, 0, -1], 0.0, np.zeros(4))
    w0 = st.rotor_speed_rad_s.copy()
    cmd = RotorCommand(w0 + 100.0)
    still = ArmJointState.still(np.zeros(4))
    tau = hexa_vehicle.rotors.time_constant_s
    n = int(round(tau / 1e-3))
    for _ in range(n):
        st = plant_step(st, PlantInputs(cmd, still), p, 1e-3)
    assert_allclose(st.rotor_speed_rad_s - w0, 100.0 * (1 - math.exp(-1.0)), rtol=1e-6)


def test_the_ground_levels_a_tipped_body_at_a_rate_the_gyro_sees(hexa_vehicle):
    # a body tipped 0.05 / -0.03 rad on flat ground with the rotors off settles level; the body
    # rates it turns at, integrated as a gyro's are, give the rotation the attitude made (a snap
    # to level would leave the gyro at zero and an estimator's attitude off by the tilt)
    from dataclasses import replace

    from aerial_common.frames import quat_wxyz_from_rpy
    from sim_bridge.plant.plant import GROUND_SETTLE_S

    p = PlantParams(hexa_vehicle, ground_z_ned_m=0.0)
    st = initial_state(p, [0, 0, 0], 0.3, [0.0, 0.0, 0.0, 0.0])
    tilted = RigidState.make([0, 0, 0], quat_wxyz_from_rpy(np.array([0.05, -0.03, 0.3])), np.zeros(3),
                             np.zeros(3), np.zeros(4), np.zeros(4))
    st = replace(st, rigid=tilted)
    still = ArmJointState.still(np.zeros(4))
    zero = WrenchCommand(0.0, np.zeros(3))
    R_gyro = R_from_quat_wxyz(tilted.quat_wxyz)
    dt = 1e-3
    for _ in range(int(10 * GROUND_SETTLE_S / dt)):
        st = plant_step(st, PlantInputs(zero, still), p, dt)
        w = st.rigid.rates_frd_rad_s
        th = float(np.linalg.norm(w)) * dt
        if th > 0:  # Rodrigues: the rotation of one gyro sample over its interval
            k = w / np.linalg.norm(w)
            K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            R_gyro = R_gyro @ (np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K)
    rpy = rpy_from_R(R_from_quat_wxyz(st.rigid.quat_wxyz))
    assert_allclose(rpy[:2], 0.0, atol=5e-5)  # level after ten time constants
    assert rpy[2] == pytest.approx(0.3, abs=1e-3)  # the heading kept, to the tilt's coupling
    assert_allclose(st.rigid.pos_ned_m[2], 0.0, atol=1e-12)
    assert_allclose(rpy_from_R(R_gyro)[:2], rpy[:2], atol=0.05 * 0.05)  # the gyro saw 95 % of it
