# The default motion-capture lab: what `sim-bridge physics --mocap FILE` serves and
# `sim-bridge firmware-flight --mocap FILE` flies. A Qualisys / OptiTrack-class system over
# a 3-5 m volume with a well-marked rigid body.
system: qtm                 # wire protocol: Qualisys QTM's real-time protocol (RT 1.25, TCP 22223)
lab_axes: z_up              # QTM's default global frame: X and Y on the floor, Z up (X is north here)
rate_hz: 240                # frames per second: Miqus / Prime-class cameras run 100-360 Hz
latency_s: 0.010            # capture -> frame on the wire; Motive and QTM report 5-15 ms end to end
position_noise_m: 0.001     # 1 sigma per axis: sub-mm in a calibrated volume, 1 mm with margin
rotation_noise_rad: 0.002   # 1 sigma per axis (0.1 deg): a 4-5 marker body of 20-30 cm spread
occlusion_rate_hz: 0.5      # a short marker occlusion (body not solved) starts every 2 s on average
occlusion_s: 0.05           # and lasts 12 frames (an arm link passing in front of markers)
outages: []                 # [[start_s, duration_s], ...]: the body lost (clock: the mission's start)
seed: 7                     # the noise and occlusion draws
bodies:
  uav: vehicle              # the body's name in the lab -> what it follows on the plant
  gripper: end_effector     # the arm's tool-centre point (markers on the gripper), link 4's axes
