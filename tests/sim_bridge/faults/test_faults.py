"""Fault schedules: loading and its errors, the MAVLink impairment's statistics, the injector's
effect on the bus, the IMU, the rotors and the plant."""

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aerial_common.measurements import VehicleMeasurement
from aerial_common.vehicle import load_vehicle
from aerial_common.yamlio import ConfigError
from arm_driver import protocol as P
from sim_bridge.armed_plant import step_with_arm
from sim_bridge.dxl.bus import VirtualDxlBus
from sim_bridge.faults.injector import FaultInjector
from sim_bridge.faults.link import LinkImpairment
from sim_bridge.faults.schedule import load_faults
from sim_bridge.physics.core import PhysicsConfig, PhysicsCore
from sim_bridge.plant.plant import PlantParams, initial_state

ROOT = Path(__file__).resolve().parents[3]
HEXA = ROOT / "configs/vehicles/paper_hexa.yaml"


def _sched(tmp_path, body: str):
    p = tmp_path / "f.yaml"
    p.write_text(body)
    return load_faults(p)


def test_every_shipped_fault_file_loads():
    files = sorted((ROOT / "configs/faults").glob("*.yaml"))
    assert len(files) >= 13
    for f in files:
        s = load_faults(f)
        assert s.faults and s.name == f.stem


@pytest.mark.parametrize("body,key,why", [
    ("name: x\nfaults:\n  - {kind: mavlink_lost, start_s: 1}\n", "kind", "not one of"),
    ("name: x\nfaults:\n  - {kind: mavlink_loss, start_s: 1}\n", "percent", "missing"),
    ("name: x\nfaults:\n  - {kind: mavlink_loss, start_s: 1, percent: 120}\n", "percent", "<= 100"),
    ("name: x\nfaults:\n  - {kind: wind_gust, start_s: 1, peak_ned_m_s: [1, 0, 0]}\n", "faults[0]", "duration_s"),
    ("name: x\nfaults:\n  - {kind: dxl_drop, start_s: 1, percent: 5, direction: to_vehicle}\n", "direction", "MAVLink"),
    ("name: x\nfaults:\n  - {kind: dxl_silent, start_s: 1, ids: [300]}\n", "ids", "Dynamixel IDs"),
    ("name: x\nfaults:\n  - {kind: rotor_loss, start_s: 1, rotor: 1, thrust_fraction: 1.5}\n", "thrust_fraction", "[0, 1]"),
    ("name: x\nfaults:\n  - {kind: mavlink_outage, start_s: 1, duration: 2}\n", "duration", "unknown key"),
    ("name: x\nfaults:\n  - {kind: dxl_hardware_error, start_s: 1, ids: [12], error: melted}\n", "error", "overload"),
    ("name: x\nfaults:\n  - {kind: dxl_drop, start_s: 1, percent: 5, missed_replies: 2}\n", "missed_replies",
     "only dxl_silent"),
    ("name: x\nfaults:\n  - {kind: dxl_silent, start_s: 1, ids: [11], missed_replies: 0}\n", "missed_replies", ">= 1"),
    ("name: x\nfaults:\n  - {kind: dxl_silent, start_s: 1, duration_s: 1, ids: [11], missed_replies: 1}\n",
     "duration_s", "not both"),
])
def test_bad_fault_files_name_the_key_and_line(tmp_path, body, key, why):
    with pytest.raises(ConfigError) as ei:
        _sched(tmp_path, body)
    msg = str(ei.value)
    assert key in msg and why in msg and ":3:" in msg, msg


