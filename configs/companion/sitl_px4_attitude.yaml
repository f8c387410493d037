# Companion against the SITL bridge, PX4 dialect (sim-bridge run --dialect px4 ... --arm-pty PATH)
dialect: px4
mavlink: udpin:0.0.0.0:14540          # PX4 SITL offboard API port (reference sec. 2)
arm_port: /tmp/omx                    # the bridge's --arm-pty; null = fly without the arm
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
set_guided_options: false
setpoint_mode: attitude               # attitude + thrust (the autopilot's attitude P shaped to give the wanted rates)
