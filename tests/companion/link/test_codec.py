"""companion/link/codec.py against pymavlink: every message the companion reads, as a firmware
sends it (v2 with MAVLink 2's trailing-zero truncation, v1, arrays, strings, an id the dialect
does not know), decodes to what pymavlink's own ``decode`` makes of the same frame; a setpoint
packed by ``frame_v2`` / ``MavLink.send_fields`` is byte for byte what pymavlink's ``send`` writes."""

from __future__ import annotations

import os
import random

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import all as mavlink  # noqa: E402

from companion.link.codec import FrameDecoder, frame_v2, wire_values  # noqa: E402
from companion.link.framing import split  # noqa: E402
from companion.link_service import FLIGHT_MSG_IDS  # noqa: E402
from tests.companion.link.messages import FrameSink  # noqa: E402

CRC = {mid: cls.crc_extra for mid, cls in mavlink.mavlink_map.items()}


def _sent(build, v1: bool = False) -> list[bytes]:
    """The frames pymavlink writes for ``build(mav)`` (which calls its ``*_send`` methods)."""
    buf = FrameSink()
    mav = mavlink.MAVLink(buf, srcSystem=1, srcComponent=1)
    build(mav, v1)
    return buf.parts


def _firmware_stream(mav, v1: bool) -> None:
    rng = random.Random(7)
    for k in range(40):
        r = [rng.uniform(-3, 3) for _ in range(9)]
        mav.attitude_quaternion_send(k, 1.0, 0.0, 0.0, 0.0, *r[:3], force_mavlink1=v1)
        mav.local_position_ned_send(k, *r[:6], force_mavlink1=v1)
        mav.highres_imu_send(k * 1000, *r, 0.0, 0.0, 0.0, 20.0, 0xFF, force_mavlink1=v1)
        mav.attitude_target_send(k, 0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5, force_mavlink1=v1)
    mav.heartbeat_send(2, 12, 1, 0, 4, force_mavlink1=v1)
    mav.statustext_send(4, b"PX4: arming denied", force_mavlink1=v1)
    mav.param_value_send(b"MC_ROLLRATE_P", 0.15, 9, 900, 3, force_mavlink1=v1)
    mav.command_ack_send(400, 0, force_mavlink1=v1)
    mav.timesync_send(0, 123456789, force_mavlink1=v1)
    mav.extended_sys_state_send(0, 2, force_mavlink1=v1)
    mav.local_position_ned_send(9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, force_mavlink1=v1)  # all zeros: cut to 1 byte


def _same(mine, theirs) -> None:
    assert type(mine) is type(theirs)
    assert mine.to_dict() == theirs.to_dict()
    for f in ("mlen", "seq", "srcSystem", "srcComponent", "msgId", "incompat_flags", "compat_flags"):
        assert getattr(mine._header, f) == getattr(theirs._header, f), f
    assert mine.get_msgbuf() == theirs.get_msgbuf() and mine.get_crc() == theirs.get_crc()
    assert mine._payload == theirs._payload and mine.get_type() == theirs.get_type()


def test_every_frame_decodes_as_pymavlink_decodes_it():
    for v1 in (False, True):
        frames = _sent(_firmware_stream, v1)
        dec = FrameDecoder(mavlink.mavlink_map, mavlink.MAVLink_header, mavlink.MAVLink_unknown)
        ref = mavlink.MAVLink(None)
        sp = split(b"".join(frames), None, CRC, (1, 1), final=True)
        assert len(sp.frames) == len(frames) == 167 and sp.bad == 0
        for f in sp.frames:
            _same(dec.decode(f), ref.decode(bytearray(f)))
    # the truncation was exercised: in v2 a LOCAL_POSITION_NED of zeros travels as one payload
    # byte (v1 frames are never cut)
    assert _sent(_firmware_stream)[-1][1] == 1 and _sent(_firmware_stream, True)[-1][1] == 28


def test_the_kinds_the_flight_reads_are_all_in_the_stream_above():
    kinds = {m.get_type() for m in (mavlink.MAVLink(None).decode(bytearray(f)) for f in _sent(_firmware_stream))}
    names = {mavlink.mavlink_map[i].msgname for i in FLIGHT_MSG_IDS}
    missing = names - kinds
    # the rest are decoded by the same rule (a plain struct, arrays, strings): checked one by one below
    for mid in FLIGHT_MSG_IDS:
        if mavlink.mavlink_map[mid].msgname in missing:
            cls = mavlink.mavlink_map[mid]
            zero = FrameDecoder(mavlink.mavlink_map, mavlink.MAVLink_header, mavlink.MAVLink_unknown)
            body = frame_v2(cls.id, cls.crc_extra, bytes(range(1, cls.unpacker.size + 1)), 5, 1, 1)
            _same(zero.decode(body), mavlink.MAVLink(None).decode(bytearray(body)))


def test_an_id_the_dialect_does_not_know_is_unknown_as_in_pymavlink():
    body = frame_v2(77777, 0, b"\x01\x02\x03", 9, 1, 1)
    mine = FrameDecoder(mavlink.mavlink_map, mavlink.MAVLink_header, mavlink.MAVLink_unknown).decode(body)
    theirs = mavlink.MAVLink(None).decode(bytearray(body))
    assert type(mine) is type(theirs) and mine.get_type() == theirs.get_type() == "UNKNOWN_77777"
    assert bytes(mine.get_msgbuf()) == bytes(theirs.get_msgbuf())


def test_the_setpoint_frame_is_pymavlinks_byte_for_byte():
    rng = random.Random(11)
    cls = mavlink.MAVLink_set_attitude_target_message
    for seq in (0, 1, 200, 255):
        for mask, q, rates in ((7, [1.0, 0.0, 0.0, 0.0], [rng.uniform(-2, 2) for _ in range(3)]),
                               (128, [0.9, 0.1, -0.2, 0.3], [0.0, 0.0, 0.0]),
                               (7, [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0])):
            args = (rng.randrange(1 << 31), 1, 1, mask, q, *rates, rng.random() * (seq > 0))
            buf = FrameSink()
            mav = mavlink.MAVLink(buf, srcSystem=1, srcComponent=191)
            mav.seq = seq
            mav.send(cls(*args))
            mine = frame_v2(cls.id, cls.crc_extra, cls.unpacker.pack(*wire_values(cls, args)), seq, 1, 191)
            assert mine == buf.parts[0]


def test_the_vision_frame_is_pymavlinks_byte_for_byte():
    from companion.mocap.forward import pose_covariance, vision_fields
    from companion.mocap.track import MocapFix

    cls = mavlink.MAVLink_vision_position_estimate_message
    cov = pose_covariance(0.001, 0.002)
    for seq, rc in ((0, 0), (37, 4), (255, 255)):
        fix = MocapFix(1234.567891, 1.0, 9, (1.5, -0.25, -1.0), (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, 2.9), 0.0)
        args = vision_fields(fix, rc, cov)
        buf = FrameSink()
        mav = mavlink.MAVLink(buf, srcSystem=1, srcComponent=191)
        mav.seq = seq
        mav.send(cls(*args))
        assert frame_v2(cls.id, cls.crc_extra, cls.unpacker.pack(*wire_values(cls, args)), seq, 1, 191) == buf.parts[0]
