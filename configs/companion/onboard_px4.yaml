# Companion on the onboard computer of a real PX4 vehicle: MAVLink on the flight controller's TELEM2
# UART, the arm on a U2D2 (udev: scripts/99-u2d2.rules -> /dev/u2d2). See README "Real flight".
dialect: px4
mavlink: serial:/dev/ttyAMA0:921600   # TELEM2 (MAV_1_CONFIG = TELEM 2, MAV_1_MODE = Onboard, SER_TEL2_BAUD = 921600)
arm_port: /dev/u2d2                   # U2D2 (latency timer 1 ms: scripts/set_latency_timer.sh)
vehicle: ../vehicles/paper_hexa.yaml  # the companion's own model of the vehicle
controller: annb
controllers:
  annb: ../controllers/annb_realistic.yaml
  pid: ../controllers/pid.yaml
  pid_ff: ../controllers/pid_ff.yaml
  annb_noff: ../controllers/annb_realistic_noff.yaml   # ANNB without the coupling feed-forward
control_rate_hz: 250                  # Hz; one cycle per fresh ATTITUDE_QUATERNION at this rate
state_timeout_s: 0.05                 # s; older state is stale: no setpoint is computed from it
estimator:                            # companion/estimation/estimator.py
  mode: filtered
  accel_cutoff_hz: 10.0
  accel_bias_cutoff_hz: 0.05
  gyro_diff_cutoff_hz: 15.0
  joint_bandwidth_rad_s: 30.0
set_guided_options: false             # ArduPilot only
