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
  annb_exact: ../controllers/annb_realistic_exact.yaml   # ANNB with the exact Newton-Euler coupling instead of the paper form
  annb_frozen: ../controllers/annb_realistic_frozen.yaml   # ANNB with the frozen arm's static coupling (arm faults)
  annb_stiff: ../controllers/annb_stiff.yaml   # ANNB with stiffer position and attitude gains (built vehicles)
  annb_stiff_frozen: ../controllers/annb_stiff_frozen.yaml   # its twin for a frozen arm
control_rate_hz: 250                  # Hz; one cycle per fresh ATTITUDE_QUATERNION at this rate
state_timeout_s: 0.05                 # s; older state is stale: no setpoint is computed from it
estimator:                            # companion/estimation/estimator.py
  mode: filtered
  accel_cutoff_hz: 10.0
  accel_bias_cutoff_hz: 0.05
  gyro_diff_cutoff_hz: 15.0
  joint_bandwidth_rad_s: 30.0
set_guided_options: false             # ArduPilot only
setpoint_mode: rates                  # rates | attitude: what SET_ATTITUDE_TARGET carries
torque_scale:                         # share of a controller's torque asked of the firmware's rate loop (not named: 1.0)
  annb: 0.85                          # Measured, real
                                      # PX4 SITL, paper mission, ANNB X/Y RMSE: quad 1.0 -> 12/21 mm, 0.85 -> 11/12 mm,
                                      # 0.7 -> 20/13 mm; hexa 1.0 -> 12/22 mm, 0.85 -> 10/13 mm; ArduCopter hexa 1.0 ->
                                      # 6/7 mm, 0.85 -> 6/7 mm. Why full torque is worse is not yet understood (the
                                      # identified path gain is 0.97; docs/real_firmware.md). The same on every firmware.
  annb_noff: 0.85
  annb_exact: 0.85
  annb_frozen: 0.85
                                      # PID: 1.0 (all of it); 0.85 aborted the PID on the emulated ArduCopter (tilt 0.6 rad at the arm
                                      # motion; 1.0: 13 / 14 mm) and is not the torque its gains were tuned for
torque_id:                            # companion/control/torque_id.py: the path's gain and lag identified in flight
  enabled: true                       # logged (tq_gain_*, tq_real_*_nm) and reported in flight.json
  apply: false                        # true: divide by the trusted gain (measured: no gain on nominal vehicles; see docs)
budget:                               # companion/headroom.py: does the loop fit the computer, measured before arming
  enabled: false                      # a SITL bench shares its CPU with the simulator and the firmware: the check would measure them
safety:                               # companion/supervisor.py; every key required
  link_stale_periods: 3               # control periods without fresh state: no setpoint is sent
  link_lost_s: 1.0                    # s without state: control given up. SITL: lockstep stops the simulated clock while a starved
                                      # process waits, so a wall-clock gap on a loaded machine is not a link loss (onboard: 0.3 s)
  arm_fault_cycles: 3                 # consecutive failed arm cycles (bus error or tracking) = arm fault
  arm_tracking_limit_rad: 0.3         # rad; |q - q_goal| past this is a failed cycle (a limp or blocked joint)
  arm_timeout_s: 0.01                 # s per Dynamixel transaction (a 4-servo sync read takes ~1 ms at 1 Mbps)
  on_arm_fault: continue               # continue: hover on with the arm frozen | land
  on_hand_over: stow                 # the vehicle handed over (pilot, failsafe): hold the arm's last goal | stow: fold it to the start pose
  arm_fault_controllers: {annb: annb_frozen, annb_exact: annb_frozen, annb_stiff: annb_stiff_frozen, pid_ff: pid}   # twins trusting no joint motion
  fallback_controller: pid            # after a NaN / Inf anywhere in the controller
  max_tilt_rad: 0.6                   # rad (34 deg); past it roll / pitch rates level the vehicle
  max_rates_rad_s: [3.0, 3.0, 1.5]    # rad/s body roll, pitch, yaw
  thrust_norm_range: [0.05, 0.95]     # normalised thrust sent
  signing_key_file: null             # MAVLink 2 signing key (mode 0600), null: unsigned
