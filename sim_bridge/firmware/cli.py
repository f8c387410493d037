"""``sim-bridge firmware-flight``: one companion flight through real ArduCopter or PX4 SITL."""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path


def add_firmware_parser(sub) -> None:
    p = sub.add_parser("firmware-flight", help="fly the companion through real ArduCopter / PX4 SITL binaries",
                       description="Start sim-bridge physics, the firmware's SITL binary (fresh run folder) "
                                   "and companion fly; stop them all; write OUT/{fly.txt,flight/,firmware_log/,...}.")
    p.add_argument("firmware", choices=("arducopter", "px4"))
    p.add_argument("vehicle", help="configs/vehicles/*.yaml (the plant, and the companion's model)")
    p.add_argument("controller", help="annb, pid, pid_ff, annb_noff, or autopilot (the firmware's own hold)")
    p.add_argument("mission", help="configs/missions/*.yaml")
    p.add_argument("out", help="output folder (replaced)")
    p.add_argument("--firmware-dir", default=None,
                   help="folder with arducopter/arducopter and px4/bin/px4 (default: $FIRMWARE_DIR)")
    p.add_argument("--instance", type=int, default=0,
                   help="firmware instance: shifts its ports (PX4 +N, ArduCopter +10N) so flights can run side by side")
    p.add_argument("--speed", type=float, default=1.0, help="simulated s per wall s (default 1: real time)")
    p.add_argument("--sensors", default="firmware", help="sim-bridge physics --sensors (default firmware)")
    p.add_argument("--sensor-seed", type=int, default=None,
                   help="sim-bridge physics --sensor-seed: another realisation of the sensor noise")
    p.add_argument("--config", default=None, help="companion config (default configs/companion/sitl_<dialect>.yaml)")
    p.add_argument("--params", action="append", default=[],
                   help="firmware parameter file(s) (default configs/firmware/<firmware>_<frame>.*)")
    p.add_argument("--timeout", type=float, default=900.0, help="wall-time limit of the whole flight, s")
    p.add_argument("--plant-vehicle", default=None,
                   help="the vehicle the plant flies if not VEHICLE (e.g. weaker motors than the file says); the "
                        "firmware's parameters and the companion's model stay VEHICLE's")
    p.add_argument("--build", default=None, metavar="FILE",
                   help="the aircraft as built, configs/builds/*.yaml (a build of VEHICLE): the plant flies its "
                        "masses, rotor spread, drag, battery sag and undeclared payload; the firmware's parameters "
                        "and the companion's model stay VEHICLE's")
    p.add_argument("--fault", default=None, metavar="KIND[:T[:D]]",
                   help="a fault of a real flight, with a pilot on the firmware's ground-station link: kill (SIGKILL "
                        "to the companion at mission T s), hang (SIGSTOP at T for D s), pilot (the pilot takes over "
                        "in a position mode at T), airborne (the companion started on a vehicle the pilot flies); "
                        "the pilot lands what is left flying; OUT/fault.json says what happened. Also "
                        "param:T:NAME=VALUE[,...]: the ground station sets firmware parameters at T (a battery "
                        "draining, a fence); plant:NAME: configs/faults/NAME.yaml timed from the mission's start")
    p.add_argument("--link", choices=("udp", "serial"), default="udp",
                   help="the companion's MAVLink: udp (PX4's offboard port, ArduCopter's TCP SERIAL0; default) or "
                        "serial (a pty pair with a UART's timing at --baud: ArduCopter's TELEM2, --serial2 uart:, "
                        "PX4's mavlink module on the device)")
    p.add_argument("--baud", type=int, default=921600, help="the serial link's baud rate (default 921600)")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="with --link serial on ArduCopter: MAVLink 2 signing, the key given to the firmware by the "
                        "ground station on SERIAL0 and to the companion (`companion fly --signing-key`)")
    p.add_argument("--companion-cpu", type=float, default=None, metavar="PCT",
                   help="the companion alone inside a kernel CPU quota of PCT %% of one core per 4 ms (cgroup CFS "
                        "bandwidth; needs root): a slower onboard computer, the firmware and the physics outside it")
    p.add_argument("--budget", choices=("on", "off"), default=None,
                   help="`companion fly --budget`: its before-arming check that the loop fits the computer")
    p.add_argument("--fallback-rate-hz", type=float, default=None, metavar="HZ",
                   help="`companion fly --fallback-rate-hz`: the rate it flies when the configured one does not fit")
    p.add_argument("--max-load", type=float, default=None, metavar="SHARE",
                   help="`companion fly --max-load`: the share of the CPU available its loop may use")
    p.add_argument("--mocap", default=None, metavar="FILE",
                   help="fly in the motion-capture lab, configs/mocap/*.yaml: the physics serves the lab's "
                        "stream (QTM RT), the companion forwards it, the firmware navigates on it with no GNSS "
                        "(configs/firmware/*_mocap.*)")
    p.add_argument("--gnss", default=None, metavar="FILE",
                   help="fly outdoors on a GNSS receiver profile, configs/gnss/*.yaml (e.g. rtk.yaml): its noise, "
                        "rate and latency, the firmware told of them")
    p.add_argument("--preflight", action="store_true",
                   help="run companion preflight (with the lab for --mocap) before companion fly; its table in "
                        "OUT/preflight.txt")
    p.add_argument("--hold", type=float, default=8.0,
                   help="simulated s the pilot watches after the fault before landing what still flies (default 8)")
    p.set_defaults(func=_run)
    c = sub.add_parser("conformance", help="replay a real PX4 or ArduCopter flight through the emulator's loops",
                       description="Open-loop replay of a firmware-flight folder's setpoints through the emulator's "
                                   "loops of the firmware that flew it (PX4: rate loop and mixer, on the gyro real PX4 "
                                   "had; ArduCopter: AC_AttitudeControl, AC_PID, AP_MotorsMatrix with the firmware's "
                                   "own parameters from its dataflash log); prints the torque error against the real "
                                   "firmware's per axis as JSON (sim_bridge/firmware/conformance*.py); --closed-loop "
                                   "adds the closed-loop replay through the truth plant.")
    c.add_argument("out", help="a sim-bridge firmware-flight output folder of a PX4 or ArduCopter flight")
    c.add_argument("vehicle", help="the vehicle file the flight used (configs/vehicles/*.yaml)")
    c.add_argument("--window", type=float, nargs=2, default=(10.0, 40.0), metavar=("T0", "T1"),
                   help="mission time compared, s (default 10 40: the paper mission's arm motion)")
    c.add_argument("--closed-loop", action="store_true",
                   help="also fly the setpoints again through the emulator's rate loop and the truth plant, in "
                        "segments started from the real truth state, and compare the body rates and torque "
                        "(sim_bridge/firmware/conformance_closed.py; a flight of configs/missions/conformance_excite.yaml "
                        "excites every axis)")
    c.add_argument("--segment", type=float, default=2.0, help="closed-loop segment length, s (default 2)")
    c.set_defaults(func=_conformance)


