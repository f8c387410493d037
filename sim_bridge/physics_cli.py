"""``sim-bridge physics``: the truth plant as the physics engine of real ArduPilot or PX4 SITL."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import math
import signal
import sys
import time

from sim_bridge.stop_event import call_on_signal, stop_on_signals

BACKENDS = ("ardupilot-json", "px4-hil")
DEFAULT_PORTS = {"ardupilot-json": 9002, "px4-hil": 4560}
#: fault kinds the plant itself times from its construction (its disturbances), which a
#: schedule started later cannot move
TIMED_BY_PLANT = frozenset({"wind_gust", "payload_mismatch"})


def add_physics_parser(sub) -> None:
    p = sub.add_parser("physics", help="be the physics engine of real ArduPilot (JSON) or PX4 (HIL) SITL",
                       description="Serve the truth plant to real autopilot firmware: ArduPilot SITL "
                                   "(--model JSON) over UDP, or PX4 SITL's simulator_mavlink over TCP.")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--vehicle", help="configs/vehicles/*.yaml: the plant flies the file")
    which.add_argument("--build", help="configs/builds/*.yaml: the plant flies the aircraft as built (its file's "
                                       "masses, rotors, drag and battery off by the build's figures, and an "
                                       "undeclared payload on the mission's clock)")
    p.add_argument("--backend", required=True, choices=BACKENDS)
    p.add_argument("--arm-pty", default=None, help="symlink path for the virtual Dynamixel bus")
    p.add_argument("--host", default="0.0.0.0", help="address to listen on (default all)")
    p.add_argument("--port", type=int, default=None,
                   help="UDP port (ardupilot-json, default 9002) or TCP port (px4-hil, default 4560)")
    p.add_argument("--log", default=None, help="truth log CSV, one row per physics frame")
    p.add_argument("--faults", default=None,
                   help="plant-side faults to inject, configs/faults/*.yaml (Dynamixel, IMU, gusts, payload, rotor)")
    p.add_argument("--sensors", default="firmware",
                   help="sensor models: 'firmware' (default: a Pixhawk-class IMU, compass and baro, "
                        "sim_bridge.physics.core.FIRMWARE_SENSORS), 'ideal' (the plant's truth, exactly "
                        "constant at rest: real PX4 refuses to arm on it), or a file such as "
                        "configs/sensors/realistic.yaml")
    p.add_argument("--sensor-seed", type=int, default=None,
                   help="seed of the sensor noise (default: the sensor set's own). The firmware "
                        "steps in lockstep, so one seed is one realisation of the noise, the same "
                        "every flight: fly several to see the spread")
    p.add_argument("--rate", type=float, default=250.0,
                   help="px4-hil: HIL_SENSOR rate = physics frame rate, Hz (ArduPilot sets its own)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="px4-hil: simulated seconds per wall second in PX4's lockstep (default 1 = real "
                        "time; 0 = as fast as PX4 answers). ArduPilot paces itself (--speedup)")
    p.add_argument("--pwm-min", type=float, default=1000.0, help="ardupilot-json: PWM of zero throttle, us")
    p.add_argument("--pwm-max", type=float, default=2000.0, help="ardupilot-json: PWM of full throttle, us")
    p.add_argument("--duration", type=float, default=None, help="stop after this simulated time (s)")
    p.add_argument("--faults-start", choices=("0", "signal"), default="0",
                   help="when the fault schedule's and the mocap outages' clock starts: at physics time 0 "
                        "(default), or on SIGUSR1 (`firmware-flight` sends it at the mission's start, which a "
                        "real firmware reaches after a boot of unknown length)")
    p.add_argument("--mocap", default=None,
                   help="serve the lab's motion capture of the plant, configs/mocap/*.yaml (Qualisys QTM's "
                        "real-time protocol, read by the qtm-rt client)")
    p.add_argument("--mocap-host", default="127.0.0.1", help="address the mocap server listens on")
    p.add_argument("--mocap-record", default=None, metavar="FILE",
                   help="write the mocap's counts and its outages (physics time) here as JSON at the end")
    p.add_argument("--mocap-port", type=int, default=22223, help="TCP port of the mocap server (QTM's: 22223)")
    p.add_argument("--gnss", default=None, metavar="FILE",
                   help="a GNSS receiver profile, configs/gnss/*.yaml: its noise on the position channel; px4-hil: "
                        "its rate and latency on HIL_GPS (ArduPilot's SITL receiver takes them as parameters)")
    p.add_argument("--no-gps", action="store_true",
                   help="px4-hil: send no GNSS fix (a lab flown on motion capture alone); ArduPilot's own "
                        "simulated GNSS is switched off by its parameters (GPS1_TYPE 0)")
    p.set_defaults(func=_run)


async def _serve_mocap(stack: contextlib.AsyncExitStack, core, profile, args):
    """The lab's cameras on the plant and their QTM RT server, fed after every physics frame."""
    from sim_bridge.mocap.camera import MocapCamera
    from sim_bridge.mocap.qtm_server import QtmRtServer
    from sim_bridge.plant.multibody import tool_pose_ned

    camera = MocapCamera(profile)
    server = await stack.enter_async_context(QtmRtServer(profile, args.mocap_host, args.mocap_port))
    sources = {src for _, src in profile.bodies}

    def observe(st) -> None:
        poses = {"vehicle": (st.rigid.pos_ned_m, st.R_frd2ned)}
        if "end_effector" in sources and camera.capture_due(st.t_s):  # forward kinematics only for a frame
            poses["end_effector"] = tool_pose_ned(core.plant.model(st.payload_kg), st.rigid)
        server.publish(camera.observe(st.t_s, poses))

    core.observers.append(observe)
    print(f"sim-bridge physics: mocap ({profile.source}: {profile.rate_hz:g} Hz, {1000 * profile.latency_s:g} ms) "
          f"on QTM RT TCP {args.mocap_host}:{server.port}", flush=True)
    return camera, server


