"""Benchmark figures, printed as one JSON object. Run through ``./scripts/bench``."""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def median_us(fn, n: int = 2000, repeats: int = 7) -> float:
    for _ in range(200):
        fn()
    per = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        per.append((time.perf_counter() - t0) / n * 1e6)
    return float(np.median(per))


def model_figures() -> dict:
    from companion.config.vehicle import load_vehicle
    from companion.model import (
        ArmJointState,
        UavMotion,
        build_vehicle_model,
        coupling_wrench_exact,
        coupling_wrench_paper,
        variable_inertia_parameters,
    )

    model = build_vehicle_model(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"))
    rng = np.random.default_rng(0)
    uav = UavMotion(rng.normal(size=3) * 0.2, rng.normal(size=3), rng.normal(size=3),
                    rng.normal(size=3), rng.normal(size=3))
    arm = ArmJointState(rng.normal(size=4), rng.normal(size=4), rng.normal(size=4))
    return {
        "coupling_wrench_paper_us": {
            "median": median_us(lambda: coupling_wrench_paper(model, uav, arm)), "target_max": 60},
        "coupling_wrench_exact_us": {
            "median": median_us(lambda: coupling_wrench_exact(model, uav, arm)), "target_max": 40},
        "variable_inertia_parameters_us": {
            "median": median_us(lambda: variable_inertia_parameters(model, arm))},
    }


def arm_bus_figures(cycles: int = 500) -> dict:
    """One arm cycle = sync write of 4 goals + fast sync read of current/velocity/position,
    through a real pty to the virtual servos (return delay 0). A pty has no UART or USB
    latency: this measures the Python stack, not the wire."""
    import asyncio
    import tempfile

    from arm_driver.bus import DynamixelBus
    from arm_driver.manipulator import OpenManipulatorX
    from arm_driver.transport import SerialTransport
    from sim_bridge.dxl.bus import VirtualDxlBus
    from sim_bridge.dxl.pty_server import PtyDxlServer

    async def run() -> dict:
        vbus = VirtualDxlBus.open_manipulator_x()
        for sv in vbus.servos.values():
            sv.preset("return_delay_time", 0)
        with tempfile.TemporaryDirectory() as d:
            async with PtyDxlServer(vbus, f"{d}/omx"), SerialTransport(f"{d}/omx") as tr:
                bus = DynamixelBus(tr)
                arm = OpenManipulatorX(bus)
                await arm.set_torque(True)
                per = []
                for k in range(cycles):
                    t0 = time.perf_counter()
                    await arm.command([0.1 * np.sin(k / 50.0)] * 4)
                    await arm.read_state()
                    per.append((time.perf_counter() - t0) * 1e3)
                st = bus.stats()
                # state reads alone, back to back
                t0 = time.perf_counter()
                n_reads = 1000
                for _ in range(n_reads):
                    await arm.read_state()
                reads_per_s = n_reads / (time.perf_counter() - t0)
                # driver overhead: the same read with the server's work excluded is not
                # separable over a pty; time the host-side encode + parse + decode instead
                from arm_driver import control_table as CT
                from arm_driver import protocol as P

                reply = P.encode_fast_sync_status([(i, 0, bytes(10)) for i in (11, 12, 13, 14)])
                parser = P.StreamParser()

                def host_side():
                    P.sync_read(126, 10, [11, 12, 13, 14], fast=True)
                    (pkt,) = parser.feed(reply)
                    for e in P.decode_fast_sync_status(pkt, 10):
                        CT.decode_state_block(e.data)

                host_us = median_us(host_side, n=2000, repeats=5)
        per = np.array(per)
        n_req, n_rep = 18, 8 + 4 * (10 + 4)
        wire = {f"{b // 1000}_kbps_ms": (n_req + n_rep) * 10 / b * 1e3 for b in (1_000_000, 4_000_000)}
        return {"state_reads_per_s": reads_per_s, "target_reads_per_s_min": 500,
                "host_codec_us_per_transaction": host_us, "target_overhead_us_max": 200,
                "fast_sync_read_wire_time": {"bytes": n_req + n_rep, **wire},
                "cycle_ms_p50": float(np.percentile(per, 50)),
                "cycle_ms_p99": float(np.percentile(per, 99)),
                "fast_sync_read_rtt_ms_p50": st.rtt_p50_ms, "fast_sync_read_rtt_ms_p99": st.rtt_p99_ms,
                "timeouts": st.timeouts, "cycles": cycles}

    return asyncio.run(run())


def codec_figures() -> dict:
    from arm_driver import protocol as P

    stream = b"".join(P.encode_status(11 + (k % 4), 0, bytes(10)) for k in range(1000))
    t0 = time.perf_counter()
    reps = 20
    for _ in range(reps):
        n = len(P.StreamParser().feed(stream))
    parse_s = (time.perf_counter() - t0) / reps
    enc_us = median_us(lambda: P.encode_status(11, 0, bytes(10)), n=5000, repeats=5)
    return {"parse_packets_per_s": n / parse_s, "encode_status_us": enc_us}


def control_figures() -> dict:
    """Median of one ANNB step (model + 6 NNs + backstepping) on a state from the paper
    scenario, and simulated seconds per wall second for the paper mission at 1 kHz physics and
    250 Hz control (the realistic scenario's rates, one controller, 10 s)."""
    from companion.config.vehicle import load_vehicle
    from companion.control.config import load_controller_params
    from companion.control.controller import Controller
    from companion.control.types import Reference, VehicleState
    from companion.model import ArmJointState, build_vehicle_model
    from sim_bridge.scenario.config import load_scenario
    from sim_bridge.scenario.runner import run_closed_loop

    model = build_vehicle_model(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"))
    out = {}
    import dataclasses as dc
    for mode in ("paper", "exact"):
        p = dc.replace(load_controller_params(ROOT / "configs/controllers/annb.yaml"), coupling_model=mode)
        ctrl = Controller("annb", p, model)
        arm = ArmJointState(np.array([0.5, 0.3, -1.57, 0.0]), np.array([0.1, 0.2, 0, 0]), np.array([0.1, -0.3, 0, 0]))
        st = VehicleState(12.0, np.array([0.01, -0.01, -1.0]), np.array([0.02, 0.0, 0.01]),
                          np.array([0.01, -0.02, 0.0]), np.array([0.01, 0.02, 0.0]),
                          np.array([0.1, 0.0, 0.05]), np.array([0.1, 0.2, 0.0]), arm)
        ref = Reference.hold([0.0, 0.0, -1.0])
        mem = ctrl.initial_memory()
        _, mem = ctrl.step(st, ref, mem, 0.004)
        def one(ctrl=ctrl, st=st, ref=ref, mem=mem):
            return ctrl.step(st, ref, mem, 0.004)
        out[f"annb_step_{mode}_us"] = {"median": median_us(one, n=500, repeats=5), "target_max": 250}
    sc = load_scenario(ROOT / "configs/scenarios/paper_sim_realistic.yaml")
    r = run_closed_loop(sc, "annb", progress=False, duration_s=10.0)
    out["sim_speed_realistic_annb_x_real_time"] = {"value": r.sim_seconds / r.wall_seconds, "target_min": 20}
    sc = load_scenario(ROOT / "configs/scenarios/paper_sim.yaml")
    r = run_closed_loop(sc, "annb", progress=False, duration_s=10.0)
    out["sim_speed_ideal_1khz_control_annb_x_real_time"] = {"value": r.sim_seconds / r.wall_seconds}
    return out


def bridge_figures() -> dict:
    """The emulated PX4 through real UDP: real-time factor in lockstep (a pymavlink client
    sending one SET_ATTITUDE_TARGET per 4 ms control period, telemetry raised to 250 Hz), and
    the latency from a setpoint's arrival to the rotor command computed from it, in real time."""
    import asyncio
    import os
    import random

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    from companion.config.vehicle import load_vehicle
    from sim_bridge.autopilot.bridge import BridgeConfig, SimBridge

    veh = load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml")

    async def one(lockstep: bool, periods: int, rate_hz: float = 250.0) -> dict:
        port = random.randint(40001, 50000)
        cfg = BridgeConfig(veh, mavlink_urls=(f"udpout:127.0.0.1:{port}",), lockstep=lockstep,
                           control_rate_hz=rate_hz)
        cli = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        async with SimBridge(cfg) as br:
            for name in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "HIGHRES_IMU"):
                br.autopilot.rates_hz[name] = 250.0
            stop = asyncio.Event()
            task = asyncio.create_task(br.run(stop=stop))
            cli.mav.heartbeat_send(6, 8, 0, 0, 4)
            t0 = time.perf_counter()
            while cli.recv_match(type="HEARTBEAT", blocking=False) is None:
                await asyncio.sleep(0.001)
            t_start, p_start = time.perf_counter(), br.stats.control_periods
            lat = []
            while br.stats.control_periods - p_start < periods:
                n_sp = br.autopilot.counters["setpoints"]
                t_send = time.perf_counter()
                cli.mav.set_attitude_target_send(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.3)
                # the bridge reads a setpoint at the start of a control period and applies the
                # rotor command in the same synchronous step: seeing the count move = applied
                while br.autopilot.counters["setpoints"] == n_sp:
                    await asyncio.sleep(0)
                lat.append((time.perf_counter() - t_send) * 1e3)
                while cli.recv_msg() is not None:
                    pass
                if not lockstep:
                    await asyncio.sleep(0.004)
            wall = time.perf_counter() - t_start
            sim = (br.stats.control_periods - p_start) / rate_hz
            lat = np.array(lat)
            stop.set()
            await task
        cli.close()
        del t0
        return {"sim_s": sim, "wall_s": wall, "x_real_time": sim / wall,
                "setpoint_to_rotor_ms_p50": float(np.percentile(lat, 50)) if lat.size else None,
                "setpoint_to_rotor_ms_p99": float(np.percentile(lat, 99)) if lat.size else None}

    return {"lockstep_250hz": dict(asyncio.run(one(True, 2500)), target_min_x=10),
            "real_time_250hz": dict(asyncio.run(one(False, 750)), target_p99_ms=2.0),
            "real_time_1khz_control": dict(asyncio.run(one(False, 3000, 1000.0)), target_p99_ms=2.0)}


def e2e_figures() -> dict:
    """End to end in real time (not lockstep): bridge and companion as two processes, the
    shortened paper mission with ANNB; loop rate and jitter from the companion's flight summary
    (wall clock), CPU share of each process from the kernel's accounting (wait4 rusage)."""
    import json
    import os
    import random
    import subprocess
    import tempfile

    bin_dir = Path(sys.executable).parent
    port = random.randint(50001, 60000)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        t0 = time.perf_counter()
        bridge = subprocess.Popen(
            [str(bin_dir / "sim-bridge"), "run", "--vehicle", str(ROOT / "configs/vehicles/paper_hexa.yaml"),
             "--mavlink", f"udpout:127.0.0.1:{port}", "--arm-pty", str(d / "omx"),
             "--sensors", str(ROOT / "configs/sensors/realistic.yaml")],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while not (d / "omx").exists():
            time.sleep(0.05)
        comp = subprocess.Popen(
            [str(bin_dir / "companion"), "fly", "--config", str(ROOT / "configs/companion/sitl_px4.yaml"),
             "--mission", str(ROOT / "configs/missions/paper_sim_short.yaml"), "--controller", "annb",
             "--mavlink", f"udpin:127.0.0.1:{port}", "--arm-port", str(d / "omx"), "--out", str(d / "f")],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, _, ru_c = os.wait4(comp.pid, 0)
        wall = time.perf_counter() - t0
        bridge.terminate()
        _, _, ru_b = os.wait4(bridge.pid, 0)
        f = json.loads((d / "f" / "flight.json").read_text())
    cpu = lambda ru: (ru.ru_utime + ru.ru_stime) / wall  # noqa: E731
    return {"outcome": f["outcome"], "loop_rate_hz": f["loop_rate_hz_mean"],
            "wall_period_ms_p50": f["wall_period_ms_p50"], "wall_period_ms_p99": f["wall_period_ms_p99"],
            "wall_jitter_ms_p99": f["wall_jitter_ms_p99"], "compute_ms_p50": f["compute_ms_p50"],
            "compute_ms_p99": f["compute_ms_p99"], "cpu_share_companion_mission": f["cpu_share_mission"],
            "cpu_share_companion": cpu(ru_c),
            "cpu_share_bridge": cpu(ru_b), "wall_s": wall,
            "targets": {"loop_rate_hz_min": 200, "jitter_ms_p99_max": 2.0}}


def physics_figures(frames: int = 2000) -> dict:
    """``sim-bridge physics`` per-frame cost, in process (decode, plant + arm step, sensors,
    reply encode), for the JSON backend at SITL's 1200 Hz and PX4's 250 Hz HIL rate."""
    import struct

    from pymavlink.dialects.v20 import common as mavlink

    from companion.config.vehicle import load_vehicle
    from sim_bridge.physics.core import PhysicsConfig, PhysicsCore
    from sim_bridge.physics.servers import ArduPilotJsonServer, Px4HilServer

    v = load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml")
    out = {}
    srv = ArduPilotJsonServer(PhysicsCore(PhysicsConfig(v, "ardupilot", ground=False, start_pos_ned_m=(0, 0, -50))))
    pkts = [struct.pack("<HHI16H", 18458, 1200, f, *([1500] * 6 + [1000] * 10)) for f in range(1, frames + 1)]
    t0 = time.perf_counter()
    for p in pkts:
        srv.handle_datagram(p, ("127.0.0.1", 1))
    wall = time.perf_counter() - t0
    out["ardupilot_json_1200hz"] = {"us_per_frame": round(wall / frames * 1e6, 1),
                                    "realtime_factor": round(frames / 1200 / wall, 2)}
    srv = Px4HilServer(PhysicsCore(PhysicsConfig(v, "px4", ground=False, start_pos_ned_m=(0, 0, -50))))
    mav = mavlink.MAVLink(None)
    msgs = [mav.hil_actuator_controls_encode(f * 4000, [0.6] * 6 + [0.0] * 10, 128, 1) for f in range(1, frames + 1)]
    t0 = time.perf_counter()
    for m in msgs:
        for r in srv.handle_message(m):
            r.pack(mav)
    wall = time.perf_counter() - t0
    out["px4_hil_250hz"] = {"us_per_frame": round(wall / frames * 1e6, 1),
                            "realtime_factor": round(frames * 0.004 / wall, 2)}
    return out


def log_and_sweep_figures() -> dict:
    """Flight-log cost per control cycle (the app's row: build + ParquetFlightLog.write, batch
    conversion and compression amortised), and sweep throughput with every core."""
    import os
    import tempfile

    from companion.flight_log import ParquetFlightLog
    from companion.flight_record import LOG_COLUMNS
    from companion.sweep import SweepSpec, run_runs

    n_num = len(LOG_COLUMNS) - 4  # after t_ap_s, t_mission_s, phase, controller
    out = {}
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.parquet"
        with ParquetFlightLog(path, LOG_COLUMNS, ("phase", "controller")) as w:
            base = [0.1 * i for i in range(n_num)]
            for k in range(2000):  # warm-up: pyarrow's first conversions and the first row group
                w.write([k * 0.004, k * 0.004, "mission", "annb", *base])
            n = 100_000
            t0 = time.perf_counter()
            for k in range(n):
                w.write([k * 0.004, k * 0.004, "mission", "annb", *base])
            wall = time.perf_counter() - t0
        out["log_write_us_per_cycle"] = round(wall / n * 1e6, 2)
        out["log_bytes_per_cycle"] = round(path.stat().st_size / (n + 2000), 1)
    workers = os.cpu_count() or 1
    spec = SweepSpec("bench", "annb", 10.0, None, tuple({"payload_kg": 0.05 * i} for i in range(2 * workers)))
    t0 = time.perf_counter()
    rows = run_runs(spec, str(ROOT / "configs/scenarios/paper_sim_realistic.yaml"), workers, progress=False)
    wall = time.perf_counter() - t0
    out["sweep"] = {"runs": len(rows), "workers": workers, "sim_s": sum(r["sim_s"] for r in rows),
                    "wall_s": round(wall, 2), "sim_s_per_wall_s": round(sum(r["sim_s"] for r in rows) / wall, 2)}
    return out


def main() -> int:
    figures = {
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                    "processor": platform.machine()},
        "model": model_figures(),
        "arm_bus_pty": arm_bus_figures(),
        "codec": codec_figures(),
        "control_and_sim": control_figures(),
        "bridge": bridge_figures(),
        "physics_backends": physics_figures(),
        "log_and_sweep": log_and_sweep_figures(),
        "end_to_end": e2e_figures(),
    }
    json.dump(figures, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
