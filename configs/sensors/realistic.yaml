# The realistic sensor set of configs/scenarios/paper_sim_realistic.yaml, for the SITL bridge's
# telemetry (sim-bridge run --sensors FILE). Joint encoders are quantised by the virtual servos'
# own tick resolution; these channels are the vehicle's. All figures chosen (mocap + Pixhawk-class IMU).
seed: 1
sensors:
  position: {noise_std: 0.001, delay_s: 0.005, rate_hz: 120}   # m
  velocity: {noise_std: 0.01, delay_s: 0.005}                  # m/s
  attitude: {noise_std: 0.002}                                 # rad
  gyro: {noise_std: 0.005, bias: 0.002}                        # rad/s
  accel: {noise_std: 0.05, bias: 0.02}                         # m/s^2
