"""``companion preflight`` with a lab: the lab streams the body, the firmware is set to navigate
on it, and the firmware's own estimate follows it.

* ``mocap stream``: the lab's system answers, knows the body, and streams it solved at or
  above ``min_rate_hz``;
* ``mocap parameters``: PX4 ``EKF2_EV_CTRL`` fuses horizontal and vertical position (bits 0
  and 1), ``EKF2_HGT_REF`` 3 (vision); ArduPilot ``VISO_TYPE`` 1 (MAVLink), ``EK3_SRC1_POSXY``
  and ``EK3_SRC1_POSZ`` 6 (ExternalNav). The heading source and the delay are reported;
* ``mocap fused``: with the lab's pose forwarded for a few seconds, the firmware's
  ``LOCAL_POSITION_NED`` agrees with the lab's fix within ``MAX_FUSED_ERROR_M`` (the firmware
  that is not fusing the stream has no local position at all, or one that wanders);
* ``estimator``: the firmware's own word on it, PX4 ``ESTIMATOR_STATUS`` / ArduPilot
  ``EKF_STATUS_REPORT``: a relative horizontal position (flag 8), horizontal aiding, and the
  position innovation test ratio below 1. Horizontal aiding: PX4 sets flag 256
  (``pred_pos_horiz_rel = isHorizontalAidingActive()``) and sets 128 whenever the vehicle is
  at rest (``const_pos_mode = fake_pos || valid_fake_pos || vehicle_at_rest``,
  ``ekf_helper.cpp``), so on the ground 128 means nothing there; ArduPilot's EKF3 sets 128
  only when it is not aiding (``AID_NONE``).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

from companion.mocap.forward import vision_sender
from companion.mocap.service import MocapError, MocapParams, MocapService

#: the firmware's local position within this of the lab's fix: it fuses the stream (m)
MAX_FUSED_ERROR_M = 0.05
#: MAVLink's ESTIMATOR_STATUS_FLAGS / EKF_STATUS_FLAGS (the same bits in both messages)
POS_HORIZ_REL, CONST_POS_MODE, PRED_POS_HORIZ_REL = 8, 128, 256
#: PX4's ESTIMATOR_STATUS (230, common) and ArduPilot's EKF_STATUS_REPORT (193, ardupilotmega)
STATUS_MSG = {"px4": ("ESTIMATOR_STATUS", 230), "ardupilot": ("EKF_STATUS_REPORT", 193)}
FUSE_WAIT_S = 6.0
EXTNAV = 6  # ArduPilot's AP_NavEKF_Source ExternalNav
PX4_PARAMS = ("EKF2_EV_CTRL", "EKF2_HGT_REF", "EKF2_EV_DELAY", "EKF2_GPS_CTRL")
ARDUPILOT_PARAMS = ("VISO_TYPE", "EK3_SRC1_POSXY", "EK3_SRC1_POSZ", "EK3_SRC1_YAW", "VISO_DELAY_MS")


def parameter_check(dialect: str, values: dict[str, float | None]):
    """The firmware's external-vision set-up from its parameters (None: not read) -> a Check."""
    from companion.preflight import Check

    missing = [n for n, v in values.items() if v is None]
    if missing:
        return Check("mocap parameters", False, f"could not read {', '.join(missing)}")
    v = {n: int(x) if n != "EKF2_EV_DELAY" else x for n, x in values.items()}
    bad = []
    if dialect == "px4":
        if v["EKF2_EV_CTRL"] & 3 != 3:
            bad.append(f"EKF2_EV_CTRL {v['EKF2_EV_CTRL']} (want bits 0 and 1: horizontal and vertical position)")
        if v["EKF2_HGT_REF"] != 3:
            bad.append(f"EKF2_HGT_REF {v['EKF2_HGT_REF']} (want 3: vision)")
        ok = (f"EKF2_EV_CTRL {v['EKF2_EV_CTRL']} (yaw {'from the lab' if v['EKF2_EV_CTRL'] & 8 else 'not fused'}), "
              f"EKF2_HGT_REF 3, EKF2_EV_DELAY {v['EKF2_EV_DELAY']:g} ms, EKF2_GPS_CTRL {v['EKF2_GPS_CTRL']}")
    else:
        if v["VISO_TYPE"] != 1:
            bad.append(f"VISO_TYPE {v['VISO_TYPE']} (want 1: MAVLink)")
        bad += [f"{n} {v[n]} (want 6: ExternalNav)" for n in ("EK3_SRC1_POSXY", "EK3_SRC1_POSZ") if v[n] != EXTNAV]
        ok = (f"VISO_TYPE 1, EK3_SRC1_POSXY / POSZ 6, heading {'from the lab' if v['EK3_SRC1_YAW'] == EXTNAV else 'EK3_SRC1_YAW ' + str(v['EK3_SRC1_YAW'])}, "
              f"VISO_DELAY_MS {v['VISO_DELAY_MS']}")
    return Check("mocap parameters", not bad, "; ".join(bad) if bad else ok)


