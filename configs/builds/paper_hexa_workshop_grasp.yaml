# BUILT VEHICLE: paper_hexa_workshop.yaml grasping a 375 g payload nobody declared at 9 s of the
# mission (the short paper mission: during the arm's motion; the paper mission: in its hover).
# As paper_hexa_workshop.yaml otherwise: paper_hexa.yaml as a
# workshop builds it. Only the plant flies this file; the firmware's parameters and the
# companion's model keep the nominal vehicle. Each figure: unit in the key, reason beside it.
# Rotor lists are in the plant's numbering (sim_bridge/plant/rotors.py: azimuth 30, 90, 150, 210, 270, 330 deg).
name: paper_hexa_workshop_grasp
nominal_vehicle: ../vehicles/paper_hexa.yaml

uav:
  mass_scale: 1.07                       # -; 2.65 -> 2.84 kg: wiring, GNSS mast, mocap markers, a heavier battery lead
  inertia_scale: [1.12, 1.10, 1.08]      # -; per FRD axis: ESCs, LEDs and cables out on the arms
  cog_offset_frd_m: [0.008, -0.004, 0.015]  # m; battery strapped 8 mm forward and 4 mm left, hung 15 mm below o

rotors:
  thrust_scale: [1.03, 0.97, 1.01, 0.98, 1.02, 0.99] # -; one batch of props on a thrust stand spreads +-2-5 %
  torque_scale: [1.05, 0.96, 0.98, 1.02, 1.03, 0.97] # -; their drag torque spreads more than their thrust
  max_speed_scale: 0.96                  # -; the motors' KV under load, 4 % below the file's
  time_constant_s: 0.04                  # s; 10-inch props measured 30-60 ms (file: 30 ms)

battery:
  speed_sag_per_min: 0.010               # -; a 3S LiPo loses ~0.1 V/cell per minute at hover current, speed follows voltage

drag:
  linear_frd_n_per_m_s: [0.25, 0.25, 0.35]  # N/(m/s); rotor induced drag plus the frame's, a 0.55 m hexa at low speed

arm:
  link_mass_scale: [1.05, 1.08, 1.08, 1.15]  # -; servo cables along the links; a camera on the gripper
  link_com_offset_m:                         # m, link frame i; the cables and the camera move the centroids
    - [0.000, 0.000, 0.002]
    - [0.004, 0.000, 0.000]
    - [0.004, 0.000, 0.000]
    - [0.008, 0.000, 0.003]

payload:
  mass_kg: 0.375                         # kg; the paper's 3.75 N load (Sec. IV-B), as a mass the gripper picks up
  grasp_at_mission_s: 9.0                # s of the mission; the companion is never told
