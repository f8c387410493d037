# Telemetry and setpoints delayed 4 ms + up to 4 ms jitter (a busy radio / USB hub) for 6 s.
name: mavlink_delay
seed: 3
faults:
  - {kind: mavlink_delay, start_s: 8.0, duration_s: 6.0, delay_s: 0.004, jitter_s: 0.004}
