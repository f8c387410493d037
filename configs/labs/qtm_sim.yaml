# The lab the simulator serves (sim-bridge physics --mocap configs/mocap/lab_default.yaml), as the
# companion's motion-capture service reads it: `companion fly --mocap configs/labs/qtm_sim.yaml`.
# For a real lab: QTM's host and the rigid body's name as QTM has them, its global frame's axes
# and where its X axis points.
system: qtm                  # Qualisys QTM real-time protocol, read with Qualisys' qtm-rt client
host: 127.0.0.1              # the QTM computer (firmware-flight: --mocap-address overrides host and port)
port: 22223                  # QTM's little-endian real-time port
body: uav                    # the vehicle's rigid body in the lab's project
lab_axes: z_up               # QTM's default global frame (X, Y on the floor, Z up); Motive: y_up
lab_heading_deg: 0.0         # heading of the lab's X axis from north, deg (the firmware's heading comes from the lab)
position_std_m: 0.001        # 1 sigma of a fix (m), sent as its covariance (the firmware lower-bounds it: EKF2_EVP_NOISE, VISO_POS_M_NSE)
rotation_std_rad: 0.002      # 1 sigma of its rotation (rad)
connect_timeout_s: 5.0       # s to reach the lab's system before the flight is refused
stream_rate_hz: null         # frames/s asked of the lab (QTM StreamFrames Frequency:n); null: every frame (240 here).
                             # 120 halves the service's cost on a slow onboard computer (docs/mocap.md)
forward_rate_hz: 100         # fixes forwarded to the autopilot per second (the EKFs fuse at 100 Hz)
lost_after_s: 0.2            # s without the body in the frames: LOST (logged; the firmware dead-reckons on its IMU)
stale_after_s: 0.1           # s without any frame: STALE (the lab's system or its network)
jump_m: 0.05                 # m beyond max_speed_m_s x gap between fixes: a jump, the reset counter moves
max_speed_m_s: 3.0           # m/s the vehicle can move between two fixes
min_rate_hz: 60              # solved frames/s below this over 0.5 s: SLOW (logged; fixes still forwarded)
settled_within_m: 0.01       # before taking the vehicle: the firmware's estimate within this of the lab's fix ...
settled_for_s: 2.0           # ... for this long on end (measured: PX4 armed 1.3 s after it began fusing held 8 cm off at first)
land_after_lost_s: 1.0       # s LOST or STALE during the mission: the companion lands (both firmwares dead-reckon on, measured
                             # drift 0.4-1.3 cm over 0.5 s, 4-12 cm over 3 s; neither fails safe with attitude setpoints)
origin_lat_lon_alt: [47.397742, 8.545594, 488.0]   # the lab on Earth (deg, deg, m AMSL): ArduPilot's EKF3 needs an origin without GNSS
