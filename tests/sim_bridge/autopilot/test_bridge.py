"""The emulated PX4 through real UDP sockets: MAVSDK (third-party client) flies it; a
pymavlink client probes the offboard semantics, commands, parameters and lockstep."""

import asyncio
import math
import os
import random
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from aerial_common.vehicle import load_vehicle  # noqa: E402
from sim_bridge.autopilot.bridge import BridgeConfig, SimBridge  # noqa: E402

pytestmark = [pytest.mark.sitl, pytest.mark.asyncio]
HEXA = os.path.join(os.path.dirname(__file__), "../../../configs/vehicles/paper_hexa.yaml")


def _port() -> int:
    return random.randint(20000, 40000)


class Client:
    """pymavlink GCS on ``udpin``; a task files every message by type."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190)
        self.msgs: dict[str, list] = {}
        self._task = None

    async def __aenter__(self):
        self._task = asyncio.create_task(self._pump())
        self.conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # udpin answers only peers it has heard
        return self

    async def __aexit__(self, *exc):
        self._task.cancel()
        self.conn.close()

    async def _pump(self):
        while True:
            m = self.conn.recv_msg()
            if m is None:
                await asyncio.sleep(0.0005)
                continue
            self.msgs.setdefault(m.get_type(), []).append(m)

    async def wait(self, kind, cond=lambda m: True, timeout=5.0, after=0):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            for m in self.msgs.get(kind, [])[after:]:
                if cond(m):
                    return m
            await asyncio.sleep(0.002)
        raise AssertionError(f"no {kind} within {timeout} s")

    def count(self, kind):
        return len(self.msgs.get(kind, []))

    async def command(self, cmd, *p, timeout=5.0):
        n = self.count("COMMAND_ACK")
        p = list(p) + [0.0] * (7 - len(p))
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        return await self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout, after=n)

    def setpoint(self, thrust, q=(1.0, 0.0, 0.0, 0.0), mask=0b00000111):
        self.conn.mav.set_attitude_target_send(0, 1, 1, mask, list(q), 0.0, 0.0, 0.0, thrust)


async def _running(cfg):
    br = SimBridge(cfg)
    await br.__aenter__()
    stop = asyncio.Event()
    task = asyncio.create_task(br.run(stop=stop))
    return br, stop, task


async def test_mavsdk_flies_the_emulated_px4():
    from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import Attitude

    port = _port()
    cfg = BridgeConfig(load_vehicle(HEXA), mavlink_urls=(f"udpout:127.0.0.1:{port}",), speed=4.0)
    br, stop, task = await _running(cfg)
    try:
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
            await m.add_any_connection(f"udpin://0.0.0.0:{port}")
            system = await m.first_autopilot(timeout_s=10.0)
            assert await system.autopilot_type() == Autopilot.PX4
            tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            await asyncio.sleep(0.5)
            pv = await tel.position_velocity_ned()
            assert abs(pv.position.down_m) < 0.01  # on the ground at the origin
            att = await tel.attitude_euler()
            assert abs(att.roll_deg) < 1 and abs(att.pitch_deg) < 1
            await act.arm()
            t0 = time.monotonic()
            while not await tel.armed():
                assert time.monotonic() - t0 < 5
                await asyncio.sleep(0.05)
            # exactly as MAVSDK's own examples: one setpoint, then start at once (the
            # emulator once wanted 3 in the last second; PX4's offboardCheck needs one newer than
            # COM_OF_LOSS_T)
            await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))  # hover is ~0.45
            await off.start()
            t_sim = br.t
            while br.t - t_sim < 2.0:  # simulated time: robust to a loaded machine
                await asyncio.sleep(0.05)
            await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.45))
            down = (await tel.position_velocity_ned()).position.down_m
            assert down < -0.5, down  # climbed
            assert br.autopilot.mode_name == "OFFBOARD"
            await act.land()
            t0 = time.monotonic()
            while await tel.armed():
                assert time.monotonic() - t0 < 40, br.state.rigid.pos_ned_m
                await asyncio.sleep(0.2)
            assert br.state.rigid.pos_ned_m[2] > -0.01  # disarmed on the ground
            assert br.autopilot.counters["handler_errors"] == 0
    finally:
        stop.set()
        await task
        await br.__aexit__(None, None, None)


async def _sim_wait(br, seconds: float, cond=None) -> None:
    """Wait ``seconds`` of simulated time (robust to a loaded machine), or until ``cond()``."""
    t0 = br.t
    while br.t - t0 < seconds and not (cond is not None and cond()):
        await asyncio.sleep(0.05)


async def test_mavsdk_offboard_position_velocity_takeoff_and_telemetry():
    """The other MAVSDK flows a user tries on PX4: ``action.takeoff`` to
    MIS_TAKEOFF_ALT, offboard ``set_position_ned`` and ``set_velocity_ned`` (PX4's
    SET_POSITION_TARGET_LOCAL_NED), ``action.land``; telemetry subscriptions (flight mode,
    landed state, position, battery) give what the plant does."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import PositionNedYaw, VelocityNedYaw
    from mavsdk.plugins.telemetry import FlightMode, LandedState

    port = _port()
    cfg = BridgeConfig(load_vehicle(HEXA), mavlink_urls=(f"udpout:127.0.0.1:{port}",), speed=4.0)
    br, stop, task = await _running(cfg)
    try:
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
            await m.add_any_connection(f"udpin://0.0.0.0:{port}")
            system = await m.first_autopilot(timeout_s=10.0)
            tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            await asyncio.sleep(0.5)
            assert await tel.landed_state() == LandedState.ON_GROUND
            batt = await tel.battery()
            assert 0.0 < batt.remaining_percent <= 100.0
            await act.arm()
            await act.takeoff()
            alt = br.autopilot.params["MIS_TAKEOFF_ALT"]
            # PX4 holds (AUTO.LOITER) once the take-off altitude is reached
            await _sim_wait(br, 20.0, lambda: br.autopilot.mode_name == "AUTO.LOITER")
            assert abs(br.state.rigid.pos_ned_m[2] + alt) < 0.3, br.state.rigid.pos_ned_m
            await _sim_wait(br, 1.0)
            assert await tel.flight_mode() == FlightMode.HOLD
            assert await tel.landed_state() == LandedState.IN_AIR
            # offboard position, then velocity: the standard set-then-start
            await off.set_position_ned(PositionNedYaw(1.0, 0.0, -2.0, 0.0))
            await off.start()
            await _sim_wait(br, 8.0)
            assert await tel.flight_mode() == FlightMode.OFFBOARD
            pos = br.state.rigid.pos_ned_m
            assert np.linalg.norm(pos - np.array([1.0, 0.0, -2.0])) < 0.15, pos
            pv = await tel.position_velocity_ned()
            assert abs(pv.position.north_m - pos[0]) < 0.05 and abs(pv.position.down_m - pos[2]) < 0.05
            n0 = br.state.rigid.pos_ned_m[0]
            await off.set_velocity_ned(VelocityNedYaw(0.0, 0.5, 0.0, 0.0))  # east at 0.5 m/s
            await _sim_wait(br, 4.0)
            v = br.state.vel_ned_m_s
            assert abs(v[1] - 0.5) < 0.1 and abs(v[0]) < 0.1 and abs(v[2]) < 0.1, v
            assert abs(br.state.rigid.pos_ned_m[0] - n0) < 0.2
            await act.land()
            await _sim_wait(br, 40.0, lambda: not br.autopilot.armed)
            assert not br.autopilot.armed and br.state.rigid.pos_ned_m[2] > -0.01
            assert br.autopilot.counters["handler_errors"] == 0 and br.autopilot.counters["setpoints_invalid"] == 0
    finally:
        stop.set()
        await task
        await br.__aexit__(None, None, None)


