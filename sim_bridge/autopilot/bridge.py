"""``SimBridge``: the truth plant presented as an autopilot over real MAVLink, with the arm on
virtual Dynamixel servos behind a pseudo-terminal.

One simulated clock drives everything: each control period (default 4 ms) the bridge reads
every pending MAVLink message, lets the emulated autopilot react, runs its inner loops, steps
the plant at the physics rate with the servos, and sends the telemetry that is due, stamped with
simulated time (``time_boot_ms``, ``time_usec``). Pacing: real time x ``speed``, or
``lockstep`` - each control period waits for the client's next SET_ATTITUDE_TARGET (commands,
parameters and heartbeats are still answered while it waits), so a client that sends one
setpoint per period runs deterministically and as fast as both sides can go.

The arm: a client commands the servos over the pty (Goal Position and profiles, as on the real
bus); the servos' profile output is the goal of the plant's XM430 joint model; the plant's joint
angles are what the client reads back (Present Position / Velocity).
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import logging
import math
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: MAVLink 2 framing

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from aerial_common.frames import quat_wxyz_from_rpy, rpy_from_R  # noqa: E402
from aerial_common.signing import enable_signing, signing_rejects  # noqa: E402
from aerial_common.vehicle import VehicleConfig  # noqa: E402
from arm_driver import control_table as CT  # noqa: E402
from sim_bridge.armed_plant import TruthLog, step_with_arm  # noqa: E402
from sim_bridge.autopilot import arducopter_att as att  # noqa: E402
from sim_bridge.autopilot.ardupilot import ArduCopterAutopilot  # noqa: E402
from sim_bridge.autopilot.inner_loop import Allocator  # noqa: E402
from sim_bridge.autopilot.params import ParamError  # noqa: E402
from sim_bridge.autopilot.px4 import Px4Autopilot  # noqa: E402
from sim_bridge.dxl.bus import VirtualDxlBus  # noqa: E402
from sim_bridge.dxl.pty_server import PtyDxlServer  # noqa: E402
from sim_bridge.faults.injector import FaultInjector  # noqa: E402
from sim_bridge.faults.schedule import FaultSchedule  # noqa: E402
from sim_bridge.plant.disturbances import PayloadGrasp  # noqa: E402
from sim_bridge.plant.multibody import gravity_dir_frd  # noqa: E402
from sim_bridge.plant.plant import PlantParams, initial_state, on_ground  # noqa: E402
from sim_bridge.plant.rotors import mix  # noqa: E402
from sim_bridge.plant.sensors import SensorConfig, SensorSuite  # noqa: E402

log = logging.getLogger(__name__)

DIALECTS = ("px4", "ardupilot")
GRIPPER_ID = 15
#: gripper goal below this (rad, servo angle from its centre) counts as closed on an object
GRIPPER_CLOSED_RAD = -0.4


class BridgeError(RuntimeError):
    pass


@dataclass(frozen=True)
class BridgeConfig:
    vehicle: VehicleConfig
    dialect: str = "px4"
    mavlink_urls: tuple[str, ...] = ("udpout:127.0.0.1:14540",)
    arm_pty: str | None = None
    speed: float = 1.0
    lockstep: bool = False
    control_rate_hz: float = 250.0
    physics_rate_hz: float = 1000.0
    log_path: str | None = None
    start_pos_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sysid: int = 1
    lockstep_timeout_s: float = 10.0  # wall seconds without a setpoint before lockstep gives up
    #: sensor models applied to the vehicle telemetry (None: the plant's truth)
    sensors: SensorConfig | None = None
    #: faults to inject (configs/faults/*.yaml), None: none
    faults: FaultSchedule | None = None
    #: MAVLink 2 signing key (32 bytes, from a 0600 key file); None: signing off
    signing_key: bytes | None = field(default=None, repr=False)
    #: systems whose arm / mode / takeoff / land commands are obeyed (None: any)
    trusted_systems: tuple[int, ...] | None = None
    #: an object of this mass (kg) within the gripper's reach: the plant carries it while the
    #: gripper servo (ID 15) is closed (goal below GRIPPER_CLOSED_RAD); 0: nothing to pick
    object_kg: float = 0.0
    #: autopilot parameters set at boot, as a SITL parameter file would (name -> value)
    params: tuple[tuple[str, float], ...] = ()
    #: lockstep: step anyway after this long (wall s) without a setpoint - a lost datagram
    #: (an injected fault, or the OS dropping UDP under load) must not deadlock both ends.
    #: While a MAVLink fault is active the shorter ``lockstep_fault_grace_s`` applies.
    lockstep_grace_s: float = 0.1
    lockstep_fault_grace_s: float = 0.02

    def __post_init__(self):
        if self.dialect not in DIALECTS:
            raise ValueError(f"dialect must be one of {DIALECTS}, got {self.dialect!r}")
        if not self.speed > 0:
            raise ValueError(f"speed must be > 0, got {self.speed}")
        ratio = self.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("physics_rate_hz must be an integer multiple of control_rate_hz")


@dataclass
class BridgeStats:
    control_periods: int = 0
    messages_in: int = 0
    bad_data: int = 0
    messages_out: int = 0
    lockstep_waits: int = 0
    lockstep_grace_steps: int = 0
    signing_rejects: int = 0
    gripper_events: list = field(default_factory=list)  # (t_s, "closed" | "opened"), object carried


class SimBridge:
    """Async context manager: opens the MAVLink links and the arm pty; ``run()`` flies."""

    def __init__(self, cfg: BridgeConfig, clock: Callable[[], float] = time.monotonic):
        self.cfg = cfg
        self.clock = clock
        k = cfg.vehicle.rotors.count
        self.faults = (FaultInjector(cfg.faults, 1.0 / cfg.control_rate_hz, k)
                       if cfg.faults is not None else None)
        self.plant = PlantParams(cfg.vehicle, actuator_mode="rotors", joint_mode="servo", ground_z_ned_m=0.0,
                                 **({"disturbances": self.faults.disturbances()} if self.faults else {}))
        self.state = initial_state(self.plant, cfg.start_pos_ned_m, 0.0, np.zeros(cfg.vehicle.arm.n_joints),
                                   hover=False)
        alloc = Allocator.for_firmware("px4" if cfg.dialect == "px4" else "ardupilot", self.plant.rotors)
        mav_type = mavlink.MAV_TYPE_HEXAROTOR if cfg.vehicle.rotors.count == 6 else mavlink.MAV_TYPE_QUADROTOR
        if cfg.dialect == "px4":
            self.autopilot = Px4Autopilot(alloc, cfg.vehicle.gravity_m_s2, sysid=cfg.sysid, mav_type=mav_type)
        else:
            # ArduCopter learns MOT_THST_HOVER in flight; start it at the true value (as learned):
            # the demand whose output, through the thrust curve, gives the rotors the weight
            self.autopilot = ArduCopterAutopilot(alloc, cfg.vehicle.gravity_m_s2, sysid=cfg.sysid,
                                                 mav_type=mav_type, rotors=self.plant.rotors)
            weight = self.plant.model(0.0).mass_total_kg * cfg.vehicle.gravity_m_s2 / alloc.max_thrust_n
            g = att.AcGains.from_params(self.autopilot.params)
            self.autopilot.params.set("MOT_THST_HOVER", att.actuator_to_thrust(math.sqrt(weight), g))
        # the airframe's geometry, as its parameter file would set it
        geom = self.plant.rotors
        if cfg.dialect == "px4":
            km = cfg.vehicle.rotors.torque_coeff_nm_per_rad2_s2 / cfg.vehicle.rotors.thrust_coeff_n_per_rad2_s2
            self.autopilot.params.set("CA_ROTOR_COUNT", geom.count)
            for j in range(geom.count):
                self.autopilot.params.set(f"CA_ROTOR{j}_PX", float(geom.positions_frd_m[j, 0]))
                self.autopilot.params.set(f"CA_ROTOR{j}_PY", float(geom.positions_frd_m[j, 1]))
                self.autopilot.params.set(f"CA_ROTOR{j}_KM", float(geom.spin[j]) * km)
        else:
            self.autopilot.params.set("FRAME_CLASS", 2 if geom.count == 6 else 1)
        for name, value in cfg.params:
            try:
                self.autopilot.params.set(name, value)
            except (KeyError, ParamError) as exc:
                raise BridgeError(f"--param {name}={value}: {exc}") from None
        if cfg.trusted_systems is not None:
            self.autopilot.trusted_systems = frozenset(cfg.trusted_systems)
        self.bus = VirtualDxlBus.open_manipulator_x()
        self.t = 0.0
        self.stats = BridgeStats()
        self._next_loop_t = 0.0  # the autopilot's next main loop (simulated s), when it has its own
        self._last_wrench: tuple[float, np.ndarray] = (0.0, np.zeros(3))
        self._out_queue: deque = deque()  # (due simulated s, thrust N, torque N m) the mixer produced
        self._conns: list = []
        self._pty: PtyDxlServer | None = None
        self._next_due: dict[str, float] = {}  # name -> simulated time it was last due
        self._log: TruthLog | None = None
        self._sp_count_seen = 0
        sensors = cfg.sensors or (SensorConfig() if self.faults and self.faults.has_imu_faults else None)
        self._suite = SensorSuite(sensors, cfg.vehicle.gravity_m_s2) if sensors else None
        self._meas = None  # this period's sensor sample (autopilot-side "EKF output")
        # impaired MAVLink: (release time, seq, conn, message) in each direction
        self._delayed_out: list = []
        self._delayed_in: list = []
        self._seq = itertools.count()

    # ------------------------------------------------------------------ lifecycle
    async def __aenter__(self) -> SimBridge:
        for url in self.cfg.mavlink_urls:
            kind, _, rest = url.partition(":")
            if kind in ("udpout", "udpin", "udp", "tcp", "tcpin", "udpbcast"):
                port = rest.rpartition(":")[2]
                if not port.isdigit() or not 0 < int(port) < 65536:
                    raise BridgeError(f"MAVLink endpoint {url!r}: port must be 1-65535")
            kw = {}
            if kind == "serial":  # serial:DEVICE:BAUD, as a flight controller's TELEM port
                dev, _, baud = rest.rpartition(":")
                if not baud.isdigit() or not dev:
                    raise BridgeError(f"serial endpoint {url!r}: expected serial:DEVICE:BAUD")
                url, kw = dev, {"baud": int(baud)}
            try:
                conn = mavutil.mavlink_connection(url, source_system=self.cfg.sysid, source_component=1,
                                                  autoreconnect=True, **kw)
                if self.cfg.signing_key is not None:
                    enable_signing(conn.mav, self.cfg.signing_key, link_id=len(self._conns))
                self._conns.append(conn)
            except (OSError, OverflowError, ValueError) as exc:
                for c in self._conns:
                    c.close()
                raise BridgeError(f"cannot open MAVLink endpoint {url!r}: {exc}") from exc
        if self.cfg.arm_pty:
            self._pty = PtyDxlServer(self.bus, self.cfg.arm_pty, clock=None)
            await self._pty.__aenter__()
        if self.cfg.log_path:
            self._log = TruthLog(self.cfg.log_path).__enter__()
        return self

    async def __aexit__(self, *exc) -> None:
        if self._pty is not None:
            await self._pty.__aexit__(*exc)
        for c in self._conns:
            c.close()
        if self._log is not None:
            self._log.__exit__(*exc)

    # ------------------------------------------------------------------ I/O
    def _send(self, conn, msg) -> None:
        if self.faults is not None:
            delays = self.faults.link.decide(self.t, "from_vehicle")
            for d in delays:
                if d > 0.0:
                    heapq.heappush(self._delayed_out, (self.t + d, next(self._seq), conn, msg))
                else:
                    self._send_now(conn, msg)
            return
        self._send_now(conn, msg)

    def _send_now(self, conn, msg) -> None:
        try:
            conn.mav.send(msg)
            self.stats.messages_out += 1
        except OSError as exc:  # nobody listening on a UDP port yet: not an error for a sender
            log.debug("send failed: %s", exc)

    def _broadcast(self, msg) -> None:
        for c in self._conns:
            self._send(c, msg)

    def _poll(self) -> None:
        while self._delayed_out and self._delayed_out[0][0] <= self.t + 1e-9:
            _, _, c, m = heapq.heappop(self._delayed_out)
            self._send_now(c, m)
        while self._delayed_in and self._delayed_in[0][0] <= self.t + 1e-9:
            _, _, c, m = heapq.heappop(self._delayed_in)
            self._handle(c, m)
        for c in self._conns:
            while True:
                try:
                    m = c.recv_msg()
                except (OSError, ConnectionError):
                    break
                if m is None:
                    break
                if m.get_type() == "BAD_DATA":
                    self.stats.bad_data += 1
                    continue
                self.stats.messages_in += 1
                if m.get_srcSystem() == self.cfg.sysid and m.get_srcComponent() == 1:
                    continue  # our own echo on a broadcast link
                if self.faults is None:
                    self._handle(c, m)
                    continue
                for d in self.faults.link.decide(self.t, "to_vehicle"):
                    if d > 0.0:
                        heapq.heappush(self._delayed_in, (self.t + d, next(self._seq), c, m))
                    else:
                        self._handle(c, m)
        if self.cfg.signing_key is not None:
            self.stats.signing_rejects = sum(signing_rejects(c.mav) for c in self._conns)

    def _handle(self, conn, m) -> None:
        for reply in self.autopilot.on_message(m, self.t):
            self._send(conn, reply)

    # ------------------------------------------------------------------ telemetry
    def _telemetry(self, name: str):
        st, ap = self.state, self.autopilot
        ms = int(self.t * 1000)
        R = st.R_frd2ned
        rpy = rpy_from_R(R)
        w = st.rigid.rates_frd_rad_s
        mav = ap.mav
        vm = self._meas
        # ArduCopter reports its filtered gyro (AP_AHRS get_gyro: INS_GYRO_FILTER) as ATTITUDE's rates
        reported = getattr(ap, "reported_gyro_frd_rad_s", None)
        if vm is not None and name in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "HIGHRES_IMU"):
            wr = vm.rates_frd_rad_s if reported is None else reported
            if name == "ATTITUDE":
                return mav.attitude_encode(ms, *vm.rpy_rad.tolist(), *wr.tolist())
            if name == "ATTITUDE_QUATERNION":
                return mav.attitude_quaternion_encode(ms, *quat_wxyz_from_rpy(vm.rpy_rad).tolist(), *wr.tolist())
            if name == "LOCAL_POSITION_NED":
                return mav.local_position_ned_encode(ms, *vm.pos_ned_m.tolist(), *vm.vel_ned_m_s.tolist())
            return mav.highres_imu_encode(int(self.t * 1e6), *vm.specific_force_frd_m_s2.tolist(),
                                          *vm.rates_frd_rad_s.tolist(), 0.0, 0.0, 0.0, 1013.25, 0.0,
                                          -vm.pos_ned_m[2], 25.0, 0b1_1110_0011_1111)
        if name == "HEARTBEAT":
            return ap.heartbeat()
        if name == "ATTITUDE":
            return mav.attitude_encode(ms, *rpy.tolist(), *w.tolist())
        if name == "ATTITUDE_QUATERNION":
            return mav.attitude_quaternion_encode(ms, *st.rigid.quat_wxyz.tolist(), *w.tolist())
        if name == "LOCAL_POSITION_NED":
            return mav.local_position_ned_encode(ms, *st.rigid.pos_ned_m.tolist(), *(R @ st.rigid.vel_frd_m_s).tolist())
        if name == "HIGHRES_IMU":
            acc = st.last.acc_frd_m_s2 if st.last is not None else np.zeros(3)
            f = acc - self.cfg.vehicle.gravity_m_s2 * gravity_dir_frd(st.rigid.quat_wxyz)
            return mav.highres_imu_encode(int(self.t * 1e6), *f.tolist(), *w.tolist(), 0.0, 0.0, 0.0,
                                          1013.25, 0.0, -st.rigid.pos_ned_m[2], 25.0, 0b1_1110_0011_1111)
        if name == "ATTITUDE_TARGET":
            return mav.attitude_target_encode(ms, 0, ap.last_q_sp.tolist(), *ap.last_rates_sp.tolist(),
                                              ap.last_thrust_norm)
        if name == "EXTENDED_SYS_STATE":
            return mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, ap.landed_state())
        if name == "SYS_STATUS":
            sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
            return mav.sys_status_encode(sensors, sensors, sensors, 200, 16200, 800, 90, 0, 0, 0, 0, 0, 0)
        if name == "BATTERY_STATUS":
            return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                             2500, [4050] * 4 + [65535] * 6, 800, -1, -1, 90)
        if name == "AUTOPILOT_VERSION":
            caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
            return mav.autopilot_version_encode(caps, (1 << 24) | (15 << 16) | (0 << 8) | 255, 0, 0, 0,
                                                [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x5349_4D42)
        if name == "HOME_POSITION":
            h = ap.home
            # no GPS in this plant: the local origin is reported at lat/lon 0 (documented)
            return mav.home_position_encode(0, 0, 0, *h.tolist(), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                            int(self.t * 1e6))
        raise KeyError(name)

    def _send_due_telemetry(self) -> None:
        for name, hz in self.autopilot.rates_hz.items():
            if hz <= 0:
                continue
            # due by the time since the last one, so a new SET_MESSAGE_INTERVAL applies at once
            last = self._next_due.get(name)
            if last is None or self.t - last >= 1.0 / hz - 1e-9:
                self._broadcast(self._telemetry(name))
                self._next_due[name] = self.t if last is None or self.t - last > 2.0 / hz else last + 1.0 / hz
        for item in self.autopilot.pending:
            if isinstance(item, tuple) and item[0] == "once":
                self._broadcast(self._telemetry(item[1]))
            else:
                self._broadcast(item)
        self.autopilot.pending.clear()

    # ------------------------------------------------------------------ simulation
    def step(self) -> None:
        """One control period on the simulated clock (no pacing)."""
        cfg, ap = self.cfg, self.autopilot
        dt = 1.0 / cfg.physics_rate_hz
        div = int(round(cfg.physics_rate_hz / cfg.control_rate_hz))
        dt_c = dt * div
        if self.cfg.object_kg > 0:
            self._gripper()
        fi = self.faults
        if fi is not None:
            fi.tick(self.t)
            fi.apply_bus(self.t, self.bus)
            for mode in fi.mode_switches(self.t):
                ap.operator_mode(mode, self.t)
        self._poll()
        # the firmware flies on what it reports: its loops on the sensor model's attitude and
        # gyro, its position hold on its position (None: the truth)
        ap.estimate = self._meas
        ap.observe(self.state, on_ground(self.state, self.plant), self.t)
        loop_s = ap.loop_period_s() if hasattr(ap, "loop_period_s") else None
        if loop_s is None:  # the autopilot's loops run once per control period
            thrust, torque = ap.control(self.t, self.state, dt_c)
            self.state = step_with_arm(self.state, self.plant, self.bus, self._speeds(thrust, torque), dt, div)
        else:
            # its own main loop (ArduCopter: SCHED_LOOP_RATE, 400 Hz), due at the physics step
            # at or after each loop time; the outputs hold between loops
            thrust, torque = self._last_wrench
            speeds = self._speeds(thrust, torque)
            delay_s = ap.output_delay_s() if hasattr(ap, "output_delay_s") else 0.0
            for _ in range(div):
                if self.state.t_s >= self._next_loop_t - 1e-9:
                    thrust, torque = ap.control(self.state.t_s, self.state, loop_s)
                    self._out_queue.append((self.state.t_s + delay_s, thrust, torque))
                    self._next_loop_t = max(self._next_loop_t + loop_s, self.state.t_s + 0.5 * loop_s)
                while self._out_queue and self._out_queue[0][0] <= self.state.t_s + 1e-9:
                    _, thrust, torque = self._out_queue.popleft()
                    speeds = self._speeds(thrust, torque)
                    self._last_wrench = (thrust, torque)
                self.state = step_with_arm(self.state, self.plant, self.bus, speeds, dt, 1)
        self.t = self.state.t_s
        if self._suite is not None:
            self._meas = self._suite.sample_vehicle(self.state)
            if fi is not None:
                self._meas = fi.imu(self.t, self._meas)
        self._send_due_telemetry()
        if self._log is not None:
            gyro = self.state.rigid.rates_frd_rad_s if self._meas is None else self._meas.rates_frd_rad_s
            # in-process autopilot: its outputs and this state pass at once
            now = time.monotonic()
            self._log.write(self.state, thrust, torque, gyro, self.autopilot.armed, self.autopilot.mode_name,
                            now, now)
        self.stats.control_periods += 1

    def _speeds(self, thrust: float, torque: np.ndarray) -> np.ndarray:
        ap, fi = self.autopilot, self.faults
        speeds = mix(self.plant.rotors, thrust, torque) if ap.armed else np.zeros(self.plant.rotors.count)
        return speeds * fi.rotor_speed_scale(self.t) if fi is not None else speeds

    def _gripper(self) -> None:
        """Attach the object when the gripper closes, drop it when it opens (plant payload)."""
        g = self.bus.servos.get(GRIPPER_ID)
        closed = g is not None and g.torque_on and CT.ticks_to_rad(g.get("goal_position")) < GRIPPER_CLOSED_RAD
        d = self.plant.disturbances
        holding = bool(d.payloads) and d.payloads[-1].end_s == math.inf and d.payloads[-1].mass_kg == self.cfg.object_kg
        if closed and not holding:
            self.plant.disturbances = replace(d, payloads=d.payloads + (PayloadGrasp(self.cfg.object_kg, self.t),))
            self.stats.gripper_events.append((round(self.t, 3), "closed"))
        elif holding and not closed:
            last = d.payloads[-1]
            self.plant.disturbances = replace(d, payloads=d.payloads[:-1] + (replace(last, end_s=self.t),))
            self.stats.gripper_events.append((round(self.t, 3), "opened"))

    async def run(self, duration_s: float | None = None, stop: asyncio.Event | None = None) -> None:
        """Fly until ``duration_s`` of simulated time or ``stop`` is set."""
        anchor = (self.clock(), self.t)  # wall and simulated time pacing is measured from
        t0 = self.t
        last_hb_wall = -1.0
        while (duration_s is None or self.t - t0 < duration_s - 1e-9) and not (stop and stop.is_set()):
            # Lockstep waits for the client's setpoint each period, except when the vehicle is
            # armed in an autonomous mode (AUTO.LAND / LOITER / TAKEOFF, a failsafe): nobody's
            # setpoint matters then, so it runs on, paced at --speed, until the client is back.
            # An outage runs free too: nothing the client sends can arrive.
            free = (self.autopilot.armed and self.autopilot.runs_autonomously()) or (
                self.faults is not None and self.faults.link.outage(self.t))
            if self.cfg.lockstep and self.t > 0 and not free:
                waited = self.clock()
                impaired = self.faults is not None and self.faults.link.any_active(self.t)
                grace = self.cfg.lockstep_fault_grace_s if impaired else self.cfg.lockstep_grace_s
                while self.autopilot.counters["setpoints"] == self._sp_count_seen:
                    self._poll()
                    if self.autopilot.armed and self.autopilot.runs_autonomously():
                        break  # a command just handed the vehicle to the autopilot
                    if self.autopilot.armed and self.clock() - waited > grace:
                        self.stats.lockstep_grace_steps += 1
                        break  # the setpoint (or the state it answers) was lost on the link
                    now = self.clock()
                    if now - last_hb_wall > 0.5:
                        self._broadcast(self.autopilot.heartbeat())
                        last_hb_wall = now
                    if now - waited > self.cfg.lockstep_timeout_s or (stop and stop.is_set()):
                        return
                    await asyncio.sleep(0.0005)
                self.stats.lockstep_waits += 1
                self._sp_count_seen = self.autopilot.counters["setpoints"]
                anchor = None
            self.step()
            if not self.cfg.lockstep or free:
                if anchor is None:
                    anchor = (self.clock(), self.t)
                lag = anchor[0] + (self.t - anchor[1]) / self.cfg.speed - self.clock()
                await asyncio.sleep(max(0.0, lag))
            elif self.stats.control_periods % 50 == 0:
                await asyncio.sleep(0)

