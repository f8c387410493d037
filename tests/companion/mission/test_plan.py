"""Mission files: schema errors with their line, IK within 1 mm or a refusal, the plan's
timeline and the runner's step logic, against independent computations."""

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aerial_common.vehicle import load_vehicle
from aerial_common.yamlio import ConfigError
from companion.mission.ik import IKError, solve_ik, tool_pose
from companion.mission.payload import with_payload
from companion.mission.plan import (
    RunnerState,
    load_plan,
    plan_reference,
    runner_step,
    timeline_text,
)
from companion.model.arm import build_vehicle_model, end_effector_frd_m

ROOT = Path(__file__).resolve().parents[3]
HEAD = "name: t\narm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]\nsteps:\n"


@pytest.fixture(scope="module")
def model():
    return build_vehicle_model(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"))


def _plan(tmp_path, steps: str, model):
    p = tmp_path / "m.yaml"
    p.write_text(HEAD + textwrap.dedent(steps))
    return load_plan(p, model)


def test_every_shipped_mission_loads(model):
    files = sorted((ROOT / "configs/missions").glob("*.yaml"))
    assert {f.stem for f in files} >= {"paper_sim", "paper_experiment", "pick_and_place", "all_steps_short"}
    for f in files:
        plan = load_plan(f, model)
        assert plan.segments[0].kind == "takeoff" and plan.land
        assert f.stem in timeline_text(plan) or plan.name in timeline_text(plan)


@pytest.mark.parametrize("steps,line,key,why", [
    ("  - {step: takeof, alt_m: 1}\n", 4, "step", "not one of"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: hover}\n", 5, "duration_s", "missing"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: hover, duration_s: 2, speed: 3}\n", 5, "speed", "unknown key"),
    ("  - {step: takeoff, alt_m: -1}\n", 4, "alt_m", "> 0"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: goto, position_ned_m: [1, 0], speed_m_s: 1}\n", 5,
     "position_ned_m", "shape"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: arm_pose, ee_pos_frd_m: [1.0, 0.0, 0.5], duration_s: 2}\n", 5,
     "ee_pos_frd_m", "IK cannot reach"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: arm_joints, waypoints: [{t_s: 1, q_rad: [0, 2.5, 0, 0]}]}\n", 5,
     "q_rad", "outside its limits"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: arm_joints, duration_s: 10, sines: [{joint: 2, amplitude_rad: 2.0, period_s: 4}]}\n",
     5, "sines", "outside its limits"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: release}\n", 5, "steps[1]", "without a grasp"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: land}\n  - {step: hover, duration_s: 1}\n", 6, "steps[2]", "follow land"),
    ("  - {step: hover, duration_s: 1}\n", 4, "steps[0]", "starts with takeoff"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: wait_for, condition: {pos_err_below_m: 0.1, temp: 3}, timeout_s: 5}\n",
     5, "temp", "unknown key"),
    ("  - {step: takeoff, alt_m: 1}\n  - {step: hover, duration_s: 5, timeout_s: 2}\n", 5, "timeout_s", "shorter"),
])
def test_invalid_missions_are_rejected_with_the_line_and_key(tmp_path, model, steps, line, key, why):
    with pytest.raises(ConfigError) as ei:
        _plan(tmp_path, steps, model)
    msg = str(ei.value)
    assert f":{line}:" in msg and key in msg and why in msg, msg


def test_ik_reaches_within_a_millimetre_or_refuses(model):
    rng = np.random.default_rng(7)
    arm = model.vehicle.arm
    for _ in range(40):
        q = rng.uniform(arm.q_min_rad, arm.q_max_rad)
        # the target from the project's own forward kinematics (end_effector_frd_m, a
        # different code path from the solver's Jacobian)
        p = end_effector_frd_m(model, q)
        sol = solve_ik(model, p)
        assert np.linalg.norm(end_effector_frd_m(model, sol.q_rad) - p) <= 1e-3
        assert np.all(sol.q_rad >= arm.q_min_rad - 1e-12) and np.all(sol.q_rad <= arm.q_max_rad + 1e-12)
    for far in ([0.6, 0.0, 0.0], [0.0, 0.0, -0.6], [2.0, 1.0, 0.3]):
        with pytest.raises(IKError, match="cannot reach"):
            solve_ik(model, far)
    # with the tool pitch fixed: both the position and the pitch are met
    q = np.array([0.3, -0.4, 0.8, -1.2])
    p, pitch = tool_pose(model, q)
    sol = solve_ik(model, p, pitch_rad=pitch)
    p2, pitch2 = tool_pose(model, sol.q_rad)
    assert np.linalg.norm(p2 - p) <= 1e-3 and abs(pitch2 - pitch) <= 1e-3


