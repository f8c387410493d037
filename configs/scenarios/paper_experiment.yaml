# The paper's model check (Sec. IV-A): hover at 1.5 m, joint 2 swings with amplitude pi/2,
# period 20 s then 10 s. The "force/torque sensor" is the truth plant's wrench at the arm
# mount plus noise (FT300-class, chosen); the model estimate is fed measured (noisy,
# quantised, filtered) states, not the truth.
name: paper_experiment
kind: model_check
vehicle: ../vehicles/paper_hexa.yaml
controller_vehicle: ../vehicles/paper_hexa.yaml
controllers:
  annb: ../controllers/annb_realistic.yaml    # flies the hover; the check is of the model
duration_s: 85.0
physics_rate_hz: 1000
control_rate_hz: 250
actuators: rotors
joints: servo
start_pos_ned_m: [0.0, 0.0, -1.5]   # paper: "fly to a height of 1.5m and keep hovering"
arm_trajectory:                     # 2 slow + 4 fast cycles (the paper gives no counts)
  base_q_rad: [0.0, 0.0, 0.0, 0.0]
  sines:
    - {joint: 2, amplitude_rad: 1.5707963267948966, period_s: 20.0, start_s: 5.0, end_s: 45.0}
    - {joint: 2, amplitude_rad: 1.5707963267948966, period_s: 10.0, start_s: 45.0, end_s: 85.0}
sensors:
  position: {noise_std: 0.001, delay_s: 0.005, rate_hz: 120}
  velocity: {noise_std: 0.01, delay_s: 0.005}
  attitude: {noise_std: 0.002}
  gyro: {noise_std: 0.005, bias: 0.002}
  accel: {noise_std: 0.05, bias: 0.02}
  joint_position: {quantum: 0.0015339807878856412}
  joint_velocity: {quantum: 0.023980823922402127, noise_std: 0.01}
estimator:
  mode: filtered
  accel_cutoff_hz: 10.0
  accel_bias_cutoff_hz: 0.05     # Hz; accelerometer bias from (accel - dv/dt), as an EKF would; chosen
  gyro_diff_cutoff_hz: 15.0
  joint_bandwidth_rad_s: 30.0
ft_sensor_noise: {force_n: 0.1, torque_nm: 0.003}   # FT300-class noise, chosen
mape_floor_fraction: 0.05    # samples with |tau_measured| below 5 % of the axis's peak are left out of MAPE
metrics_windows:
  all: [5.0, 85.0]
seed: 2