def _conformance(args: argparse.Namespace) -> int:
    import json

    from sim_bridge.firmware.conformance import ConformanceError, replay_px4_rate_loop

    def say(i: int, n: int) -> None:  # a replay takes 20-60 s: say where it is
        print(f"\rclosed loop: segment {i + 1} of {n}", end="" if i + 1 < n else "\n", file=sys.stderr, flush=True)

    try:
        rec = json.loads((Path(args.out) / "firmware_flight.json").read_text())
        firmware = rec["spec"]["firmware"]
        print(f"open loop: replaying the {firmware} flight {args.out}", file=sys.stderr, flush=True)
        if firmware == "arducopter":
            from sim_bridge.firmware.conformance_ac import ac_inputs, replay_arducopter

            inp = ac_inputs(Path(args.out), Path(args.vehicle))  # read once for both replays
            r = replay_arducopter(Path(args.out), Path(args.vehicle), tuple(args.window), inputs=inp)
        else:
            r = replay_px4_rate_loop(Path(args.out), Path(args.vehicle), tuple(args.window))
        out = {"firmware": firmware, "open_loop": r.as_dict()}
        if args.closed_loop:
            if firmware == "arducopter":
                from sim_bridge.firmware.conformance_ac_closed import replay_arducopter_closed_loop

                c = replay_arducopter_closed_loop(Path(args.out), Path(args.vehicle), tuple(args.window),
                                                  args.segment, open_loop=r, progress=say, inputs=inp)
            else:
                from sim_bridge.firmware.conformance_closed import replay_px4_closed_loop

                c = replay_px4_closed_loop(Path(args.out), Path(args.vehicle), tuple(args.window), args.segment,
                                           lag_frames=r.lag_frames, progress=say)
            out["closed_loop"] = c.as_dict()
    except (ConformanceError, OSError, KeyError, json.JSONDecodeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(out, indent=2))
    return 0


def _run(args: argparse.Namespace) -> int:
    from sim_bridge.firmware.flight import FlightSpec, fly
    from sim_bridge.firmware.sitl import FirmwareError, find_firmware_dir

    if not args.speed > 0:
        print(f"error: --speed must be > 0, got {args.speed}", file=sys.stderr)
        return 2
    if args.companion_cpu is not None and not 0 < args.companion_cpu <= 100:
        print(f"error: --companion-cpu must be in (0, 100] %, got {args.companion_cpu}", file=sys.stderr)
        return 2
    for name in ("vehicle", "mission", "plant_vehicle", "build"):
        if getattr(args, name) is not None and not Path(getattr(args, name)).is_file():
            print(f"error: {name} file {getattr(args, name)} not found", file=sys.stderr)
            return 2
    from sim_bridge.firmware.fault_flight import FirmwareFault

    try:
        fault = FirmwareFault.parse(args.fault, args.hold) if args.fault else None
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        spec = FlightSpec(args.firmware, Path(args.vehicle), args.controller, Path(args.mission), Path(args.out),
                          find_firmware_dir(args.firmware_dir), args.instance, args.speed, args.sensors,
                          Path(args.config) if args.config else None, tuple(Path(p) for p in args.params),
                          args.timeout, plant_vehicle=Path(args.plant_vehicle) if args.plant_vehicle else None,
                          build=Path(args.build) if args.build else None,
                          physics_args=() if args.sensor_seed is None else ("--sensor-seed", str(args.sensor_seed)),
                          fault=fault, link=args.link, serial_baud=args.baud,
                          signing_key=Path(args.signing_key) if args.signing_key else None,
                          companion_cpu_share=None if args.companion_cpu is None else args.companion_cpu / 100.0,
                          mocap=Path(args.mocap) if args.mocap else None,
                          gnss=Path(args.gnss) if args.gnss else None, preflight=args.preflight,
                          fly_args=(*(("--budget", args.budget) if args.budget else ()),
                                    *(("--fallback-rate-hz", f"{args.fallback_rate_hz:g}")
                                      if args.fallback_rate_hz is not None else ()),
                                    *(("--max-load", f"{args.max_load:g}") if args.max_load is not None else ())))
        return asyncio.run(fly(spec))
    except FirmwareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
