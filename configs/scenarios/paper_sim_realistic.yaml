# The paper's mission made realistic: noisy, delayed sensors; rotors with lag and saturation
# through the mixer; 250 Hz control; servo-driven joints read through quantised encoders; a
# 375 g payload grasped at 15 s instead of the ideal step force (the paper's own reading of
# its 3.75 N step). Sensor figures: chosen, typical of mocap + a Pixhawk-class IMU.
name: paper_sim_realistic
kind: closed_loop
vehicle: ../vehicles/paper_hexa.yaml
controller_vehicle: ../vehicles/paper_hexa.yaml
controllers:
  pid: ../controllers/pid.yaml
  pid_ff: ../controllers/pid_ff.yaml
  annb: ../controllers/annb_realistic.yaml
duration_s: 40.0
physics_rate_hz: 1000
control_rate_hz: 250      # Hz; the companion's default loop rate
actuators: rotors
joints: servo
start_pos_ned_m: [0.0, 0.0, 0.0]
takeoff: {time_s: 1.0, altitude_m: 1.0}
arm_trajectory:
  base_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
  sines:
    - {joint: 1, amplitude_rad: 1.0471975511965976, period_s: 20.0, start_s: 10.0}
    - {joint: 2, amplitude_rad: 1.0471975511965976, period_s: 15.0, start_s: 10.0}
disturbances:
  payloads:
    - {mass_kg: 0.375, start_s: 15.0}     # paper: "grasping an object weighing about 375g"
sensors:
  position: {noise_std: 0.001, delay_s: 0.005, rate_hz: 120}   # m; mocap (OptiTrack-class), chosen
  velocity: {noise_std: 0.01, delay_s: 0.005}                  # m/s; EKF output, chosen
  attitude: {noise_std: 0.002}                                 # rad; chosen
  gyro: {noise_std: 0.005, bias: 0.002}                        # rad/s; Pixhawk-class, chosen
  accel: {noise_std: 0.05, bias: 0.02}                         # m/s^2; chosen
  joint_position: {quantum: 0.0015339807878856412}             # rad; 4096 ticks/rev (0.088 deg)
  joint_velocity: {quantum: 0.023980823922402127, noise_std: 0.01}   # rad/s; 0.229 rpm LSB
estimator:
  mode: filtered
  accel_cutoff_hz: 10.0          # Hz; chosen
  accel_bias_cutoff_hz: 0.05     # Hz; accelerometer bias from (accel - dv/dt), as an EKF would; chosen
  gyro_diff_cutoff_hz: 15.0      # Hz; chosen
  joint_bandwidth_rad_s: 30.0    # rad/s; chosen
metrics_windows:
  all: [0.0, 40.0]
  arm_motion: [10.0, 40.0]
seed: 1
