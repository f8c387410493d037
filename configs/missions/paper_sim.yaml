# The paper's simulation mission (Sec. IV-B) for a real flight or SITL: take off to 1 m at 1 s,
# hover, from 10 s the joints move as equation manipulator_motion; land at the end.
name: paper_sim
takeoff: {time_s: 1.0, altitude_m: 1.0}
duration_s: 40.0
arm_trajectory:
  base_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
  sines:
    - {joint: 1, amplitude_rad: 1.0471975511965976, period_s: 20.0, start_s: 10.0}
    - {joint: 2, amplitude_rad: 1.0471975511965976, period_s: 15.0, start_s: 10.0}
metrics_windows:
  arm_motion: [10.0, 40.0]
land: true
