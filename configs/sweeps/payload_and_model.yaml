# How ANNB's hold degrades with an undeclared payload and a wrong model of the UAV's mass.
# companion sweep --scenario configs/scenarios/paper_sim_realistic.yaml --grid configs/sweeps/payload_and_model.yaml --out results/sweep
controller: annb
window: arm_motion                 # the scenario's 10-40 s window
parameters:
  payload_kg: [0.0, 0.2, 0.375, 0.5]        # kg grasped at 15 s (the scenario's payload time)
  model_mass_scale: [0.9, 1.0, 1.1]         # the controller's UAV mass, x
  eta_scale: [0.5, 1.0, 2.0]                # NN learning rates, x
