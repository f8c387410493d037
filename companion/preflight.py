"""``companion preflight``: is this vehicle ready for the companion to fly it? A pass/fail table.

Checks, in order (each independent; one failing does not hide the others):

* link: a heartbeat from the configured system, of the configured autopilot type;
* the parameters the companion relies on: the rate-loop gains it inverts; PX4
  ``COM_OF_LOSS_T`` <= 0.5 s (the fault matrix: at PX4's default 1 s the last rate setpoint is
  flown open loop for a second, 2.6 m off with the arm swinging) and ``COM_OBL_RC_ACT`` a
  hold or a landing; ArduPilot ``GUID_TIMEOUT`` <= 3 s and ``GUID_OPTIONS`` bit 3 (thrust) or
  the companion allowed to set it;
* the companion's rate limits (``safety.max_rates_rad_s``) within the autopilot's own
  (PX4 ``MC_*RATE_MAX``, ArduPilot ``ATC_RATE_*_MAX``, 0 = none): its attitude loop flies
  with them after a failsafe and in attitude-setpoint mode, and they are the envelope the
  vehicle was tuned for;
* time sync: TIMESYNC round trips, RTT below 10 ms;
* MAVLink signing, when configured: the key file is private and the autopilot's messages
  verify;
* the arm: every servo answers with the right model, operating mode, return delay, no
  hardware error; the USB adapter's latency timer is 1 ms;
* disk: room for the flight logs (>= 200 MB free where they are written);
* with a lab (the config's ``mocap`` section or ``--mocap FILE``): the lab streams the body,
  the firmware's external-vision parameters, and the firmware's estimate following the lab's
  pose (:mod:`companion.mocap.preflight`).
"""

from __future__ import annotations

import asyncio
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from companion.app_config import CompanionConfig

MIN_FREE_MB = 200.0
MAX_RTT_MS = 10.0


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    detail: str


def rate_limit_check(companion_rad_s: tuple[float, float, float] | None,
                     autopilot_deg_s: list[float | None], names: list[str]) -> Check:
    """Each companion body-rate limit (roll, pitch, yaw; rad/s) within the autopilot's (deg/s,
    0 = no limit). A parameter that could not be read fails the check."""
    if companion_rad_s is None:
        return Check("rate limits", True, "no safety section: the companion sets no rate limits")
    missing = [n for n, v in zip(names, autopilot_deg_s) if v is None]
    if missing:
        return Check("rate limits", False, f"could not read {', '.join(missing)}")
    over = []
    for axis, mine, name, theirs in zip(("roll", "pitch", "yaw"), companion_rad_s, names, autopilot_deg_s):
        if theirs > 0 and mine > math.radians(theirs) * (1 + 1e-6):
            over.append(f"{axis} {mine:.2f} rad/s > {name} {theirs:.0f} deg/s ({math.radians(theirs):.2f} rad/s)")
    limits = "/".join("none" if v == 0 else f"{math.radians(v):.2f}" for v in autopilot_deg_s)
    mine = "/".join(f"{v:.2f}" for v in companion_rad_s)
    return Check("rate limits", not over, "; ".join(over) if over else
                 f"companion {mine} rad/s within the autopilot's {limits} rad/s (roll/pitch/yaw)")


def latency_timer_ms(device: str) -> int | None:
    """The FTDI latency timer of a USB serial device (sysfs), None when it is not one (a pty,
    a UART)."""
    try:
        real = Path(os.path.realpath(device)).name
    except OSError:
        return None
    p = Path(f"/sys/bus/usb-serial/devices/{real}/latency_timer")
    try:
        return int(p.read_text().strip())
    except (OSError, ValueError):
        return None


