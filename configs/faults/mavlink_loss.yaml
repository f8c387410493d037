# 10 % packet loss each way for 6 s: the loop must ride through it.
name: mavlink_loss
seed: 2
faults:
  - {kind: mavlink_loss, start_s: 8.0, duration_s: 6.0, percent: 10.0}