def test_plan_timeline_and_reference(tmp_path, model):
    plan = _plan(tmp_path, """\
      - {step: takeoff, alt_m: 1.0, climb_m_s: 0.5}
      - {step: goto, position_ned_m: [1.0, 0.0, -1.0], speed_m_s: 0.5, yaw_rad: 0.5}
      - {step: arm_joints, duration_s: 4, sines: [{joint: 1, amplitude_rad: 0.3, period_s: 2.0}]}
      - {step: grasp, mass_kg: 0.2}
      - {step: land}
    """, model)
    to, go, aj, gr, _ = plan.segments
    assert_allclose([to.t1_s, go.t0_s], [2.0, 2.0])  # 1 m at 0.5 m/s
    assert_allclose(go.duration_s, 1.0 / 0.5 * 1.875)  # a min-jerk move peaks at 1.875x its mean speed
    mid = plan_reference(plan, go.t0_s + go.duration_s / 2)
    assert_allclose(mid.pos_ned_m, [0.5, 0.0, -1.0], atol=1e-12)
    assert_allclose(np.linalg.norm(mid.vel_ned_m_s), 0.5, rtol=1e-9)  # peak speed = speed_m_s
    assert_allclose(mid.yaw_rad, 0.25)
    s = plan_reference(plan, aj.t0_s + 0.5)  # a quarter period: q1 = base + A
    assert_allclose(s.q_rad[0], 0.3, atol=1e-12)
    assert_allclose(s.dq_rad_s[0], 0.0, atol=1e-12)
    assert plan_reference(plan, gr.t0_s + 0.1).payload_kg == 0.2
    assert plan_reference(plan, aj.t0_s + 0.1).payload_kg == 0.0


def test_runner_waits_for_its_condition_aborts_and_times_out(tmp_path, model):
    plan = _plan(tmp_path, """\
      - {step: takeoff, alt_m: 1.0, at_s: 0.0}
      - {step: wait_for, condition: {pos_err_below_m: 0.05}, timeout_s: 3.0}
      - {step: hover, duration_s: 2.0, abort: {pos_err_above_m: 0.3}}
      - {step: land}
    """, model)
    rs = RunnerState()
    at = np.array([0.0, 0.0, -1.0])
    _, rs, _ = runner_step(plan, rs, 0.0, np.zeros(3), np.zeros(3), 0.0)
    assert rs.seg == 1  # the step take-off is instant
    _, rs, _ = runner_step(plan, rs, 0.5, at + [0.2, 0, 0], np.zeros(3), 0.0)
    assert rs.seg == 1  # 0.2 m off: still waiting
    _, rs, ev = runner_step(plan, rs, 0.7, at + [0.01, 0, 0], np.zeros(3), 0.0)
    assert rs.seg == 2 and rs.seg_t0_s == pytest.approx(0.7) and ev
    _, rs2, ev = runner_step(plan, rs, 1.0, at + [0.5, 0, 0], np.zeros(3), 0.0)
    assert rs2.aborted and "position error 0.500 m" in rs2.aborted and "line 6" in rs2.aborted
    _, rs3, _ = runner_step(plan, rs, 2.71, at, np.zeros(3), 0.0)
    assert rs3.done and not rs3.aborted  # the hover's 2 s from 0.7 s, then land
    rs4 = RunnerState(1, 0.0)
    _, rs4, ev = runner_step(plan, rs4, 3.5, at + [0.2, 0, 0], np.zeros(3), 0.0)
    assert rs4.aborted and "not met in 3.0 s" in rs4.aborted


def test_payload_model_adds_the_mass_at_the_tool(model):
    v = model.vehicle
    v2 = with_payload(v, 0.2)
    assert_allclose(v2.total_mass_kg, v.total_mass_kg + 0.2)
    m2 = build_vehicle_model(v2)
    q = np.array([0.2, -0.3, 0.5, -0.4])
    # the arm's centre of mass moves towards the tool by 0.2 / (m_arm + 0.2) of the way
    def com(mdl):
        from aerial_common.arm_types import ArmJointState
        from companion.model.arm import link_kinematics

        k = link_kinematics(mdl, ArmJointState.still(q))
        return (mdl.link_mass_kg[:, None] * k.pos_frd_m).sum(axis=0) / mdl.link_mass_kg.sum()
    c1, c2 = com(model), com(m2)
    tool = end_effector_frd_m(model, q)
    w = 0.2 / (v.arm.mass_kg + 0.2)
    assert_allclose(c2, c1 + w * (tool - c1), atol=1e-9)
    assert math.isclose(with_payload(v, 0.0).total_mass_kg, v.total_mass_kg)


