# Inner-loop excitation for the closed-loop conformance replay (sim-bridge conformance
# --closed-loop): torque chirps and doublets on each axis, added to what ANNB asks of the
# autopilot, while the arm moves. The setpoints the flight leaves in the log are the sequence
# replayed into the emulator. Amplitudes are a share of the controller's own torque (the arm's
# static pitch torque is 0.15 N m; roll / pitch torque RMS 0.45-0.55 N m, yaw 0.012-0.016 N m).
name: conformance_excite
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
metrics_windows:
  excitation: [6.0, 40.0]
steps:
  - {step: takeoff, alt_m: 1.0, at_s: 1.0}
  - {step: hover, duration_s: 5.0, abort: {pos_err_above_m: 1.5}}   # the take-off is a 1 m step
  - step: arm_joints
    duration_s: 34.0
    sines:
      - {joint: 1, amplitude_rad: 0.5, period_s: 20.0}
      - {joint: 2, amplitude_rad: 0.5, period_s: 15.0}
    excite:
      - {axis: roll, kind: chirp, amplitude_nm: 0.15, start_s: 1.0, duration_s: 8.0, f0_hz: 0.5, f1_hz: 8.0}      # N m, s, Hz
      - {axis: pitch, kind: chirp, amplitude_nm: 0.15, start_s: 10.0, duration_s: 8.0, f0_hz: 0.5, f1_hz: 8.0}
      - {axis: yaw, kind: chirp, amplitude_nm: 0.06, start_s: 19.0, duration_s: 8.0, f0_hz: 0.5, f1_hz: 8.0}
      - {axis: roll, kind: doublet, amplitude_nm: 0.15, start_s: 28.0, duration_s: 2.0, period_s: 0.5}
      - {axis: pitch, kind: doublet, amplitude_nm: 0.15, start_s: 30.0, duration_s: 2.0, period_s: 0.5}
      - {axis: yaw, kind: doublet, amplitude_nm: 0.06, start_s: 32.0, duration_s: 2.0, period_s: 0.5}
    abort: {pos_err_above_m: 0.5, tilt_above_rad: 0.6}
  - {step: land}
