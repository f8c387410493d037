"""``companion mission check|plot``, ``companion preflight``, ``companion report``,
``companion mcap``, ``companion sweep``: the bench-day tools around ``companion fly``."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

DEFAULT_VEHICLE = Path(__file__).resolve().parents[1] / "configs/vehicles/paper_hexa.yaml"


def add_tools_parsers(sub) -> None:
    m = sub.add_parser("mission", help="validate a mission file and show or plot its timeline")
    msub = m.add_subparsers(dest="mission_cmd", required=True)
    c = msub.add_parser("check", help="validate (schema, joint limits, IK) and print the timeline")
    c.add_argument("file")
    c.add_argument("--vehicle", default=str(DEFAULT_VEHICLE), help="vehicle file (IK and joint limits)")
    c.set_defaults(func=_mission_check)
    p = msub.add_parser("plot", help="draw the planned position and joint trajectories (PNG)")
    p.add_argument("file")
    p.add_argument("--vehicle", default=str(DEFAULT_VEHICLE))
    p.add_argument("--out", default=None, help="PNG path (default: next to the mission, .png)")
    p.set_defaults(func=_mission_plot)

    f = sub.add_parser("preflight", help="check link, parameters, time sync, arm and disk; pass/fail table")
    f.add_argument("--config", required=True, help="configs/companion/*.yaml")
    f.add_argument("--mavlink", default=None, help="override the config's MAVLink endpoint")
    f.add_argument("--arm-port", default=None, help="override the config's arm port")
    f.add_argument("--log-dir", default=".", help="where flight logs are written (disk-space check)")
    f.add_argument("--timeout", type=float, default=10.0, help="s to wait for the heartbeat")
    f.add_argument("--sysid", type=int, default=None, help="the autopilot's MAVLink system id (default: the config's)")
    f.add_argument("--mocap", default=None, metavar="FILE",
                   help="the lab's motion capture (configs/labs/*.yaml): its stream, the firmware's vision "
                        "parameters, and the firmware fusing it")
    f.add_argument("--mocap-address", default=None, metavar="HOST:PORT", help="override the lab file's host:port")
    f.set_defaults(func=_preflight)

    r = sub.add_parser("report", help="a self-contained HTML report of a flight (companion fly --out DIR)")
    _flight_log_arguments(r, "HTML path (default: report.html beside the log)", "align and plot beside the companion's")
    r.set_defaults(func=_report)

    m = sub.add_parser("mcap", help="the flight log (and the firmware's, aligned) as MCAP for Foxglove / PlotJuggler")
    _flight_log_arguments(m, "MCAP path (default: flight.mcap beside the log)", "add")
    m.set_defaults(func=_mcap)

    s = sub.add_parser("sweep", help="many in-process simulations in parallel: one table, one plot")
    s.add_argument("--scenario", required=True, help="configs/scenarios/*.yaml")
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--grid", help="sweep spec (YAML): every combination of the listed values")
    g.add_argument("--random", help="sweep spec (YAML): `samples` draws from the listed ranges")
    s.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    s.add_argument("--ray", default=None, metavar="ADDRESS", help="run on a Ray cluster (pip install ray)")
    s.add_argument("--out", required=True, help="output directory (sweep.csv, sweep.parquet, sweep.png)")
    s.add_argument("--duration", type=float, default=None, help="shorten every run to this many s")
    s.set_defaults(func=_sweep)


def _load_plan(args):
    from aerial_common.vehicle import load_vehicle
    from companion.mission.plan import load_plan
    from companion.model.arm import build_vehicle_model

    return load_plan(args.file, build_vehicle_model(load_vehicle(args.vehicle)))


def _mission_check(args) -> int:
    from companion.mission.plan import timeline_text

    print(timeline_text(_load_plan(args)))  # a ConfigError (file:line: key reason) exits 2
    return 0


def _mission_plot(args) -> int:
    from companion.mission.figures import plot_plan

    plan = _load_plan(args)
    out = Path(args.out) if args.out else Path(args.file).with_suffix(".png")
    plot_plan(plan, out)
    print(f"wrote {out}")
    return 0


def _preflight(args) -> int:
    import dataclasses

    from companion.app_config import load_companion_config, load_mocap_params, with_mocap_address
    from companion.preflight import preflight, table

    cfg = load_companion_config(args.config)
    changes = {k: v for k, v in (("mavlink", args.mavlink), ("arm_port", args.arm_port)) if v}
    if args.mocap:
        changes["mocap"] = load_mocap_params(args.mocap)
    if args.sysid is not None:
        changes["target_system"] = args.sysid
    cfg = dataclasses.replace(cfg, **changes)
    if args.mocap_address:
        try:
            cfg = with_mocap_address(cfg, args.mocap_address)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    checks = asyncio.run(preflight(cfg, Path(args.log_dir), args.timeout))
    print(table(checks))
    return 0 if all(c.ok for c in checks) else 1


def _flight_log_arguments(p, out_help: str, firmware_use: str) -> None:
    """The arguments ``report`` and ``mcap`` share: the flight, the output, the firmware's log."""
    p.add_argument("log", help="flight_log.parquet, or the flight directory")
    p.add_argument("--out", default=None, help=out_help)
    p.add_argument("--firmware-log", default=None,
                   help=f"the firmware's own log (.ulg PX4, .BIN ArduPilot) to {firmware_use} (default: "
                        "firmware_log/ in or beside the flight directory, if there)")
    p.add_argument("--no-firmware-log", action="store_true", help="do not look for the firmware's log")


