"""Benchmark figures, printed as one JSON object. Run through ``./scripts/bench``.

Every timed figure is printed with its spread over repeats and as a ratio to a reference
operation timed in the same run on the same machine, just before the figure's group
(``references``, printed as ``reference_us`` beside each figure): a loaded or slower
machine moves the figure and its reference together, so the verdict ``met`` (ratio against
``target_ratio``) holds on a noisy shared box where the microseconds do not. The targets are
in microseconds on the machine they were set on; ``target_ratio`` is that target over the
reference as measured there (``BASELINE_REF_US``, quiet machine).

``--quick`` runs fewer repeats and shorter flights (CI's smoke run of this script).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: the references on the machine the targets were set on (x86_64, 2 cores, Python 3.11.7;
#: quiet, ``./scripts/bench`` references section): us per operation
BASELINE_REF_US = {"numpy_matmul3": 1.30, "pin_rnea_10dof": 1.40, "asyncio_iteration": 3.56}
QUICK = False


def repeats_us(fn, n: int = 2000, repeats: int = 7) -> list[float]:
    """us per call of ``fn``, one value per repeat of ``n`` calls (after a warm-up)."""
    for _ in range(min(n, 200)):
        fn()
    per = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        per.append((time.perf_counter() - t0) / n * 1e6)
    return per


def median_us(fn, n: int = 2000, repeats: int = 7) -> float:
    return float(np.median(repeats_us(fn, n, repeats)))


def summary(values: list[float]) -> dict:
    """Median and spread (inter-quartile range, as a share of the median) of repeats."""
    v = np.asarray(values, dtype=float)
    med = float(np.median(v))
    q1, q3 = np.percentile(v, [25, 75])
    return {"median": round(med, 3), "min": round(float(v.min()), 3), "max": round(float(v.max()), 3),
            "iqr_pct": round(float((q3 - q1) / med * 100.0), 1) if med else None, "repeats": int(v.size)}


def references() -> dict[str, dict]:
    """The reference operations: one 3x3 numpy matmul (numpy's per-call cost, which most of
    the Python figures are made of), one Pinocchio RNEA on the 10-DOF free-flyer model (the
    C++ the plant and the model call), one asyncio event-loop iteration (the companion's and
    the bridge's I/O)."""
    import pinocchio as pin

    from aerial_common.vehicle import load_vehicle
    from companion.model import build_vehicle_model

    m = build_vehicle_model(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"))
    q, v = pin.neutral(m.ff_model), np.full(m.ff_model.nv, 0.1)
    A, B = np.eye(3) * 1.1, np.ones((3, 3))

    async def loop_iterations(n: int = 20000) -> list[float]:
        per = []
        for _ in range(500):
            await asyncio.sleep(0)
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                await asyncio.sleep(0)  # one trip through the loop's ready queue
            per.append((time.perf_counter() - t0) / n * 1e6)
        return per

    return {"numpy_matmul3": summary(repeats_us(lambda: A @ B, n=20000, repeats=5)),
            "pin_rnea_10dof": summary(repeats_us(lambda: pin.rnea(m.ff_model, m.ff_data, q, v, v), n=20000,
                                                 repeats=5)),
            "asyncio_iteration": summary(asyncio.run(loop_iterations()))}


class Judge:
    """Figures against targets as ratios to this run's references."""

    def __init__(self, refs: dict[str, dict]):
        self.refs = refs
        self.verdicts: dict[str, bool] = {}

    def cost(self, name: str, values_us: list[float] | float, ref: str, target_max_us: float | None) -> dict:
        """A cost (lower is better), in us, against ``target_max_us`` on the baseline machine."""
        s = summary(values_us if isinstance(values_us, list) else [values_us])
        r = self.refs[ref]["median"]
        out = {**s, "unit": "us", "reference": ref, "reference_us": r, "ratio": round(s["median"] / r, 2)}
        if target_max_us is not None:
            tr = target_max_us / BASELINE_REF_US[ref]
            out.update(target_max_us=target_max_us, target_ratio_max=round(tr, 2), met=out["ratio"] <= tr)
            self.verdicts[name] = out["met"]
        return out

    def speed(self, name: str, x_real_time: list[float] | float, ref: str, target_min_x: float | None) -> dict:
        """A speed (x real time, higher is better), judged as its cost: wall us per simulated
        second against 1e6 / target."""
        xs = x_real_time if isinstance(x_real_time, list) else [x_real_time]
        s = summary(xs)
        r = self.refs[ref]["median"]
        cost_us = 1e6 / s["median"]
        out = {**s, "unit": "x real time", "reference": ref, "reference_us": r,
               "wall_us_per_sim_s_ratio": round(cost_us / r, 1)}
        if target_min_x is not None:
            tr = 1e6 / target_min_x / BASELINE_REF_US[ref]
            out.update(target_min_x=target_min_x, target_ratio_max=round(tr, 1),
                       met=out["wall_us_per_sim_s_ratio"] <= tr)
            self.verdicts[name] = out["met"]
        return out


def model_figures(j: Judge) -> dict:
    from aerial_common.vehicle import load_vehicle
    from companion.model import (
        ArmJointState,
        UavMotion,
        build_vehicle_model,
        coupling_wrench_exact,
        coupling_wrench_paper,
        variable_inertia_parameters,
    )
    from companion.model.inertia import VIP_BACKEND, variable_inertia_parameters_pinocchio

    model = build_vehicle_model(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"))
    rng = np.random.default_rng(0)
    uav = UavMotion(rng.normal(size=3) * 0.2, rng.normal(size=3), rng.normal(size=3),
                    rng.normal(size=3), rng.normal(size=3))
    arm = ArmJointState(rng.normal(size=4), rng.normal(size=4), rng.normal(size=4))
    return {
        "coupling_wrench_paper": j.cost("coupling_wrench_paper",
                                        repeats_us(lambda: coupling_wrench_paper(model, uav, arm)), "numpy_matmul3", 25),
        "coupling_wrench_exact": j.cost("coupling_wrench_exact",
                                        repeats_us(lambda: coupling_wrench_exact(model, uav, arm)), "pin_rnea_10dof", 40),
        "variable_inertia_parameters": j.cost("variable_inertia_parameters",
                                              repeats_us(lambda: variable_inertia_parameters(model, arm)),
                                              "numpy_matmul3", None),
        "variable_inertia_parameters_backend": VIP_BACKEND,
        # the path the compiled one replaced on the control loop, kept as its reference
        "variable_inertia_parameters_pinocchio": j.cost(
            "variable_inertia_parameters_pinocchio",
            repeats_us(lambda: variable_inertia_parameters_pinocchio(model, arm)), "numpy_matmul3", None),
    }


def plant_figures(j: Judge) -> dict:
    """One truth-plant step (1 ms): rotors with lag through the mixer's speeds and XM430 servo
    joints (the bridges' and the realistic scenario's plant), and the paper's ideal actuators
    with prescribed joints."""
    from aerial_common.vehicle import load_vehicle
    from companion.model import ArmJointState
    from sim_bridge.plant.plant import (
        PlantInputs,
        PlantParams,
        RotorCommand,
        ServoGoals,
        WrenchCommand,
        initial_state,
        plant_step,
    )

    v = load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml")
    q0 = np.array([0.0, 0.3, -1.2, 0.0])
    out = {}
    for name, am, jm, target in (("plant_step_rotors_servo", "rotors", "servo", 20), ("plant_step_ideal_prescribed",
                                                                                      "ideal", "prescribed", None)):
        p = PlantParams(v, actuator_mode=am, joint_mode=jm)
        st = initial_state(p, (0, 0, -10), 0.0, q0)
        act = RotorCommand(st.rotor_speed_rad_s * 1.01) if am == "rotors" else WrenchCommand(20.0, np.zeros(3))
        jt = (ServoGoals(q0 + 0.1, np.zeros(4)) if jm == "servo"
              else ArmJointState(q0, np.full(4, 0.1), np.full(4, 0.1)))
        inp = PlantInputs(act, jt)
        out[name] = j.cost(name, repeats_us(lambda p=p, st=st, inp=inp: plant_step(st, inp, p, 0.001)),
                           "numpy_matmul3", target)
    from sim_bridge.plant.compiled import PLANT_BACKEND

    out["plant_actuators_backend"] = PLANT_BACKEND  # the rotors' and servos' arithmetic: "c" or "python"
    return out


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


def mocap_figures(seconds: float = 3.0) -> dict:
    """The companion's mocap service: one frame's cost (qtm-rt's packet, lab -> NED, the track)
    in a tight loop, and the CPU share of the whole service streaming the simulator's 240 Hz
    lab over a real socket (its process time over the wall time, beside an idle loop)."""
    import asyncio
    import dataclasses

    import numpy as np
    from qtm_rt.packet import QRTPacket

    from companion.app_config import load_mocap_params
    from companion.mocap.service import MocapService
    from sim_bridge.mocap.camera import MocapCamera
    from sim_bridge.mocap.profile import load_mocap_profile
    from sim_bridge.mocap.qtm_server import COMPONENT_6D_RES, QtmRtServer, data_packet

    prof = load_mocap_profile(ROOT / "configs/mocap/lab_default.yaml")
    params = load_mocap_params(ROOT / "configs/labs/qtm_sim.yaml")
    poses = {"vehicle": (np.array([1.0, 2.0, -1.0]), np.eye(3)), "end_effector": (np.zeros(3), np.eye(3))}
    frame = MocapCamera(dataclasses.replace(prof, occlusion_rate_hz=0.0)).observe(1.0, poses)[0]
    raw = data_packet(frame, (COMPONENT_6D_RES,))[8:]
    svc = MocapService(params, lambda fix, rc: None, time.monotonic, lambda e: None)
    svc._index = 0

    def one():
        svc._on_packet(QRTPacket(raw))

    frame_us = median_us(one, n=2000 if not QUICK else 300, repeats=5)

    async def stream(rate_hz=None):
        camera = MocapCamera(prof)
        async with QtmRtServer(prof, port=0) as server:
            t0 = time.monotonic()

            async def feed():
                while True:
                    server.publish(camera.observe(time.monotonic() - t0, poses))
                    await asyncio.sleep(1 / 250)

            feeder = asyncio.create_task(feed())
            sent = []
            p = dataclasses.replace(params, port=server.port, stream_rate_hz=rate_hz)
            async with MocapService(p, lambda fix, rc: sent.append(rc), time.monotonic, lambda e: None) as s:
                cpu0, t1, f0 = time.process_time(), time.monotonic(), s.state.frames
                await asyncio.sleep(seconds)
                out = (s.state.frames - f0, len(sent), (time.process_time() - cpu0) / (time.monotonic() - t1))
            feeder.cancel()
            return out

    async def idle() -> float:  # the same loop with no lab: what the feeder alone costs
        camera = MocapCamera(prof)
        cpu0, t0 = time.process_time(), time.monotonic()
        while time.monotonic() < t0 + seconds:
            camera.observe(time.monotonic() - t0, poses)
            await asyncio.sleep(1 / 250)
        return (time.process_time() - cpu0) / (time.monotonic() - t0)

    base = asyncio.run(idle())
    frames, forwarded, busy = asyncio.run(stream())
    _, _, busy_120 = asyncio.run(stream(120.0))
    return {"frame_us": frame_us, "stream_frames_per_s": round(frames / seconds, 1),
            "forwarded_per_s": round(forwarded / seconds, 1),
            "service_cpu_share_240hz": round(max(busy - base, 0.0), 4),
            "service_cpu_share_120hz": round(max(busy_120 - base, 0.0), 4),
            "note": "service_cpu_share_*: the service's share of one core beyond the feeding loop's, streaming every "
                    "frame (240 Hz) or asking the lab for 120 (stream_rate_hz); server and camera in the same process "
                    "here, the companion onboard runs only the service"}


def _annb_case(model, params):
    """An ANNB controller on a state from the paper scenario (arm moving, small errors), its
    reference and its memory after one step: (controller, state, reference, memory)."""
    from companion.control.controller import Controller
    from companion.control.types import Reference, VehicleState
    from companion.model import ArmJointState

    ctrl = Controller("annb", params, model)
    arm = ArmJointState(np.array([0.5, 0.3, -1.57, 0.0]), np.array([0.1, 0.2, 0, 0]), np.array([0.1, -0.3, 0, 0]))
    st = VehicleState(12.0, np.array([0.01, -0.01, -1.0]), np.array([0.02, 0.0, 0.01]),
                      np.array([0.01, -0.02, 0.0]), np.array([0.01, 0.02, 0.0]),
                      np.array([0.1, 0.0, 0.05]), np.array([0.1, 0.2, 0.0]), arm)
    ref = Reference.hold([0.0, 0.0, -1.0])
    _, mem = ctrl.step(st, ref, ctrl.initial_memory(), 0.004)
    return ctrl, st, ref, mem


def control_figures(j: Judge) -> dict:
    """Median of one ANNB step (model + 6 NNs + backstepping) on a state from the paper
    scenario, and simulated seconds per wall second for the paper mission at 1 kHz physics and
    250 Hz control (the realistic scenario's rates, one controller), over repeated runs."""
    from aerial_common.vehicle import load_vehicle
    from companion.control.config import load_controller_params
    from companion.model import build_vehicle_model
    from sim_bridge.scenario.config import load_scenario
    from sim_bridge.scenario.runner import run_closed_loop

    model = build_vehicle_model(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"))
    out = {}
    import dataclasses as dc
    for mode, target in (("paper", 100), ("exact", None)):
        p = dc.replace(load_controller_params(ROOT / "configs/controllers/annb.yaml"), coupling_model=mode)
        ctrl, st, ref, mem = _annb_case(model, p)

        def one(ctrl=ctrl, st=st, ref=ref, mem=mem):
            return ctrl.step(st, ref, mem, 0.004)
        out[f"annb_step_{mode}"] = j.cost(f"annb_step_{mode}", repeats_us(one, n=500, repeats=7), "numpy_matmul3",
                                          target)
    runs, dur = (2, 3.0) if QUICK else (3, 8.0)
    for key, scenario, target in (("sim_realistic_annb", "paper_sim_realistic", 20),
                                  ("sim_ideal_1khz_control_annb", "paper_sim", None)):
        sc = load_scenario(ROOT / f"configs/scenarios/{scenario}.yaml")
        xs = []
        for _ in range(runs):
            r = run_closed_loop(sc, "annb", progress=False, duration_s=dur)
            xs.append(r.sim_seconds / r.wall_seconds)
        out[key] = j.speed(key, xs, "numpy_matmul3", target)
    return out


def after_sleep_us(fn, n: int = 300, sleep_s: float = 0.003) -> list[float]:
    """us per call of ``fn``, each call timed alone right after a ``sleep_s`` sleep (the
    companion's wait for the next state between its cycles), after a warm-up."""
    for _ in range(50):
        fn()
    per = []
    for _ in range(n):
        time.sleep(sleep_s)
        t0 = time.perf_counter()
        fn()
        per.append((time.perf_counter() - t0) * 1e6)
    return per


def wake_figures() -> dict:
    """The same calls timed in a tight loop (as every other figure here) and one at a time
    right after a 3 ms sleep, as they run in flight: an empty call (the wake and the timer
    alone), a numpy 3x3 matmul, the compiled variable
    inertia parameters' bare C call and the ANNB step (paper form). The ratio after / tight is
    what the machine charges code that runs after its thread slept; the companion pays it
    every cycle, so its end-to-end compute is more than the sum of the tight-loop figures."""
    from aerial_common.vehicle import load_vehicle
    from companion.control.config import load_controller_params
    from companion.model import build_vehicle_model
    from companion.model import inertia as vip

    model = build_vehicle_model(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"))
    A, B = np.eye(3) * 1.1, np.ones((3, 3))
    ctrl, st, ref, mem = _annb_case(model, load_controller_params(ROOT / "configs/controllers/annb.yaml"))
    arm = st.arm
    calls = {"empty_call": lambda: None,  # the wake-up and the timer alone
             "numpy_matmul3": lambda: A @ B,
             "annb_step_paper": lambda: ctrl.step(st, ref, mem, 0.004)}
    if vip.VIP_BACKEND == "c":
        out_buf = np.empty(vip._VIP_OUT)
        calls["vip_c_call"] = lambda: vip._vip_c.vip(model.vip_consts, arm.q_rad, arm.dq_rad_s, arm.ddq_rad_s2,
                                                     out_buf)
    n = 100 if QUICK else 300
    out = {}
    for name, fn in calls.items():
        tight = float(np.median(repeats_us(fn, n=200 if QUICK else 1000, repeats=5)))
        woke = float(np.median(after_sleep_us(fn, n=n)))
        out[name] = {"tight_loop_us": round(tight, 3), "after_sleep_3ms_us_p50": round(woke, 2),
                     "after_over_tight": round(woke / tight, 1), "samples_after_sleep": n}
    return out


def bridge_figures(j: Judge) -> dict:
    """The emulated PX4 through real UDP: real-time factor in lockstep (a pymavlink client
    sending one SET_ATTITUDE_TARGET per 4 ms control period, telemetry raised to 250 Hz), and
    the latency from a setpoint's arrival to the rotor command computed from it, in real time."""
    import asyncio
    import os
    import random

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    from aerial_common.vehicle import load_vehicle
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

    runs, periods = (1, 750) if QUICK else (3, 2500)
    lock = [asyncio.run(one(True, periods)) for _ in range(runs)]
    return {"lockstep_250hz": {**j.speed("bridge_lockstep_250hz", [r["x_real_time"] for r in lock],
                                         "asyncio_iteration", 10),
                               "setpoint_to_rotor_ms_p99": max(r["setpoint_to_rotor_ms_p99"] for r in lock)},
            "real_time_250hz": dict(asyncio.run(one(False, 250 if QUICK else 750)), target_p99_ms=2.0),
            "real_time_1khz_control": dict(asyncio.run(one(False, 1000 if QUICK else 3000, 1000.0)),
                                           target_p99_ms=2.0)}


def start_bridge(pty_path: Path, port: int, prefix: list[str] | tuple[str, ...] = ()):
    """``sim-bridge run`` as a separate process (``prefix``: e.g. ``taskset -c 0``): the paper
    hexa, realistic sensors, MAVLink out to ``udpout:127.0.0.1:port``, the arm on a pty at
    ``pty_path``. Returns the process once the pty exists; the caller ends it."""
    import subprocess

    bridge = subprocess.Popen(
        [*prefix, str(Path(sys.executable).parent / "sim-bridge"), "run", "--vehicle",
         str(ROOT / "configs/vehicles/paper_hexa.yaml"), "--mavlink", f"udpout:127.0.0.1:{port}",
         "--arm-pty", str(pty_path), "--sensors", str(ROOT / "configs/sensors/realistic.yaml")],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t_end = time.monotonic() + 60.0
    while not pty_path.exists():
        if bridge.poll() is not None or time.monotonic() > t_end:
            bridge.kill()
            bridge.wait()
            raise RuntimeError(f"the bridge did not open its pty {pty_path} (exit {bridge.returncode})")
        time.sleep(0.05)
    return bridge


def _fly_e2e(pinned: bool = False, hog: bool = False) -> dict:
    """Bridge and companion as two processes in real time (not lockstep), the shortened paper
    mission with ANNB. ``pinned``: the bridge on CPU 0, the companion on CPU 1 (``taskset``);
    ``hog``: a busy process on the companion's CPU beside it, as an onboard computer's other
    work would be. Returns the companion's flight summary and each process's CPU share of the
    whole run (kernel accounting, wait4)."""
    import os
    import random
    import subprocess
    import tempfile

    bin_dir = Path(sys.executable).parent
    port = random.randint(50001, 60000)
    on = (lambda cpu: ["taskset", "-c", str(cpu)]) if pinned else (lambda cpu: [])
    hog_p = None
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        t0 = time.perf_counter()
        bridge = start_bridge(d / "omx", port, on(0))
        try:
            if hog:
                hog_p = subprocess.Popen([*on(1), sys.executable, "-c", "while True: pass"])
            comp = subprocess.Popen(
                [*on(1), str(bin_dir / "companion"), "fly", "--config", str(ROOT / "configs/companion/sitl_px4.yaml"),
                 "--mission", str(ROOT / "configs/missions/paper_sim_short.yaml"), "--controller", "annb",
                 "--mavlink", f"udpin:127.0.0.1:{port}", "--arm-port", str(d / "omx"), "--out", str(d / "f")],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            _, _, ru_c = os.wait4(comp.pid, 0)
            wall = time.perf_counter() - t0
        finally:
            if hog_p is not None:
                hog_p.kill()
                hog_p.wait()
            bridge.terminate()
        _, _, ru_b = os.wait4(bridge.pid, 0)
        f = json.loads((d / "f" / "flight.json").read_text())
    cpu = lambda ru: (ru.ru_utime + ru.ru_stime) / wall  # noqa: E731
    return {"flight": f, "cpu_share_companion_run": cpu(ru_c), "cpu_share_bridge_run": cpu(ru_b), "wall_s": wall}


def e2e_figures(j: Judge) -> dict:
    """End to end in real time: loop rate and jitter from the companion's flight summary (wall
    clock), its compute per cycle, and its CPU share over the mission (process time / wall
    time, ``cpu_share_mission``) also as CPU us per 250 Hz cycle, judged against 15 % of a core."""
    r = _fly_e2e()
    f = r["flight"]
    rate = f["loop_rate_hz_mean"] or 250.0
    share = f["cpu_share_mission"]
    out = {"outcome": f["outcome"], "loop_rate_hz": f["loop_rate_hz_mean"],
           "wall_period_ms_p50": f["wall_period_ms_p50"], "wall_period_ms_p99": f["wall_period_ms_p99"],
           "wall_jitter_ms_p99": f["wall_jitter_ms_p99"],
           "compute_p50": j.cost("companion_compute_p50", f["compute_ms_p50"] * 1e3, "numpy_matmul3", 300),
           "compute_ms_p99": f["compute_ms_p99"],
           "cpu_share_mission": share,
           "cpu_per_cycle": j.cost("companion_cpu_per_cycle", share * 1e6 / rate, "numpy_matmul3", 0.15e6 / 250),
           "cpu_share_companion_run": r["cpu_share_companion_run"], "cpu_share_bridge_run": r["cpu_share_bridge_run"],
           "wall_s": r["wall_s"], "targets": {"loop_rate_hz_min": 200, "jitter_ms_p99_max": 2.0}}
    if not (out["compute_p50"]["met"] and out["cpu_per_cycle"]["met"]) and not QUICK:
        out["where_the_time_goes"] = where_the_time_goes()
    return out


def where_the_time_goes(top: int = 10) -> dict:
    """A missed compute or CPU target says where the cycle's time goes: ``scripts/cycle_profile``
    (each piece of the cycle timed in flight), its pieces by their share of the cycle's time."""
    import subprocess

    p = subprocess.run([sys.executable, "-m", "scripts.cycle_profile"], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    if p.returncode != 0:
        return {"error": p.stderr.strip().splitlines()[-1:] or [f"exit {p.returncode}"]}
    prof = json.loads(p.stdout)
    pieces = prof["pieces_in_flight"]
    cycles = max(1, prof["flight"]["cycles"])
    per_cycle = {k: v["mean_us"] * v["calls"] / cycles for k, v in pieces.items()}
    return {"flight": prof["flight"],
            "us_per_cycle": {k: round(v, 1) for k, v in sorted(per_cycle.items(), key=lambda kv: -kv[1])[:top]}}


def onboard_budget_figures() -> dict:
    """The onboard case: the companion pinned to one core (``taskset -c 1``; the bridge on the
    other) with a busy process sharing that core, as a Raspberry Pi's other work would. What
    it keeps of its loop rate, its compute tail and its CPU share. Skipped, saying why,
    without ``taskset`` or with one core."""
    import os
    import shutil

    if shutil.which("taskset") is None or (os.cpu_count() or 1) < 2:
        return {"skipped": "needs taskset and two cores"}
    out = {}
    for key, hog in (("pinned_alone", False), ("pinned_with_a_busy_process", True)):
        r = _fly_e2e(pinned=True, hog=hog)
        f = r["flight"]
        out[key] = {"outcome": f["outcome"], "loop_rate_hz": f["loop_rate_hz_mean"],
                    "compute_ms_p50": f["compute_ms_p50"], "compute_ms_p99": f["compute_ms_p99"],
                    "wall_period_ms_p99": f["wall_period_ms_p99"], "cpu_share_mission": f["cpu_share_mission"],
                    "stale_cycles": f["stale_cycles"]}
    out["targets"] = {"loop_rate_hz_min": 200}
    return out


def onboard_quota_figures() -> dict:
    """The companion alone in a kernel CPU quota (100 / 50 / 25 / 12 % of a core per 4 ms) on
    real-firmware short missions, the before-arming check off and on
    (:mod:`scripts.onboard_quota`; ``--quick``: PX4 at 100 and 25 %, and the check at 40 and 12 %).
    Skipped, saying why, without root or the firmware."""
    from scripts.onboard_quota import run

    return run(QUICK, ROOT / "results/bench_onboard_quota", repeat=1 if QUICK else 3)


def physics_figures(j: Judge, frames: int = 2000) -> dict:
    """``sim-bridge physics`` per-frame cost, in process (decode, plant + arm step, sensors,
    reply encode), for the JSON backend at SITL's 1200 Hz and PX4's 250 Hz HIL rate; each of
    ``repeats`` runs is a fresh server flying ``frames`` frames."""
    import struct

    from pymavlink.dialects.v20 import common as mavlink

    from aerial_common.vehicle import load_vehicle
    from sim_bridge.physics.core import PhysicsConfig, PhysicsCore
    from sim_bridge.physics.servers import ArduPilotJsonServer, Px4HilServer

    v = load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml")
    repeats = 2 if QUICK else 5
    frames = 500 if QUICK else frames
    json_us, hil_us = [], []
    for _ in range(repeats):
        srv = ArduPilotJsonServer(PhysicsCore(PhysicsConfig(v, "ardupilot", ground=False,
                                                            start_pos_ned_m=(0, 0, -50))))
        pkts = [struct.pack("<HHI16H", 18458, 1200, f, *([1500] * 6 + [1000] * 10)) for f in range(1, frames + 1)]
        t0 = time.perf_counter()
        for p in pkts:
            srv.handle_datagram(p, ("127.0.0.1", 1))
        json_us.append((time.perf_counter() - t0) / frames * 1e6)
        srv = Px4HilServer(PhysicsCore(PhysicsConfig(v, "px4", ground=False, start_pos_ned_m=(0, 0, -50))))
        mav = mavlink.MAVLink(None)
        msgs = [mav.hil_actuator_controls_encode(f * 4000, [0.6] * 6 + [0.0] * 10, 128, 1)
                for f in range(1, frames + 1)]
        t0 = time.perf_counter()
        for m in msgs:
            for r in srv.handle_message(m):
                r.pack(mav)
        hil_us.append((time.perf_counter() - t0) / frames * 1e6)
    json_fig = j.cost("ardupilot_json_frame", json_us, "numpy_matmul3", 80)
    hil_fig = j.cost("px4_hil_frame", hil_us, "numpy_matmul3", None)
    return {"ardupilot_json_1200hz": {**json_fig, "realtime_factor": round(1e6 / 1200 / json_fig["median"], 2)},
            "px4_hil_250hz": {**hil_fig, "realtime_factor": round(4000 / hil_fig["median"], 2)}}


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


def main(argv: list[str] | None = None) -> int:
    global QUICK
    ap = argparse.ArgumentParser(prog="scripts/bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs (a smoke run)")
    ap.add_argument("--only", nargs="+", metavar="GROUP", help="these groups only (names as in the JSON)")
    args = ap.parse_args(argv)
    QUICK = args.quick
    references()  # a first pass warms the process (frequency, caches): its figures are slow and discarded
    refs_before = references()
    j = Judge(refs_before)
    groups = {
        "model": lambda: model_figures(j),
        "plant": lambda: plant_figures(j),
        "arm_bus_pty": arm_bus_figures,
        "codec": codec_figures,
        "mocap": mocap_figures,
        "control_and_sim": lambda: control_figures(j),
        "wake_penalty": wake_figures,
        "bridge": lambda: bridge_figures(j),
        "physics_backends": lambda: physics_figures(j),
        "log_and_sweep": log_and_sweep_figures,
        "end_to_end": lambda: e2e_figures(j),
        "onboard_budget": onboard_budget_figures,
        "onboard_quota": onboard_quota_figures,
    }
    unknown = sorted(set(args.only or ()) - set(groups))
    if unknown:
        ap.error(f"unknown group(s) {unknown}; groups: {sorted(groups)}")
    figures = {"machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                           "processor": platform.machine()},
               "references_us": refs_before}
    for name, fn in groups.items():
        if args.only and name not in args.only:
            continue
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        # each group against references timed just before it: the machine's load moves over
        # a run of minutes, and a group's figures move with the load of their own minute
        j.refs = references()
        figures[name] = fn()
        print(f"[bench] {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    figures["references_us_after"] = references()
    drift = {k: round(figures["references_us_after"][k]["median"] / v["median"], 2) for k, v in refs_before.items()}
    figures["reference_drift"] = drift  # after / before: far from 1, the machine's load changed mid-run
    figures["targets"] = {"met": sorted(k for k, v in j.verdicts.items() if v),
                          "missed": sorted(k for k, v in j.verdicts.items() if not v),
                          "baseline_references_us": BASELINE_REF_US}
    json.dump(figures, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