def _excite_mission(tmp_path, excite: str) -> Path:
    f = tmp_path / "m.yaml"
    f.write_text(textwrap.dedent("""\
        name: ex
        arm_start_q_rad: [0.0, 0.0, -1.5708, 0.0]
        steps:
          - {step: takeoff, alt_m: 1.0}
          - step: hover
            duration_s: 10.0
            excite:
        """) + textwrap.indent(textwrap.dedent(excite), "      ") + "  - {step: land}\n")
    return f


def test_chirp_sweeps_its_band_with_its_amplitude_and_fades(tmp_path):
    from companion.mission.plan import load_plan, plan_reference

    f = _excite_mission(tmp_path, "- {axis: pitch, kind: chirp, amplitude_nm: 0.2, start_s: 1.0, duration_s: 8.0, "
                                  "f0_hz: 0.5, f1_hz: 8.0, fade_s: 0.5}\n")
    plan = load_plan(f)
    t0 = plan.segments[1].t0_s
    ts = np.arange(0.0, 10.0, 0.0005)
    x = np.array([plan_reference(plan, t0 + t).torque_excitation_frd_nm for t in ts])
    assert np.all(x[:, [0, 2]] == 0.0)  # pitch only
    p = x[:, 1]
    assert np.all(p[(ts < 1.0) | (ts >= 9.0)] == 0.0)
    assert abs(p).max() <= 0.2 + 1e-12 and abs(p[(ts > 2.0) & (ts < 8.0)]).max() > 0.199
    # instantaneous frequency of an exponential chirp: f0 exp(t ln(f1/f0) / T), from the zero
    # crossings (independent of the phase formula): half a period between two of them
    zc = ts[1:][np.diff(np.sign(p)) != 0]
    zc = zc[(zc > 1.6) & (zc < 8.4)]  # inside the fades the sign still changes at the zeros
    f_meas = 0.5 / np.diff(zc)
    t_mid = 0.5 * (zc[1:] + zc[:-1]) - 1.0
    assert_allclose(f_meas, 0.5 * np.exp(t_mid * math.log(16.0) / 8.0), rtol=0.03)


def test_doublet_and_a_signal_past_its_step_is_refused(tmp_path):
    from companion.mission.plan import load_plan, plan_reference

    plan = load_plan(_excite_mission(tmp_path, "- {axis: yaw, kind: doublet, amplitude_nm: 0.05, start_s: 2.0, "
                                               "duration_s: 2.0, period_s: 1.0}\n"))
    t0 = plan.segments[1].t0_s
    v = [plan_reference(plan, t0 + t).torque_excitation_frd_nm[2] for t in (1.9, 2.1, 2.6, 3.1, 3.6, 4.1)]
    assert v == [0.0, 0.05, -0.05, 0.05, -0.05, 0.0]
    with pytest.raises(ConfigError, match=r"excite\[0\]\.duration_s.*after its step"):
        load_plan(_excite_mission(tmp_path, "- {axis: roll, kind: doublet, amplitude_nm: 0.1, start_s: 5.0, "
                                            "duration_s: 6.0, period_s: 1.0}\n"))
    with pytest.raises(ConfigError, match="axis"):
        load_plan(_excite_mission(tmp_path, "- {axis: heave, kind: doublet, amplitude_nm: 0.1, duration_s: 1.0, "
                                            "period_s: 1.0}\n"))
    with pytest.raises(ConfigError, match="f1_hz"):
        load_plan(_excite_mission(tmp_path, "- {axis: roll, kind: chirp, amplitude_nm: 0.1, duration_s: 4.0, "
                                            "f0_hz: 1.0}\n"))
    with pytest.raises(ConfigError, match="period_s"):  # a chirp's key on a doublet
        load_plan(_excite_mission(tmp_path, "- {axis: roll, kind: doublet, amplitude_nm: 0.1, duration_s: 4.0, "
                                            "f0_hz: 1.0}\n"))