def test_link_impairment_statistics(tmp_path):
    s = _sched(tmp_path, """name: x
seed: 3
faults:
  - {kind: mavlink_loss, start_s: 1.0, duration_s: 1.0, percent: 20, direction: to_vehicle}
  - {kind: mavlink_delay, start_s: 3.0, duration_s: 1.0, delay_s: 0.004, jitter_s: 0.002}
  - {kind: mavlink_duplicate, start_s: 5.0, duration_s: 1.0, percent: 30}
  - {kind: mavlink_outage, start_s: 7.0, duration_s: 1.0}
""")
    li = LinkImpairment(s, 0.004)
    n = 20000
    assert li.decide(0.5, "to_vehicle") == [0.0]  # before anything: delivered now
    drops = sum(not li.decide(1.5, "to_vehicle") for _ in range(n))
    assert abs(drops / n - 0.2) < 4 * math.sqrt(0.2 * 0.8 / n)  # binomial, 4 sigma
    assert all(li.decide(1.5, "from_vehicle") == [0.0] for _ in range(100))  # one direction only
    d = [li.decide(3.5, "from_vehicle")[0] for _ in range(2000)]
    assert 0.004 <= min(d) and max(d) <= 0.006 and abs(np.mean(d) - 0.005) < 1e-4
    dup = sum(len(li.decide(5.5, "to_vehicle")) == 2 for _ in range(n))
    assert abs(dup / n - 0.3) < 4 * math.sqrt(0.3 * 0.7 / n)
    assert li.outage(7.5) and not li.outage(8.0)
    assert li.decide(7.5, "to_vehicle") == [] and li.decide(7.5, "from_vehicle") == []


def test_injector_bus_imu_rotors_and_plant(tmp_path):
    s = _sched(tmp_path, """name: x
faults:
  - {kind: dxl_silent, start_s: 1.0, duration_s: 1.0, ids: [13]}
  - {kind: dxl_hardware_error, start_s: 2.0, ids: [12], error: overload}
  - {kind: imu_bias_step, start_s: 1.0, gyro_bias_rad_s: [0.1, 0, 0], accel_bias_m_s2: [0, 0, 0.5]}
  - {kind: rotor_loss, start_s: 1.0, rotor: 2, thrust_fraction: 0.64}
  - {kind: payload_mismatch, start_s: 1.0, mass_kg: 0.3}
""")
    fi = FaultInjector(s, 0.004, 6)
    bus = VirtualDxlBus.open_manipulator_x()
    bus.servos[12].preset("torque_enable", 1)
    fi.apply_bus(1.5, bus)
    assert bus.faults.vanished_ids == {13}
    fi.apply_bus(2.5, bus)
    assert bus.faults.vanished_ids == set()
    assert bus.servos[12].get("hardware_error_status") == 0x20 and not bus.servos[12].torque_on  # shutdown
    vm = VehicleMeasurement(1.5, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.array([0, 0, -9.81]))
    out = fi.imu(1.5, vm)
    assert_allclose(out.rates_frd_rad_s, [0.1, 0, 0])
    assert_allclose(out.specific_force_frd_m_s2, [0, 0, -9.31])
    assert fi.imu(0.5, vm) is vm
    assert_allclose(fi.rotor_speed_scale(1.5), [1, 0.8, 1, 1, 1, 1])  # sqrt(0.64): thrust x 0.64
    d = fi.disturbances()
    assert d.payload_kg(0.5) == 0.0 and d.payload_kg(1.5) == pytest.approx(0.3)
    fi.tick(0.5)
    fi.tick(1.5)
    fi.tick(2.5)
    assert (1.5, "start", "dxl_silent") in fi.events and (2.5, "end", "dxl_silent") in fi.events
    with pytest.raises(ValueError, match="rotor 2"):
        FaultInjector(s, 0.004, 1)


def test_a_count_of_missed_replies_skips_exactly_that_many_reads_and_no_write(tmp_path):
    """dxl_silent with missed_replies: the listed servos withhold that many replies from start_s
    and answer again after, however long the reader waits between reads; sync writes (never
    answered) neither count nor are lost. Replies are decoded with the driver's own parser."""
    s = _sched(tmp_path, "name: x\nfaults:\n  - {kind: dxl_silent, start_s: 1.0, ids: [11, 12], missed_replies: 2}\n")
    fi = FaultInjector(s, 0.004, 4)
    bus = VirtualDxlBus.open_manipulator_x()
    parser = P.StreamParser()

    def answered() -> list[int]:
        return sorted(pkt.dxl_id for r in bus.handle(parser.feed(P.sync_read(132, 4, (11, 12, 13)))[0])
                      for pkt in parser.feed(r))

    fi.apply_bus(0.5, bus)
    assert answered() == [11, 12, 13]
    fi.apply_bus(1.0, bus)
    bus.handle(parser.feed(P.sync_write(116, 4, {11: P.le(1000, 4), 12: P.le(1500, 4)}))[0])
    assert bus.servos[11].get("goal_position") == 1000 and bus.servos[12].get("goal_position") == 1500
    fi.apply_bus(1.5, bus)
    assert answered() == [13]
    fi.apply_bus(60.0, bus)  # a minute later: the count, not the clock, ends the miss
    assert answered() == [13]
    assert answered() == [11, 12, 13] and answered() == [11, 12, 13]
    assert bus.faults.vanished_ids == set()


