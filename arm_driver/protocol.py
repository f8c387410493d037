"""Dynamixel Protocol 2.0 codec: pure functions and an incremental stream parser. No I/O.

Packet: ``FF FF FD 00 | ID | LEN_L LEN_H | INSTR | PARAMS... | CRC_L CRC_H`` where LEN counts
instruction + params + CRC (status packets carry the error byte as their first param).
Instruction and params are byte-stuffed (``FF FF FD`` -> ``FF FF FD FD``) and the CRC is
computed over the stuffed packet. Facts and their sources: ``docs/wire_protocols.md``.

The parser never raises on wire data: bad CRC, bad length and truncated packets are counted
by typed reason and skipped, and it resynchronises on the next header.
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
STATUS = 0x55
MAX_LEN = 1024  # largest LEN field accepted from the wire (instruction + params + CRC)


class Instruction(enum.IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class StatusError(enum.IntEnum):
    """Bits 0-6 of a status packet's error byte (a number, not a bit field)."""

    NONE = 0
    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    DATA_RANGE = 4
    DATA_LENGTH = 5
    DATA_LIMIT = 6
    ACCESS = 7


ALERT_BIT = 0x80  # bit 7: hardware fault, read Hardware Error Status (70)


class HardwareError(enum.IntFlag):
    """Hardware Error Status (address 70) bits."""

    NONE = 0
    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


@dataclass(frozen=True)
class ErrorByte:
    code: StatusError
    alert: bool

    @staticmethod
    def decode(b: int) -> ErrorByte:
        return _ERROR_BYTES[b & 0xFF]


def _decode_error_byte(b: int) -> ErrorByte:
    low = b & 0x7F
    try:
        code = StatusError(low)
    except ValueError:
        code = StatusError.RESULT_FAIL  # undefined code: treat as a failed result
    return ErrorByte(code=code, alert=bool(b & ALERT_BIT))


#: every error byte decoded once (an enum lookup per status packet was a tenth of the bus's cost)
_ERROR_BYTES = tuple(_decode_error_byte(b) for b in range(256))


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


CRC_TABLE = _make_crc_table()  # computed once at import


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, no reflection), as ROBOTIS uses it."""
    t = CRC_TABLE
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ t[((crc >> 8) ^ b) & 0xFF]
    return crc


def stuff(body: bytes) -> bytes:
    """Byte-stuff instruction + params: every ``FF FF FD`` gets an extra ``FD``."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def frame(dxl_id: int, body: bytes, *, do_stuff: bool = True) -> bytes:
    """Header, ID, LEN and CRC around ``body`` (instruction + params); stuffed by default."""
    if not 0 <= dxl_id <= 0xFE:
        raise ValueError(f"Dynamixel ID must be 0..254, got {dxl_id}")
    sb = stuff(body) if do_stuff else body
    length = len(sb) + 2
    pkt = HEADER + bytes((dxl_id, length & 0xFF, length >> 8)) + sb
    c = crc16(pkt)
    return pkt + bytes((c & 0xFF, c >> 8))


def encode_instruction(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    return frame(dxl_id, bytes((instruction,)) + bytes(params))


def encode_status(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    return frame(dxl_id, bytes((STATUS, error & 0xFF)) + bytes(params))


def le(value: int, size: int) -> bytes:
    """Little-endian two's complement of ``value`` in ``size`` bytes."""
    return int(value).to_bytes(size, "little", signed=value < 0)


def from_le(data: bytes, signed: bool = False) -> int:
    return int.from_bytes(data, "little", signed=signed)


# --- instruction builders -------------------------------------------------------------------


def ping(dxl_id: int) -> bytes:
    return encode_instruction(dxl_id, Instruction.PING)


def read(dxl_id: int, address: int, length: int) -> bytes:
    return encode_instruction(dxl_id, Instruction.READ, le(address, 2) + le(length, 2))


def write(dxl_id: int, address: int, data: bytes) -> bytes:
    return encode_instruction(dxl_id, Instruction.WRITE, le(address, 2) + bytes(data))


def reboot(dxl_id: int) -> bytes:
    return encode_instruction(dxl_id, Instruction.REBOOT)


def sync_read(address: int, length: int, ids: Sequence[int], *, fast: bool = False) -> bytes:
    instr = Instruction.FAST_SYNC_READ if fast else Instruction.SYNC_READ
    return encode_instruction(BROADCAST_ID, instr, le(address, 2) + le(length, 2) + bytes(ids))


def sync_write(address: int, length: int, data_by_id: Mapping[int, bytes]) -> bytes:
    params = bytearray(le(address, 2) + le(length, 2))
    for dxl_id, data in data_by_id.items():
        if len(data) != length:
            raise ValueError(f"sync_write: ID {dxl_id} data is {len(data)} bytes, expected {length}")
        params += bytes((dxl_id,)) + bytes(data)
    return encode_instruction(BROADCAST_ID, Instruction.SYNC_WRITE, bytes(params))


def encode_fast_sync_status(entries: Sequence[tuple[int, int, bytes]]) -> bytes:
    """The single combined reply to FAST_SYNC_READ. entries: (id, error, data), all data the
    same length. Layout per the reference: header, ID 0xFE, LEN, 0x55, then per servo
    ``ERR ID DATA CRC_L CRC_H`` where each CRC is the running CRC of the packet so far and
    the last one closes the packet. Not byte-stuffed."""
    if not entries:
        raise ValueError("fast sync status needs at least one entry")
    n = len(entries)
    dlen = len(entries[0][2])
    length = 1 + n * (dlen + 4)
    pkt = bytearray(HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, STATUS)))
    for dxl_id, err, data in entries:
        if len(data) != dlen:
            raise ValueError("fast sync status entries must have equal data length")
        pkt += bytes((err & 0xFF, dxl_id)) + bytes(data)
        c = crc16(pkt)
        pkt += bytes((c & 0xFF, c >> 8))
    return bytes(pkt)