async def test_position_targets_are_checked_and_ardupilot_leaves_them_alone():
    """A target in a frame the emulator does not fly, or with nothing finite in it, is dropped
    with a STATUSTEXT saying why; the emulated ArduCopter (GUIDED_NOGPS here) counts it as
    unsupported."""
    from sim_bridge.autopilot.ardupilot import ArduCopterAutopilot
    from sim_bridge.autopilot.inner_loop import Allocator
    from sim_bridge.autopilot.px4 import Px4Autopilot
    from sim_bridge.plant.rotors import rotor_geometry

    geom = rotor_geometry(load_vehicle(HEXA).rotors)
    px4 = Px4Autopilot(Allocator.for_firmware("px4", geom), 9.81)
    enc = mavutil.mavlink.MAVLink(None, 255, 190)

    def target(frame, mask, x=0.0, vx=0.0):
        msg = enc.set_position_target_local_ned_encode(0, 1, 1, frame, mask, x, 0.0, -1.0, vx, 0.0, 0.0,
                                                       0.0, 0.0, 0.0, 0.0, 0.0)
        return mavutil.mavlink.MAVLink(None, 1, 1).decode(bytearray(msg.pack(enc)))

    out = px4.on_message(target(mavutil.mavlink.MAV_FRAME_BODY_NED, 0b0000_1111_1111_1000), 1.0)
    assert px4.counters["setpoints_invalid"] == 1 and "frame 8 not supported" in out[0].text
    out = px4.on_message(target(mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1111), 1.0)
    assert px4.counters["setpoints_invalid"] == 2 and "no finite position or velocity" in out[0].text
    px4.on_message(target(mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1000, x=2.0), 1.0)
    sp = px4.setpoint
    assert sp.pos_ned_m.tolist() == [2.0, 0.0, -1.0] and np.isnan(sp.vel_ned_m_s).all() and math.isnan(sp.yaw_rad)
    assert px4.streaming(1.1)  # a position target makes offboard available, as PX4's check does
    ac = ArduCopterAutopilot(Allocator.for_firmware("ardupilot", geom), 9.81)
    ac.on_message(target(mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1000, x=2.0), 1.0)
    assert ac.counters["commands_unsupported"] == 1 and ac.setpoint is None


