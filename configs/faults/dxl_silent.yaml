# Servo ID 13 (joint 3) stops answering at 10 s and never comes back (a cut cable).
# Expected: arm fault after safety.arm_fault_cycles, arm frozen, ANNB without feed-forward,
# the vehicle holds position.
name: dxl_silent
seed: 7
faults:
  - {kind: dxl_silent, start_s: 10.0, ids: [13]}
