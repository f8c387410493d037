# 10 % of packets duplicated and 10 % reordered each way for 6 s.
name: mavlink_dup_reorder
seed: 4
faults:
  - {kind: mavlink_duplicate, start_s: 8.0, duration_s: 6.0, percent: 10.0}
  - {kind: mavlink_reorder, start_s: 8.0, duration_s: 6.0, percent: 10.0}
