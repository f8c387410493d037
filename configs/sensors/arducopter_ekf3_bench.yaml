# The emulated ArduCopter's telemetry with the real ArduCopter EKF3's estimate error on this
# bench: what real ArduCopter SITL (4.7.0-dev 90700977c553, configs/firmware/arducopter_hexa_x.parm)
# reported against the physics' truth, paper mission, 10-40 s, hexa, ANNB and PID flights
# (scripts/firmware_flight arducopter configs/vehicles/paper_hexa.yaml {annb,pid}
# configs/missions/paper_sim.yaml OUT; docs/real_firmware.md "The estimate error"). Per axis
# x, y, z (NED) or roll, pitch, yaw. The IMU is the realistic set's. Values measured, not chosen.
seed: 1
sensors:
  position:                             # m, NED
    bias: [0.0022, -0.0021, -0.0014]    # m: mean error (x +1.0 / +3.5, y -2.0 / -2.2, z -1.6 / -1.2 mm)
    drift_std: [0.0026, 0.0020, 0.0028] # m: std (x 2.1 / 3.1, y 1.7 / 2.4, z 2.7 / 2.9 mm)
    drift_tau_s: 2.0                    # s: 1/e autocorrelation time (x 2.1-2.7, y 1.5-2.5, z 1.2-1.3 s)
    delay_s: 0.005                      # s: chosen (the realistic set's)
  velocity:                             # m/s, NED
    noise_std: 0.0013                   # m/s: the error above 1 Hz (total 2.4, below 1 Hz 2.05 mm/s in x)
    bias: [-0.0029, 0.0029, -0.0002]    # m/s: mean error, both flights (x -2.98 / -2.87, y +2.79 / +2.99 mm/s)
    drift_std: [0.0024, 0.0023, 0.0030] # m/s: std below 1 Hz (x 2.05-2.85, y 1.7-3.2, z 3.0-3.1 mm/s)
    drift_tau_s: 0.8                    # s: x 0.80-0.85, y 0.69-0.90, z 1.2-1.4 s
    delay_s: 0.005                      # s: chosen
  attitude:                             # rad: roll, pitch, yaw
    noise_std: 0.0004                   # rad: roll / pitch error above 1 Hz (ANNB 0.28-0.52, PID 0.17-0.27 mrad)
    bias: [-0.0007, 0.0029, 0.0]        # rad: mean error (pitch +2.9 mrad); yaw's +31 mrad left out: the
                                        #   mission's heading is taken from the estimate at its start
    drift_std: [0.00028, 0.00038, 0.0022] # rad: below 1 Hz (roll 0.22 / 0.22 / 0.35, pitch 0.36 / 0.37 /
                                        #   0.42 mrad, ANNB / ANNB / PID); yaw std 2.2 mrad
    drift_tau_s: [2.5, 2.5, 7.8]        # s: roll 3.3 / 3.5 / 1.0, pitch 2.7 / 2.7 / 1.2 s; yaw 7.8 s.
                                        #   Uncorrelated with the vehicle's acceleration (R2 <= 0.04)
  gyro: {noise_std: 0.005, bias: 0.002}   # rad/s: the realistic set's
  accel: {noise_std: 0.05, bias: 0.02}    # m/s^2: the realistic set's
