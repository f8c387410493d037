"""sim_bridge/plant/build.py: a built vehicle, against the YAML read raw and mechanics by hand."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from numpy.testing import assert_allclose

from aerial_common.arm_types import ArmJointState
from aerial_common.vehicle import load_vehicle
from aerial_common.yamlio import ConfigError
from sim_bridge.physics.core import PhysicsConfig, PhysicsCore
from sim_bridge.plant.build import hover_margin, load_build
from sim_bridge.plant.disturbances import Disturbances, StepForce
from sim_bridge.plant.multibody import RigidState, accelerations, build_truth_model
from sim_bridge.plant.plant import PlantInputs, PlantParams, WrenchCommand, plant_step
from sim_bridge.plant.rotors import rotor_geometry, rotor_wrench_frd

ROOT = Path(__file__).resolve().parents[3]
BUILDS = sorted((ROOT / "configs/builds").glob("*.yaml"))


def test_every_shipped_build_names_its_vehicle_and_keeps_the_thrust_to_lift_its_payload():
    assert len(BUILDS) >= 6
    for path in BUILDS:
        b = load_build(path)
        raw = yaml.safe_load(path.read_text())
        assert b.nominal_vehicle == (path.parent / raw["nominal_vehicle"]).resolve()
        assert hover_margin(b, t_s=300.0) > 1.4, path  # five minutes of sag still leave authority


def test_the_plant_vehicle_is_the_nominal_file_scaled_as_the_build_says():
    path = ROOT / "configs/builds/paper_quad_heavy.yaml"
    raw = yaml.safe_load(path.read_text())
    nom = yaml.safe_load((ROOT / "configs/vehicles/paper_quad.yaml").read_text())
    v = load_build(path).vehicle
    assert v.uav.mass_kg == pytest.approx(nom["uav"]["mass_kg"] * raw["uav"]["mass_scale"])
    J0, s = np.array(nom["uav"]["inertia_kgm2"]), np.array(raw["uav"]["inertia_scale"])
    assert_allclose(np.diag(v.uav.inertia_frd_kgm2), np.diag(J0) * s)
    assert v.rotors.max_speed_rad_s == pytest.approx(nom["rotors"]["max_speed_rad_s"] * raw["rotors"]["max_speed_scale"])
    assert v.rotors.time_constant_s == raw["rotors"]["time_constant_s"]
    for lk, lk0, ms, off in zip(v.arm.links, nom["arm"]["links"], raw["arm"]["link_mass_scale"],
                                raw["arm"]["link_com_offset_m"], strict=True):
        assert lk.mass_kg == pytest.approx(lk0["mass_kg"] * ms)
        assert_allclose(lk.com_link_m, np.array(lk0["com_m"]) + off)


def test_each_rotor_pushes_its_own_share_and_the_wrench_is_the_sum_of_r_cross_f():
    b = load_build(ROOT / "configs/builds/paper_hexa_workshop.yaml")
    rp = b.vehicle.rotors
    geom = rotor_geometry(rp, b.rotor_thrust_scale, b.rotor_torque_scale)
    w = np.linspace(500.0, 800.0, 6)
    L = rp.arm_length_m
    force, torque = np.zeros(3), np.zeros(3)
    for i, az in enumerate((30, 90, 150, 210, 270, 330)):  # hexa_x azimuths, spins +1 -1 ...
        r = L * np.array((math.cos(math.radians(az)), math.sin(math.radians(az)), 0.0))
        f = np.array((0.0, 0.0, -rp.thrust_coeff_n_per_rad2_s2 * b.rotor_thrust_scale[i] * w[i] ** 2))
        force += f
        torque += np.cross(r, f) + np.array((0, 0, (-1) ** i * rp.torque_coeff_nm_per_rad2_s2
                                             * b.rotor_torque_scale[i] * w[i] ** 2))
    assert_allclose(rotor_wrench_frd(geom, w), np.concatenate((force, torque)), rtol=1e-12)
    with pytest.raises(ValueError, match="6 rotors"):
        rotor_geometry(rp, (1.0,) * 4, None)


def test_a_centroid_off_o_is_a_weight_torque_and_the_mount_wrench_keeps_its_lever():
    v = load_vehicle(ROOT / "configs/vehicles/paper_quad.yaml")
    c = (0.01, -0.02, 0.03)
    tm0, tm = build_truth_model(v), build_truth_model(v, uav_cog_frd_m=c)
    # the whole vehicle's centroid moves by m_b c / m (Pinocchio's own centre of mass)
    q = np.concatenate((np.zeros(3), (0, 0, 0, 1), np.zeros(4)))
    shift = pin.centerOfMass(tm.model, tm.data, q) - pin.centerOfMass(tm0.model, tm0.data, q)
    assert_allclose(shift, v.uav.mass_kg * np.array(c) / tm.mass_total_kg, atol=1e-12)
    # the mount wrench of a moving body agrees with Pinocchio's joint-1 force (RNEA), a separate path
    rng = np.random.default_rng(5)
    quat = rng.normal(size=4)
    s = RigidState.make(rng.normal(size=3), quat, rng.normal(size=3), rng.normal(size=3), rng.normal(size=4),
                        rng.normal(size=4))
    acc = accelerations(tm, s, rng.normal(size=6), ddq_prescribed=rng.normal(size=4))
    pin.rnea(tm.model, tm.data, s.q_pin, s.v_pin, acc.dv)
    j1 = tm.arm_joint_ids[0]
    on_arm = tm.data.liMi[j1].act(tm.data.f[j1])  # what the body applies to link 1, moved to o
    assert_allclose(acc.mount_force_frd_n, -on_arm.linear, atol=1e-9)
    assert_allclose(acc.mount_torque_frd_nm, -on_arm.angular, atol=1e-9)


def test_drag_is_a_force_against_the_body_airspeed():
    b = load_build(ROOT / "configs/builds/paper_quad_workshop.yaml")
    q = np.array([0.0, 0.0, -math.pi / 2, 0.0])
    quat = np.array([math.cos(0.2), 0.05, -0.03, math.sin(0.2)])
    st0 = RigidState.make((0, 0, -1), quat, (1.5, -0.8, 0.3), (0.1, 0.0, -0.2), q, np.zeros(4))
    from sim_bridge.plant.plant import PlantState

    state = PlantState(0.0, st0, np.zeros(4), None, 0.0)
    drag = np.array(b.drag_frd_n_per_m_s)
    f_ned = st0.R_frd2ned @ (-drag * st0.vel_frd_m_s)  # the same force, as a disturbance in NED
    cmd = PlantInputs(WrenchCommand(30.0, np.array((0.01, 0.0, 0.0))), ArmJointState.still(q))
    with_drag = plant_step(state, cmd, PlantParams(b.vehicle, drag_frd_n_per_m_s=b.drag_frd_n_per_m_s), 1e-3)
    as_force = plant_step(state, cmd, PlantParams(b.vehicle, disturbances=Disturbances(
        steps=(StepForce(tuple(f_ned), 0.0),))), 1e-3)
    assert_allclose(with_drag.rigid.v_pin, as_force.rigid.v_pin, atol=1e-12)
    assert not np.allclose(with_drag.rigid.v_pin, plant_step(state, cmd, PlantParams(b.vehicle), 1e-3).rigid.v_pin)


def test_the_battery_sags_and_the_payload_waits_for_the_mission_clock():
    b = load_build(ROOT / "configs/builds/paper_quad_workshop_grasp.yaml")
    raw = yaml.safe_load((ROOT / "configs/builds/paper_quad_workshop_grasp.yaml").read_text())
    assert b.speed_scale(120.0) == pytest.approx(1.0 - 2.0 * raw["battery"]["speed_sag_per_min"])
    core = PhysicsCore(PhysicsConfig(b.vehicle, "px4", ground=False, build=b))
    grasp = raw["payload"]["grasp_at_mission_s"]
    assert core.plant.disturbances.payload_kg(grasp - 0.01) == 0.0
    assert core.plant.disturbances.payload_kg(grasp) == raw["payload"]["mass_kg"]
    core.start_mission(math.inf)  # `--faults-start signal`: not until the mission starts
    assert core.plant.disturbances.payload_kg(1e6) == 0.0
    core.start_mission(40.0)
    assert core.plant.disturbances.payload_kg(40.0 + grasp - 0.01) == 0.0
    assert core.plant.disturbances.payload_kg(40.0 + grasp) == raw["payload"]["mass_kg"]
    # the rotors' top speed follows the sag: full throttle a minute in
    core.state = type(core.state)(60.0, core.state.rigid, core.state.rotor_speed_rad_s, None, 0.0)
    core.step(np.ones(4), 1e-3)
    cmd_speed = b.vehicle.rotors.max_speed_rad_s * b.speed_scale(60.0)
    lag = 1.0 - math.exp(-1e-3 / b.vehicle.rotors.time_constant_s)
    assert_allclose(core.state.rotor_speed_rad_s, lag * cmd_speed, rtol=1e-9)


@pytest.mark.parametrize("old,new,words", [
    ("thrust_scale: [1.03, 0.97, 1.01, 0.98]", "thrust_scale: [1.03, 0.97, 1.01]", ("rotors.thrust_scale", "4 entries")),
    ("mass_scale: 1.07", "mass_scale: 3.0", ("uav.mass_scale", "<= 2.0")),
    ("nominal_vehicle: ../vehicles/paper_quad.yaml", "nominal_vehicle: ../vehicles/nope.yaml", ("nominal_vehicle", "not found")),
    ("drag:\n", "drag:\n  quadratic: 1\n", ("drag.quadratic", "unknown key")),
    ("cog_offset_frd_m: [0.008, -0.004, 0.015]", "cog_offset_frd_m: [0.08, -0.004, 0.015]", ("uav.cog_offset_frd_m", "5 cm")),
])
def test_a_bad_build_is_refused_by_key(tmp_path, old, new, words):
    text = (ROOT / "configs/builds/paper_quad_workshop.yaml").read_text()
    assert old in text
    p = tmp_path / "builds" / "bad.yaml"
    p.parent.mkdir()
    (tmp_path / "vehicles").mkdir()
    (tmp_path / "vehicles/paper_quad.yaml").write_text((ROOT / "configs/vehicles/paper_quad.yaml").read_text())
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as e:
        load_build(p)
    for w in words:
        assert w in str(e.value)