def _flight_inputs(args) -> tuple[Path, Path | None] | None:
    """(flight log, firmware log or None) of ``report`` / ``mcap``; None after printing why not."""
    from companion.fwlog import find_firmware_log

    log = Path(args.log)
    if log.is_dir():
        log = log / "flight_log.parquet"
    if not log.exists():
        print(f"error: no flight log at {log}", file=sys.stderr)
        return None
    fw = None if args.no_firmware_log else (Path(args.firmware_log) if args.firmware_log
                                            else find_firmware_log(log.parent))
    if fw is not None:
        print(f"reading the firmware's log {fw}")
    return log, fw


def _print_clock(clock: dict | None) -> None:
    if clock is not None:
        print(f"firmware clock + {clock['offset_ms']} ms = companion clock"
              + ("" if clock["determined"] else f" (not determined: {clock['reason']})"))


def _write_from_flight(args, default_name: str, writer) -> tuple[dict, Path] | None:
    """``report`` / ``mcap``: find the flight log and the firmware's, run ``writer(log, out,
    firmware_log=...)``; None after printing why not (no log, an unreadable firmware log)."""
    from companion.fwlog import FirmwareLogError

    got = _flight_inputs(args)
    if got is None:
        return None
    log, fw = got
    out = Path(args.out) if args.out else log.with_name(default_name)
    try:
        return writer(log, out, firmware_log=fw), out
    except FirmwareLogError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


def _report(args) -> int:
    from companion.report import write_report

    done = _write_from_flight(args, "report.html", write_report)
    if done is None:
        return 2
    res, out = done
    _print_clock(res["firmware"]["clock"] if res["firmware"] is not None else None)
    print(f"wrote {out}")
    return 0


def _mcap(args) -> int:
    from companion.export_mcap import write_mcap

    done = _write_from_flight(args, "flight.mcap", write_mcap)
    if done is None:
        return 2
    res, out = done
    _print_clock(res["clock"])
    n = sum(res["messages"].values())
    print(f"wrote {out}: {n} messages on {len(res['messages'])} topics (open it in Foxglove or PlotJuggler)")
    return 0


def _sweep(args) -> int:
    from companion.sweep import run_sweep

    return run_sweep(args)
