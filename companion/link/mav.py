"""Asyncio MAVLink link for the companion: one pymavlink connection (UDP, TCP or serial), a
reader task that files every message, the companion's own heartbeat as an onboard computer,
commands that wait for their COMMAND_ACK with timeout and bounded retries, parameter reads and
message-interval requests.

Layering as crazyflie-lib-python: this is the link; vehicle state assembly
(:mod:`companion.link.state`) and the offboard state machine (:mod:`companion.app`) sit on it.
Constructors do no I/O; ``async with`` opens and closes; every task has an owner (the link)
and is cancelled on exit.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2 framing, before pymavlink is imported

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.link.codec import FrameDecoder, frame_v2, wire_values  # noqa: E402
from companion.link.framing import split  # noqa: E402

log = logging.getLogger(__name__)

COMPANION_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
#: bytes read from a serial or TCP stream at a time (a UART at 921600 baud brings ~370 in 4 ms)
STREAM_READ_BYTES = 4096


_INT_TYPES = {mavlink.MAV_PARAM_TYPE_UINT8: "<B", mavlink.MAV_PARAM_TYPE_INT8: "<b",
              mavlink.MAV_PARAM_TYPE_UINT16: "<H", mavlink.MAV_PARAM_TYPE_INT16: "<h",
              mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT32: "<i"}


def param_value_of(msg, bytewise: bool) -> float:
    """PARAM_VALUE -> its value. ``bytewise``: an integer parameter's bits sit in the float
    field (PX4); otherwise the float is the value (ArduPilot's C cast). MAVLink parameter
    protocol, "Parameter Encoding"."""
    v = float(msg.param_value)
    fmt = _INT_TYPES.get(int(msg.param_type))
    if bytewise and fmt is not None:
        raw = struct.pack("<f", v)
        size = struct.calcsize(fmt)
        return float(struct.unpack(fmt, raw[:size])[0])
    return v


class LinkError(RuntimeError):
    pass


class CommandRefused(LinkError):
    """The autopilot answered a command with something other than ACCEPTED."""

    def __init__(self, command: int, result: int, reason: str | None):
        self.command, self.result, self.reason = command, result, reason
        name = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] else result
        super().__init__(f"command {command} refused: {name}" + (f" ({reason})" if reason else ""))


class CommandTimeout(LinkError):
    pass


@dataclass
class LinkStats:
    received: int = 0
    bad_data: int = 0
    foreign: int = 0  # well-formed, but from another system or component: not listened to
    signing_rejects: int = 0  # unsigned, wrongly signed or replayed (with a key configured)
    lost: int = 0  # messages the autopilot sent that never arrived (gaps in its sequence numbers)
    skipped: int = 0  # well-formed frames of messages the companion does not read, left unparsed
    sent: int = 0
    retries: int = 0
    timesync_answered: int = 0  # the autopilot's TIMESYNC requests answered
    #: TIMESYNC round trips (s) and offsets (autopilot clock - ours, s), newest last
    rtt_s: list = field(default_factory=list)
    offset_s: list = field(default_factory=list)

    def timesync_summary(self) -> dict:
        if not self.rtt_s:
            return {"samples": 0}
        r, o = sorted(self.rtt_s), sorted(self.offset_s)
        return {"samples": len(r), "rtt_ms_p50": 1e3 * r[len(r) // 2], "rtt_ms_max": 1e3 * r[-1],
                "offset_s_median": o[len(o) // 2]}


class MavLink:
    def __init__(self, url: str, target_system: int = 1, target_component: int = 1,
                 clock: Callable[[], float] = time.monotonic, heartbeat_hz: float = 1.0,
                 signing_key: bytes | None = None, accept_ids: frozenset[int] | None = None):
        self.url = url
        #: message ids filed (None: all); the others are skipped unparsed (:meth:`_drain`)
        self.accept_ids = accept_ids
        self._rx = bytearray()  # a stream's bytes not yet split into frames
        #: the connection's dialect (mavutil's: all), from :meth:`__aenter__`: CRC_EXTRA per message
        #: id for the framing, and the decoder of the frames it checked
        self._crc_table: dict[int, int] = {}
        self._decoder: FrameDecoder | None = None
        self.target_system, self.target_component = target_system, target_component
        self.param_bytewise = False  # set from the heartbeat: how integer parameters are encoded
        self.clock = clock
        self.heartbeat_hz = heartbeat_hz
        self._signing_key = signing_key
        self.conn = None
        self.latest: dict[str, tuple[float, object]] = {}  # type -> (receive time, message)
        self.statustexts: list[tuple[float, str]] = []
        self.stats = LinkStats()
        self._listeners: list[Callable[[object, float], None]] = []
        self._acks: dict[int, asyncio.Future] = {}
        self._tasks: list[asyncio.Task] = []
        self._ts_sent: dict[int, float] = {}
        self._last_seq: int | None = None  # the autopilot's last sequence number seen

    async def __aenter__(self) -> MavLink:
        url, kw = self.url, {}
        if url.startswith("serial:"):  # serial:/dev/ttyAMA0:921600 -> device + baud
            dev, _, baud = url[len("serial:"):].rpartition(":")
            if not baud.isdigit() or not dev:
                raise LinkError(f"serial endpoint {url!r}: expected serial:DEVICE:BAUD")
            url, kw = dev, {"baud": int(baud)}
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=self.target_system,
                                                   source_component=COMPANION_COMPID, autoreconnect=True, **kw)
        except (OSError, OverflowError, ValueError) as exc:
            raise LinkError(f"cannot open MAVLink endpoint {self.url!r}: {exc}") from exc
        dialect = sys.modules[type(self.conn.mav).__module__]
        self._crc_table = {mid: cls.crc_extra for mid, cls in dialect.mavlink_map.items()}
        self._decoder = FrameDecoder(dialect.mavlink_map, dialect.MAVLink_header, dialect.MAVLink_unknown)
        if self._signing_key is not None:
            from aerial_common.signing import enable_signing

            enable_signing(self.conn.mav, self._signing_key, link_id=1)
        self._tasks = [asyncio.create_task(self._reader(), name="mav-reader"),
                       asyncio.create_task(self._heartbeat(), name="mav-heartbeat"),
                       asyncio.create_task(self._timesync(), name="mav-timesync")]
        return self

    async def __aexit__(self, *exc) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):  # noqa: BLE001 - closing
                pass
        if self.conn is not None:
            self.conn.close()

    def add_listener(self, fn: Callable[[object, float], None]) -> None:
        self._listeners.append(fn)

    # ------------------------------------------------------------------ tasks
    async def _reader(self) -> None:
        """Wakes when the link's descriptor is readable (the event loop's selector), drains
        every complete message, and sleeps again: no polling. A sub-millisecond poll loop
        woke the process ~2500 times a second for ~1000 messages and was a third of its CPU.
        Links without a descriptor (pymavlink sets none on some platforms) fall back to
        polling; one that changes it (a reconnected TCP link) is registered again."""
        loop = asyncio.get_running_loop()
        readable = asyncio.Event()
        fd = None

        def recheck() -> None:  # now and then, the descriptor is checked again (one timer, re-armed)
            nonlocal timer
            readable.set()
            timer = loop.call_later(0.1, recheck)

        timer = loop.call_later(0.1, recheck)
        try:
            while True:
                cur = getattr(self.conn, "fd", None)
                if cur != fd:
                    if fd is not None:
                        loop.remove_reader(fd)
                    fd = cur
                    if fd is not None:
                        loop.add_reader(fd, readable.set)
                readable.clear()  # before draining: a message after the drain sets it again
                self._drain()
                if fd is None:
                    await asyncio.sleep(0.0005)
                    continue
                # woken by the descriptor or by the recheck timer. Not asyncio.wait_for with a
                # timeout: before Python 3.12 it can swallow a cancellation that meets the
                # timeout, and the link's close then waits on this task for ever (seen: a hang
                # after landing); nor a timer per wait, which cost 4 % of the process
                await readable.wait()
        finally:
            timer.cancel()
            if fd is not None:
                loop.remove_reader(fd)

    def _drain(self) -> None:
        """File every message the link has ready.

        The bytes (a UDP datagram, or what a serial or TCP stream has ready) are split into
        frames by :mod:`companion.link.framing` and only the frames of ``accept_ids`` go to
        pymavlink's parser, past mavutil's per-message bookkeeping (its message tables, a copy
        of every instanced message, loss counts the companion keeps itself; a third of the
        receive path's cost) and its reads of a few bytes at a time on a stream. A datagram's
        incomplete tail is noise; a stream's waits for the next read."""
        conn = self.conn
        udp = isinstance(conn, mavutil.mavudp)
        while True:
            try:
                data = conn.recv() if udp else conn.recv(STREAM_READ_BYTES)
            except (OSError, ConnectionError) as exc:
                log.warning("mavlink read: %s", exc)
                return
            if not data:
                return
            if conn.first_byte:
                conn.auto_mavlink_version(data)
            if udp:
                buf = data
            else:
                self._rx += data
                buf = self._rx
            sp = split(buf, self.accept_ids, self._crc_table, (self.target_system, self.target_component),
                       final=udp)  # a datagram ends with its last frame; a stream goes on
            if not udp:
                del self._rx[:sp.consumed]
            for seq in sp.seqs:
                self._count_seq(seq)
            self.stats.skipped += sp.skipped
            self.stats.bad_data += sp.bad
            if self._signing_key is None:  # checked frames, decoded once (companion.link.codec)
                decode = self._decoder.decode
                for f in sp.frames:
                    self._file(decode(f))
            else:  # pymavlink checks each frame's signature
                for m in conn.mav.parse_buffer(b"".join(sp.frames)) or ():
                    self._file(m)

    def _count_seq(self, seq: int) -> None:
        if self._last_seq is not None:
            self.stats.lost += (seq - self._last_seq - 1) % 256  # the autopilot's sequence gaps
        self._last_seq = seq

    def _file(self, m) -> None:
        kind = m.get_type()
        if kind == "BAD_DATA":
            self.stats.bad_data += 1
            if self._signing_key is not None:
                self.stats.signing_rejects = int(self.conn.mav.signing.reject_count)
            return
        if m.get_srcSystem() != self.target_system or m.get_srcComponent() != self.target_component:
            self.stats.foreign += 1
            return  # only the autopilot we fly speaks to us here
        now = self.clock()
        self.stats.received += 1
        self.latest[kind] = (now, m)
        if kind == "STATUSTEXT":
            self.statustexts.append((now, m.text))
        elif kind == "TIMESYNC" and m.tc1 == 0:
            # the autopilot's request: answered with our clock, so that it can map the times we
            # stamp (a vision fix's usec) onto its own (PX4's Timesync, ArduPilot's jitter filter)
            self.send(self.conn.mav.timesync_encode(int(now * 1e9), m.ts1))
            self.stats.timesync_answered += 1
        elif kind == "TIMESYNC" and m.tc1 != 0 and m.ts1 in self._ts_sent:
            # reply to our request: ts1 is our send time (ns), tc1 the autopilot's clock (ns)
            sent = self._ts_sent.pop(m.ts1)
            rtt = now - sent
            self.stats.rtt_s.append(rtt)
            self.stats.offset_s.append(m.tc1 * 1e-9 - (sent + rtt / 2.0))
        elif kind == "COMMAND_ACK":
            fut = self._acks.get(m.command)
            if fut is not None and not fut.done() and m.result != mavlink.MAV_RESULT_IN_PROGRESS:
                fut.set_result(m)
        for fn in self._listeners:
            fn(m, now)

    async def _timesync(self) -> None:
        """TIMESYNC at 1 Hz: link latency (round trip) and the autopilot clock's offset."""
        while True:
            now = self.clock()
            ts1 = int(now * 1e9)
            self._ts_sent[ts1] = now
            if len(self._ts_sent) > 20:
                self._ts_sent.pop(next(iter(self._ts_sent)))
            self.send(self.conn.mav.timesync_encode(0, ts1))
            await asyncio.sleep(1.0)

    async def _heartbeat(self) -> None:
        while True:
            self.send(self.conn.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                     mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                     mavlink.MAV_STATE_ACTIVE))
            await asyncio.sleep(1.0 / self.heartbeat_hz)

    # ------------------------------------------------------------------ sending
    def send(self, msg) -> None:
        try:
            self.conn.mav.send(msg)
            self.stats.sent += 1
        except OSError as exc:
            log.debug("mavlink send: %s", exc)

    def send_fields(self, cls, *args) -> None:
        """Send one message of pymavlink class ``cls`` built from ``args`` (the order of its
        ``*_encode``), packed straight into a frame with no message object: the per-cycle
        setpoint's path. Bytes equal to ``send(cls(*args))`` (tests/companion/link/test_codec.py);
        a signing link goes through pymavlink, which signs."""
        mav = self.conn.mav
        if mav.signing.sign_outgoing:
            self.send(cls(*args))
            return
        try:
            self.conn.write(frame_v2(cls.id, cls.crc_extra, cls.unpacker.pack(*wire_values(cls, args)), mav.seq,
                                     mav.srcSystem, mav.srcComponent))
            mav.seq = (mav.seq + 1) % 256
            self.stats.sent += 1
        except OSError as exc:
            log.debug("mavlink send: %s", exc)

    @property
    def mav(self):
        return self.conn.mav

    async def wait_heartbeat(self, timeout_s: float = 10.0):
        t0 = self.clock()
        while "HEARTBEAT" not in self.latest:
            if self.clock() - t0 > timeout_s:
                raise LinkError(f"no heartbeat from system {self.target_system} on {self.url} "
                                f"within {timeout_s} s")
            await asyncio.sleep(0.01)
        hb = self.latest["HEARTBEAT"][1]
        # PX4 sends integer parameters bytewise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE:
        # the int32's bits in the float field), ArduPilot C-cast (the value as a float)
        self.param_bytewise = hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        return hb

    async def command(self, cmd: int, *params: float, timeout_s: float = 1.0, retries: int = 3):
        """COMMAND_LONG, resent on timeout (confirmation field counting up); raises
        :class:`CommandRefused` with the newest STATUSTEXT as the reason, or
        :class:`CommandTimeout`."""
        p = list(params) + [0.0] * (7 - len(params))
        n_text = len(self.statustexts)
        for attempt in range(retries + 1):
            fut = asyncio.get_running_loop().create_future()
            self._acks[cmd] = fut
            self.send(self.mav.command_long_encode(self.target_system, self.target_component, cmd,
                                                   attempt, *p))
            try:
                ack = await asyncio.wait_for(fut, timeout_s)
            except TimeoutError:
                self.stats.retries += 1
                continue
            finally:
                self._acks.pop(cmd, None)
            if ack.result != mavlink.MAV_RESULT_ACCEPTED:
                await asyncio.sleep(0.05)  # the reason follows the ack
                texts = [t for _, t in self.statustexts[n_text:]]
                raise CommandRefused(cmd, ack.result, texts[-1] if texts else None)
            return ack
        raise CommandTimeout(f"command {cmd}: no COMMAND_ACK after {retries + 1} tries of {timeout_s} s")

    async def set_message_interval(self, msg_id: int, rate_hz: float) -> None:
        await self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id,
                           1e6 / rate_hz if rate_hz > 0 else -1)

    async def read_param(self, name: str, timeout_s: float = 1.0, retries: int = 3) -> float:
        for _ in range(retries + 1):
            t_req = self.clock()
            self.send(self.mav.param_request_read_encode(self.target_system, self.target_component,
                                                         name.encode(), -1))
            while self.clock() - t_req < timeout_s:
                got = self.latest.get("PARAM_VALUE")
                if got and got[0] >= t_req and got[1].param_id == name:
                    v = param_value_of(got[1], self.param_bytewise)
                    if not math.isfinite(v):
                        raise LinkError(f"parameter {name} is not finite: {v}")
                    return v
                await asyncio.sleep(0.005)
        raise CommandTimeout(f"parameter {name}: no PARAM_VALUE")
