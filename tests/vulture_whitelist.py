"""Names vulture reports as unused that are used, each with why (read by ``tests/test_dead_code.py``).

Vulture sees attribute reads in the source; these are read otherwise: counters and records
printed or serialised whole (``repr``, ``dataclasses.asdict``, ``as_dict``), protocol tables kept
complete, callbacks a library calls, fields a user's file may carry. Anything else it reports
is dead and goes.
"""

# ruff: noqa: B018, F821
# counters of stats records, printed whole (repr) and returned in the CLIs' summaries
_.transactions, _.truncated, _.bad_length, _.garbage_bytes, _.unexpected_packets, _.rtt_max_ms  # BusStats
_.instructions, _.corrupted, _.bad_instructions  # the virtual Dynamixel bus's stats
_.dropped_to_vehicle, _.dropped_from_vehicle, _.delayed, _.duplicated, _.reordered  # LinkFaultStats
_.messages_out  # BridgeStats
_.packets, _.sensors_out, _.gps_out, _.ground_truth_out, _.ignored, _.non_lockstep, _.pace_reanchors  # physics stats
_.firmware_logs  # FlightRecord, written to firmware_flight.json by asdict
_.segment_torque_error  # ClosedLoopResult: per-segment errors for a caller that plots them
# complete protocol and unit tables (Dynamixel Protocol 2.0 e-Manual; XM430 control table)
_.FACTORY_RESET, _.CRC, _.INPUT_VOLTAGE, _.MOTOR_ENCODER, _.ELECTRICAL_SHOCK
_.RAD_S2_PER_ACC_UNIT  # Profile Acceleration's unit, 214.577 rev/min^2
_.READY  # PX4's AUTO.READY sub-mode, in the mode table for decoding
# fields of result records and of users' files
_.notes  # a vehicle file's free-text notes
_.rates_desired_frd_rad_s  # ControllerOutput: the attitude loop's virtual control, for diagnosis
_.iterations, _.pitch_error_rad  # IkSolution: how the solve went
_.spread_momentum_frd_nms  # CouplingWrench: the links' spread momentum (paper error 4)
_.ft_noise_force_n  # scenario: the F/T sensor's force noise (the paper's MAPE table is torque only)
_.pilot_landed_it, _.setpoints_after_take_over, _.last_setpoint_after_take_over_s  # FaultRecord: fault.json
_.serial_link  # FlightRecord: firmware_flight.json's bytes over the serial line
_.cpu_quota  # FlightRecord: firmware_flight.json's CPU quota and the kernel's throttle counts
# set for pymavlink / asyncio, which read them
_.sign_outgoing, _.allow_unsigned_callback, _.robust_parsing, _.secret_key  # pymavlink's signing and parser
_.datagram_received  # asyncio.DatagramProtocol callback
_.connection_made, _.connection_lost, _.data_received  # asyncio.Protocol callbacks (the QTM RT server)
_.commands  # ServerStats: mocap.json's count of the commands the QTM server took
_.residual_m  # MocapFix: the lab's fit residual, for users of the fix
_.writeable  # numpy's array flag: shared zero and bias arrays made read-only
# pytest's own names
_.pytestmark  # module-level marks
_.quad_path  # a fixture, requested by name
_.v_b  # reference_newton_euler.coupling_wrench takes the UAV velocity to show the wrench ignores it
_._signed, _._msgbuf, _._crc  # codec.FrameDecoder: the header fields pymavlink's own decode sets on a message
_.me  # tests/companion/test_heap.py: a reference cycle
