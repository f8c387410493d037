# Both directions of MAVLink dead for 0.1 s: what the autopilot sees when the companion's
# computer stalls that long (a scheduling stall, a blocked process). Expected: the autopilot
# flies the last setpoint through it (shorter than COM_OF_LOSS_T / GUID_TIMEOUT), the companion
# declares the state stale, and on the first fresh state resumes control with one cycle that
# spans the gap: no command spike, no abort, the mission flown to the end.
name: mavlink_stall
seed: 1
faults:
  - {kind: mavlink_outage, start_s: 12.0, duration_s: 0.1}   # s, bridge clock
