# 5 % of the servos' replies with a bad CRC for 6 s.
name: dxl_corrupt
seed: 6
faults:
  - {kind: dxl_corrupt, start_s: 8.0, duration_s: 6.0, percent: 5.0}
