# Pick and place: climb, fly 1 m north, reach below the body (IK), grasp a 0.1 kg object,
# carry it 1 m east with the arm tucked, put it down, come back and land. With
# `sim-bridge run --object-kg 0.1` the plant picks the object up when the gripper closes.
name: pick_and_place
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
metrics_windows:
  carry: [16.0, 30.0]
steps:
  - {step: takeoff, alt_m: 1.0, climb_m_s: 0.5, abort: {tilt_above_rad: 0.5}}
  - {step: hover, duration_s: 2.0}
  - {step: goto, position_ned_m: [1.0, 0.0, -1.0], speed_m_s: 0.4, abort: {pos_err_above_m: 0.5}}
  - {step: wait_for, condition: {pos_err_below_m: 0.05, speed_below_m_s: 0.1}, timeout_s: 10.0}
  - {step: arm_pose, ee_pos_frd_m: [0.12, 0.0, 0.30], duration_s: 3.0, abort: {pos_err_above_m: 0.3}}
  - {step: grasp, mass_kg: 0.1}
  - {step: arm_joints, waypoints: [{t_s: 3.0, q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]}]}
  - {step: goto, position_ned_m: [1.0, 1.0, -1.0], speed_m_s: 0.4, abort: {pos_err_above_m: 0.5}}
  - {step: wait_for, condition: {pos_err_below_m: 0.05}, timeout_s: 10.0}
  - {step: arm_pose, ee_pos_frd_m: [0.12, 0.0, 0.30], duration_s: 3.0}
  - {step: release}
  - {step: arm_joints, waypoints: [{t_s: 3.0, q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]}]}
  - {step: goto, position_ned_m: [0.0, 0.0, -1.0], speed_m_s: 0.4}
  - {step: hover, duration_s: 2.0}
  - {step: land}
