# BUILT VEHICLE (sim-bridge physics --build, firmware-flight --build): paper_hexa.yaml with a
# bigger battery, worn motors and cheaper props: errors of 10-25 %, what a research aircraft
# reaches after a season of changes nobody wrote back into its file. Only the plant flies this;
# the firmware's parameters and the companion's model keep the nominal vehicle.
# Rotor lists are in the plant's numbering (sim_bridge/plant/rotors.py: azimuth 30, 90, 150, 210, 270, 330 deg).
name: paper_hexa_heavy
nominal_vehicle: ../vehicles/paper_hexa.yaml

uav:
  mass_scale: 1.15                       # -; 2.65 -> 3.05 kg: a 5000 mAh battery for the 3300 of the file, a companion computer
  inertia_scale: [1.25, 1.20, 1.15]      # -; per FRD axis: the heavier battery is long along x
  cog_offset_frd_m: [0.015, 0.006, 0.020]  # m; the battery's tray 15 mm forward, 6 mm right, 20 mm below o

rotors:
  thrust_scale: [1.05, 0.95, 1.02, 0.96, 1.04, 0.97] # -; unbalanced, unmatched props: +-5 %
  torque_scale: [1.08, 0.94, 0.97, 1.03, 1.05, 0.95] # -
  max_speed_scale: 0.93                  # -; worn bearings and a warm motor: 7 % below the file's speed (thrust 0.86)
  time_constant_s: 0.05                  # s; heavier props on the same motors (file: 30 ms)

battery:
  speed_sag_per_min: 0.015               # -; an older pack sags faster under load

drag:
  linear_frd_n_per_m_s: [0.35, 0.35, 0.45]  # N/(m/s); the battery and the computer in the airflow

arm:
  link_mass_scale: [1.10, 1.15, 1.12, 1.20]  # -; an aluminium bracket, cables, a heavier gripper
  link_com_offset_m:                         # m, link frame i
    - [0.000, 0.002, 0.004]
    - [0.008, 0.000, 0.000]
    - [0.006, 0.000, 0.002]
    - [0.012, 0.000, 0.004]

payload: null                            # none
