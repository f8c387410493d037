"""Real autopilot firmware SITL (ArduCopter, PX4) run against ``sim-bridge physics``: where the
binaries are, how a fresh run folder is laid out, which ports an instance takes, and one flight
of the companion through them all (:mod:`.flight`)."""
