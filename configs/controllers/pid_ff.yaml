# PID_ff: the cascade PID plus the coupling feed-forward: paper Table "Parameters of Controllers", column PID.
# Units are our reading of the paper (it gives none): see companion/control/pid.py.
type: pid
coupling_model: paper            # PID_ff: the paper's coupling model fed forward
gains:
  kp_xy: 5.0                     # (m/s)/m; paper table kp_xy
  kp_z: 4.0                      # (m/s)/m; paper table kp_z
  kp_vxvy: 1.5                   # (m/s^2)/(m/s); paper table
  kp_vz: 5.0                     # (m/s^2)/(m/s); paper table
  ki_vxvy: 0.02                  # (m/s^2)/m; paper table
  ki_vz: 0.02                    # (m/s^2)/m; paper table
  kd_vxvy: 1.0                   # (m/s^2)/(m/s^2); paper table
  kd_vz: 1.0                     # (m/s^2)/(m/s^2); paper table
  kp_phitheta: 6.5               # (rad/s)/rad; paper table
  kp_psi: 3.5                    # (rad/s)/rad; paper table
  kp_pq: 0.8                     # N m/(rad/s); paper table
  kp_r: 2.0                      # N m/(rad/s); paper table
  ki_pq: 0.2                     # N m/rad; paper table
  ki_r: 0.5                      # N m/rad; paper table
  kd_pq: 0.03                    # N m/(rad/s^2); paper table
  kd_r: 0.02                     # N m/(rad/s^2); paper table
d_filter:                        # design note 9: D terms through a first-order low-pass
  velocity_cutoff_hz: 5.0        # Hz; PX4 MPC_VELD_LP default
  rate_cutoff_hz: 30.0           # Hz; PX4 IMU_DGYRO_CUTOFF default
integrator_limits:
  velocity_m_s2: 3.0             # m/s^2 clamp on ki * integral; chosen
  rate_nm: 0.5                   # N m clamp on ki * integral; chosen
max_tilt_rad: 0.6                # rad; chosen
