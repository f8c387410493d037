"""The companion's motion-capture service: the lab's stream in, the autopilot's vision input out.

``async with MocapService(params, send, clock, on_event) as mocap:`` connects to the lab's
system with its own client library (Qualisys' ``qtm-rt`` for QTM's real-time protocol), finds
the body by name, and streams its 6-DOF frames. Each frame is decoded, turned into NED
(:func:`aerial_common.frames.pose_ned_from_lab`), tracked (:mod:`.track`) and, where the track
says so, handed to ``send`` (which forwards it to the autopilot without waiting). A watchdog
at 20 Hz notices a stream gone quiet and reconnects after a lost connection. The constructor
does no I/O; leaving the block stops the stream and closes the connection.

The frames arrive as callbacks on the event loop the control loop runs on; each costs a
decode and a few small matrix products (tens of microseconds), never a wait.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from aerial_common.frames import LAB_AXES_TO_NED, pose_ned_from_lab, quat_wxyz_from_R, rpy_from_R
from companion.mocap.track import (
    MocapFix,
    MocapStatus,
    SettleParams,
    TrackParams,
    TrackState,
    lost_for_s,
    on_fix,
    on_frame,
    on_tick,
)

SYSTEMS = ("qtm",)
WATCHDOG_HZ = 20.0
RECONNECT_S = 1.0


class MocapError(RuntimeError):
    """The lab's system could not be reached or does not know the body."""


@dataclass(frozen=True)
class MocapParams:
    system: str = "qtm"
    host: str = "127.0.0.1"
    port: int = 22223
    body: str = "uav"  # the rigid body's name in the lab's system
    lab_axes: str = "z_up"  # aerial_common.frames.LAB_AXES_TO_NED
    lab_heading_deg: float = 0.0  # heading of the lab's X axis from north
    position_std_m: float = 0.001  # the fix's 1-sigma noise, sent as its covariance
    rotation_std_rad: float = 0.002
    connect_timeout_s: float = 5.0
    #: frames asked of the lab per second (QTM ``StreamFrames Frequency:n``); None: every frame.
    #: Fewer frames cost the companion less (a slower onboard computer), the lab's latency stays
    stream_rate_hz: float | None = None
    #: the body lost (or the stream stale) this long during the mission: the companion lands.
    #: Neither firmware fails safe on its own here: with attitude setpoints it needs no position,
    #: and it dead-reckons on its IMU meanwhile (docs/mocap.md)
    land_after_lost_s: float = 1.0
    track: TrackParams = field(default_factory=TrackParams)
    #: the firmware's estimate on the lab before the companion takes the vehicle
    settle: SettleParams = field(default_factory=SettleParams)
    #: where the lab is on Earth (ArduPilot's EKF3 needs an origin without GNSS); None: not sent
    origin_lat_lon_alt: tuple[float, float, float] | None = None

    def __post_init__(self):
        if self.system not in SYSTEMS:
            raise ValueError(f"mocap system must be one of {SYSTEMS}, got {self.system!r}")
        if self.lab_axes not in LAB_AXES_TO_NED:
            raise ValueError(f"lab_axes must be one of {sorted(LAB_AXES_TO_NED)}, got {self.lab_axes!r}")


def fix_from_body(params: MocapParams, t_rx_s: float, t_lab_s: float, frame_number: int, pos_lab_mm,
                  rot_colmajor, residual_mm: float) -> MocapFix | None:
    """One body of a QTM 6D frame -> a fix in NED, or None when the body was not solved (NaN)."""
    pos = np.asarray(pos_lab_mm, dtype=float) * 1e-3
    if not np.all(np.isfinite(pos)) or not all(math.isfinite(v) for v in rot_colmajor):
        return None
    R_lab = np.asarray(rot_colmajor, dtype=float).reshape(3, 3, order="F")
    p, R = pose_ned_from_lab(params.lab_axes, math.radians(params.lab_heading_deg), pos, R_lab)
    return MocapFix(t_rx_s, t_lab_s, int(frame_number), (float(p[0]), float(p[1]), float(p[2])),
                    tuple(float(v) for v in quat_wxyz_from_R(R)), tuple(float(v) for v in rpy_from_R(R)),
                    residual_mm * 1e-3 if math.isfinite(residual_mm) else math.nan)


