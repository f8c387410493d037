"""``companion fly``: fly a mission with the offboard app; ``companion sitl-table``: merge the
results of several SITL flights into one table (each scored against the simulator's truth by
``sim-bridge score``)."""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import logging
import sys
import traceback
from enum import IntEnum
from pathlib import Path


class FlyExit(IntEnum):
    """``companion fly``'s exit status, for scripts and for the systemd unit's restart rule
    (``deploy/companion.service`` restarts only on ``INTERNAL_ERROR`` or a signal: a flight that
    ended, a bad command line and a vehicle the companion would not take are not retried)."""

    FLOWN = 0  # the mission flown and landed (or left in the air by its own land: false)
    NOT_COMPLETED = 1  # the flight ended short of the mission: aborted and landed, handed over, link lost
    USAGE = 2  # a bad command line, config, mission or output folder: nothing was flown
    HELD_OFF = 4  # the vehicle was armed before the companion started: control not taken
    REFUSED = 5  # the control loop does not fit this computer (measured before arming): not armed
    INTERNAL_ERROR = 70  # an error the companion did not expect (EX_SOFTWARE), traceback on stderr


def add_fly_parser(sub) -> None:
    p = sub.add_parser("fly", help="fly a mission (SITL bridge or a real vehicle)")
    p.add_argument("--config", required=True, help="configs/companion/*.yaml")
    p.add_argument("--mission", required=True, help="configs/missions/*.yaml")
    p.add_argument("--controller", default=None,
                   help="a name from the config's controllers (annb, pid, pid_ff, annb_noff), or "
                        "'autopilot': the autopilot's own position hold flies, the companion moves "
                        "the arm (PX4 AUTO.TAKEOFF hold, ArduCopter GUIDED take-off hold; the baseline). Default: the config's")
    p.add_argument("--mavlink", default=None, help="override the config's MAVLink endpoint")
    p.add_argument("--vehicle", default=None,
                   help="override the config's vehicle file (the companion's model), e.g. configs/vehicles/paper_quad.yaml")
    p.add_argument("--arm-port", default=None, help="override the config's arm serial port")
    p.add_argument("--sysid", type=int, default=None,
                   help="the autopilot's MAVLink system id (default: the config's target_system, else 1; "
                        "PX4 SITL instance N has N + 1)")
    p.add_argument("--no-arm", action="store_true", help="fly without the arm bus")
    p.add_argument("--mocap", default=None, metavar="FILE",
                   help="forward the lab's motion capture to the autopilot's estimator: configs/labs/*.yaml "
                        "(replaces the config's mocap section)")
    p.add_argument("--mocap-address", default=None, metavar="HOST:PORT",
                   help="the lab's mocap server, overriding the lab file's host and port")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (mode 0600; 32 raw bytes or 64 hex characters), in place of "
                        "the config's safety.signing_key_file")
    p.add_argument("--budget", choices=("on", "off"), default=None,
                   help="the before-arming check that the loop fits this computer (companion/headroom.py): "
                        "override the config's budget.enabled")
    p.add_argument("--fallback-rate-hz", type=float, default=None, metavar="HZ",
                   help="with the check on: the rate flown when control_rate_hz does not fit (override the "
                        "config's budget.fallback_rate_hz; 0 = none: refuse)")
    p.add_argument("--max-load", type=float, default=None, metavar="SHARE",
                   help="with the check on: the share of the CPU available the loop may use (override the "
                        "config's budget.max_load, 0 < SHARE <= 1)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", help="output folder; refused if it already holds a flight")
    where.add_argument("--flights-dir", help="a new folder per flight under this one, FLIGHTS_DIR/YYYYmmdd-HHMMSS (UTC); "
                                             "what the onboard unit uses")
    p.add_argument("--drill", action="append", default=[], metavar="KIND:T",
                   help="fault drill at mission time T s: nn_nan (poison the network's weights: the "
                        "supervisor must fall back to PID) or arm_silent (the arm bus stops: the arm "
                        "freezes); repeatable")
    p.set_defaults(func=_fly)
    t = sub.add_parser("sitl-table", help="one table from several `companion fly` output directories")
    t.add_argument("dirs", nargs="+", help="flight output folders; LABEL=DIR names a row (e.g. 'PX4 quad annb (real)=out/')")
    t.add_argument("--window", default="arm_motion")
    t.add_argument("--compact", action="store_true",
                   help="one row per flight: X / Y / Z / yaw RMSE, estimate error, time at a rate limit, "
                        "saturated cycles, mean loop rate, outcome")
    t.set_defaults(func=_table)


