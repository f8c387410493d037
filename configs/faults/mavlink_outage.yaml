# Both directions of MAVLink dead for 2 s. Expected: the companion sees stale state within
# 3 control periods, sends nothing computed from it, gives up control after safety.link_lost_s;
# the autopilot's offboard-loss failsafe (COM_OF_LOSS_T, COM_OBL_RC_ACT) takes the vehicle; the
# companion does not take it back when the link returns.
name: mavlink_outage
seed: 1
faults:
  - {kind: mavlink_outage, start_s: 10.0, duration_s: 2.0}   # s, bridge clock
