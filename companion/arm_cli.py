"""``companion arm check --port PORT``: startup checks, then joint states at a measured rate."""

from __future__ import annotations

import asyncio
import time


def add_arm_parser(sub) -> None:
    p = sub.add_parser("arm", help="the OpenMANIPULATOR-X on its Dynamixel bus")
    asub = p.add_subparsers(dest="arm_cmd", required=True)
    c = asub.add_parser("check", help="run the startup checks and print joint states")
    c.add_argument("--port", required=True, help="serial port (/dev/u2d2, /dev/ttyUSB0, a pty)")
    c.add_argument("--baud", type=int, default=1_000_000)
    c.add_argument("--seconds", type=float, default=2.0, help="how long to read joint states")
    c.add_argument("--timeout-ms", type=float, default=20.0)
    c.set_defaults(func=cmd_check)


def cmd_check(args) -> int:
    from arm_driver.bus import DxlError, DynamixelBus
    from arm_driver.manipulator import OpenManipulatorX
    from arm_driver.transport import SerialTransport, TransportError

    async def run() -> int:
        try:
            async with SerialTransport(args.port, args.baud) as port:
                if port.latency_timer_ms is not None:
                    print(f"FTDI latency_timer: {port.latency_timer_ms} ms"
                          + ("" if port.latency_timer_ms <= 2 else "  <- set 1 ms: scripts/set_latency_timer.sh"))
                bus = DynamixelBus(port, timeout_s=args.timeout_ms / 1000.0)
                arm = OpenManipulatorX(bus)
                report = await arm.startup_check()
                print(report)
                print(f"startup checks: {'PASS' if report.ok else 'FAIL'}")
                if any(f.item in ("ping", "read") for f in report.failures()):
                    return 1
                n, t0, last = 0, time.perf_counter(), None
                errors = 0
                while time.perf_counter() - t0 < args.seconds:
                    try:
                        last = await arm.read_state()
                        n += 1
                    except DxlError as exc:
                        errors += 1
                        print(f"read failed: {exc}")
                    if n % 50 == 1 and last is not None:
                        print("q_rad " + " ".join(f"{x:+.4f}" for x in last.q_rad)
                              + "  dq_rad_s " + " ".join(f"{x:+.3f}" for x in last.dq_rad_s)
                              + "  current_a " + " ".join(f"{x:+.3f}" for x in last.current_a))
                dt = time.perf_counter() - t0
                st = bus.stats()
                print(f"joint-state reads: {n} in {dt:.2f} s = {n / dt:.0f} Hz; failed {errors}; "
                      f"round trip p50 {st.rtt_p50_ms:.2f} ms p99 {st.rtt_p99_ms:.2f} ms; "
                      f"retries {st.retries}, CRC errors {st.crc_errors}")
                return 0 if report.ok and errors == 0 else 1
        except TransportError as exc:
            print(f"error: {exc}")
            return 2

    return asyncio.run(run())
