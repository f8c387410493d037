# IMU: extra noise and a bias step (a vibration-mount failure) from 8 s.
name: imu_noise_bias
seed: 9
faults:
  - {kind: imu_noise, start_s: 8.0, gyro_std_rad_s: 0.01, accel_std_m_s2: 0.2}
  - {kind: imu_bias_step, start_s: 10.0, gyro_bias_rad_s: [0.01, -0.01, 0.0], accel_bias_m_s2: [0.2, -0.2, 0.1]}
