"""The lab's motion capture into the autopilot's estimator: the lab's stream read with its own
client library (:mod:`.service`), each frame turned into NED (``aerial_common.frames``),
tracked (:mod:`.track`: tracking, occluded, lost, stale, jumps) and forwarded as MAVLink
``VISION_POSITION_ESTIMATE`` (:mod:`.forward`)."""
