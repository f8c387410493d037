# Shortened paper mission for CI: same take-off, the arm moves from 6 s, 14 s in all.
name: paper_sim_short
takeoff: {time_s: 1.0, altitude_m: 1.0}
duration_s: 14.0
arm_trajectory:
  base_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
  sines:
    - {joint: 1, amplitude_rad: 1.0471975511965976, period_s: 20.0, start_s: 6.0}
    - {joint: 2, amplitude_rad: 1.0471975511965976, period_s: 15.0, start_s: 6.0}
metrics_windows:
  arm_motion: [6.0, 14.0]
land: true
