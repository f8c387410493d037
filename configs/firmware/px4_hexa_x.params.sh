# PX4 SITL (none_iris, simulator_mavlink) reconfigured as the paper's hexa X for
# `sim-bridge physics --backend px4-hil` with configs/vehicles/paper_hexa.yaml.
# Paste into the pxh> shell, then `param save` and restart PX4.
# Geometry: PX4 hex_x.toml (motor 1 mid right CW, 2 mid left CCW, 3 front left CW, 4 rear right
# CCW, 5 front right CCW, 6 rear left CW), scaled to the 0.275 m arm; CA_ROTORn_KM > 0 is CCW.
param set CA_ROTOR_COUNT 6
param set CA_ROTOR0_PX 0.0
param set CA_ROTOR0_PY 0.275
param set CA_ROTOR0_KM -0.016
param set CA_ROTOR1_PX 0.0
param set CA_ROTOR1_PY -0.275
param set CA_ROTOR1_KM 0.016
param set CA_ROTOR2_PX 0.238
param set CA_ROTOR2_PY -0.1375
param set CA_ROTOR2_KM -0.016
param set CA_ROTOR3_PX -0.238
param set CA_ROTOR3_PY 0.1375
param set CA_ROTOR3_KM 0.016
param set CA_ROTOR4_PX 0.238
param set CA_ROTOR4_PY 0.1375
param set CA_ROTOR4_KM 0.016
param set CA_ROTOR5_PX -0.238
param set CA_ROTOR5_PY -0.1375
param set CA_ROTOR5_KM -0.016
param set HIL_ACT_FUNC5 105
param set HIL_ACT_FUNC6 106
param set MAV_TYPE 13
# thrust = CT * u^2 in the plant: quadratic thrust model
param set THR_MDL_FAC 1.0
# computed: hover collective thrust = 3.353 kg * 9.81 / (6 * 12.15 N)
param set MPC_THR_HOVER 0.45
# offboard loss: 1 s, then land (safer than position hold with an arm under the vehicle)
param set COM_OF_LOSS_T 1.0
param set COM_OBL_RC_ACT 4
