# The paper's simulation (Sec. IV-B), ideal: perfect states, ideal actuators (commanded thrust
# and torque applied directly), joints follow the trajectory exactly. docs/model.md
# "The scenarios that anchor the numbers".
name: paper_sim
kind: closed_loop
vehicle: ../vehicles/paper_hexa.yaml             # the truth plant's vehicle
controller_vehicle: ../vehicles/paper_hexa.yaml  # the controllers' own model (separate object)
controllers:
  pid: ../controllers/pid.yaml
  pid_ff: ../controllers/pid_ff.yaml
  annb: ../controllers/annb.yaml
duration_s: 40.0          # s; the paper does not say; two periods of q2 after 10 s
physics_rate_hz: 1000     # Hz; plant step
control_rate_hz: 1000     # Hz; the paper's sim rate is not given; ideal = every physics step
actuators: ideal          # ideal | rotors
joints: prescribed        # prescribed | servo
start_pos_ned_m: [0.0, 0.0, 0.0]   # paper: "initial position ... origin"
takeoff: {time_s: 1.0, altitude_m: 1.0}   # paper: "at 1s ... takes off to a height of 1m" (step)
arm_trajectory:           # paper equation manipulator_motion
  base_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
  sines:
    - {joint: 1, amplitude_rad: 1.0471975511965976, period_s: 20.0, start_s: 10.0}   # q1 = pi/3 sin(pi/10 (t-10))
    - {joint: 2, amplitude_rad: 1.0471975511965976, period_s: 15.0, start_s: 10.0}   # q2 = pi/3 sin(2pi/15 (t-10))
disturbances:
  step_forces:
    - {force_ned_n: [0.0, 0.0, 3.75], start_s: 15.0}   # paper: 3.75 N step along Z at 15 s
sensors: ideal
estimator: {mode: ideal}
metrics_windows:          # [start_s, end_s] over which mean / max / RMSE of |error| are taken
  all: [0.0, 40.0]        # the paper's table (Z includes the 1 m take-off step)
  arm_motion: [10.0, 40.0]
seed: 0
