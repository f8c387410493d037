"""One companion flight through real firmware: ``sim-bridge physics`` (the truth plant and the
virtual arm), the firmware's SITL binary in a fresh run folder, and ``companion fly``, each a
process of its own with its output in OUT; all stopped at the end whatever happened.

OUT holds ``physics.txt``, ``firmware.txt``, ``fly.txt``, ``truth.csv``, ``flight/`` (the
companion's ``flight_log.parquet``, ``flight.json``, ``results.json``, ``table.md``),
``firmware_log/`` (the firmware's own ULog or dataflash log) and ``firmware_flight.json``
(what ran: binaries, parameter files, ports, exit codes, wall time).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import shutil
import signal
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sim_bridge.firmware.cpu_quota import CpuQuota, QuotaUnavailable
from sim_bridge.firmware.fault_flight import FaultRun, FirmwareFault
from sim_bridge.firmware.pilot import Pilot, companion_url_beside_pilot, pilot_url
from sim_bridge.firmware.serial_link import SerialLink
from sim_bridge.firmware.sitl import FIRMWARES, FirmwareError, FirmwareProcess, binary
from sim_bridge.scenario.flight_score import score_flight

ROOT = Path(__file__).resolve().parents[2]
#: the firmware's frame parameters per vehicle frame (configs/firmware/)
PARAM_FILES = {("arducopter", "quad_x"): "arducopter_quad_x.parm", ("arducopter", "hexa_x"): "arducopter_hexa_x.parm",
               ("px4", "quad_x"): "px4_quad_x.params", ("px4", "hexa_x"): "px4_hexa_x.params"}
COMPANION_CONFIGS = {"arducopter": "sitl_ardupilot.yaml", "px4": "sitl_px4.yaml"}
#: the firmware's parameters for navigating on the lab's motion capture alone (added after the frame's)
MOCAP_PARAM_FILES = {"arducopter": "arducopter_mocap.parm", "px4": "px4_mocap.params"}
#: the lab as the companion reads it (companion fly --mocap)
MOCAP_LAB = ROOT / "configs/labs/qtm_sim.yaml"
#: the mocap server's TCP port is this plus the instance number
MOCAP_BASE_PORT = 22300


@dataclass(frozen=True)
class FlightSpec:
    firmware: str  # "arducopter" | "px4"
    vehicle: Path  # configs/vehicles/*.yaml: the plant and the companion's model
    controller: str  # a controller of the companion config, or "autopilot" (the firmware's own hold)
    mission: Path
    out: Path
    fw_dir: Path
    instance: int = 0
    speed: float = 1.0  # simulated s per wall s (ArduCopter --speedup; PX4 lockstep pacing)
    sensors: str = "firmware"  # sim-bridge physics --sensors
    companion_config: Path | None = None
    param_files: tuple[Path, ...] = ()  # () = configs/firmware/<firmware>_<frame>
    timeout_s: float = 900.0  # wall time for the whole flight
    fly_args: tuple[str, ...] = ()
    physics_args: tuple[str, ...] = ()
    #: the vehicle the plant flies, if not ``vehicle`` (a real aircraft unlike its file: weaker
    #: motors, another payload); the firmware's parameters and the companion keep ``vehicle``
    plant_vehicle: Path | None = None
    #: the aircraft as built (configs/builds/*.yaml, a build of ``vehicle``): the plant flies it,
    #: its undeclared payload on the mission's clock; the firmware and the companion keep ``vehicle``
    build: Path | None = None
    #: a fault of a real flight (:mod:`sim_bridge.firmware.fault_flight`), with the pilot on the
    #: firmware's ground-station link; None: none, and no pilot
    fault: FirmwareFault | None = None
    #: the companion's link: "udp" (PX4's offboard port, ArduCopter's TCP SERIAL0) or "serial"
    #: (a pty pair at ``serial_baud``, :mod:`sim_bridge.firmware.serial_link`)
    link: str = "udp"
    serial_baud: int = 921600
    #: MAVLink 2 signing key file: the ground station provisions the firmware (ArduCopter, serial
    #: link), the companion signs with it
    signing_key: Path | None = None
    #: a command the companion runs under (``taskset -c 1``, a CPU-quota wrapper, a profiler);
    #: the physics and the firmware run outside it
    companion_prefix: tuple[str, ...] = ()
    #: the companion (alone) inside a kernel CPU quota of this share of one core per 4 ms
    #: (:mod:`sim_bridge.firmware.cpu_quota`): a slower onboard computer; None: no quota
    companion_cpu_share: float | None = None
    #: the lab's motion capture (configs/mocap/*.yaml): the physics serves it, the companion
    #: forwards it, the firmware navigates on it with no GNSS (MOCAP_PARAM_FILES); None: GNSS
    mocap: Path | None = None
    #: a GNSS receiver profile (configs/gnss/*.yaml): the physics' fix noise, rate and latency, the
    #: firmware told of them (sim_bridge.physics.gnss.firmware_params); None: the bench's default
    gnss: Path | None = None
    #: run ``companion preflight`` (with the lab, for a mocap flight) before ``companion fly``;
    #: its table is ``preflight.txt``, its status ``exit_codes.preflight``
    preflight: bool = False


@dataclass
class FlightRecord:
    spec: dict
    argv: dict = field(default_factory=dict)
    exit_codes: dict = field(default_factory=dict)
    firmware_logs: list = field(default_factory=list)
    wall_s: float = 0.0
    error: str | None = None
    fault: dict | None = None  # fault.json, for a flight with a fault
    serial_link: dict | None = None  # bytes each way over the serial line, for a serial flight
    cpu_quota: dict | None = None  # the companion's CPU quota and how often the kernel held it
    mocap: dict | None = None  # what the lab served and, per outage, how far the vehicle went


def default_param_files(firmware: str, vehicle: Path) -> tuple[Path, ...]:
    from aerial_common.vehicle import load_vehicle

    frame = load_vehicle(vehicle).rotors.frame
    name = PARAM_FILES.get((firmware, frame))
    if name is None:
        raise FirmwareError(f"no {firmware} parameter file for frame {frame!r} ({vehicle})")
    return (ROOT / "configs/firmware" / name,)


def _say(text: str) -> None:
    print(f"[firmware-flight] {text}", flush=True)


#: a wait longer than this says what it waits for, and again as often
WAIT_PROGRESS_S = 5.0


async def _wait_for(pred, timeout_s: float, what: str, procs: dict) -> None:
    t0 = t_said = time.monotonic()
    while not pred():
        for name, p in procs.items():
            if p is not None and p.returncode is not None:
                raise FirmwareError(f"{name} exited with {p.returncode} while waiting for {what}")
        now = time.monotonic()
        if now - t0 > timeout_s:
            raise FirmwareError(f"no {what} within {timeout_s:.0f} s")
        if now - t_said >= WAIT_PROGRESS_S:
            t_said = now
            _say(f"waiting for {what}: {now - t0:.0f} s of {timeout_s:.0f}")
        await asyncio.sleep(0.05)


async def _stop(proc: asyncio.subprocess.Process | None, grace_s: float = 10.0) -> None:
    if proc is None or proc.returncode is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        proc.send_signal(signal.SIGINT)
    try:
        await asyncio.wait_for(proc.wait(), grace_s)
    except TimeoutError:
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        await proc.wait()


async def _pump(stream: asyncio.StreamReader, path: Path, prefix: str, on_line=None) -> None:
    """The companion's output to its file, and its event lines to our console (progress) and to
    ``on_line`` (a fault's clock)."""
    with open(path, "wb") as f:
        while line := await stream.readline():
            f.write(line)
            f.flush()
            text = line.decode(errors="replace").rstrip()
            if on_line is not None:
                on_line(text)
            if " companion.app: " in text:
                text = text.split(" companion.app: ", 1)[1]
            print(f"{prefix}{text}", flush=True)


def _score(out: Path, rec: FlightRecord, rc: int) -> int:
    """The flight against the physics' truth log (complete now the physics has stopped):
    ``flight/results.json`` and ``table.md``. A flight that could not be scored (it never
    started its mission) fails, whatever the companion said."""
    if not (out / "flight" / "flight.json").exists():
        return rc
    try:
        _say(score_flight(out / "flight", out / "truth.csv").splitlines()[0])
    except (OSError, ValueError, KeyError) as exc:
        rec.error = rec.error or f"no results: {exc}"
        print(f"error: no results: {exc}", file=sys.stderr)
        return rc or 1
    return rc


#: after an outage ends, the vehicle's drift is watched this much longer (s of physics time)
OUTAGE_AFTER_S = 2.0


def mocap_report(out: Path) -> dict | None:
    """``mocap.json`` (what the physics served) with, per outage, the vehicle's largest
    horizontal distance from where it was when the lab lost it, during the outage and until
    ``OUTAGE_AFTER_S`` after (m, on the truth log). None when the physics wrote no record."""
    from sim_bridge.scenario.flight_score import read_truth_csv

    path = out / "mocap.json"
    if not path.exists():
        return None
    rec = json.loads(path.read_text())
    if rec["outages"] and (out / "truth.csv").exists():
        tr = read_truth_csv(out / "truth.csv", ("t_s", "x_ned_m", "y_ned_m"))
        t = np.asarray(tr["t_s"])
        xy = np.stack((tr["x_ned_m"], tr["y_ned_m"]), axis=1)
        for o in rec["outages"]:
            k0, k1, k2 = np.searchsorted(t, (o["start_s"], o["end_s"], o["end_s"] + OUTAGE_AFTER_S))
            if k0 < len(t) and k1 > k0:
                d = np.linalg.norm(xy[k0:max(k2, k1)] - xy[k0], axis=1)
                o["drift_during_m"] = round(float(d[:k1 - k0].max()), 4)
                o["drift_max_m"] = round(float(d.max()), 4)
    return rec


def _fault_rc(fault: dict) -> int:
    """A fault flight's status: 0 when the fault was done and the vehicle ended disarmed, 1
    when not (the companion's own exit status is in the record: by design it is not 0 when
    killed, handed over or held off)."""
    return 0 if fault["error"] is None and fault["disarmed"] else 1


#: the fly command's options that preflight takes too
_PREFLIGHT_OPTIONS = ("--config", "--mavlink", "--arm-port", "--sysid", "--mocap", "--mocap-address")


async def _preflight(spec: FlightSpec, fly_argv: list[str], env: dict, out: Path, rec: FlightRecord) -> None:
    """``companion preflight`` on the flight's link, arm and lab, as a user runs it before flying."""
    i = fly_argv.index("fly")
    argv = [*fly_argv[:i], "preflight", "--log-dir", str(out)]
    for k, a in enumerate(fly_argv):
        if a in _PREFLIGHT_OPTIONS:
            argv += [a, fly_argv[k + 1]]
    p = await asyncio.create_subprocess_exec(*argv, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
                                             stdin=asyncio.subprocess.DEVNULL, env=env)
    try:
        text, _ = await asyncio.wait_for(p.communicate(), 90.0)
    except TimeoutError:
        p.kill()
        text, _ = await p.communicate()
    (out / "preflight.txt").write_bytes(text)
    rec.exit_codes["preflight"] = p.returncode
    _say(f"preflight: exit {p.returncode}\n" + text.decode(errors="replace").rstrip())


@dataclass(frozen=True)
class _Sensing:
    """What a flight's sensing profile adds: the firmware's parameter files, the physics' and
    the companion's arguments."""

    param_files: tuple[Path, ...] = ()
    physics_args: tuple[str, ...] = ()
    fly_args: tuple[str, ...] = ()


def _sensing(spec: FlightSpec, out: Path) -> _Sensing:
    """The lab (``--mocap``: the physics serves it, the companion forwards it, the firmware has no
    GNSS) or a GNSS receiver (``--gnss``), or the bench's default."""
    if spec.gnss is not None:
        return _Sensing((_gnss_param_file(spec, out),), ("--gnss", str(spec.gnss)))
    if spec.mocap is None:
        return _Sensing()
    port = MOCAP_BASE_PORT + spec.instance
    return _Sensing((ROOT / "configs/firmware" / MOCAP_PARAM_FILES[spec.firmware],),
                    ("--mocap", str(spec.mocap), "--mocap-port", str(port), "--mocap-record", str(out / "mocap.json"),
                     *(("--no-gps",) if spec.firmware == "px4" else ()),
                     *(("--faults-start", "signal") if spec.fault is None or spec.fault.plant_faults is None else ())),
                    ("--mocap", str(MOCAP_LAB), "--mocap-address", f"127.0.0.1:{port}"))


def _gnss_param_file(spec: FlightSpec, out: Path) -> Path:
    """The firmware's parameters for the flight's GNSS receiver, written beside the flight."""
    from sim_bridge.physics.gnss import firmware_params, load_gnss_profile

    if spec.mocap is not None:
        raise FirmwareError("--gnss and --mocap: one sensing profile per flight")
    try:
        g = load_gnss_profile(spec.gnss)
    except ValueError as exc:  # ConfigError names the file and the key
        raise FirmwareError(str(exc)) from None
    p = out / ("gnss.params" if spec.firmware == "px4" else "gnss.parm")
    p.write_text(f"# the receiver of {spec.gnss}\n" + firmware_params(spec.firmware, g))
    return p


def _mission_signal(spec: FlightSpec, run: _Run):
    """The companion's lines -> SIGUSR1 to the physics at the mission's start, when the lab's
    outage schedule and a build's payload clock start (a plant fault's pilot does it instead)."""
    if (spec.mocap is None and spec.build is None) or (spec.fault is not None and spec.fault.plant_faults is not None):
        return None
    sent = []

    def on_line(text: str) -> None:
        if not sent and "mission start at autopilot t" in text and run.physics is not None:
            sent.append(True)
            with contextlib.suppress(ProcessLookupError):
                run.physics.send_signal(signal.SIGUSR1)

    return on_line


def _both(a, b):
    """One line handler of two (either None)."""
    if a is None or b is None:
        return a or b
    return lambda text: (a(text), b(text))


def _plant_args(spec: FlightSpec) -> list[str]:
    """What the physics flies: the build (checked to be a build of the flight's vehicle), the
    plant vehicle, or the vehicle itself."""
    if spec.build is None:
        return ["--vehicle", str(spec.plant_vehicle or spec.vehicle)]
    from aerial_common.yamlio import ConfigError
    from sim_bridge.plant.build import load_build

    if spec.plant_vehicle is not None:
        raise FirmwareError("--build and --plant-vehicle: one plant per flight")
    try:
        b = load_build(spec.build)
    except ConfigError as exc:
        raise FirmwareError(str(exc)) from None
    if b.nominal_vehicle != spec.vehicle.resolve():
        raise FirmwareError(f"{spec.build} is a build of {b.nominal_vehicle}, not of the flight's vehicle {spec.vehicle}")
    signal_set = spec.mocap is not None or (spec.fault is not None and spec.fault.plant_faults is not None)
    return ["--build", str(spec.build), *(() if signal_set else ("--faults-start", "signal"))]


def _autopilot_sysid(spec: FlightSpec) -> int:
    """The firmware's MAVLink system id: PX4 SITL sets MAV_SYS_ID to instance + 1 (rcS);
    ArduCopter keeps SYSID_THISMAV 1."""
    return spec.instance + 1 if spec.firmware == "px4" else 1


@dataclass
class _Run:
    """What the flight's steps hand back to its clean-up: the companion's process and status."""

    companion: asyncio.subprocess.Process | None = None
    rc: int = 3
    physics: asyncio.subprocess.Process | None = None


async def _ground_station(spec: FlightSpec, serial: SerialLink, links: contextlib.ExitStack) -> None:
    """ArduCopter's SERIAL0 client (its loop waits for one), which gives the firmware the
    signing key when there is one; watches only. Closed by ``links``."""
    from aerial_common.signing import load_signing_key

    gs = links.enter_context(Pilot(spec.firmware, pilot_url(spec.firmware, spec.instance), _autopilot_sysid(spec)))
    if spec.signing_key is not None:
        await asyncio.to_thread(gs.wait, lambda: gs.custom_mode is not None, 60.0, "ArduCopter's heartbeat")
        serial.provision_signing(gs, load_signing_key(spec.signing_key))
        _say(f"ground station: signing key given to ArduCopter ({spec.signing_key})")


async def _fly_firmware(spec: FlightSpec, fw: FirmwareProcess, serial: SerialLink | None, fault: FaultRun | None,
                        fly_argv: list[str], env: dict, out: Path, rec: FlightRecord, t0: float, run: _Run) -> None:
    """The firmware up, the pilot (if any) on, the companion flown to its end. The pilot and the
    ground station (``links``) close before the firmware stops, so their links close cleanly."""
    async with fw:
        with contextlib.ExitStack() as links:
            rec.argv["firmware"] = fw.command()[0]
            _say(f"{spec.firmware} started in {fw.run_dir} (physics port {fw.ports.physics}, MAVLink {fw.ports.mavlink})")
            # start the companion once the firmware's MAVLink is up (a loaded machine boots PX4 in
            # 5-20 s; ArduCopter listens on SERIAL0 at once and waits there for its one client)
            ready = b"SERIAL0 on TCP" if spec.firmware == "arducopter" else b"Startup script returned successfully"
            await _wait_for(lambda: ready in (out / "firmware.txt").read_bytes(), 120.0,
                            f"{spec.firmware} start-up ({ready.decode()!r} in firmware.txt)", {spec.firmware: fw.proc})
            if serial is not None:  # PX4 opens the serial line once booted; ArduCopter did at start
                await serial.start_on_px4(fw.run_dir, spec.instance)
                if spec.firmware == "arducopter":  # its ground station on SERIAL0, as on the aircraft
                    await _ground_station(spec, serial, links)
            if fault is not None:
                links.enter_context(fault.pilot)
                if spec.firmware == "arducopter":  # the pilot on SERIAL0 lets it open SERIAL1, the companion's
                    await _wait_for(lambda: b"SERIAL1 on TCP" in (out / "firmware.txt").read_bytes(), 60.0,
                                    "ArduCopter's SERIAL1", {spec.firmware: fw.proc})
                await fault.before_companion()
            if spec.preflight:
                await _preflight(spec, fly_argv, env, out, rec)
            run.companion = companion = await asyncio.create_subprocess_exec(*fly_argv, stdout=asyncio.subprocess.PIPE,
                                                             stderr=asyncio.subprocess.STDOUT,
                                                             stdin=asyncio.subprocess.DEVNULL, env=env)
            pump = asyncio.create_task(_pump(companion.stdout, out / "fly.txt", "  companion: ",
                                             _both(fault.on_line if fault is not None else None,
                                                   _mission_signal(spec, run))))
            faulting = asyncio.create_task(fault.run(companion, run.physics)) if fault is not None else None
            try:
                left = spec.timeout_s - (time.monotonic() - t0)
                run.rc = await asyncio.wait_for(companion.wait(), max(left, 1.0))
                if faulting is not None:  # the pilot lands what the companion left flying
                    await asyncio.wait_for(faulting, max(spec.timeout_s - (time.monotonic() - t0), 1.0))
            except TimeoutError:
                rec.error = f"companion still running after {spec.timeout_s:.0f} s"
                await _stop(companion)
                run.rc = 3
            finally:
                if faulting is not None and not faulting.done():
                    faulting.cancel()
                await pump
            rec.exit_codes["companion"] = companion.returncode
        rec.exit_codes["firmware_before_stop"] = fw.proc.returncode
    rec.exit_codes["firmware"] = fw.proc.returncode


async def fly(spec: FlightSpec) -> int:
    """Run the flight; returns the companion's exit code (0 = landed and disarmed), 3 when the
    set-up failed (named in the record and on stderr)."""
    if spec.companion_cpu_share is None:
        return await _fly(spec, None)
    try:
        with CpuQuota(spec.companion_cpu_share) as quota:
            return await _fly(spec, quota)
    except QuotaUnavailable as exc:
        raise FirmwareError(f"companion CPU quota: {exc}") from None


async def _fly(spec: FlightSpec, quota: CpuQuota | None) -> int:
    if spec.firmware not in FIRMWARES:
        raise FirmwareError(f"firmware must be one of {FIRMWARES}, got {spec.firmware!r}")
    binary(spec.fw_dir, spec.firmware)  # fail before anything starts
    out = spec.out.resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    if spec.link not in ("udp", "serial") or (spec.link == "serial" and spec.fault is not None):
        raise FirmwareError(f"link must be udp or serial (serial without --fault), got {spec.link!r}")
    if spec.signing_key is not None and (spec.link != "serial" or spec.firmware != "arducopter"):
        raise FirmwareError("--signing-key: the bench signs ArduCopter's serial link only (this PX4 build has no "
                            "MAVLink signing)")
    serial = SerialLink(spec.firmware, out, spec.serial_baud) if spec.link == "serial" else None
    params = spec.param_files or default_param_files(spec.firmware, spec.vehicle)
    sensing = _sensing(spec, out)
    params = (*params, *(serial.param_file(out) if serial is not None else ()), *sensing.param_files)
    cfg = spec.companion_config or ROOT / "configs/companion" / COMPANION_CONFIGS[spec.firmware]
    rec = FlightRecord(spec={k: str(v) for k, v in asdict(spec).items()})
    rec.spec["param_files"] = [str(p) for p in params]
    fw = FirmwareProcess(spec.firmware, spec.fw_dir, out / "firmware_run", params, spec.instance,
                         speedup=spec.speed, log_path=out / "firmware.txt",
                         extra_args=serial.firmware_args() if serial is not None else ())
    backend = "ardupilot-json" if spec.firmware == "arducopter" else "px4-hil"
    bridge = Path(sys.executable).parent
    phys_argv = [str(bridge / "sim-bridge"), "physics", *_plant_args(spec), "--backend", backend,
                 "--host", "127.0.0.1", "--port", str(fw.ports.physics), "--arm-pty", str(out / "omx"),
                 "--log", str(out / "truth.csv"), "--sensors", spec.sensors, *spec.physics_args]
    if spec.fault is not None and spec.fault.plant_faults is not None:
        phys_argv += ["--faults", str(spec.fault.plant_faults), "--faults-start", "signal"]
    if backend == "px4-hil":
        phys_argv += ["--speed", f"{spec.speed:g}"]
    phys_argv += sensing.physics_args
    mav_url = (serial.companion_url() if serial is not None else fw.ports.mavlink if spec.fault is None
               else companion_url_beside_pilot(spec.firmware, spec.instance, fw.ports.mavlink))
    fly_argv = [*(quota.prefix() if quota is not None else ()), *spec.companion_prefix,
                str(bridge / "companion"), "fly", "--config", str(cfg), "--vehicle", str(spec.vehicle),
                "--mission", str(spec.mission), "--controller", spec.controller, "--mavlink", mav_url,
                "--arm-port", str(out / "omx"), "--out", str(out / "flight"),
                "--sysid", str(_autopilot_sysid(spec)),
                *(("--signing-key", str(spec.signing_key)) if spec.signing_key is not None else ()),
                *sensing.fly_args,
                *spec.fly_args]  # last: they win (a test gives the companion another key)
    rec.argv = {"physics": phys_argv, "firmware": None, "companion": fly_argv}  # firmware: once laid out
    t0 = time.monotonic()
    physics = None
    run = _Run()
    fault = None
    if spec.fault is not None:
        pilot = Pilot(spec.firmware, pilot_url(spec.firmware, spec.instance), _autopilot_sysid(spec))
        fault = FaultRun(spec.fault, spec.firmware, pilot, spec.speed, _say)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    try:
        _say(f"{spec.firmware} {spec.vehicle.stem} {spec.controller} {spec.mission.stem} -> {out}")
        fw.check_ports()
        with open(out / "physics.txt", "wb") as plog:
            run.physics = physics = await asyncio.create_subprocess_exec(
                *phys_argv, stdout=plog, stderr=asyncio.subprocess.STDOUT, stdin=asyncio.subprocess.DEVNULL, env=env)
        await _wait_for(lambda: (out / "omx").exists() and b"sim-bridge physics:" in (out / "physics.txt").read_bytes(),
                        60.0, "physics backend banner", {"sim-bridge physics": physics})
        async with contextlib.AsyncExitStack() as wires:
            if serial is not None:
                await wires.enter_async_context(serial)
            await _fly_firmware(spec, fw, serial, fault, fly_argv, env, out, rec, t0, run)
    except FirmwareError as exc:
        rec.error = str(exc)
        print(f"error: {exc}", file=sys.stderr)
        run.rc = 3
    finally:
        await _stop(run.companion)
        await _stop(physics)
        if physics is not None:
            rec.exit_codes["physics"] = physics.returncode
        rc = run.rc
        if fault is None or fault.fault.kind != "airborne":  # a held-off companion flew no mission to score
            rc = _score(out, rec, rc)
        if fault is not None:  # judged by what the fault did, not by the companion's status
            rec.fault = fault.finish(out, run.companion.returncode if run.companion is not None else None)
            rc = _fault_rc(rec.fault)
        if serial is not None:
            rec.serial_link = serial.stats()
        if spec.mocap is not None:
            rec.mocap = mocap_report(out)
        if quota is not None:
            rec.cpu_quota = {"share_of_core": quota.share, "period_us": quota.period_us, "quota_us": quota.quota_us,
                             **asdict(quota.stats())}
        logs = fw.logs() if fw.run_dir.exists() else []
        if logs:
            (out / "firmware_log").mkdir(exist_ok=True)
            for p in logs:
                shutil.copy(p, out / "firmware_log" / p.name)
        rec.firmware_logs = [p.name for p in logs]
        rec.wall_s = round(time.monotonic() - t0, 1)
        (out / "firmware_flight.json").write_text(json.dumps(asdict(rec), indent=2) + "\n")
    _say(f"done in {rec.wall_s:.0f} s wall, companion exit {rc}" + (f" ({rec.error})" if rec.error else ""))
    return rc