async def stream_check(params: MocapParams, seconds: float = 1.0):
    """Connect to the lab, stream ``seconds`` without forwarding, judge the solved rate."""
    from companion.preflight import Check

    events: list[str] = []
    try:
        async with MocapService(params, lambda fix, rc: None, time.monotonic, events.append) as svc:
            await asyncio.sleep(seconds)
            s = svc.state
    except MocapError as exc:
        return Check("mocap stream", False, str(exc))
    rate = s.solved / seconds
    ok = rate >= params.track.min_rate_hz
    return Check("mocap stream", ok, f"body {params.body!r} at {params.host}:{params.port}: {rate:.0f} solved "
                                     f"frames/s of {s.frames / seconds:.0f} (want >= {params.track.min_rate_hz:g})")


def estimator_check(dialect: str, msg):
    """The firmware's estimator status message (None: none came) -> a Check."""
    from companion.preflight import Check

    name = STATUS_MSG[dialect][0]
    if msg is None:
        return Check("estimator", False, f"no {name} from the firmware")
    flags = int(msg.flags)
    ratio = float(msg.pos_horiz_ratio if dialect == "px4" else msg.pos_horiz_variance)
    bad = [] if flags & POS_HORIZ_REL else ["no relative horizontal position (flag 8 clear)"]
    if dialect == "px4" and not flags & PRED_POS_HORIZ_REL:
        bad.append("no horizontal aiding (flag 256 clear)")
    if dialect != "px4" and flags & CONST_POS_MODE:
        bad.append("constant-position mode (flag 128): not aiding")
    if not ratio < 1.0:
        bad.append(f"position innovation test ratio {ratio:.2f} >= 1")
    what = "pos_horiz_ratio" if dialect == "px4" else "pos_horiz_variance"
    said = f"{name}: flags {flags:#x}, {what} {ratio:.2f}"
    return Check("estimator", not bad, f"{'; '.join(bad)} ({said})" if bad else said)


async def fused_check(params: MocapParams, link, dialect: str, clock: Callable[[], float] = time.monotonic):
    """Forward the lab's pose to the firmware and compare its LOCAL_POSITION_NED with the fix;
    then the firmware's own estimator status. Two Checks."""
    from companion.link.mav import mavlink
    from companion.preflight import Check

    send = vision_sender(link, params.position_std_m, params.rotation_std_rad)
    await link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10.0)
    status_name, status_id = STATUS_MSG[dialect]
    await link.set_message_interval(status_id, 5.0)
    try:
        async with MocapService(params, send, clock, lambda e: None) as svc:
            t0 = clock()
            err, status = math.inf, None
            while clock() - t0 < FUSE_WAIT_S:
                await asyncio.sleep(0.2)
                got, fix = link.latest.get("LOCAL_POSITION_NED"), svc.state.last_fix
                if got is not None and fix is not None and clock() - got[0] < 0.5:
                    m = got[1]
                    err = math.dist((m.x, m.y, m.z), fix.pos_ned_m)
                st = link.latest.get(status_name)
                if st is not None and clock() - st[0] < 1.0:
                    status = st[1]
                # both judged on what came last: done once both pass (the EKF takes a few
                # seconds to start fusing a new source)
                if err < MAX_FUSED_ERROR_M and status is not None and estimator_check(dialect, status).ok:
                    break
    except MocapError as exc:
        return [Check("mocap fused", False, str(exc))]
    est = estimator_check(dialect, status)
    if not math.isfinite(err):
        return [Check("mocap fused", False, f"no LOCAL_POSITION_NED from the firmware in {FUSE_WAIT_S:g} s of the "
                                            "lab's pose (not fusing it: see the mocap parameters)"), est]
    return [Check("mocap fused", err < MAX_FUSED_ERROR_M,
                  f"the firmware's local position {100 * err:.1f} cm from the lab's fix "
                  f"(want < {100 * MAX_FUSED_ERROR_M:.0f} cm)"), est]