def _fly(args: argparse.Namespace) -> int:
    from aerial_common.vehicle import load_vehicle
    from aerial_common.yamlio import ConfigError
    from companion.app import OffboardApp
    from companion.app_config import load_companion_config, load_mocap_params, with_mocap_address
    from companion.mission.plan import load_plan
    from companion.model.arm import build_vehicle_model

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    drills = []
    for d in args.drill:
        kind, _, t = d.partition(":")
        try:
            drills.append((kind, float(t)))
        except ValueError:
            print(f"error: --drill {d!r}: expected KIND:T (mission time in s)", file=sys.stderr)
            return 2
    try:
        cfg = load_companion_config(args.config)
        if args.vehicle:
            cfg = dataclasses.replace(cfg, vehicle=load_vehicle(args.vehicle))
        mission = load_plan(args.mission, build_vehicle_model(cfg.vehicle))
        if args.mocap:
            cfg = dataclasses.replace(cfg, mocap=load_mocap_params(args.mocap))
    except ConfigError as exc:  # names the file, the line and the key
        print(f"error: {exc}", file=sys.stderr)
        return 2
    changes = {}
    if args.mavlink:
        changes["mavlink"] = args.mavlink
    if args.arm_port:
        changes["arm_port"] = args.arm_port
    if args.sysid is not None:
        if not 1 <= args.sysid <= 255:
            print(f"error: --sysid must be 1-255, got {args.sysid}", file=sys.stderr)
            return 2
        changes["target_system"] = args.sysid
    if args.no_arm:
        changes["arm_port"] = None
    cfg = dataclasses.replace(cfg, **changes)
    if args.mocap_address:
        try:
            cfg = with_mocap_address(cfg, args.mocap_address)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return FlyExit.USAGE
    if args.signing_key:
        cfg = dataclasses.replace(cfg, safety=dataclasses.replace(cfg.safety, signing_key_file=args.signing_key))
    budget = _budget(args, cfg)
    if isinstance(budget, str):
        print(f"error: {budget}", file=sys.stderr)
        return FlyExit.USAGE
    cfg = dataclasses.replace(cfg, budget=budget)
    name = args.controller or cfg.controller
    if name not in cfg.controllers and name != "autopilot":
        print(f"error: {args.config}: no controller {name!r} (has {sorted(cfg.controllers)})", file=sys.stderr)
        return 2
    try:
        app = OffboardApp(cfg, mission, name, Path("."), drills=tuple(drills))
        app.out = _flight_folder(args)
    except ValueError as exc:  # FlightDirError is one
        print(f"error: {exc}", file=sys.stderr)
        return FlyExit.USAGE
    print(f"flight folder: {app.out}", flush=True)
    try:
        summary = asyncio.run(app.run())
    except Exception:  # noqa: BLE001 - any error: said, and a status the unit restarts on
        traceback.print_exc()
        return FlyExit.INTERNAL_ERROR
    print(f"flight: {summary.outcome}; {summary.cycles} cycles, {summary.stale_cycles} stale")
    return _exit_status(summary.outcome)