# --- decoded packets ------------------------------------------------------------------------


@dataclass(frozen=True)
class Packet:
    """A packet whose CRC checked. ``params`` is unstuffed and excludes instruction and, for
    status packets, the error byte. ``raw`` is the packet as received (stuffed)."""

    dxl_id: int
    instruction: int
    params: bytes
    raw: bytes
    error: ErrorByte | None = None  # status packets only

    @property
    def is_status(self) -> bool:
        return self.instruction == STATUS


@dataclass(frozen=True)
class FastSyncEntry:
    dxl_id: int
    error: ErrorByte
    data: bytes


def decode_fast_sync_status(pkt: Packet, data_length: int) -> list[FastSyncEntry]:
    """Split a FAST_SYNC_READ reply into per-servo entries. Raises ValueError if the packet
    does not have that shape (the packet's own CRC already checked)."""
    if pkt.dxl_id != BROADCAST_ID or not pkt.is_status:
        raise ValueError("not a fast sync status packet (ID must be 0xFE, instruction 0x55)")
    body = pkt.raw[8:-2]  # from the first ERR to before the final CRC (not stuffed)
    step = data_length + 4
    if (len(body) + 2) % step != 0:
        raise ValueError(f"fast sync body of {len(body) + 2} bytes is not a multiple of {step}")
    out = []
    for k in range(0, len(body) + 2, step):
        chunk = body[k : k + step]
        out.append(FastSyncEntry(dxl_id=chunk[1], error=ErrorByte.decode(chunk[0]),
                                 data=bytes(chunk[2 : 2 + data_length])))
    return out


class Reject(enum.Enum):
    """Why the parser dropped bytes."""

    BAD_CRC = "bad_crc"
    BAD_LENGTH = "bad_length"
    TRUNCATED = "truncated"  # a new header starts inside the declared packet, or flushed partial
    GARBAGE = "garbage_bytes"  # bytes outside any packet (counted per byte)


@dataclass
class StreamParser:
    """Incremental parser: ``feed(data)`` returns the complete valid packets found so far.

    Keeps at most one partial packet. ``flush()`` discards a partial packet (counted as
    TRUNCATED), which the bus calls when a transaction times out.
    """

    max_len: int = MAX_LEN
    rejects: Counter = field(default_factory=Counter)
    packets_ok: int = 0
    _buf: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        out: list[Packet] = []
        buf = self._buf
        while True:
            i = buf.find(HEADER)
            if i < 0:
                # keep a possible header prefix at the end
                keep = 0
                for k in (3, 2, 1):
                    if len(buf) >= k and HEADER.startswith(bytes(buf[-k:])):
                        keep = k
                        break
                dropped = len(buf) - keep
                if dropped:
                    self.rejects[Reject.GARBAGE] += dropped
                    del buf[:dropped]
                break
            if i > 0:
                self.rejects[Reject.GARBAGE] += i
                del buf[:i]
            if len(buf) < 7:
                break
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > self.max_len:
                self.rejects[Reject.BAD_LENGTH] += 1
                del buf[:1]  # resync after this header
                continue
            total = 7 + length
            if len(buf) < total:
                # A header inside the incomplete span means this one was cut short.
                j = buf.find(HEADER, 4)
                if 0 < j < len(buf):
                    self.rejects[Reject.TRUNCATED] += 1
                    del buf[:j]
                    continue
                break
            pkt_bytes = bytes(buf[:total])
            crc = pkt_bytes[-2] | (pkt_bytes[-1] << 8)
            if crc16(pkt_bytes[:-2]) != crc:
                j = pkt_bytes.find(HEADER, 4)
                self.rejects[Reject.TRUNCATED if j > 0 else Reject.BAD_CRC] += 1
                del buf[:1]
                continue
            del buf[:total]
            pkt = self._decode(pkt_bytes)
            if pkt is None:
                self.rejects[Reject.BAD_LENGTH] += 1
                continue
            self.packets_ok += 1
            out.append(pkt)
        return out

    @staticmethod
    def _decode(raw: bytes) -> Packet | None:
        dxl_id, instr = raw[4], raw[7]
        # Stuffing covers instruction + params (error byte included); fast sync replies
        # (status from the broadcast ID) are sent unstuffed.
        body = raw[7:-2] if (instr == STATUS and dxl_id == BROADCAST_ID) else unstuff(raw[7:-2])
        if instr == STATUS:
            if len(body) < 2:
                return None
            return Packet(dxl_id, instr, bytes(body[2:]), raw, ErrorByte.decode(body[1]))
        return Packet(dxl_id, instr, bytes(body[1:]), raw)

    def flush(self) -> None:
        if self._buf:
            if self._buf.startswith(HEADER[: min(4, len(self._buf))]) and len(self._buf) >= 4:
                self.rejects[Reject.TRUNCATED] += 1
            else:
                self.rejects[Reject.GARBAGE] += len(self._buf)
            self._buf.clear()

    @property
    def pending_bytes(self) -> int:
        return len(self._buf)
