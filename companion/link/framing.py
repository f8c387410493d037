"""MAVLink frames found in a byte stream or a datagram by their headers and checksums, before
any message is decoded.

A firmware streams a thousand messages a second to its companion; the flight reads a handful
of kinds. Splitting the bytes into frames here (header, length, the frame's CRC with its
message's CRC_EXTRA, one C call) lets the link decode only the frames it reads, count the
autopilot's sequence numbers over every frame, and read a serial or TCP stream in whole
chunks instead of pymavlink's few bytes a call. Frames are as the MAVLink serialization
spec has them (https://mavlink.io/en/guide/serialization.html): v2 ``0xFD``, a 10-byte header,
the payload, the CRC, and a 13-byte signature when incompat flag 0x01 is set; v1 ``0xFE``, a
6-byte header, the payload, the CRC.

:func:`split` is pure: bytes in, frames and counts out; the caller keeps what it has not
consumed (an incomplete frame at the end of a stream chunk) for the next call.
"""

from __future__ import annotations

from dataclasses import dataclass, field

try:  # pymavlink's own dependency (its CRC in C)
    from fastcrc.crc16 import mcrf4xx
except ImportError:  # pragma: no cover - pymavlink without fastcrc: the same CRC in Python
    def mcrf4xx(data, crc: int = 0xFFFF) -> int:
        for b in data:
            tmp = b ^ (crc & 0xFF)
            tmp = (tmp ^ (tmp << 4)) & 0xFF
            crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
        return crc

V2_MAGIC, V1_MAGIC = 0xFD, 0xFE
V2_HEADER, V1_HEADER = 10, 6
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
_EXTRA = tuple(bytes((k,)) for k in range(256))


@dataclass
class Split:
    """What :func:`split` found: ``frames`` the whole frames of accepted messages (bytes, in
    order); ``seqs`` the sequence numbers of every whole frame from the target (in order);
    ``skipped`` whole frames of other messages; ``bad`` runs of bytes that were no frame (noise,
    a torn frame, a failed checksum); ``consumed`` how far the input was read (the rest is an
    incomplete frame)."""

    frames: list[bytes] = field(default_factory=list)
    seqs: list[int] = field(default_factory=list)
    skipped: int = 0
    bad: int = 0
    consumed: int = 0


_V2_START, _V1_START = bytes((V2_MAGIC,)), bytes((V1_MAGIC,))


def _next_magic(buf, i: int) -> int:
    a, b = buf.find(_V2_START, i), buf.find(_V1_START, i)
    return a if b < 0 else b if a < 0 else min(a, b)


def split(buf: bytes | bytearray, accept: frozenset[int] | None, crc_extra: dict[int, int],
          target: tuple[int, int], final: bool = False) -> Split:
    """The frames of ``buf``. ``accept``: the message ids to hand on (None: all); ``crc_extra``:
    the CRC_EXTRA of each message id the dialect knows; ``target``: (system, component) whose
    sequence numbers count; ``final``: no more bytes follow (a datagram), so a frame cut short
    is noise, not one to wait for. A frame whose checksum fails is noise: the search goes on
    one byte after its start. A frame of an id the dialect does not know cannot be checked and
    is taken by its length, as pymavlink takes it (firmwares send messages of newer dialects)."""
    out, n, i = Split(), len(buf), 0
    view = memoryview(buf)
    while i < n:
        j = _next_magic(buf, i)
        if j < 0:
            out.bad += 1
            i = n
            break
        if j > i:
            out.bad += 1
        i = j
        v2 = buf[i] == V2_MAGIC
        hdr = i + (V2_HEADER if v2 else V1_HEADER)
        if hdr > n:  # the header itself not yet whole
            if final:
                out.bad += 1
                i = n
            break
        plen = buf[i + 1]
        if v2:
            end = hdr + plen + 2 + (SIGNATURE_LEN if buf[i + 2] & IFLAG_SIGNED else 0)
            seq, src, comp = buf[i + 4], buf[i + 5], buf[i + 6]
            msgid = int.from_bytes(buf[i + 7:i + 10], "little")
        else:
            end = hdr + plen + 2
            seq, src, comp, msgid = buf[i + 2], buf[i + 3], buf[i + 4], buf[i + 5]
        if end > n:
            if final:  # cut short, or a false header in a datagram: the search goes on
                out.bad += 1
                i += 1
                continue
            break
        extra = crc_extra.get(msgid)
        if extra is not None and mcrf4xx(_EXTRA[extra], mcrf4xx(view[i + 1:hdr + plen], 0xFFFF)) != (
                buf[hdr + plen] | buf[hdr + plen + 1] << 8):
            out.bad += 1
            i += 1
            continue
        if (src, comp) == target:
            out.seqs.append(seq)
        if accept is None or msgid in accept:
            out.frames.append(bytes(view[i:end]))
        else:
            out.skipped += 1
        i = end
    out.consumed = i
    return out
