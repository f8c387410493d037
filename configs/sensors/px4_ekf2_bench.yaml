# The emulated PX4's telemetry with the real PX4 EKF2's estimate error on this bench: what real
# PX4 SITL (main 02e73e3b6f48, configs/firmware/px4_quad_x.params) reported against the physics'
# truth, paper mission, 10-40 s, quad, ANNB and PID flights (scripts/firmware_flight px4
# configs/vehicles/paper_quad.yaml {annb,pid} configs/missions/paper_sim.yaml OUT, then the
# flight log's x_m.. against truth.csv; docs/real_firmware.md "The estimate error"). Per axis
# x, y, z (NED) or roll, pitch, yaw. The IMU is the realistic set's. Values measured, not chosen.
seed: 1
sensors:
  position:                             # m, NED
    bias: [0.0, 0.0, -0.0063]           # m: mean error, both flights (-6.29 / -6.33 mm in z; x, y < 0.3 mm)
    drift_std: [0.0044, 0.0062, 0.0043] # m: std of the error (x 4.39 / 4.38, y 6.53 / 5.98, z 4.05 / 4.49 mm)
    drift_tau_s: 0.8                    # s: 1/e autocorrelation time (x 0.44, y 0.70-0.96, z 1.2 s)
    delay_s: 0.005                      # s: chosen (the realistic set's)
  velocity:                             # m/s, NED
    noise_std: 0.003                    # m/s: the error above 1 Hz (total 7.6, below 1 Hz 7.0 mm/s in x)
    drift_std: [0.0075, 0.0100, 0.0064] # m/s: the error below 1 Hz (x 7.0-7.9, y 10.2-10.5, z 6.2-6.7 mm/s)
    drift_tau_s: 0.7                    # s: x 0.50-0.53, y 0.76-1.22, z 1.2 s
    delay_s: 0.005                      # s: chosen
  attitude:                             # rad: roll, pitch, yaw
    bias: [0.0002, 0.0044, 0.0]         # rad: mean error (pitch +4.4 mrad); yaw's +40 mrad left out: the
                                        #   mission's heading is taken from the estimate at its start
    drift_std: [0.0007, 0.0008, 0.011]  # rad: std (yaw 11 mrad)
    drift_tau_s: 1.4                    # s: roll 1.1, pitch 3.1, yaw 1.4 s
  gyro: {noise_std: 0.005, bias: 0.002}   # rad/s: the realistic set's (the flight log's p error: 5.7 mrad/s std)
  accel: {noise_std: 0.05, bias: 0.02}    # m/s^2: the realistic set's
