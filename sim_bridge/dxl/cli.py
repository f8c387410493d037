"""``sim-bridge dxl``: virtual OpenMANIPULATOR-X servos on a pty until interrupted."""

from __future__ import annotations

import asyncio
import contextlib

from sim_bridge.stop_event import stop_on_signals


def add_dxl_parser(sub) -> None:
    p = sub.add_parser("dxl", help="serve virtual Dynamixel servos on a pseudo-terminal")
    p.add_argument("--pty", required=True, help="symlink path to create, e.g. /tmp/omx")
    p.add_argument("--ids", default="11,12,13,14,15", help="comma-separated servo IDs")
    p.add_argument("--baud", type=int, default=1_000_000,
                   help="nominal baud rate (a pty does not pace bytes; recorded in Baud Rate)")
    p.add_argument("--return-delay-us", type=int, default=None,
                   help="Return Delay Time to preset, microseconds (default: XM430's 500)")
    p.set_defaults(func=run_dxl)


def run_dxl(args) -> int:
    from arm_driver.control_table import BAUD_RATES
    from sim_bridge.dxl.bus import VirtualDxlBus
    from sim_bridge.dxl.pty_server import PtyDxlServer

    try:
        ids = tuple(int(x) for x in args.ids.split(","))
    except ValueError:
        print(f"error: --ids: expected comma-separated integers, got '{args.ids}'")
        return 2
    if any(not 0 <= i <= 252 for i in ids) or len(set(ids)) != len(ids):
        print(f"error: --ids: IDs must be unique and within 0..252, got {ids}")
        return 2
    by_rate = {v: k for k, v in BAUD_RATES.items()}
    if args.baud not in by_rate:
        print(f"error: --baud: {args.baud} is not an XM430 rate {sorted(by_rate)}")
        return 2
    bus = VirtualDxlBus.open_manipulator_x(ids)
    for s in bus.servos.values():
        s.preset("baud_rate", by_rate[args.baud])
        if args.return_delay_us is not None:
            s.preset("return_delay_time", max(0, min(254, args.return_delay_us // 2)))

    async def main() -> None:
        stop = stop_on_signals()
        async with PtyDxlServer(bus, args.pty) as srv:
            print(f"virtual servos {list(ids)} on {args.pty} -> {srv.device}; Ctrl-C to stop",
                  flush=True)
            await stop.wait()

    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(main())
    return 0
