# 5 % of the servos' replies lost for 6 s: retries and the last good reading cover it.
name: dxl_drop
seed: 5
faults:
  - {kind: dxl_drop, start_s: 8.0, duration_s: 6.0, percent: 5.0}