def _write_mocap_record(path: str, camera, server) -> None:
    """What the lab served: its counts and each outage's window in physics time (inf: the
    schedule never started)."""
    import dataclasses
    import json
    from pathlib import Path

    t0 = camera.outages_t0_s
    outages = [{"start_s": t0 + o.start_s, "end_s": t0 + o.start_s + o.duration_s}
               for o in camera.profile.outages] if math.isfinite(t0) else []
    rec = {"profile": camera.profile.source, "camera": dataclasses.asdict(camera.stats),
           "server": dataclasses.asdict(server.stats), "outages": outages}
    tmp = Path(path).with_suffix(".tmp")
    tmp.write_text(json.dumps(rec, indent=2) + "\n")
    tmp.replace(path)


def _run(args: argparse.Namespace) -> int:
    from aerial_common.vehicle import load_vehicle
    from aerial_common.yamlio import ConfigError
    from sim_bridge.armed_plant import TruthLog
    from sim_bridge.faults.schedule import load_faults
    from sim_bridge.mocap.profile import load_mocap_profile
    from sim_bridge.physics.airframes import AirframeError
    from sim_bridge.physics.core import FIRMWARE_SENSORS, PhysicsConfig, PhysicsCore
    from sim_bridge.physics.gnss import load_gnss_profile
    from sim_bridge.physics.servers import ArduPilotJsonServer, Px4HilServer
    from sim_bridge.plant.build import load_build
    from sim_bridge.plant.sensors import reseeded
    from sim_bridge.scenario.config import load_sensors

    port = args.port if args.port is not None else DEFAULT_PORTS[args.backend]
    if not 0 <= port < 65536:
        print(f"error: --port must be 0-65535, got {port}", file=sys.stderr)
        return 2
    if not args.speed >= 0:
        print(f"error: --speed must be >= 0 (0: as fast as PX4 answers), got {args.speed}", file=sys.stderr)
        return 2
    try:
        sensors = {"firmware": FIRMWARE_SENSORS, "ideal": None}.get(args.sensors) \
            if args.sensors in ("firmware", "ideal") else load_sensors(args.sensors)
        sensors = reseeded(sensors, args.sensor_seed)
        faults = load_faults(args.faults) if args.faults else None
        build = load_build(args.build) if args.build else None
        mocap = load_mocap_profile(args.mocap) if args.mocap else None
        gnss = load_gnss_profile(args.gnss) if args.gnss else None
        if gnss is not None:  # the receiver's noise on the position channel (the baro's altitude too)
            base = sensors or FIRMWARE_SENSORS
            sensors = dataclasses.replace(base, position=dataclasses.replace(base.position,
                                                                              noise_std=gnss.position_noise_m))
        if args.faults_start == "signal":
            timed = sorted({f.kind for f in (faults.faults if faults else ())} & TIMED_BY_PLANT)
            if (faults is None and mocap is None and build is None) or timed:
                raise ValueError("--faults-start signal: needs --faults, --mocap or --build, and moves Dynamixel, IMU and "
                                 f"rotor faults only (the plant times {timed or 'gusts and payloads'} itself)")
        if args.no_gps and args.backend != "px4-hil":
            raise ValueError("--no-gps: px4-hil only (ArduPilot simulates its own GNSS: set GPS1_TYPE 0)")
        firmware = "ardupilot" if args.backend == "ardupilot-json" else "px4"
        vehicle = build.vehicle if build is not None else load_vehicle(args.vehicle)
        core = PhysicsCore(PhysicsConfig(vehicle, firmware, sensors=sensors, faults=faults, build=build))
    except (ValueError, ConfigError, AirframeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    async def main() -> None:
        stop = stop_on_signals()
        async with contextlib.AsyncExitStack() as stack:
            tlog = stack.enter_context(TruthLog(args.log)) if args.log else None
            if args.arm_pty:
                from sim_bridge.dxl.pty_server import PtyDxlServer

                await stack.enter_async_context(PtyDxlServer(core.bus, args.arm_pty, clock=None))
            if args.backend == "ardupilot-json":
                server = ArduPilotJsonServer(core, args.host, port, truth_log=tlog,
                                             pwm_min_us=args.pwm_min, pwm_max_us=args.pwm_max)
            else:
                server = Px4HilServer(core, args.host, port, rate_hz=args.rate, truth_log=tlog, speed=args.speed,
                                      gps_rate_hz=None if args.no_gps else gnss.rate_hz if gnss else 10.0,
                                      gps_delay_s=gnss.latency_s if gnss else 0.0)
            await stack.enter_async_context(server)
            camera = None
            if mocap is not None:
                camera, mocap_server = await _serve_mocap(stack, core, mocap, args)
            proto = "UDP" if args.backend == "ardupilot-json" else "TCP"
            print(f"sim-bridge physics: {args.backend} on {proto} {args.host}:{server.port}, "
                  f"{core.plant.rotors.count} motors ({core.plant.rotors.params.frame}, {firmware} order "
                  f"{[int(i) for i in core.motors.plant_index]} -> plant rotors)"
                  + (f", arm on {args.arm_pty}" if args.arm_pty else "")
                  + (f", built vehicle {build.name} ({build.source})" if build is not None else ""), flush=True)
            if args.faults_start == "signal":
                core.start_mission(math.inf)

                if camera is not None:
                    camera.start_outages(math.inf)

                def start_faults() -> None:
                    core.start_mission(core.t_s)
                    if camera is not None:
                        camera.start_outages(core.t_s)
                    print(f"sim-bridge physics: fault schedule started at t={core.t_s:.3f} s", flush=True)

                call_on_signal(signal.SIGUSR1, start_faults)
            wall0 = last = time.monotonic()
            while not stop.is_set() and (args.duration is None or core.t_s < args.duration):
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), 0.1)
                if time.monotonic() - last >= 5.0:
                    last = time.monotonic()
                    print(f"sim-bridge physics: t={core.t_s:.2f} s, {server.stats}", flush=True)
            wall = time.monotonic() - wall0
            print(f"sim-bridge physics: stopped at t={core.t_s:.2f} s after {wall:.1f} s wall; {server.stats}",
                  flush=True)
            if camera is not None:
                print(f"sim-bridge physics: mocap {camera.stats}, {mocap_server.stats}", flush=True)
                if args.mocap_record:
                    _write_mocap_record(args.mocap_record, camera, mocap_server)

    try:
        asyncio.run(main())
    except OSError as exc:  # port in use, pty path not writable
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
