"""ArduPilot SITL's JSON physics interface: the servo packet in, the state JSON out. Pure codec.

SITL (``sim_vehicle.py --model JSON:<ip>``) sends one little-endian binary packet per physics
frame to UDP 9002 and waits for the reply, which it takes to the packet's sender address:

* 16 channels: ``u16 magic = 18458, u16 frame_rate_hz, u32 frame_count, u16 pwm_us[16]`` (40 B);
* 32 channels (``SERVO_32_ENABLE = 1``): ``magic = 29569`` and ``pwm_us[32]`` (72 B).

``frame_rate_hz`` is ``SIM_RATE_HZ``; the physics steps ``1 / frame_rate_hz`` per new frame.
``frame_count`` increments by one per frame: equal to the last is a repeat (SITL resends while
it waits, every 10 s when idle), a jump is lost frames, lower is a SITL restart.

The reply is one JSON object on its own line (a newline before and after), with
``timestamp`` (s, physics time), ``imu.gyro`` (rad/s, body FRD), ``imu.accel_body`` (m/s^2,
specific force, body FRD), ``position`` (m, NED from the origin), ``velocity`` (m/s, NED) and
``quaternion`` ([w, x, y, z], body -> NED).
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass

import numpy as np

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEAD = struct.Struct("<HHI")
_FORMS = {MAGIC_16: 16, MAGIC_32: 32}


class PacketError(ValueError):
    """A datagram that is not a servo packet; the message says what is wrong."""


@dataclass(frozen=True, eq=False)
class ServoPacket:
    frame_rate_hz: int
    frame_count: int
    pwm_us: np.ndarray  # (16,) or (32,) uint16 as float


def decode_servo_packet(data: bytes) -> ServoPacket:
    if len(data) < _HEAD.size:
        raise PacketError(f"servo packet of {len(data)} bytes is shorter than its {_HEAD.size}-byte header")
    magic, rate, count = _HEAD.unpack_from(data)
    n = _FORMS.get(magic)
    if n is None:
        raise PacketError(f"servo packet magic {magic} is neither {MAGIC_16} (16 channels) nor {MAGIC_32} (32)")
    want = _HEAD.size + 2 * n
    if len(data) != want:
        raise PacketError(f"{n}-channel servo packet (magic {magic}) has {len(data)} bytes, expected {want}")
    if rate == 0:
        raise PacketError("servo packet frame_rate_hz is 0")
    pwm = np.frombuffer(data, dtype="<u2", count=n, offset=_HEAD.size).astype(float)
    return ServoPacket(rate, count, pwm)


@dataclass(frozen=True)
class FrameVerdict:
    kind: str  # "first" | "next" | "repeat" | "lost" | "reset"
    lost: int = 0  # frames skipped (kind "lost")


@dataclass(frozen=True)
class FrameTracker:
    """Frame-counter bookkeeping, pure: ``verdict, tracker = tracker.see(count)``."""

    last: int | None = None

    def see(self, count: int) -> tuple[FrameVerdict, FrameTracker]:
        if self.last is None:
            return FrameVerdict("first"), FrameTracker(count)
        if count == self.last:
            return FrameVerdict("repeat"), self
        if count < self.last:
            return FrameVerdict("reset"), FrameTracker(count)
        if count == self.last + 1:
            return FrameVerdict("next"), FrameTracker(count)
        return FrameVerdict("lost", count - self.last - 1), FrameTracker(count)


def throttle_from_pwm(pwm_us: np.ndarray, pwm_min_us: float, pwm_max_us: float) -> np.ndarray:
    """PWM (us) -> throttle 0..1 (ArduPilot's MOT_PWM_MIN / MOT_PWM_MAX range)."""
    return np.clip((pwm_us - pwm_min_us) / (pwm_max_us - pwm_min_us), 0.0, 1.0)


_STATE_LINE = ('\n{"timestamp":%r,"imu":{"gyro":[%r,%r,%r],"accel_body":[%r,%r,%r]},'
               '"position":[%r,%r,%r],"velocity":[%r,%r,%r],"quaternion":[%r,%r,%r,%r]}\n')


def encode_state(timestamp_s: float, gyro_frd_rad_s, accel_body_frd_m_s2, pos_ned_m, vel_ned_m_s,
                 quat_wxyz) -> bytes:
    """The reply line, ASCII, newline before and after as SITL's own examples send it.

    Formatted by hand (a frame at 1.2 kHz: json.dumps of the nested document was a tenth of the
    frame's cost): ``repr`` of a finite float is what json writes for it. A non-finite value
    goes through json.dumps, which spells it as SITL's parser expects (NaN, Infinity)."""
    vals = (round(float(timestamp_s), 9), *np.concatenate(
        (gyro_frd_rad_s, accel_body_frd_m_s2, pos_ned_m, vel_ned_m_s, quat_wxyz), dtype=float).tolist())
    if len(vals) == 17 and all(map(math.isfinite, vals)):
        return (_STATE_LINE % vals).encode("ascii")
    doc = {
        "timestamp": round(float(timestamp_s), 9),
        "imu": {"gyro": [float(v) for v in gyro_frd_rad_s],
                "accel_body": [float(v) for v in accel_body_frd_m_s2]},
        "position": [float(v) for v in pos_ned_m],
        "velocity": [float(v) for v in vel_ned_m_s],
        "quaternion": [float(v) for v in quat_wxyz],
    }
    return ("\n" + json.dumps(doc, separators=(",", ":")) + "\n").encode("ascii")
