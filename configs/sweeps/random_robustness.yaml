# Random draws over payload, wind, model errors and gains (companion sweep --random ...).
controller: annb
window: arm_motion
seed: 1
samples: 16
parameters:
  payload_kg: [0.0, 0.5]
  wind_peak_m_s: [0.0, 3.0]
  model_mass_scale: [0.85, 1.15]
  model_inertia_scale: [0.7, 1.3]
  k_pos_scale: [0.8, 1.25]
