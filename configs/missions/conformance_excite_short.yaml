# The excitation mission shortened for CI (14 s like paper_sim_short): a chirp and a doublet on
# roll and pitch while the arm moves. See conformance_excite.yaml.
name: conformance_excite_short
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
metrics_windows:
  excitation: [6.0, 14.0]
steps:
  - {step: takeoff, alt_m: 1.0, at_s: 1.0}
  - {step: hover, duration_s: 5.0, abort: {pos_err_above_m: 1.5}}
  - step: arm_joints
    duration_s: 8.0
    sines:
      - {joint: 1, amplitude_rad: 0.5, period_s: 20.0}
    excite:
      - {axis: roll, kind: chirp, amplitude_nm: 0.15, start_s: 0.5, duration_s: 3.0, f0_hz: 1.0, f1_hz: 8.0}     # N m, s, Hz
      - {axis: pitch, kind: chirp, amplitude_nm: 0.15, start_s: 3.5, duration_s: 3.0, f0_hz: 1.0, f1_hz: 8.0}
      - {axis: roll, kind: doublet, amplitude_nm: 0.15, start_s: 6.5, duration_s: 1.0, period_s: 0.5}
      - {axis: pitch, kind: doublet, amplitude_nm: 0.15, start_s: 7.0, duration_s: 1.0, period_s: 0.5}
    abort: {pos_err_above_m: 0.5, tilt_above_rad: 0.6}
  - {step: land}
