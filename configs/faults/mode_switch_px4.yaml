# The operator switches to POSCTL at 10 s. Expected: the companion stops at once, the autopilot flies.
name: mode_switch_px4
seed: 13
faults:
  - {kind: mode_switch, start_s: 10.0, mode: POSCTL}
