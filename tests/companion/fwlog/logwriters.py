"""Minimal writers of the two firmware log formats, written from their specifications, so the
readers are tested on files whose contents are known exactly.

- ULog: PX4's "ULog File Format" (docs.px4.io, dev_log/ulog_file_format): a 16-byte header
  (magic ``ULog\\x01\\x12\\x35``, version, uint64 start stamp), then messages of
  ``uint16 size, uint8 type, payload``: 'F' format definitions (``name:type field;...``, the first
  field ``uint64_t timestamp``), 'A' subscriptions (uint8 multi_id, uint16 msg_id, name), 'D'
  data (uint16 msg_id, the packed fields), 'I' info (uint8 key length, "type name" key, value).
- DataFlash: ArduPilot's binary log: each message ``0xA3 0x95 id payload``; message 128 (FMT)
  defines the others: ``Type B, Length B`` (whole message, header included), ``Name char[4],
  Format char[16], Columns char[64]``; format letters Q uint64, f float, B uint8, H uint16,
  N char[16], Z char[64], b int8.
"""

from __future__ import annotations

import struct
from pathlib import Path

_ULOG_TYPES = {"uint64_t": "Q", "float": "f", "uint8_t": "B", "int8_t": "b", "uint16_t": "H"}


class ULogWriter:
    def __init__(self):
        self.defs, self.data, self.ids = bytearray(), bytearray(), {}

    @staticmethod
    def _msg(kind: bytes, payload: bytes) -> bytes:
        return struct.pack("<HB", len(payload), kind[0]) + payload

    def info(self, key_type: str, key: str, value: bytes) -> None:
        k = f"{key_type} {key}".encode()
        self.defs += self._msg(b"I", struct.pack("<B", len(k)) + k + value)

    def topic(self, name: str, fields: list[tuple[str, str]]) -> None:
        """fields: (type, name) after the timestamp, e.g. ("float[4]", "q")."""
        spec = ";".join(f"{t} {n}" for t, n in [("uint64_t", "timestamp"), *fields]) + ";"
        self.defs += self._msg(b"F", f"{name}:{spec}".encode())
        msg_id = len(self.ids)
        fmt = "<Q"
        for t, _ in fields:
            base, _, count = t.partition("[")
            fmt += (count.rstrip("]") if count else "") + _ULOG_TYPES[base]
        self.ids[name] = (msg_id, fmt)
        self.data += self._msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())

    def write(self, name: str, t_us: int, *values) -> None:
        msg_id, fmt = self.ids[name]
        self.data += self._msg(b"D", struct.pack("<H", msg_id) + struct.pack(fmt, t_us, *values))

    def save(self, path: Path) -> Path:
        header = b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0)
        path.write_bytes(header + bytes(self.defs) + bytes(self.data))
        return path


class DataflashWriter:
    _SIZES = {"Q": 8, "f": 4, "B": 1, "b": 1, "H": 2, "h": 2, "i": 4, "I": 4, "N": 16, "Z": 64, "n": 4}
    _PACK = {"N": "16s", "Z": "64s", "n": "4s"}

    def __init__(self):
        self.buf, self.fmts = bytearray(), {}
        self.define(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")

    def define(self, type_id: int, name: str, fmt: str, columns: str) -> None:
        length = 3 + sum(self._SIZES[c] for c in fmt)
        self.fmts[name] = (type_id, fmt)
        if name != "FMT":
            self._emit("FMT", type_id, length, name.encode(), fmt.encode(), columns.encode())
        else:
            self._emit("FMT", 128, 89, b"FMT", fmt.encode(), columns.encode())

    def _emit(self, name: str, *values) -> None:
        type_id, fmt = self.fmts[name]
        pack = "<" + "".join(self._PACK.get(c, c) for c in fmt)
        self.buf += bytes((0xA3, 0x95, type_id)) + struct.pack(pack, *values)

    def write(self, name: str, *values) -> None:
        self._emit(name, *[v.encode() if isinstance(v, str) else v for v in values])

    def save(self, path: Path) -> Path:
        path.write_bytes(bytes(self.buf))
        return path
