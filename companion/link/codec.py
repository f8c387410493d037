"""MAVLink messages from frames already checked, and frames from payloads already packed, on
pymavlink's own message classes and tables, without its byte-at-a-time parser or its message
objects on the way out.

:func:`companion.link.framing.split` has found each frame and checked its CRC; pymavlink's
``parse_buffer`` would search the same bytes again, copy them through its buffer and check the
CRC a second time (40 % of the receive path's time in flight). :class:`FrameDecoder` builds the
message object pymavlink's ``MAVLink.decode`` builds (the same class, field order, arrays,
strings, header) straight from the frame. :func:`frame_v2` is the other way: the header, the
payload with its trailing zeros cut (MAVLink 2 truncation) and the CRC, as pymavlink's
``MAVLink_message._pack`` writes them, for a payload packed with the message class's own
``unpacker``. Neither signs nor checks signatures: a signed link keeps pymavlink's path
(:class:`companion.link.mav.MavLink`). Frame layout: https://mavlink.io/en/guide/serialization.html
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable
from dataclasses import dataclass

from companion.link.framing import (
    IFLAG_SIGNED,
    SIGNATURE_LEN,
    V1_HEADER,
    V1_MAGIC,
    V2_HEADER,
    V2_MAGIC,
    mcrf4xx,
)

_V2_HEAD = struct.Struct("<BBBBBBB")  # magic, length, flags, seq, system, component; the 3-byte id follows


@dataclass(frozen=True)
class _Plan:
    """How one message id's payload becomes its class's constructor arguments."""

    cls: type
    size: int  # bytes the class's unpacker reads (a truncated payload is zero-padded to it)
    picks: tuple[tuple[int, int], ...]  # per constructor argument: (index in the unpacked tuple, array length)
    strings: tuple[int, ...]  # constructor arguments that are char arrays (NULs cut off the end)


def _plan_of(cls) -> _Plan:
    """Field order and arrays as pymavlink's ``decode`` takes them from ``orders`` / ``lengths``."""
    lengths = cls.lengths
    zero = cls.unpacker.unpack(bytes(cls.unpacker.size))
    picks, strings = [], []
    for k, order in enumerate(cls.orders):
        tip = sum(lengths[:order])
        if isinstance(zero[tip], bytes):  # a char array unpacks as one bytes object (struct 's')
            picks.append((tip, 1))
            strings.append(k)
        else:
            picks.append((tip, lengths[order]))
    return _Plan(cls, cls.unpacker.size, tuple(picks), tuple(strings))


class FrameDecoder:
    """Whole frames (bytes; v1 or v2, CRC already checked) -> pymavlink message objects.

    ``mavlink_map``: the dialect's message id -> class table; ``header``: its ``MAVLink_header``;
    ``unknown``: its ``MAVLink_unknown`` (what an id the dialect does not know becomes)."""

    def __init__(self, mavlink_map: dict[int, type], header: Callable, unknown: Callable):
        self._map, self._header, self._unknown = mavlink_map, header, unknown
        self._plans: dict[int, _Plan | None] = {}

    def _plan(self, msgid: int) -> _Plan | None:
        try:
            return self._plans[msgid]
        except KeyError:
            cls = self._map.get(msgid)
            plan = self._plans[msgid] = None if cls is None else _plan_of(cls)
            return plan

    def decode(self, frame: bytes):
        if frame[0] == V2_MAGIC:
            hl, iflags, cflags = V2_HEADER, frame[2], frame[3]
            seq, src, comp = frame[4], frame[5], frame[6]
            msgid = int.from_bytes(frame[7:10], "little")
        elif frame[0] == V1_MAGIC:
            hl, iflags, cflags = V1_HEADER, 0, 0
            seq, src, comp, msgid = frame[2], frame[3], frame[4], frame[5]
        else:
            raise ValueError(f"not a MAVLink frame: starts with 0x{frame[0]:02x}")
        mlen = frame[1]
        plan = self._plan(msgid)
        if plan is None:
            return self._unknown(msgid, frame)
        sig = SIGNATURE_LEN if iflags & IFLAG_SIGNED else 0
        payload = frame[hl:hl + mlen]
        if mlen < plan.size:
            payload += bytes(plan.size - mlen)
        t = plan.cls.unpacker.unpack(payload[:plan.size])
        args = [t[tip] if n == 1 else list(t[tip:tip + n]) for tip, n in plan.picks]
        for k in plan.strings:
            args[k] = args[k].rstrip(b"\x00")
        m = plan.cls(*args)
        end = len(frame) - 2 - sig
        m._signed = False
        m._msgbuf = bytearray(frame)
        m._payload = bytearray(frame[6:end])  # as pymavlink keeps it
        m._crc = frame[end] | frame[end + 1] << 8
        m._header = self._header(msgid, iflags, cflags, mlen, seq, src, comp)
        return m


def frame_v2(msgid: int, crc_extra: int, payload: bytes, seq: int, src: int, comp: int) -> bytes:
    """An unsigned MAVLink 2 frame of ``payload`` (the message's fields packed in wire order by
    its class's ``unpacker``), trailing zero bytes cut down to one."""
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    body = _V2_HEAD.pack(V2_MAGIC, plen, 0, 0, seq, src, comp) + msgid.to_bytes(3, "little") + payload[:plen]
    crc = mcrf4xx(bytes((crc_extra,)), mcrf4xx(memoryview(body)[1:], 0xFFFF))
    return body + crc.to_bytes(2, "little")


@functools.cache
def _wire_plan(cls) -> tuple[tuple[int, int], ...]:
    """Per wire field of ``cls``: (its constructor argument's index, its array length)."""
    index = {name: k for k, name in enumerate(cls.fieldnames)}
    return tuple((index[name], n) for name, n in zip(cls.ordered_fieldnames, cls.lengths, strict=True))


def wire_values(cls, args) -> list:
    """A message's constructor arguments (``fieldnames`` order) as the flat list its
    ``unpacker`` packs: wire order (``ordered_fieldnames``), arrays spread, as its ``pack``."""
    out: list = []
    for k, n in _wire_plan(cls):
        if n == 1:
            out.append(args[k])
        else:
            out.extend(args[k])
    return out
