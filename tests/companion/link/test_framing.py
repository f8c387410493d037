"""companion/link/framing.py against pymavlink's own encoder and parser: a stream of real
frames, cut at random points and with noise between, splits into exactly the frames sent."""

from __future__ import annotations

import os
import random

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.link.framing import split  # noqa: E402
from tests.companion.link.messages import FrameSink  # noqa: E402

CRC = {mid: cls.crc_extra for mid, cls in mavlink.mavlink_map.items()}


def _frames(n: int, seed: int = 3, signed: bool = False) -> tuple[list[bytes], list[int]]:
    buf = FrameSink()
    ap = mavlink.MAVLink(buf, srcSystem=1, srcComponent=1)
    if signed:
        ap.signing.secret_key = bytes(range(32))
        ap.signing.link_id = 1
        ap.signing.sign_outgoing = True
    rng = random.Random(seed)
    kinds = []
    for k in range(n):
        c = rng.randrange(4)
        if c == 0:
            ap.attitude_quaternion_send(k, 1.0, 0.0, 0.0, 0.0, rng.random(), 0.0, 0.0)
        elif c == 1:
            ap.local_position_ned_send(k, rng.random(), 0.0, 0.0, 0.0, 0.0, 0.0)
        elif c == 2:
            ap.attitude_send(k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            ap.statustext_send(6, b"x" * rng.randrange(1, 50))
        kinds.append(c)
    return buf.parts, kinds


ACCEPT = frozenset((mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                    mavlink.MAVLINK_MSG_ID_STATUSTEXT))


def _noise(rng: random.Random) -> bytes:
    """Line noise: any bytes, a false start-of-frame among them now and then (a known message
    id after it, so that its checksum tells it from a frame)."""
    b = bytes(rng.choice([x for x in range(256) if x not in (0xFD, 0xFE)]) for _ in range(rng.randrange(0, 9)))
    if rng.random() < 0.2:  # a false v2 header: LOCAL_POSITION_NED's id, a length, no frame
        b += bytes((0xFD, 28, 0, 0, 7, 1, 1, 32, 0, 0)) + bytes(rng.randrange(256) for _ in range(5))
    return b


def _stream(parts: list[bytes], noise: bool, seed: int) -> list[bytes]:
    rng = random.Random(seed)
    data = b"".join(p + (_noise(rng) if noise else b"") for p in parts)
    cuts = sorted(rng.sample(range(1, len(data)), 60))
    return [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)])]


def _split_stream(chunks: list[bytes]):
    rx, frames, seqs, skipped = bytearray(), [], [], 0
    for c in chunks:
        rx += c
        sp = split(rx, ACCEPT, CRC, (1, 1))
        del rx[:sp.consumed]
        frames += sp.frames
        seqs += sp.seqs
        skipped += sp.skipped
    return frames, seqs, skipped, rx


def test_a_stream_cut_anywhere_splits_into_the_frames_sent():
    parts, kinds = _frames(300)
    frames, seqs, skipped, rest = _split_stream(_stream(parts, noise=False, seed=1))
    assert frames == [p for p, k in zip(parts, kinds) if k != 2]
    assert seqs == [k % 256 for k in range(300)]  # every frame's sequence number, in order
    assert skipped == kinds.count(2) and not rest


def test_noise_between_frames_is_passed_over_and_every_frame_still_found():
    parts, kinds = _frames(300, seed=5)
    # a stream goes on: the zeros after the last frame stand for what comes next, which ends a
    # false header the noise began near the end (it waits for the bytes its length claims)
    frames, seqs, skipped, _ = _split_stream([*_stream(parts, noise=True, seed=2), bytes(300)])
    assert frames == [p for p, k in zip(parts, kinds) if k != 2]
    assert seqs == [k % 256 for k in range(300)]


def test_signed_frames_carry_their_signature_and_pymavlink_verifies_them():
    parts, kinds = _frames(40, signed=True)
    sp = split(b"".join(parts), ACCEPT, CRC, (1, 1))
    assert sp.frames == [p for p, k in zip(parts, kinds) if k != 2] and sp.consumed == len(b"".join(parts))
    rx = mavlink.MAVLink(None, 255, 191)
    rx.signing.secret_key = bytes(range(32))
    got = rx.parse_buffer(b"".join(sp.frames)) or []
    assert [m.get_type() for m in got] == [("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", None, "STATUSTEXT")[k]
                                           for k in kinds if k != 2]


def test_a_frame_with_a_wrong_checksum_is_noise():
    parts, _ = _frames(3)
    bad = bytearray(parts[1])
    bad[-1] ^= 0xFF
    sp = split(parts[0] + bytes(bad) + parts[2], None, CRC, (1, 1))
    assert sp.frames == [parts[0], parts[2]] and sp.bad >= 1 and sp.seqs == [0, 2]


def test_a_message_the_dialect_does_not_know_is_taken_by_its_length():
    """Firmwares send messages of newer dialects (PX4: ids 290, 291, 380, 410 ...): skipped as
    frames, their sequence numbers counted, the frames after them found."""
    parts, _ = _frames(2)
    unknown = bytearray(parts[0])
    unknown[7:10] = (60000).to_bytes(3, "little")  # an id no dialect has; its CRC cannot be checked
    unknown[4] = 1
    sp = split(bytes(unknown) + parts[1], ACCEPT, CRC, (1, 1))
    assert sp.frames == [parts[1]] and sp.skipped == 1 and sp.seqs == [1, 1] and sp.bad == 0


def test_in_a_datagram_a_frame_cut_short_is_noise_and_the_search_goes_on():
    parts, _ = _frames(3)
    torn = parts[0][:-3]
    sp = split(torn + parts[1] + parts[2], None, CRC, (1, 1), final=True)
    assert sp.frames == [parts[1], parts[2]] and sp.bad >= 1 and sp.consumed == len(torn + parts[1] + parts[2])
