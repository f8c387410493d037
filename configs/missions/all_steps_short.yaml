# Every step kind in one short mission (CI flies it against the bridge in lockstep, with
# `sim-bridge run --object-kg 0.1` so the grasp carries a real object).
name: all_steps_short
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
metrics_windows:
  carry: [9.0, 16.0]
steps:
  - {step: takeoff, alt_m: 1.0, climb_m_s: 0.5, abort: {tilt_above_rad: 0.5}}
  - {step: hover, duration_s: 1.0}
  - {step: goto, position_ned_m: [0.5, 0.0, -1.0], speed_m_s: 0.4, abort: {pos_err_above_m: 0.5}}
  - {step: wait_for, condition: {pos_err_below_m: 0.05, speed_below_m_s: 0.1}, timeout_s: 8.0}
  - {step: arm_pose, ee_pos_frd_m: [0.12, 0.0, 0.30], duration_s: 2.0}
  - {step: grasp, mass_kg: 0.1}
  - step: arm_joints
    duration_s: 3.0
    sines: [{joint: 1, amplitude_rad: 0.5, period_s: 3.0}]
  - {step: arm_joints, waypoints: [{t_s: 2.0, q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]}]}
  - {step: release}
  - {step: land}
