"""The lab's motion-capture system as the simulator serves it: a camera model of the plant's
rigid bodies (:mod:`.camera`: rate, latency, noise, occlusions, outages) behind a real mocap
wire protocol (:mod:`.qtm_server`: Qualisys QTM's real-time protocol, read by Qualisys' own
``qtm-rt`` client)."""
