"""The two firmware-facing servers around :class:`~sim_bridge.physics.core.PhysicsCore`.

* :class:`ArduPilotJsonServer`: UDP (default 9002), one reply per servo packet, to its sender.
* :class:`Px4HilServer`: TCP (default 4560); PX4 connects, the server sends HIL_SENSOR /
  HIL_GPS / HIL_STATE_QUATERNION and steps once per HIL_ACTUATOR_CONTROLS (lockstep). Until
  PX4's first actuator message (it is still booting) the server sends sensors on its own, paced
  at real time with the motors off, as Gazebo's mavlink interface does.

Both are async context managers (nothing is opened in the constructor); the per-packet work is
in plain methods (``handle_datagram``, ``handle_message``) so it runs the same under a test's
stand-in firmware and the real one. Bad input is counted in ``stats`` and never raises.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from aerial_common.frames import quat_wxyz_from_rpy
from sim_bridge.armed_plant import TruthLog
from sim_bridge.physics import px4_hil
from sim_bridge.physics.ardupilot_json import (
    FrameTracker,
    PacketError,
    decode_servo_packet,
    encode_state,
    throttle_from_pwm,
)
from sim_bridge.physics.core import PhysicsCore

log = logging.getLogger(__name__)


@dataclass
class JsonStats:
    packets: int = 0
    frames: int = 0
    malformed: int = 0
    foreign: int = 0
    repeated: int = 0
    lost_frames: int = 0
    resets: int = 0
    replies: int = 0
    last_error: str = ""


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, owner: ArduPilotJsonServer):
        self.owner = owner

    def datagram_received(self, data: bytes, addr) -> None:
        reply = self.owner.handle_datagram(data, addr)
        if reply is not None:
            self.owner._transport.sendto(reply, addr)


class ArduPilotJsonServer:
    def __init__(self, core: PhysicsCore, host: str = "0.0.0.0", port: int = 9002,
                 truth_log: TruthLog | None = None, pwm_min_us: float = 1000.0, pwm_max_us: float = 2000.0):
        if not pwm_max_us > pwm_min_us:
            raise ValueError(f"pwm_max_us ({pwm_max_us}) must be above pwm_min_us ({pwm_min_us})")
        self.core, self.host, self.port = core, host, port
        self.truth_log = truth_log
        self.pwm_min_us, self.pwm_max_us = pwm_min_us, pwm_max_us
        self.stats = JsonStats()
        self.peer = None
        self._frames = FrameTracker()
        self._last_reply: bytes | None = None
        self._transport: asyncio.DatagramTransport | None = None
        self.frame_arrived = asyncio.Event()

    async def __aenter__(self) -> ArduPilotJsonServer:
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(lambda: _Datagrams(self),
                                                                 local_addr=(self.host, self.port))
        self.port = self._transport.get_extra_info("sockname")[1]
        return self

    async def __aexit__(self, *exc) -> None:
        if self._transport is not None:
            self._transport.close()

    def _reject(self, counter: str, why: str) -> None:
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        if self.stats.last_error != why:
            log.warning("ardupilot-json: ignored a packet: %s", why)
        self.stats.last_error = why

    def handle_datagram(self, data: bytes, addr) -> bytes | None:
        """One datagram from the firmware -> the reply to send (None: nothing to send)."""
        t_rx = time.monotonic()
        self.stats.packets += 1
        if self.peer is not None and addr != self.peer:
            self._reject("foreign", f"packet from {addr}, the firmware is {self.peer}")
            return None
        try:
            pkt = decode_servo_packet(data)
        except PacketError as exc:
            self._reject("malformed", str(exc))
            return None
        verdict, self._frames = self._frames.see(pkt.frame_count)
        if verdict.kind == "repeat":
            # SITL resends a frame when our reply did not reach it: the same reply answers it,
            # without stepping (its clock only moves with our timestamp)
            self.stats.repeated += 1
            return self._last_reply
        if verdict.kind == "reset":
            self.stats.resets += 1
            log.info("ardupilot-json: frame counter went back to %d: SITL restarted, physics reset",
                     pkt.frame_count)
            self.core.reset()
        elif verdict.kind == "lost":
            self.stats.lost_frames += verdict.lost
        self.peer = addr
        k = self.core.plant.rotors.count
        throttle = throttle_from_pwm(pkt.pwm_us[:k], self.pwm_min_us, self.pwm_max_us)
        vm = self.core.step(throttle, 1.0 / pkt.frame_rate_hz)
        self.stats.frames += 1
        self._last_reply = encode_state(self.core.t_s, vm.rates_frd_rad_s, vm.specific_force_frd_m_s2,
                                        vm.pos_ned_m, vm.vel_ned_m_s, quat_wxyz_from_rpy(vm.rpy_rad))
        if self.truth_log is not None:  # the reply goes out as this returns
            thrust, torque = self.core.commanded_wrench()
            self.truth_log.write(self.core.state, thrust, torque, vm.rates_frd_rad_s, bool(throttle.any()),
                                 "ardupilot-json", t_rx, time.monotonic())
        self.stats.replies += 1
        self.frame_arrived.set()
        return self._last_reply


@dataclass
class HilStats:
    connections: int = 0
    messages_in: int = 0
    actuator_messages: int = 0
    frames: int = 0
    free_frames: int = 0  # stepped before PX4's first actuator message
    repeated: int = 0
    malformed: int = 0
    ignored: int = 0
    non_lockstep: int = 0
    sensors_out: int = 0
    gps_out: int = 0
    ground_truth_out: int = 0
    pace_reanchors: int = 0  # times the paced server fell > 0.1 s behind real time


class Px4HilServer:
    def __init__(self, core: PhysicsCore, host: str = "0.0.0.0", port: int = 4560, rate_hz: float = 250.0,
                 gps_rate_hz: float | None = 10.0, ground_truth_rate_hz: float = 50.0,
                 truth_log: TruthLog | None = None, clock: Callable[[], float] = time.monotonic,
                 speed: float = 1.0, gps_delay_s: float = 0.0):
        for name, v in (("rate_hz", rate_hz), ("gps_rate_hz", 1.0 if gps_rate_hz is None else gps_rate_hz),
                        ("ground_truth_rate_hz", ground_truth_rate_hz)):
            if not v > 0:
                raise ValueError(f"{name} must be > 0, got {v}")
        if not speed >= 0:
            raise ValueError(f"speed must be >= 0 (0: as fast as PX4 answers), got {speed}")
        #: simulated seconds per wall second in lockstep; 0 = unpaced. PX4's lockstep runs as
        #: fast as the simulator answers, so an unpaced server runs PX4 at 2-3x real time and
        #: leaves a companion outside the lockstep behind (seen on real PX4).
        self.speed = speed
        self.core, self.host, self.port = core, host, port
        self.dt_s = 1.0 / rate_hz
        #: None: no GNSS receiver (a lab flown on motion capture alone)
        self.gps_period_s = None if gps_rate_hz is None else 1.0 / gps_rate_hz
        self.gt_period_s = 1.0 / ground_truth_rate_hz
        #: a fix leaves this long after it was measured (s): the receiver's latency
        self.gps_delay_s = gps_delay_s
        self._gps_queue: collections.deque = collections.deque()  # (due physics time, HIL_GPS)
        # the fix's accuracy as a receiver reports it: the position channel's own noise (a
        # noise-free fix still says 1 cm, the field's resolution)
        sens = core.cfg.sensors
        self.gps_accuracy_m = max(0.01, sens.position.noise_std if sens is not None else 0.0)
        self.truth_log = truth_log
        self.clock = clock
        self.stats = HilStats()
        self.geo = px4_hil.Geo(core.cfg.origin_lat_deg, core.cfg.origin_lon_deg, core.cfg.origin_alt_m,
                               core.cfg.mag_ned_gauss)
        self._server: asyncio.AbstractServer | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._tasks: set[asyncio.Task] = set()
        self._mav = _new_mav(None)
        self._last_act_usec: int | None = None
        self._next_gps = self._next_gt = 0.0
        self._pace_anchor: tuple[float, float] | None = None
        self._row: tuple | None = None  # the truth row of the state about to go out
        self._t_act_rx = float("nan")  # CLOCK_MONOTONIC when the data being handled arrived
        self.client_gone = asyncio.Event()

    async def __aenter__(self) -> Px4HilServer:
        self._server = await asyncio.start_server(self._serve, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]
        return self

    async def __aexit__(self, *exc) -> None:
        if self._writer is not None:
            self._writer.close()  # the connection's task reads EOF and ends on its own
        for t in list(self._tasks):
            try:
                await asyncio.wait_for(asyncio.shield(t), 2.0)
            except TimeoutError:
                t.cancel()
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()

    # ------------------------------------------------------------------ per message
    def sensor_messages(self) -> list:
        """Messages due at the core's current time: HIL_SENSOR always, GPS and ground truth
        at their rates."""
        core, mav, t = self.core, self._mav, self.core.t_s
        vm = core.measurement
        out = [px4_hil.hil_sensor(mav, t, vm, self.geo)]
        self.stats.sensors_out += 1
        if self.gps_period_s is not None and t >= self._next_gps - 1e-9:
            # the position measured now, sent and stamped when due, as a receiver's driver stamps a
            # fix when it arrives: EKF2_GPS_DELAY must say the latency
            self._gps_queue.append((t + self.gps_delay_s, px4_hil.hil_gps(mav, t + self.gps_delay_s, vm, self.geo,
                                                                         self.gps_accuracy_m)))
            self._next_gps = t + self.gps_period_s
        while self._gps_queue and self._gps_queue[0][0] <= t + 1e-9:
            out.append(self._gps_queue.popleft()[1])
            self.stats.gps_out += 1
        if t >= self._next_gt - 1e-9:
            st = core.state
            f = vm.specific_force_frd_m_s2
            out.append(px4_hil.hil_state_quaternion(mav, t, st.rigid.pos_ned_m, st.vel_ned_m_s, st.rigid.quat_wxyz,
                                                    st.rigid.rates_frd_rad_s, f, self.geo))
            self._next_gt = t + self.gt_period_s
            self.stats.ground_truth_out += 1
        return out

    def handle_message(self, msg) -> list:
        """One parsed message from PX4 -> the messages to send back."""
        self.stats.messages_in += 1
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.stats.malformed += 1
            return []
        if kind != "HIL_ACTUATOR_CONTROLS":
            self.stats.ignored += 1  # HEARTBEAT, COMMAND_LONG to the simulator, ...
            return []
        act = px4_hil.read_actuator_controls(msg)
        self.stats.actuator_messages += 1
        if act.time_usec == self._last_act_usec:
            self.stats.repeated += 1
            return []
        self._last_act_usec = act.time_usec
        if not act.lockstep:
            self.stats.non_lockstep += 1
        k = self.core.plant.rotors.count
        throttle = act.controls[:k] if act.armed else np.zeros(k)
        self._step(throttle, act.armed, "px4-hil")
        self.stats.frames += 1
        return self.sensor_messages()

    def _pace_delay_s(self) -> float:
        """Wall time to wait before answering, so simulated time runs at ``speed``. A server
        that falls behind (a loaded machine) re-anchors instead of bursting to catch up."""
        if self.speed == 0:
            return 0.0
        now = self.clock()
        if self._pace_anchor is None:
            self._pace_anchor = (now, self.core.t_s)
        wall0, t0 = self._pace_anchor
        delay = wall0 + (self.core.t_s - t0) / self.speed - now
        if delay < -0.1:
            self._pace_anchor = (now, self.core.t_s)
            self.stats.pace_reanchors += 1
            return 0.0
        return max(delay, 0.0)

    def _step(self, throttle: np.ndarray, armed: bool, mode: str) -> None:
        self.core.step(throttle, self.dt_s)
        if self.truth_log is not None:
            thrust, torque = self.core.commanded_wrench()
            # the gyro sensor_messages() sends with this state; the row is written once the
            # state has gone out (after the pacing wait), stamped with that moment
            self._row = (self.core.state, thrust, torque, self.core.measurement.rates_frd_rad_s, armed, mode,
                         self._t_act_rx)

    # ------------------------------------------------------------------ connection
    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self._writer is not None:
            log.warning("px4-hil: a second simulator client connected; refusing it")
            writer.close()
            return
        task = asyncio.current_task()
        self._tasks.add(task)
        self._writer = writer
        self.stats.connections += 1
        self._mav = _new_mav(_StreamFile(writer))
        self._last_act_usec = None
        self._pace_anchor = None
        self._next_gps = self._next_gt = self.core.t_s
        self.client_gone.clear()
        try:
            self._send(self.sensor_messages())
            anchor = (self.clock(), self.core.t_s)
            while True:
                if self.stats.actuator_messages == 0:
                    # PX4 is booting: keep its clock running on ours, motors off
                    lag = anchor[0] + (self.core.t_s + self.dt_s - anchor[1]) - self.clock()
                    try:
                        data = await asyncio.wait_for(reader.read(4096), timeout=max(lag, 0.0) + 1e-4)
                    except TimeoutError:
                        self._t_act_rx = float("nan")  # stepped on no outputs of PX4's
                        self._step(np.zeros(self.core.plant.rotors.count), False, "px4-hil")
                        self.stats.free_frames += 1
                        self._send(self.sensor_messages())
                        continue
                else:
                    data = await reader.read(4096)
                if not data:
                    break
                self._t_act_rx = time.monotonic()
                for m in self._mav.parse_buffer(data) or []:
                    out = self.handle_message(m)
                    if out and self.stats.actuator_messages > 0:
                        delay = self._pace_delay_s()
                        if delay > 0:
                            await asyncio.sleep(delay)
                    self._send(out)
                await writer.drain()
        except (ConnectionError, OSError) as exc:
            log.info("px4-hil: connection closed: %s", exc)
        finally:
            self._writer = None
            self._tasks.discard(task)
            writer.close()
            self.client_gone.set()

    def _send(self, msgs: list) -> None:
        for m in msgs:
            self._mav.send(m)
        if self._row is not None and msgs:
            self.truth_log.write(*self._row, time.monotonic())  # CLOCK_MONOTONIC whatever self.clock is
            self._row = None


class _StreamFile:
    """pymavlink writes through ``file.write``; this points it at the TCP stream."""

    def __init__(self, writer: asyncio.StreamWriter):
        self.writer = writer

    def write(self, buf: bytes) -> None:
        self.writer.write(buf)


def _new_mav(file) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(file, srcSystem=1, srcComponent=51)
    mav.robust_parsing = True  # garbage comes back as BAD_DATA messages, counted, not raised
    return mav
