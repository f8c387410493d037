"""Qualisys QTM's real-time protocol (RT protocol 1.25, little endian, TCP), served from the
camera model, so that the lab's own client library (``qtm-rt``) reads the simulator as it
reads QTM.

What is served, as the QTM RT documentation defines it: every packet is ``<u32 size, u32
type>`` then the payload (size counts the header). On connect the server says ``QTM RT
Interface connected`` (a Command packet). Commands (case-insensitive, NUL-terminated):
``Version n`` -> ``Version set to n``; ``QTMVersion``; ``ByteOrder``; ``GetState`` -> an
Event packet; ``GetParameters General|6D|All`` -> an XML packet (the bodies' names in
``The_6D/Body/Name``); ``GetCurrentFrame 6D|6DRes``; ``StreamFrames AllFrames|Frequency:n|
FrequencyDivisor:n 6D|6DRes`` -> Data packets until ``StreamFrames Stop``. Anything else ->
an Error packet naming it. A Data packet: ``<i64 timestamp_us, u32 frame, u32 components>``,
each component ``<u32 size, u32 type>``; 6D (type 5) and 6D-with-residual (type 11) are
``<i32 bodies, i16 drop_rate, i16 out_of_sync>`` then per body ``3 f32`` position (mm),
``9 f32`` rotation matrix (column-major) and, for type 11, ``f32`` residual (mm).

The physics drives it: :meth:`QtmRtServer.publish` takes the frames the camera made due and
writes them to every streaming client without waiting (a client that does not read loses
frames, counted, as a stalled TCP stream would).
"""

from __future__ import annotations

import asyncio
import logging
import struct
from dataclasses import dataclass, field

from sim_bridge.mocap.camera import MocapFrame
from sim_bridge.mocap.profile import MocapProfile

log = logging.getLogger(__name__)

DEFAULT_PORT = 22223  # QTM's little-endian RT port
PROTOCOL_VERSION = "1.25"
PACKET_ERROR, PACKET_COMMAND, PACKET_XML, PACKET_DATA, PACKET_EVENT = 0, 1, 2, 3, 6
COMPONENT_6D, COMPONENT_6D_RES = 5, 11
EVENT_CAPTURE_STARTED = 3
_HEADER = struct.Struct("<II")
_DATA_HEADER = struct.Struct("<qII")
_COMPONENT = struct.Struct("<II")
_BODIES = struct.Struct("<ihh")
_BODY_6D = struct.Struct("<12f")
_BODY_6D_RES = struct.Struct("<13f")
_COMPONENTS = {"6d": COMPONENT_6D, "6dres": COMPONENT_6D_RES}
#: a client with more than this unsent loses frames instead of growing the buffer
MAX_CLIENT_BUFFER_BYTES = 64 * 1024


def packet(kind: int, payload: bytes) -> bytes:
    return _HEADER.pack(_HEADER.size + len(payload), kind) + payload


def text_packet(kind: int, text: str) -> bytes:
    return packet(kind, text.encode() + b"\0")


def data_packet(frame: MocapFrame, components: tuple[int, ...]) -> bytes:
    parts = []
    for comp in components:
        body = _BODY_6D_RES if comp == COMPONENT_6D_RES else _BODY_6D
        rows = b"".join(body.pack(*b.pos_lab_mm, *b.rot_lab_colmajor, *((b.residual_mm,) if comp == COMPONENT_6D_RES
                                                                       else ())) for b in frame.bodies)
        payload = _BODIES.pack(len(frame.bodies), 0, 0) + rows
        parts.append(_COMPONENT.pack(_COMPONENT.size + len(payload), comp) + payload)
    head = _DATA_HEADER.pack(int(round(frame.capture_t_s * 1e6)), frame.frame_number, len(parts))
    return packet(PACKET_DATA, head + b"".join(parts))


def parameters_xml(profile: MocapProfile, what: set[str]) -> str:
    xml = [f"<QTM_Parameters_Ver_{PROTOCOL_VERSION}>"]
    if what & {"all", "general"}:
        xml.append(f"<General><Frequency>{profile.rate_hz:g}</Frequency><Capture_Time>0</Capture_Time>"
                   f"<Cameras>0</Cameras></General>")
    if what & {"all", "6d"}:
        xml.append(f"<The_6D><Bodies>{len(profile.bodies)}</Bodies>")
        xml += [f"<Body><Name>{name}</Name><Color R=\"255\" G=\"0\" B=\"0\"/></Body>" for name, _ in profile.bodies]
        xml.append("</The_6D>")
    xml.append(f"</QTM_Parameters_Ver_{PROTOCOL_VERSION}>")
    return "".join(xml)


@dataclass
class ServerStats:
    connections: int = 0
    commands: int = 0
    errors: int = 0  # commands refused
    frames_sent: int = 0
    frames_dropped: int = 0  # not sent: the client's buffer was full


@dataclass
class _Stream:
    components: tuple[int, ...]
    divisor: int = 1


