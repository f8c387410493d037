# Rotor 1 (plant numbering, front right at 30 deg) gives 70 % of its thrust from 10 s.
name: rotor_loss
seed: 12
faults:
  - {kind: rotor_loss, start_s: 10.0, rotor: 1, thrust_fraction: 0.7}
