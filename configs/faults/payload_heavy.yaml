# 0.3 kg more than declared hangs at the gripper from 10 s (the model does not know).
name: payload_heavy
seed: 11
faults:
  - {kind: payload_mismatch, start_s: 10.0, mass_kg: 0.3}
