# Shortened paper mission for CI: the same take-off, the arm moves from 6 s, 14 s in all.
name: paper_sim_short
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
metrics_windows:
  arm_motion: [6.0, 14.0]
steps:
  - {step: takeoff, alt_m: 1.0, at_s: 1.0}
  - {step: hover, duration_s: 5.0, abort: {pos_err_above_m: 1.5}}   # the take-off is a 1 m step
  - step: arm_joints
    duration_s: 8.0
    sines:
      - {joint: 1, amplitude_rad: 1.0471975511965976, period_s: 20.0}
      - {joint: 2, amplitude_rad: 1.0471975511965976, period_s: 15.0}
    abort: {pos_err_above_m: 0.5, tilt_above_rad: 0.6}
  - {step: land}
