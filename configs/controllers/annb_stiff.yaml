# ANNB with stiffer position and attitude gains, for a vehicle that is not its file (configs/builds/*.yaml).
# The paper's gains put the attitude poles at -3.3 rad/s: 0.05 kg m^2 x 11 = 0.55 N m per rad, so a 0.45 N m
# centroid torque is 0.8 rad of tilt until the network has learned it (a heavy build tipped at lift-off, and a
# 375 g grasp, ~0.9 N m at full reach, aborted). Chosen on the training missions (configs/missions/
# conformance_excite_short.yaml on the builds); reported on the held-out paper missions (docs/builds.md).
type: annb
coupling_model: paper            # paper | exact | none; paper = the paper's method
gains:
  k1: 2.0                        # 1/s, x position; paper table
  k2: 2.5                        # 1/s, x velocity; chosen (paper 0.3): poles -2.25 +- 1.2j for 1.26 rad/s
  k3: 2.0                        # 1/s, y position; paper table
  k4: 2.5                        # 1/s, y velocity; chosen (paper 0.3)
  k5: 2.5                        # 1/s, z position; paper table
  k6: 0.9                        # 1/s, z velocity; paper table
  k7: 6.0                        # 1/s, roll; chosen (paper 4.0): poles -6.2, -11.8 rad/s
  k8: 12.0                       # 1/s, roll rate; chosen (paper 2.5): 3.7 N m per rad at J_b 0.05
  k9: 6.0                        # 1/s, pitch; chosen (paper 4.0)
  k10: 12.0                      # 1/s, pitch rate; chosen (paper 2.5)
  k11: 9.2                       # 1/s, yaw; paper table
  k12: 3.56                      # 1/s, yaw rate; paper table
learning_rates:                  # eta_i; paper table x5 (x, y); attitude the paper's (x10 before: see below)
  x: 0.03
  y: 0.03
  z: 0.04
  phi: 0.03                      # x10 (0.3) adapted faster than the real firmware's torque path answers: on
  theta: 0.03                    # real ArduCopter the attitude NNs limit-cycled and the hexa fell (abort at 6 s),
  psi: 0.03                      # on real PX4 the yaw rate sat at its limit 65 % of cycles; with 0.03 both fly
                                 # (sim-bridge firmware-flight ... paper_sim_short: 0 / 2 saturated cycles)
rbf:                             # design note 6: not in the paper, all chosen
  nodes_per_dim: 11              # grid of 11 x 11 centres over the normalised (z_odd, z_even) input
  width: 3.0                     # b, normalised units; |S|^2 ~ 100 at the origin
  input_scale_position: [0.05, 0.1]    # m, m/s that map to 1 in the NN input; chosen
  input_scale_attitude: [0.05, 0.2]    # rad, rad/s that map to 1; chosen
  weight_norm_max: [3.0, 3.0, 3.0, 5.0, 5.0, 5.0]   # |W_i| bound per channel (projection); chosen
command_filter:                  # design note 6: derivatives of phi_d, theta_d; chosen
  natural_freq_rad_s: 40.0       # rad/s, >> attitude loop (~3.3 rad/s), << control rate
  damping: 1.0
max_tilt_rad: 0.6                # rad (34 deg) clip on phi_d, theta_d; chosen
