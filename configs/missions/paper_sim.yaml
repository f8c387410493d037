# The paper's simulation mission (Sec. IV-B) for a real flight or SITL: take off to 1 m at 1 s
# (a step in the reference, as the paper), hover, from 10 s the joints move as equation
# manipulator_motion (q1 = pi/3 sin(pi/10 t'), q2 = pi/3 sin(2 pi/15 t')) for 30 s; land.
name: paper_sim
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]   # rad, DH theta; paper: q3 = -pi/2
metrics_windows:
  arm_motion: [10.0, 40.0]                               # s of mission time
steps:
  - {step: takeoff, alt_m: 1.0, at_s: 1.0}
  - {step: hover, duration_s: 9.0, abort: {pos_err_above_m: 1.5}}   # the take-off is a 1 m step
  - step: arm_joints
    duration_s: 30.0
    sines:
      - {joint: 1, amplitude_rad: 1.0471975511965976, period_s: 20.0}
      - {joint: 2, amplitude_rad: 1.0471975511965976, period_s: 15.0}
    abort: {pos_err_above_m: 0.5, tilt_above_rad: 0.6}
  - {step: land}
