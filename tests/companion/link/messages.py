"""Stand-ins for pymavlink's decoded messages, as the state assembler reads them (a type and
the fields by name), for tests that feed it directly; and a sink for the frames pymavlink writes."""

from __future__ import annotations


class Msg:
    def __init__(self, kind: str, **fields):
        self._kind = kind
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._kind


def att(t_ms: int, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)) -> Msg:
    """An ATTITUDE_QUATERNION stamped ``t_ms`` (autopilot ms)."""
    return Msg("ATTITUDE_QUATERNION", time_boot_ms=t_ms, q1=q[0], q2=q[1], q3=q[2], q4=q[3],
               rollspeed=rates[0], pitchspeed=rates[1], yawspeed=rates[2])


class FrameSink:
    """A file for pymavlink's ``MAVLink(file)``: each frame it writes, as bytes, in ``parts``."""

    def __init__(self):
        self.parts: list[bytes] = []

    def write(self, b):
        self.parts.append(bytes(b))