def _budget(args: argparse.Namespace, cfg):
    """The config's budget with --budget / --fallback-rate-hz applied; a str says what is wrong."""
    b = cfg.budget
    if args.budget is not None:
        b = dataclasses.replace(b, enabled=args.budget == "on")
    if args.fallback_rate_hz is not None:
        fb = args.fallback_rate_hz
        if not 0 <= fb < cfg.control_rate_hz:
            return f"--fallback-rate-hz must be 0 (none) or below control_rate_hz {cfg.control_rate_hz:g}, got {fb:g}"
        b = dataclasses.replace(b, fallback_rate_hz=fb or None)
    if args.max_load is not None:
        if not 0 < args.max_load <= 1:
            return f"--max-load must be in (0, 1], got {args.max_load:g}"
        b = dataclasses.replace(b, max_load=args.max_load)
    return b


def _flight_folder(args: argparse.Namespace) -> Path:
    from companion.flight_dir import check_fresh, new_flight_dir

    if args.flights_dir:
        return new_flight_dir(Path(args.flights_dir))
    out = Path(args.out)
    check_fresh(out)
    return out


def _exit_status(outcome: str) -> FlyExit:
    from companion.app import HELD_OFF, REFUSED

    if outcome.startswith(("landed", "mission done")):
        return FlyExit.FLOWN
    if outcome.startswith(HELD_OFF):
        return FlyExit.HELD_OFF
    if outcome.startswith(REFUSED):
        return FlyExit.REFUSED
    # an aborted mission that landed safely is still 1, so a script sees that the work was not done
    return FlyExit.NOT_COMPLETED


def _table(args: argparse.Namespace) -> int:
    from companion.results_table import table_md

    merged, name, rows = {}, "sitl", []
    for d in args.dirs:
        label, _, path = d.rpartition("=")
        try:
            r = json.loads((Path(path) / "results.json").read_text())
        except (OSError, json.JSONDecodeError) as exc:
            rows.append(f"| {label or path} | - | - | - | - | - | - | - | - | no results ({type(exc).__name__}) |")
            continue
        ctrls = r["controllers"]
        if label:
            ctrls = {label: next(iter(ctrls.values()))}
        merged.update(ctrls)
        name = r["scenario"]
        if args.compact:
            fl = json.loads((Path(path) / "flight.json").read_text())
            for c, s in ctrls.items():
                m = s["metrics"].get(args.window, {})
                rmse = [f"{m[a]['rmse']:.4f}" if a in m else "-" for a in ("x", "y", "z", "psi")]
                est = s.get("estimate_error", {}).get(args.window, {})
                est_xy = (f"{est['x']['rmse']:.4f} / {est['y']['rmse']:.4f}" if est else "-")
                sp = s.get("setpoints", {}).get(args.window, {})
                at = [sp[a]["at_limit_fraction"] for a in ("p", "q", "r")] if sp else []
                at_s = f"{100 * max(at):.1f}" if at and None not in at else "-"
                sat = f"{fl['saturated_cycles']} / {fl['cycles']}"
                # a real-time flight that fell short of its rate (a loaded machine) shows here
                rate = fl.get("loop_rate_hz_mean")
                rate_s = f"{rate:.0f}" if rate is not None else "-"
                rows.append(f"| {c} | {' | '.join(rmse)} | {est_xy} | {at_s} | {sat} | {rate_s} | {fl['outcome']} |")
    if args.compact:
        print(f"## {name}: RMSE over the window '{args.window}' (truth log)\n")
        print("| flight | x (m) | y (m) | z (m) | yaw (rad) | estimate error x / y (m) | at a rate limit (% cycles) "
              "| saturated cycles | loop (Hz) | outcome |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        print("\n".join(rows))
        return 0
    print(table_md(name, merged, args.window))
    for c, s in merged.items():
        print(f"{c}: loop {s['loop']['loop_rate_hz_mean']:.1f} Hz, period p99 {s['loop']['period_ms_p99']:.2f} ms, "
              f"compute p99 {s['loop']['compute_ms_p99']:.2f} ms; {s['outcome']}")
    return 0
