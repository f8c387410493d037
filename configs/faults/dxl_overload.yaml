# Servo ID 12 (joint 2) reports an overload at 10 s: its shutdown turns its torque off and the
# joint swings free. Expected: the hardware-error poll (5 Hz) or the tracking check trips the
# arm fault.
name: dxl_overload
seed: 8
faults:
  - {kind: dxl_hardware_error, start_s: 10.0, ids: [12], error: overload}
