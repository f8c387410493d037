# The paper's experiment (Sec. IV-A, the model check) as a flight: hover at 1.5 m, then joint 2
# swings +-pi/2 on the hanging arm, two slow cycles (20 s) and four fast ones (10 s).
name: paper_experiment
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
metrics_windows:
  slow_swing: [8.0, 48.0]
  fast_swing: [48.0, 88.0]
steps:
  - {step: takeoff, alt_m: 1.5, climb_m_s: 0.5}
  - {step: hover, duration_s: 5.0, abort: {pos_err_above_m: 0.5}}
  - step: arm_joints
    duration_s: 40.0
    sines: [{joint: 2, amplitude_rad: 1.5707963267948966, period_s: 20.0}]
    abort: {pos_err_above_m: 0.5, tilt_above_rad: 0.6}
  - step: arm_joints
    duration_s: 40.0
    sines: [{joint: 2, amplitude_rad: 1.5707963267948966, period_s: 10.0}]
    abort: {pos_err_above_m: 0.5, tilt_above_rad: 0.6}
  - {step: hover, duration_s: 3.0}
  - {step: land}