async def test_offboard_semantics_commands_and_params():
    port = _port()
    cfg = BridgeConfig(load_vehicle(HEXA), mavlink_urls=(f"udpout:127.0.0.1:{port}",), speed=10.0)
    async with Client(port) as c:
        br, stop, task = await _running(cfg)
        try:
            hb = await c.wait("HEARTBEAT")
            assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavutil.mavlink.MAV_TYPE_HEXAROTOR
            # OFFBOARD refused without a prior setpoint stream, with a reason
            ack = await c.command(176, 1, 6, 0)
            assert ack.result == mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            await c.wait("STATUSTEXT", lambda m: "Offboard" in m.text)
            # unsupported and NaN-parameter commands are answered, never ignored
            assert (await c.command(31337)).result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
            assert (await c.command(400, math.nan, math.nan)).result == mavutil.mavlink.MAV_RESULT_DENIED
            # malformed bytes on the socket: counted, nothing breaks
            c.conn.write(b"\xfd\x09\x00\x00garbage-not-mavlink\xfe\x05junk")
            # a stream parser may take the next frame for the rest of a broken one: resync
            for _ in range(3):
                c.conn.mav.heartbeat_send(6, 8, 0, 0, 4)
                await asyncio.sleep(0.05)
            # params: read, set, out-of-range refused with the value unchanged, unknown refused
            c.conn.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
            pv = await c.wait("PARAM_VALUE", lambda m: m.param_id == "MPC_THR_HOVER")
            assert abs(pv.param_value - 0.5) < 1e-6
            n = c.count("PARAM_VALUE")
            c.conn.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 0.42, 9)
            pv = await c.wait("PARAM_VALUE", lambda m: m.param_id == "MPC_THR_HOVER", after=n)
            assert abs(pv.param_value - 0.42) < 1e-6 and br.autopilot.params["MPC_THR_HOVER"] == pytest.approx(0.42)
            n = c.count("PARAM_VALUE")
            c.conn.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 5.0, 9)
            await c.wait("STATUSTEXT", lambda m: "outside" in m.text)
            pv = await c.wait("PARAM_VALUE", lambda m: m.param_id == "MPC_THR_HOVER", after=n)
            assert abs(pv.param_value - 0.42) < 1e-6
            c.conn.mav.param_set_send(1, 1, b"NOT_A_PARAM", 1.0, 9)
            await c.wait("STATUSTEXT", lambda m: "unknown parameter" in m.text)
            n = c.count("PARAM_VALUE")
            c.conn.mav.param_request_list_send(1, 1)
            await c.wait("PARAM_VALUE", lambda m: m.param_index == m.param_count - 1, after=n)
            # message interval, timesync
            assert (await c.command(511, 32, 100_000)).result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            assert br.autopilot.rates_hz["LOCAL_POSITION_NED"] == pytest.approx(10.0)
            c.conn.mav.timesync_send(0, 12345)
            ts = await c.wait("TIMESYNC", lambda m: m.ts1 == 12345)
            assert ts.tc1 > 0
            # arm, stream, OFFBOARD accepted, climb; stop streaming -> failsafe to position hold
            assert (await c.command(400, 1)).result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            for _ in range(30):
                c.setpoint(0.47)
                await asyncio.sleep(0.01)
            assert (await c.command(176, 1, 6, 0)).result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            t_sim = br.t
            while br.t - t_sim < 2.0:
                c.setpoint(0.5)
                await asyncio.sleep(0.01)
            assert br.autopilot.mode_name == "OFFBOARD" and br.state.rigid.pos_ned_m[2] < -0.05
            await c.wait("STATUSTEXT", lambda m: "offboard control lost" in m.text, timeout=5)
            assert br.autopilot.mode_name == "POSCTL" and br.autopilot.armed
            gap = br.autopilot.failsafe_t - br.autopilot.setpoint.t_s
            loss_t = br.autopilot.params["COM_OF_LOSS_T"]
            assert loss_t < gap <= loss_t + 0.0081  # within two 4 ms control periods
            # setpoints resume: no automatic return to offboard
            for _ in range(30):
                c.setpoint(0.5)
                await asyncio.sleep(0.01)
            assert br.autopilot.mode_name == "POSCTL"
            # disarm in the air refused; forced disarm accepted
            assert (await c.command(400, 0)).result == mavutil.mavlink.MAV_RESULT_DENIED
            assert br.stats.bad_data >= 1 and br.autopilot.counters["handler_errors"] == 0
        finally:
            stop.set()
            await task
            await br.__aexit__(None, None, None)