class MocapService:
    def __init__(self, params: MocapParams, send: Callable[[MocapFix, int], None], clock: Callable[[], float],
                 on_event: Callable[[str], None]):
        self.params, self._send, self.clock, self._on_event = params, send, clock, on_event
        self.state = TrackState()
        self.connections = 0
        self._conn = None
        self._index: int | None = None
        self._watchdog: asyncio.Task | None = None
        self._reconnect_at = math.inf
        self._closing = False

    # ------------------------------------------------------------------ life cycle
    async def __aenter__(self) -> MocapService:
        await self._connect()
        self._watchdog = asyncio.create_task(self._watch(), name="mocap-watchdog")
        return self

    async def __aexit__(self, *exc) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._watchdog
        await self._close()

    async def _connect(self) -> None:
        import qtm_rt  # the lab's own client: imported where the lab is used

        p = self.params
        conn = await qtm_rt.connect(p.host, port=p.port, timeout=p.connect_timeout_s,
                                    on_disconnect=self._disconnected)
        if conn is None:
            raise MocapError(f"mocap: no QTM real-time server at {p.host}:{p.port}")
        try:
            xml = ET.fromstring(await conn.get_parameters(parameters=["6d"]))
            names = [(n.text or "").strip() for n in xml.findall("*/Body/Name")]
            if p.body not in names:
                raise MocapError(f"mocap: the lab has no body {p.body!r} (it has {names})")
            self._index = names.index(p.body)
            frames = "allframes" if p.stream_rate_hz is None else f"frequency:{p.stream_rate_hz:g}"
            await conn.stream_frames(frames=frames, components=["6dres"], on_packet=self._on_packet)
        except (TimeoutError, qtm_rt.QRTCommandException, ET.ParseError) as exc:
            conn.disconnect()
            raise MocapError(f"mocap: {p.host}:{p.port} did not stream: {exc!r}") from exc
        except MocapError:
            conn.disconnect()
            raise
        self._conn = conn
        self.connections += 1
        self._reconnect_at = math.inf

    async def _close(self) -> None:
        self._closing = True
        conn, self._conn = self._conn, None
        if conn is not None and conn.has_transport():
            with contextlib.suppress(Exception):
                await asyncio.wait_for(conn.stream_frames_stop(), 1.0)
            if conn.has_transport():  # the server may have gone meanwhile
                conn.disconnect()

    def _disconnected(self, exc) -> None:
        if self._closing:
            return
        self._conn = None
        self._reconnect_at = self.clock()
        self._on_event(f"mocap: connection to {self.params.host}:{self.params.port} closed ({exc or 'by the server'})")

    # ------------------------------------------------------------------ frames
    def _on_packet(self, packet) -> None:
        t = self.clock()
        t_lab = packet.timestamp * 1e-6  # the lab's capture time (QTM: microseconds)
        got = packet.get_6d_residual()
        body = got[1][self._index] if got is not None and self._index is not None and self._index < len(got[1]) else None
        # a body the lab did not solve comes as NaN; only a frame due to go out is converted
        solved = body is not None and math.isfinite(body[0].x) and math.isfinite(body[1].matrix[0])
        self.state, due, event = on_frame(self.state, t, t_lab, solved, self.params.track)
        if event is not None:
            self._on_event(event)
        if due:
            pos, rot, res = body
            fix = fix_from_body(self.params, t, t_lab, packet.framenumber, pos, rot.matrix, res.residual)
            if fix is None:  # NaN in the rotation alone
                return
            self.state, event = on_fix(self.state, fix, self.params.track)
            if event is not None:
                self._on_event(event)
            self._send(fix, self.state.reset_counter)

    async def _watch(self) -> None:
        while True:
            await asyncio.sleep(1.0 / WATCHDOG_HZ)
            now = self.clock()
            self.state, event = on_tick(self.state, now, self.params.track)
            if event is not None:
                self._on_event(event)
            if self._conn is None and now >= self._reconnect_at:
                try:
                    await self._connect()
                    self._on_event(f"mocap: reconnected to {self.params.host}:{self.params.port}")
                except MocapError as exc:
                    self._reconnect_at = now + RECONNECT_S
                    self._on_event(f"{exc}; again in {RECONNECT_S:g} s")

    @property
    def status(self) -> MocapStatus:
        return self.state.status

    def lost_for_s(self, now_s: float) -> float:
        """How long the body has been LOST or the stream STALE (s): :func:`.track.lost_for_s`."""
        return lost_for_s(self.state, now_s)

    def summary(self) -> dict:
        s = self.state
        return {"status": s.status.value, "connections": self.connections,
                **{k: v for k, v in asdict(s).items() if k in ("frames", "solved", "forwarded", "jumps", "losses",
                                                               "stale_spells", "slow_spells", "occlusions",
                                                               "reset_counter")},
                "longest_gap_s": round(s.longest_gap_s, 4)}