def test_a_servo_with_torque_off_lets_its_joint_swing():
    """Joint 2 holds against gravity with torque on; with torque off it falls (ABA, no torque)."""
    v = load_vehicle(HEXA)
    plant = PlantParams(v, actuator_mode="rotors", joint_mode="servo")
    q0 = np.array([0.0, 0.6, -0.6, 0.0])

    def run(torque_on: bool) -> np.ndarray:
        bus = VirtualDxlBus.open_manipulator_x()
        st = initial_state(plant, (0, 0, -10), 0.0, q0)
        for j, i in enumerate((11, 12, 13, 14)):
            bus.servos[i].report_measured(float(q0[j]), 0.0)
            bus.servos[i].preset("torque_enable", 1)
            bus.servos[i].preset("goal_position", bus.servos[i].get("present_position"))
        if not torque_on:
            bus.servos[12].preset("torque_enable", 0)
        w = np.full(6, math.sqrt(v.total_mass_kg * 9.81 / 6 / v.rotors.thrust_coeff_n_per_rad2_s2))
        st = step_with_arm(st, plant, bus, w, 0.001, 300)
        return st.rigid.q_rad

    held, limp = run(True), run(False)
    assert abs(held[1] - q0[1]) < 0.05
    assert abs(limp[1] - q0[1]) > 0.2


def test_physics_backend_refuses_faults_that_belong_to_the_firmware():
    s = load_faults(ROOT / "configs/faults/mavlink_outage.yaml")
    with pytest.raises(ValueError, match="firmware owns"):
        PhysicsCore(PhysicsConfig(load_vehicle(HEXA), "ardupilot", faults=s))
    core = PhysicsCore(PhysicsConfig(load_vehicle(HEXA), "ardupilot", ground=False, start_pos_ned_m=(0, 0, -10),
                                     faults=load_faults(ROOT / "configs/faults/imu_noise_bias.yaml")))
    for _ in range(12):
        core.step(np.zeros(6), 1.0)  # 12 s: both IMU faults are on
    assert abs(core.measurement.rates_frd_rad_s[0]) > 0.0  # noise + bias on the gyro


def test_a_schedule_started_late_counts_from_its_start(tmp_path):
    """``sim-bridge physics --faults-start signal``: nothing is active before the start; after,
    ``start_s`` counts from the physics time it came at (a real flight's mission start)."""
    s = load_faults(ROOT / "configs/faults/rotor_loss.yaml")  # rotor 1 at 70 % from 10 s
    core = PhysicsCore(PhysicsConfig(load_vehicle(HEXA), "ardupilot", ground=False, start_pos_ned_m=(0, 0, -10),
                                     faults=s))
    core.faults_t0_s = math.inf
    for _ in range(30):
        core.step(np.full(6, 0.5), 0.5)  # 15 s, past the file's 10 s: not started, nothing on
    assert core.faults.rotor_speed_scale(core.t_s - core.faults_t0_s).min() == 1.0 and core.faults.events == []
    core.faults_t0_s = t0 = core.t_s
    while core.t_s < t0 + 10.5:
        core.step(np.full(6, 0.5), 0.5)
    start = [t for t, what, kind in core.faults.events if what == "start" and kind == "rotor_loss"]
    assert start and start[0] == pytest.approx(10.0, abs=0.5 + 1e-9), core.faults.events
    assert core.faults.rotor_speed_scale(core.t_s - t0).min() < 1.0
