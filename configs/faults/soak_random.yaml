# Soak: recoverable faults recurring through a long flight (scripts/faults --soak builds its
# own schedule from these kinds at random times; this file is the short CI version).
name: soak_random
seed: 14
faults:
  - {kind: mavlink_loss, start_s: 8.0, duration_s: 2.0, percent: 5.0}
  - {kind: dxl_drop, start_s: 9.0, duration_s: 2.0, percent: 3.0}
  - {kind: mavlink_duplicate, start_s: 11.0, duration_s: 2.0, percent: 5.0}
  - {kind: imu_noise, start_s: 12.0, duration_s: 2.0, gyro_std_rad_s: 0.005, accel_std_m_s2: 0.1}
  - {kind: wind_gust, start_s: 13.0, duration_s: 2.0, peak_ned_m_s: [1.5, 0.0, 0.0]}