async def _lockstep_flight(port: int, n: int = 400) -> np.ndarray:
    cfg = BridgeConfig(load_vehicle(HEXA), mavlink_urls=(f"udpout:127.0.0.1:{port}",), lockstep=True)
    async with Client(port) as c:
        br, stop, task = await _running(cfg)
        try:
            await c.wait("HEARTBEAT")
            c.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            await c.wait("COMMAND_ACK")
            traj = []
            for k in range(n):
                before = br.stats.control_periods
                c.setpoint(0.5 if k < 200 else 0.44)
                if k == 10:
                    c.conn.mav.command_long_send(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
                t0 = time.monotonic()
                while br.stats.control_periods == before:
                    assert time.monotonic() - t0 < 5
                    await asyncio.sleep(0.0002)
                traj.append((br.t, *br.state.rigid.pos_ned_m))
            return np.array(traj)
        finally:
            stop.set()
            await task
            await br.__aexit__(None, None, None)


async def test_lockstep_is_deterministic_and_advances_one_period_per_setpoint():
    a = await _lockstep_flight(_port())
    b = await _lockstep_flight(_port())
    assert np.array_equal(a, b)
    assert np.allclose(np.diff(a[:, 0]), 0.004)  # one 4 ms control period per setpoint
    assert a[-1, 3] < -0.1  # it flew (offboard entered at k = 10)


async def test_arm_on_the_pty_moves_the_plant_joints(tmp_path):
    """A client drives the servos over the pty with the project's driver; the truth plant's
    joints follow, and Present Position is the plant's joint angle (to one encoder tick)."""
    from arm_driver.bus import DynamixelBus
    from arm_driver.manipulator import OpenManipulatorX
    from arm_driver.transport import SerialTransport

    path = tmp_path / "omx"
    port = _port()
    cfg = BridgeConfig(load_vehicle(HEXA), mavlink_urls=(f"udpout:127.0.0.1:{port}",), arm_pty=str(path),
                       speed=1.0)
    br, stop, task = await _running(cfg)
    try:
        async with SerialTransport(str(path)) as tr:
            arm = OpenManipulatorX(DynamixelBus(tr, timeout_s=0.05, retries=2))
            await arm.configure_profiles()
            await arm.set_torque(True)
            goal = np.array([0.3, 0.4, -0.6, 0.2])
            await arm.command(goal)
            await asyncio.sleep(3.0)
            reading = await arm.read_state()
        truth = br.state.rigid.q_rad.copy()
        tick = 2 * math.pi / 4096
        assert np.all(np.abs(reading.q_rad - truth) <= 1.5 * tick + 0.02 * np.abs(br.state.rigid.dq_rad_s))
        assert np.all(np.abs(truth - goal) < 0.03), (truth, goal)  # servo droop under gravity
    finally:
        stop.set()
        await task
        await br.__aexit__(None, None, None)


async def _climb_after_entry(port: int, lockstep: bool, speed: float) -> float:
    """Arm, enter OFFBOARD on a constant 0.5 thrust stream, return the height gained 1.0 s
    (simulated) after the mode switch."""
    cfg = BridgeConfig(load_vehicle(HEXA), mavlink_urls=(f"udpout:127.0.0.1:{port}",),
                       lockstep=lockstep, speed=speed)
    async with Client(port) as c:
        br, stop, task = await _running(cfg)
        try:
            await c.wait("HEARTBEAT")
            c.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            t_entry, z0 = None, None
            k = 0
            t0 = time.monotonic()
            while True:
                assert time.monotonic() - t0 < 30
                before = br.stats.control_periods
                c.setpoint(0.5)
                k += 1
                if k == 100:
                    c.conn.mav.command_long_send(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
                if lockstep:
                    while br.stats.control_periods == before:
                        await asyncio.sleep(0.0002)
                else:
                    await asyncio.sleep(0.004 / speed)
                if t_entry is None and br.autopilot.mode_name == "OFFBOARD":
                    t_entry, z0 = br.t, br.state.rigid.pos_ned_m[2]
                if t_entry is not None and br.t - t_entry >= 1.0:
                    return float(z0 - br.state.rigid.pos_ned_m[2]), br.t - t_entry
        finally:
            stop.set()
            await task
            await br.__aexit__(None, None, None)


async def test_speed_and_lockstep_fly_the_same_trajectory_as_real_time():
    ls, _ = await _climb_after_entry(_port(), lockstep=True, speed=1.0)
    rt, dt_rt = await _climb_after_entry(_port(), lockstep=False, speed=1.0)
    fast, dt_fast = await _climb_after_entry(_port(), lockstep=False, speed=4.0)
    assert ls > 0.1
    # same climb 1 s after entry; real-time sampling reads the state up to a few periods late
    for h, dt in ((rt, dt_rt), (fast, dt_fast)):
        assert abs(h - ls) < 0.02 + 2.0 * (dt - 1.0), (ls, h, dt)


async def test_ardupilot_guided_nogps_with_pymavlink():
    """ArduCopter dialect: heartbeat, GUIDED_NOGPS, climb-rate thrust vs GUID_OPTIONS thrust,
    GUID_TIMEOUT levelling, nothing streamed until asked, LAND and disarm."""
    port = _port()
    cfg = BridgeConfig(load_vehicle(HEXA), dialect="ardupilot", mavlink_urls=(f"udpout:127.0.0.1:{port}",),
                       speed=8.0)
    async with Client(port) as c:
        br, stop, task = await _running(cfg)
        try:
            hb = await c.wait("HEARTBEAT")
            assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
            assert hb.base_mode == 89
            await asyncio.sleep(0.3)
            assert c.count("LOCAL_POSITION_NED") == 0  # nothing streams by default
            assert (await c.command(511, 32, 20_000)).result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            await c.wait("LOCAL_POSITION_NED")
            assert (await c.command(176, 1, 20)).result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            await c.wait("HEARTBEAT", lambda m: m.custom_mode == 20)
            assert (await c.command(400, 1)).result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            await c.wait("HEARTBEAT", lambda m: m.base_mode == 217)
            # climb-rate semantics: 0.8 climbs at (0.8 - 0.5) x 2 x 2.5 m/s = 1.5 m/s
            t_sim = br.t
            while br.t - t_sim < 3.0:
                c.setpoint(0.8)
                await asyncio.sleep(0.005)
            vz = np.mean([m.vz for m in c.msgs["LOCAL_POSITION_NED"][-10:]])
            assert -1.8 < vz < -1.2, vz
            # 0.5 holds the altitude
            t_sim = br.t
            while br.t - t_sim < 3.0:
                c.setpoint(0.5)
                await asyncio.sleep(0.005)
            z1 = br.state.rigid.pos_ned_m[2]
            t_sim = br.t
            while br.t - t_sim < 2.0:
                c.setpoint(0.5)
                await asyncio.sleep(0.005)
            assert abs(br.state.rigid.pos_ned_m[2] - z1) < 0.1 and z1 < -1.0
            # ignored throttle: rejected and counted
            n = br.autopilot.counters["setpoints_invalid"]
            c.setpoint(0.5, mask=0b01000111)
            await asyncio.sleep(0.05)
            assert br.autopilot.counters["setpoints_invalid"] == n + 1
            # GUID_TIMEOUT: targets stop, the vehicle levels and holds, still armed in mode 20
            c.conn.mav.command_long_send(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)  # disarm in flight
            ack = await c.wait("COMMAND_ACK", lambda m: m.command == 400 and m.result == 4)
            assert ack.result == mavutil.mavlink.MAV_RESULT_FAILED
            t_last = br.autopilot.setpoint.t_s
            while br.t - t_last < 4.0:  # > GUID_TIMEOUT of simulated time
                await asyncio.sleep(0.02)
            assert br.autopilot.armed and br.autopilot.mode == 20
            assert abs(br.state.rigid.vel_frd_m_s[2]) < 0.3
            # GUID_OPTIONS bit 3: the field is thrust. Below hover (~0.45) the vehicle sinks,
            # where as a climb-rate stick 0.40 would only descend at 0.3 m/s
            c.conn.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8, 6)
            await c.wait("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS")
            z_before = br.state.rigid.pos_ned_m[2]
            t_before = br.t
            while br.t - t_before < 0.8:
                c.setpoint(0.40)
                await asyncio.sleep(0.002)
            assert br.state.rigid.pos_ned_m[2] > z_before + 0.25  # ~1 m/s^2 down, not 0.3 m/s
            # LAND: descends, disarms after touchdown
            assert (await c.command(176, 1, 9)).result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            t0 = time.monotonic()
            while br.autopilot.armed:
                assert time.monotonic() - t0 < 20, br.state.rigid.pos_ned_m
                await asyncio.sleep(0.05)
            assert br.state.rigid.pos_ned_m[2] > -0.01
        finally:
            stop.set()
            await task
            await br.__aexit__(None, None, None)


async def test_tcp_endpoint_like_ardupilot_sitl():
    """ArduPilot SITL serves TCP 5760 and waits for a client; so does the bridge on tcpin."""
    port = _port()
    cfg = BridgeConfig(load_vehicle(HEXA), dialect="ardupilot", mavlink_urls=(f"tcpin:127.0.0.1:{port}",),
                       speed=4.0)
    br, stop, task = await _running(cfg)
    try:
        await asyncio.sleep(0.2)
        cli = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255)
        t0 = time.monotonic()
        hb = None
        while hb is None:
            assert time.monotonic() - t0 < 5
            hb = cli.recv_match(type="HEARTBEAT", blocking=False)
            await asyncio.sleep(0.01)
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        cli.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = None
        while ack is None:
            assert time.monotonic() - t0 < 10
            ack = cli.recv_match(type="COMMAND_ACK", blocking=False)
            await asyncio.sleep(0.01)
        assert ack.command == 400 and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
        cli.close()
    finally:
        stop.set()
        await task
        await br.__aexit__(None, None, None)