@dataclass(eq=False)
class _Client(asyncio.Protocol):
    server: QtmRtServer
    transport: asyncio.Transport | None = None
    buf: bytes = b""
    stream: _Stream | None = None
    latest: MocapFrame | None = None
    frames_seen: int = 0
    _pending_one: list = field(default_factory=list)  # GetCurrentFrame requests waiting for a frame

    def connection_made(self, transport) -> None:
        self.transport = transport
        self.server.clients.add(self)
        self.server.stats.connections += 1
        transport.write(text_packet(PACKET_COMMAND, "QTM RT Interface connected"))

    def connection_lost(self, exc) -> None:
        self.server.clients.discard(self)

    def data_received(self, data: bytes) -> None:
        self.buf += data
        while len(self.buf) >= _HEADER.size:
            size, kind = _HEADER.unpack_from(self.buf)
            if size < _HEADER.size or size > 65536:
                self._error(f"bad packet size {size}")
                self.transport.close()
                return
            if len(self.buf) < size:
                return
            body, self.buf = self.buf[_HEADER.size:size], self.buf[size:]
            if kind != PACKET_COMMAND:
                self._error(f"packet type {kind} not handled (commands only)")
                continue
            self.server.stats.commands += 1
            self._command(body.rstrip(b"\0").decode(errors="replace").strip())

    def _reply(self, text: str) -> None:
        self.transport.write(text_packet(PACKET_COMMAND, text))

    def _error(self, text: str) -> None:
        self.server.stats.errors += 1
        if self.transport is not None:
            self.transport.write(text_packet(PACKET_ERROR, text))

    def _command(self, line: str) -> None:
        words = line.split()
        verb = words[0].lower() if words else ""
        args = [w.lower() for w in words[1:]]
        if verb == "version" and args:
            self._reply(f"Version set to {words[1]}")
        elif verb == "qtmversion":
            self._reply("QTM Version is 2024.2 (build sim-bridge)")
        elif verb == "byteorder":
            self._reply("Byte order is little endian")
        elif verb == "getstate":
            self.transport.write(packet(PACKET_EVENT, bytes([EVENT_CAPTURE_STARTED])))
        elif verb == "getparameters":
            self.transport.write(text_packet(PACKET_XML, parameters_xml(self.server.profile, set(args) or {"all"})))
        elif verb == "getcurrentframe":
            comps = self._components(args)
            if comps is not None:
                self._send_frame(self.latest, comps) if self.latest is not None else self._pending_one.append(comps)
        elif verb == "streamframes":
            self._stream_command(args)
        else:
            self._error(f"Parse error: {line!r} is not a command of this server")

    def _components(self, names: list[str]) -> tuple[int, ...] | None:
        bad = [n for n in names if n not in _COMPONENTS]
        if bad or not names:
            self._error(f"Parse error: components {bad or names} (served: 6D, 6DRes)")
            return None
        return tuple(_COMPONENTS[n] for n in names)

    def _stream_command(self, args: list[str]) -> None:
        if args[:1] == ["stop"]:
            self.stream = None
            return
        if not args:
            self._error("Parse error: StreamFrames needs AllFrames, Frequency:n or FrequencyDivisor:n")
            return
        rate = self.server.profile.rate_hz
        try:
            if args[0] == "allframes":
                divisor = 1
            elif args[0].startswith("frequency:"):
                divisor = max(1, round(rate / float(args[0].split(":", 1)[1])))
            elif args[0].startswith("frequencydivisor:"):
                divisor = max(1, int(args[0].split(":", 1)[1]))
            else:
                raise ValueError(args[0])
        except ValueError:
            self._error(f"Parse error: StreamFrames {args[0]!r}")
            return
        comps = self._components(args[1:])
        if comps is not None:
            self.stream = _Stream(comps, divisor)

    def _send_frame(self, frame: MocapFrame, comps: tuple[int, ...]) -> None:
        if self.transport.get_write_buffer_size() > MAX_CLIENT_BUFFER_BYTES:
            self.server.stats.frames_dropped += 1
            return
        self.transport.write(data_packet(frame, comps))
        self.server.stats.frames_sent += 1

    def frame(self, frame: MocapFrame) -> None:
        self.latest = frame
        self.frames_seen += 1
        for comps in self._pending_one:
            self._send_frame(frame, comps)
        self._pending_one.clear()
        if self.stream is not None and self.frames_seen % self.stream.divisor == 0:
            self._send_frame(frame, self.stream.components)


class QtmRtServer:
    """``async with QtmRtServer(profile, host, port) as s:`` then ``s.publish(frames)``."""

    def __init__(self, profile: MocapProfile, host: str = "127.0.0.1", port: int = DEFAULT_PORT):
        self.profile, self.host, self.port = profile, host, port
        self.clients: set[_Client] = set()
        self.stats = ServerStats()
        self._server: asyncio.AbstractServer | None = None

    async def __aenter__(self) -> QtmRtServer:
        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(lambda: _Client(self), self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]
        return self

    async def __aexit__(self, *exc) -> None:
        for c in list(self.clients):
            if c.transport is not None:
                c.transport.close()
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()

    def publish(self, frames: list[MocapFrame]) -> None:
        for f in frames:
            for c in list(self.clients):
                if c.transport is not None and not c.transport.is_closing():
                    c.frame(f)
