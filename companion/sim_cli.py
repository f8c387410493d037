"""``companion sim``: run a scenario through the truth plant and write results."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_sim_parser(sub) -> None:
    p = sub.add_parser("sim", help="run a simulation scenario (truth plant in-process)")
    p.add_argument("--scenario", required=True, help="configs/scenarios/*.yaml")
    p.add_argument("--controllers", default=None,
                   help="comma-separated names from the scenario's controllers (default: all)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--duration", type=float, default=None, help="override duration_s (s)")
    p.add_argument("--controller-vehicle", default=None,
                   help="vehicle file for the controllers' own model (model-error runs)")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sim_bridge.scenario.config import load_scenario
    from sim_bridge.scenario.experiment import run_scenario

    sc = load_scenario(args.scenario, controller_vehicle=args.controller_vehicle)
    names = [n.strip() for n in args.controllers.split(",")] if args.controllers else None
    if names:
        unknown = [n for n in names if n not in sc.controllers]
        if unknown:
            print(f"error: {args.scenario}: controllers {unknown} not in the scenario "
                  f"(has {sorted(sc.controllers)})", file=sys.stderr)
            return 2
    res = run_scenario(sc, names, Path(args.out), progress=not args.quiet,
                       duration_s=args.duration, figures_on=not args.no_figures)
    print(res["table_md"])
    print(f"results in {args.out}/ (results.json, table.md, timeseries.csv, *.png)")
    return 0
