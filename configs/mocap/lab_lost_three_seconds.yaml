# The default lab (lab_default.yaml) with the vehicle's body lost for 3 s mid-mission: longer
# than either firmware dead-reckons on its IMU, so its own failsafe must take the vehicle.
system: qtm
lab_axes: z_up
rate_hz: 240
latency_s: 0.010
position_noise_m: 0.001
rotation_noise_rad: 0.002
occlusion_rate_hz: 0.5
occlusion_s: 0.05
outages: [[10.0, 3.0]]
seed: 7
bodies:
  uav: vehicle
  gripper: end_effector
