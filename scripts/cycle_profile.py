"""Where a control cycle's time goes in flight, not in a tight loop. Run through
``./scripts/cycle_profile``.

Flies the short paper mission in real time against the emulated bridge (``sim-bridge run``, a
separate process, realistic sensors, the arm on a pseudo-terminal) with the companion in this
process, each of the cycle's pieces wrapped in a timer, and prints one JSON object: per piece
the calls, median, mean and 99th percentile in microseconds, and the flight's own compute
median and CPU share. The tight-loop figures of ``scripts/bench`` are warm: each call there runs
right after the same call. In flight each piece runs once per cycle after the thread slept,
and costs several times more (``scripts/bench`` ``wake_penalty``; docs/performance.md).

A profiling tool, not part of the product: the timers wrap module attributes for this run only.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import inspect
import json
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: (module, attribute path, label): what is timed. Functions are wrapped where the caller looks
#: them up (its module's namespace), methods on their class.
PIECES = (
    ("companion.app", "control_cycle", "control_cycle (all below to saturate_rates)"),
    ("companion.control_cycle", "estimate", "estimator"),
    ("companion.supervisor", "Supervisor.step", "supervisor + controller"),
    ("companion.control.controller", "annb_step", "ANNB step"),
    ("companion.control.annb", "coupling_feedforward", "ANNB: coupling feed-forward (VIP + paper wrench)"),
    ("companion.control.annb", "rbf_eval", "ANNB: RBF basis + output"),
    ("companion.control.annb", "rbf_step", "ANNB: RBF update + weight norms"),
    ("companion.control_cycle", "torque_id_step", "torque-path identification"),
    ("companion.control_cycle", "realised_torque_nm", "realised torque"),
    ("companion.control_cycle", "saturate_rates", "rate saturation"),
    ("companion.app", "runner_step", "mission runner"),
    ("companion.app", "log_row", "flight-log row"),
    ("companion.app", "joint_measurement", "joint measurement"),
    ("companion.link_service", "VehicleLink.send_rates", "setpoint out (encode + send)"),
    ("companion.arm_service", "ArmService.step", "arm service (post goal, take results)"),
    ("companion.link.state", "StateAssembler.on_message", "state assembler, per message"),
    ("companion.link.mav", "MavLink._file", "MAVLink filing, per message"),
    ("companion.link.mav", "MavLink._drain", "MAVLink drain, per wake (reads, split, decode, filing)"),
    ("companion.link.mav", "split", "MAVLink framing, per datagram or read"),
    ("companion.link.codec", "FrameDecoder.decode", "MAVLink decode, per message"),
)


def _wrap(owner, name: str, times: list[float]) -> None:
    fn = getattr(owner, name)
    clock = time.perf_counter
    if inspect.iscoroutinefunction(fn):
        async def timed(*a, **k):
            t0 = clock()
            r = await fn(*a, **k)
            times.append(clock() - t0)
            return r
    else:
        def timed(*a, **k):
            t0 = clock()
            r = fn(*a, **k)
            times.append(clock() - t0)
            return r
    setattr(owner, name, timed)


def instrument() -> dict[str, list[float]]:
    """Wrap every piece of :data:`PIECES`; returns the lists their durations (s) go into."""
    times: dict[str, list[float]] = {}
    for mod_name, path, label in PIECES:
        owner = importlib.import_module(mod_name)
        *outer, name = path.split(".")
        for part in outer:
            owner = getattr(owner, part)
        times[label] = []
        _wrap(owner, name, times[label])
    return times


def fly(out_dir: Path, mission: Path) -> None:
    """The bridge as a separate process, the companion here (instrumented by the caller)."""
    from companion.cli import main as companion_main
    from scripts.bench_figures import start_bridge

    port = random.randint(50001, 60000)
    bridge = start_bridge(out_dir / "omx", port)
    try:
        with contextlib.redirect_stdout(sys.stderr):  # its summary line; stdout carries the JSON
            rc = companion_main(["fly", "--config", str(ROOT / "configs/companion/sitl_px4.yaml"), "--mission",
                                 str(mission), "--controller", "annb", "--mavlink", f"udpin:127.0.0.1:{port}",
                                 "--arm-port", str(out_dir / "omx"), "--out", str(out_dir / "flight")])
        if rc != 0:
            raise RuntimeError(f"cycle_profile: the flight failed (exit {rc})")
    finally:
        bridge.terminate()
        bridge.wait()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/cycle_profile", description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "configs/missions/paper_sim_short.yaml")
    args = ap.parse_args(argv)
    times = instrument()
    with tempfile.TemporaryDirectory() as d:
        fly(Path(d), args.mission)
        f = json.loads((Path(d) / "flight" / "flight.json").read_text())
    pieces = {}
    for label, ts in times.items():
        if ts:
            us = np.asarray(ts) * 1e6
            pieces[label] = {"calls": int(us.size), "p50_us": round(float(np.median(us)), 1),
                             "mean_us": round(float(us.mean()), 1), "p99_us": round(float(np.percentile(us, 99)), 1)}
    json.dump({"flight": {"outcome": f["outcome"], "cycles": f["cycles"], "loop_rate_hz_mean": f["loop_rate_hz_mean"],
                          "compute_ms_p50": f["compute_ms_p50"], "cpu_share_mission": f["cpu_share_mission"]},
               "pieces_in_flight": pieces}, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