async def _link_checks(cfg: CompanionConfig, timeout_s: float) -> list[Check]:
    from aerial_common.signing import SigningKeyError, load_signing_key
    from companion.link.mav import LinkError, MavLink, mavlink

    out: list[Check] = []
    key = None
    if cfg.safety is not None and cfg.safety.signing_key_file:
        try:
            key = load_signing_key(cfg.safety.signing_key_file)
            out.append(Check("signing key", True, f"{cfg.safety.signing_key_file} (private)"))
        except SigningKeyError as exc:
            out.append(Check("signing key", False, str(exc)))
            return out
    try:
        async with MavLink(cfg.mavlink, target_system=cfg.target_system, signing_key=key) as link:
            try:
                hb = await link.wait_heartbeat(timeout_s)
            except LinkError as exc:
                out.append(Check("heartbeat", False, str(exc)))
                return out
            out.append(Check("heartbeat", True, f"system {link.target_system} on {cfg.mavlink}"))
            want = mavlink.MAV_AUTOPILOT_PX4 if cfg.dialect == "px4" else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            out.append(Check("autopilot type", hb.autopilot == want,
                             f"{hb.autopilot} (config {cfg.dialect}: {want})"))

            async def param(name: str):
                try:
                    return await link.read_param(name)
                except LinkError as exc:
                    out.append(Check(f"param {name}", False, str(exc)))
                    return None

            limits = cfg.safety.max_rates_frd_rad_s if cfg.safety is not None else None
            if cfg.dialect == "px4":
                names = [f"MC_{a}RATE_{g}" for a in ("ROLL", "PITCH", "YAW") for g in ("P", "I", "K")]
                vals = [await param(n) for n in names]
                out.append(Check("rate-loop gains", all(v is not None for v in vals),
                                 f"{len([v for v in vals if v is not None])}/{len(names)} MC_*RATE_* read"))
                names = [f"MC_{a}RATE_MAX" for a in ("ROLL", "PITCH", "YAW")]
                out.append(rate_limit_check(limits, [await param(n) for n in names], names))
                t = await param("COM_OF_LOSS_T")
                if t is not None:
                    out.append(Check("COM_OF_LOSS_T", t <= 0.5, f"{t:.2f} s (want <= 0.5 s: the last rate setpoint "
                                                                 "is flown open loop until it expires)"))
                a = await param("COM_OBL_RC_ACT")
                if a is not None:
                    ok = int(a) in (0, 1, 3, 4, 5)
                    out.append(Check("COM_OBL_RC_ACT", ok, f"{int(a)} (0/1 hold, 3/4 land, 5 loiter; not 2 or 7)"))
            else:
                names = [f"ATC_RAT_{a}_{g}" for a in ("RLL", "PIT", "YAW") for g in ("P", "I", "IMAX")]
                vals = [await param(n) for n in names]
                out.append(Check("rate-loop gains", all(v is not None for v in vals),
                                 f"{len([v for v in vals if v is not None])}/{len(names)} ATC_RAT_* read"))
                names = [f"ATC_RATE_{a}_MAX" for a in "RPY"]
                out.append(rate_limit_check(limits, [await param(n) for n in names], names))
                t = await param("GUID_TIMEOUT")
                if t is not None:
                    out.append(Check("GUID_TIMEOUT", t <= 3.0, f"{t:.1f} s (want <= 3 s)"))
                g = await param("GUID_OPTIONS")
                if g is not None:
                    ok = bool(int(g) & 8) or cfg.set_guided_options
                    out.append(Check("GUID_OPTIONS", ok, f"{int(g)} (bit 3 = thrust is thrust"
                                     + ("; the companion sets it)" if cfg.set_guided_options else ")")))
            t0 = asyncio.get_running_loop().time()
            while link.stats.timesync_summary()["samples"] < 2 and asyncio.get_running_loop().time() - t0 < 4.0:
                await asyncio.sleep(0.1)
            ts = link.stats.timesync_summary()
            if ts["samples"] == 0:
                out.append(Check("time sync", False, "no TIMESYNC answer in 4 s"))
            else:
                out.append(Check("time sync", ts["rtt_ms_max"] < MAX_RTT_MS,
                                 f"RTT p50 {ts['rtt_ms_p50']:.2f} ms, max {ts['rtt_ms_max']:.2f} ms "
                                 f"(want < {MAX_RTT_MS:.0f} ms), {ts['samples']} samples"))
            if cfg.mocap is not None:
                out += await _mocap_checks(cfg, link, param)
            if key is not None:
                ok = link.stats.signing_rejects == 0 and link.stats.received > 0
                out.append(Check("signed link", ok, f"{link.stats.received} verified, "
                                                    f"{link.stats.signing_rejects} rejected"))
    except LinkError as exc:
        out.append(Check("link", False, str(exc)))
    return out


async def _mocap_checks(cfg: CompanionConfig, link, param) -> list[Check]:
    from companion.mocap import preflight as mp

    names = mp.PX4_PARAMS if cfg.dialect == "px4" else mp.ARDUPILOT_PARAMS
    out = [mp.parameter_check(cfg.dialect, {n: await param(n) for n in names}),
           await mp.stream_check(cfg.mocap)]
    if out[-1].ok:
        out += await mp.fused_check(cfg.mocap, link, cfg.dialect)
    return out


async def _arm_checks(cfg: CompanionConfig) -> list[Check]:
    if not cfg.arm_port:
        return [Check("arm", True, "no arm port configured (flying without the arm)")]
    from arm_driver.bus import DynamixelBus
    from arm_driver.manipulator import OpenManipulatorX
    from arm_driver.transport import SerialTransport, TransportError

    out = []
    try:
        async with SerialTransport(cfg.arm_port) as tr:
            arm = OpenManipulatorX(DynamixelBus(tr, timeout_s=0.05, retries=2))
            rep = await arm.startup_check()
        bad = [f"ID {i.dxl_id} {i.item}: {i.detail}" for i in rep.items if not i.ok]
        ids = sorted({i.dxl_id for i in rep.items if i.item == "ping" and i.ok})
        out.append(Check("arm servos", not bad, "; ".join(bad) if bad else f"IDs {ids}: model, mode, "
                                                                          "return delay, no hardware error"))
    except TransportError as exc:
        out.append(Check("arm servos", False, f"{cfg.arm_port}: {exc}"))
    lt = latency_timer_ms(cfg.arm_port)
    out.append(Check("USB latency timer", lt is None or lt <= 1,
                     "not a USB serial adapter (pty / UART)" if lt is None
                     else f"{lt} ms (want 1 ms: deploy/99-companion.rules)"))
    return out


def disk_check(path: Path) -> Check:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    free = shutil.disk_usage(p).free / 1e6
    return Check("disk space", free >= MIN_FREE_MB, f"{free:.0f} MB free at {p} (want >= {MIN_FREE_MB:.0f} MB)")


async def preflight(cfg: CompanionConfig, log_dir: Path, timeout_s: float = 10.0) -> list[Check]:
    return [*(await _link_checks(cfg, timeout_s)), *(await _arm_checks(cfg)), disk_check(log_dir)]


def table(checks: list[Check]) -> str:
    w = max(len(c.name) for c in checks)
    lines = [f"{'check':<{w}}  result  detail", f"{'-' * w}  ------  ------"]
    lines += [f"{c.name:<{w}}  {'PASS' if c.ok else 'FAIL':<6}  {c.detail}" for c in checks]
    n_bad = sum(not c.ok for c in checks)
    lines.append(f"preflight: {'PASS' if n_bad == 0 else f'FAIL ({n_bad} of {len(checks)})'}")
    return "\n".join(lines)
