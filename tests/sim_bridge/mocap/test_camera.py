"""The lab's camera model: rate, latency, noise, occlusions and outages, on the plant's truth."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from aerial_common.frames import R_frd2ned
from aerial_common.yamlio import ConfigError
from sim_bridge.mocap.camera import MocapCamera, lab_pose
from sim_bridge.mocap.profile import Outage, load_mocap_profile

ROOT = Path(__file__).resolve().parents[3]
LAB = load_mocap_profile(ROOT / "configs/mocap/lab_default.yaml")
QUIET = dataclasses.replace(LAB, position_noise_m=0.0, rotation_noise_rad=0.0, occlusion_rate_hz=0.0)


def fly(camera, seconds, dt=0.004, pos=(1.0, 2.0, -3.0), rpy=(0.1, -0.2, 0.3)):
    R = R_frd2ned(np.array(rpy))
    out, t = [], 0.0
    while t <= seconds + 1e-9:
        out += camera.observe(t, {"vehicle": (np.array(pos), R), "end_effector": (np.array(pos) + 0.3, R)})
        t += dt
    return out


def test_frames_come_at_the_rate_and_leave_latency_after_capture():
    frames = fly(MocapCamera(QUIET), 1.0)
    assert 230 <= len(frames) <= 240  # the last 10 ms are still held back
    assert all(math.isclose(f.due_t_s - f.capture_t_s, 0.010) for f in frames)
    assert_allclose(np.diff([f.capture_t_s for f in frames]), 1 / 240, atol=1e-9)
    assert [f.frame_number for f in frames] == list(range(1, len(frames) + 1))


def test_a_noise_free_frame_is_the_truth_in_the_lab_axes():
    f = fly(MocapCamera(QUIET), 0.1)[-1]
    b = f.bodies[0]
    assert [name for name, _ in QUIET.bodies] == ["uav", "gripper"]
    assert_allclose(b.pos_lab_mm, [1000.0, -2000.0, 3000.0], atol=1e-9)  # X north, Y west, Z up
    assert_allclose(f.bodies[1].pos_lab_mm, [1300.0, -2300.0, 2700.0], atol=1e-9)
    R_lab = np.array(b.rot_lab_colmajor).reshape(3, 3, order="F")
    M = np.diag([1.0, -1.0, -1.0])
    assert_allclose(R_lab, M @ R_frd2ned(np.array([0.1, -0.2, 0.3])) @ M, atol=1e-12)


def test_noise_has_the_profiles_spread():
    frames = fly(MocapCamera(dataclasses.replace(LAB, occlusion_rate_hz=0.0)), 4.0)
    pos = np.array([f.bodies[0].pos_lab_mm for f in frames])
    assert_allclose(pos.std(axis=0), 1.0, rtol=0.15)  # 1 mm
    assert_allclose(pos.mean(axis=0), [1000.0, -2000.0, 3000.0], atol=0.2)


def test_occlusions_start_at_the_profiles_rate_and_last_their_length():
    camera = MocapCamera(dataclasses.replace(QUIET, occlusion_rate_hz=2.0, occlusion_s=0.05))
    frames = fly(camera, 60.0)
    seen = np.array([math.isfinite(f.bodies[0].pos_lab_mm[0]) for f in frames])
    starts = int(np.sum(seen[:-1] & ~seen[1:]))
    assert 90 <= starts <= 150  # 2 per second over 60 s, Poisson
    runs = np.diff(np.flatnonzero(np.diff(seen.astype(int)) != 0))[::2]
    assert 12 <= np.median(runs) <= 13  # 50 ms at 240 Hz
    assert camera.stats.occluded == 2 * int((~seen).sum())  # both bodies hidden at once


def test_an_outage_is_counted_from_its_start_signal():
    camera = MocapCamera(dataclasses.replace(QUIET, outages=(Outage(0.2, 0.5),)), outages_t0_s=math.inf)
    before = fly(camera, 1.0)
    assert all(math.isfinite(f.bodies[0].pos_lab_mm[0]) for f in before)
    camera.start_outages(1.0)
    frames, t = [], 1.0
    while t < 2.5:
        frames += camera.observe(t, {"vehicle": (np.zeros(3), np.eye(3)), "end_effector": (np.ones(3), np.eye(3))})
        t += 0.004
    lost = [f.capture_t_s for f in frames if not math.isfinite(f.bodies[0].pos_lab_mm[0])]
    assert all(not math.isfinite(f.bodies[1].pos_lab_mm[0]) for f in frames if f.capture_t_s in lost)
    assert min(lost) >= 1.2 - 1e-6 and max(lost) < 1.7
    assert math.isclose(len(lost), 0.5 * 240, abs_tol=2)


def test_a_physics_restart_restarts_the_frames():
    camera = MocapCamera(QUIET)
    fly(camera, 2.0)
    assert camera.observe(0.02, {"vehicle": (np.zeros(3), np.eye(3)), "end_effector": (np.ones(3), np.eye(3))}) == []
    assert len(fly(camera, 0.1)) > 10


def test_y_up_lab_axes():
    p, R = lab_pose("y_up", np.array([1.0, 2.0, -3.0]), np.eye(3))
    assert_allclose(p, [1000.0, 3000.0, 2000.0])  # X north, Y up, Z east
    assert_allclose(R, np.eye(3))


@pytest.mark.parametrize("text, key", [
    ("lab_axes: x_up", "lab_axes"),
    ("outages: [[1.0, 0.0]]", "outages[0]"),
    ("rate_hz: 0", "rate_hz"),
    ("colour: red", "colour"),
])
def test_a_bad_profile_names_its_key(tmp_path, text, key):
    lines = (ROOT / "configs/mocap/lab_default.yaml").read_text().splitlines()
    name = text.split(":")[0]
    lines = [ln for ln in lines if not ln.startswith(name + ":")] + [text]
    f = tmp_path / "lab.yaml"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as exc:
        load_mocap_profile(f)
    assert exc.value.key == key and str(f) in str(exc.value)


def test_the_tool_pose_is_the_dh_chain_times_the_tool_point():
    """The plant's tool-centre point against the DH chain multiplied out here by hand."""
    from aerial_common.vehicle import load_vehicle
    from sim_bridge.plant.multibody import (
        TOOL_POINT_LINK4_M,
        RigidState,
        build_truth_model,
        tool_pose_ned,
    )

    veh = load_vehicle(ROOT / "configs/vehicles/paper_quad.yaml")
    tm = build_truth_model(veh)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 4)
        rpy = rng.uniform(-0.3, 0.3, 3)
        pos = rng.uniform(-2, 2, 3)
        quat = Rotation.from_matrix(R_frd2ned(rpy)).as_quat()  # x y z w
        s = RigidState.make(pos, (quat[3], *quat[:3]), np.zeros(3), np.zeros(3), q, np.zeros(4))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R_frd2ned(rpy), pos
        for row, qi in zip(veh.arm.dh, q, strict=True):
            ca, sa = math.cos(row.alpha_prev_rad), math.sin(row.alpha_prev_rad)
            th = qi + row.theta_offset_rad
            ct, st = math.cos(th), math.sin(th)
            T = T @ np.array([[ct, -st, 0, row.a_prev_m], [st * ca, ct * ca, -sa, -sa * row.d_m],
                              [st * sa, ct * sa, ca, ca * row.d_m], [0, 0, 0, 1]])
        p, R = tool_pose_ned(tm, s)
        assert_allclose(R, T[:3, :3], atol=1e-12)
        assert_allclose(p, T[:3, :3] @ TOOL_POINT_LINK4_M + T[:3, 3], atol=1e-12)


def test_capture_due_says_when_observe_reads_the_poses():
    camera = MocapCamera(QUIET)
    vehicle_only = {"vehicle": (np.zeros(3), np.eye(3))}
    t, captures = 0.0, 0
    while t < 0.5:
        due = camera.capture_due(t)
        n = camera.stats.frames
        camera.observe(t, {**vehicle_only, "end_effector": (np.ones(3), np.eye(3))} if due else vehicle_only)
        assert (camera.stats.frames > n) is due  # a frame was captured exactly when it was due
        captures += due
        t += 0.004
    assert 115 <= captures <= 121  # 240 Hz frames over 0.5 s of 4 ms physics frames (some frames share one)
    camera.observe(5.0, {**vehicle_only, "end_effector": (np.ones(3), np.eye(3))})
    assert camera.capture_due(0.01)  # the physics went back to 0: due at once
