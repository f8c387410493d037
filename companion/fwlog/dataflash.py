"""ArduPilot's dataflash log (``logs/*.BIN`` in SITL, the SD card's ``APM/LOGS`` on a vehicle),
read with pymavlink's ``DFReader`` into a :class:`FirmwareLog`.

The messages are ArduCopter's own (their fields and units are in the log's FMT / FMTU records,
which this reader checks rather than assumes): ``ATT`` (Roll, Pitch, Yaw; deg), ``RATE`` (RDes /
R / ROut, PDes / P / POut, YDes / Y / YOut: the rate loop's target and measured rate in deg/s,
its normalised output, ``AC_AttitudeControl::Write_Rate``), ``CTUN`` (ThO: the throttle out),
``RCOU`` (C1..C14: PWM, us; the motors are the channels whose ``SERVOn_FUNCTION`` is 33..40,
scaled by ``MOT_PWM_MIN`` / ``MOT_PWM_MAX``) and ``XKF3`` of EKF core 0 (IVN IVE IVD, IPN IPE IPD:
the GNSS velocity and position innovations). ``TimeUS`` is the boot clock, the clock of
MAVLink's ``time_boot_ms``. Parameter values come from the PARM records.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from companion.fwlog.types import FirmwareLog, FirmwareLogError, Signal

MESSAGES = ("ATT", "RATE", "CTUN", "RCOU", "XKF3", "PARM", "VER")
_RPY = ("roll", "pitch", "yaw")
_UNIT_SCALE = {"deg": math.pi / 180.0, "degheading": math.pi / 180.0, "deg/s": math.pi / 180.0,
               "m": 1.0, "m/s": 1.0, "us": 1.0, "": 1.0}
#: the units ArduPilot logs these fields in (its LogStructure.h / AC_AttitudeControl_Logging.cpp):
#: used where a log carries no FMTU records (older firmware), checked against them where it does
KNOWN_UNITS = {**{("ATT", f): "deg" for f in ("Roll", "Pitch")}, ("ATT", "Yaw"): "degheading",
               **{("RATE", f): "deg/s" for f in ("RDes", "R", "PDes", "P", "YDes", "Y")},
               **{("RATE", f): "" for f in ("ROut", "POut", "YOut")}, ("CTUN", "ThO"): "",
               **{("XKF3", f): "m/s" for f in ("IVN", "IVE", "IVD")},
               **{("XKF3", f): "m" for f in ("IPN", "IPE", "IPD")}}
#: ArduPilot's SERVOn_FUNCTION of motor 1..8 (SRV_Channel::k_motor1 .. k_motor8)
MOTOR_FUNCTIONS = range(33, 41)


def read_dataflash(path: str | Path) -> FirmwareLog:
    """The signals of :mod:`companion.fwlog.types` from one ``.BIN``; raises
    :class:`FirmwareLogError` naming the file, message and field on what it cannot use."""
    from pymavlink import DFReader

    path = Path(path)
    try:
        r = DFReader.DFReader_binary(str(path), zero_time_base=True)
    except Exception as exc:  # DFReader raises what its parser meets
        raise FirmwareLogError(f"{path}: not a readable dataflash log ({exc})") from None
    rows: dict[str, list[dict]] = {m: [] for m in MESSAGES}
    params: dict[str, float] = {}
    version = "?"
    while True:
        m = r.recv_match(type=list(MESSAGES))
        if m is None:
            break
        t = m.get_type()
        if t == "PARM":
            params[m.Name] = float(m.Value)
        elif t == "VER":
            version = str(getattr(m, "FWS", "?"))
        elif t == "XKF3" and getattr(m, "C", 0) != 0:
            continue  # core 0 only: the primary EKF
        else:
            rows[t].append(m.to_dict())

    def units(msg: str) -> dict[str, str]:
        fid = r.name_to_id.get(msg)
        fmt = r.formats.get(fid) if fid is not None else None
        u = getattr(fmt, "units", None) if fmt is not None else None
        return dict(zip(fmt.columns, u)) if u else {}

    def series(msg: str, fields: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        # degrees become radians by the unit the log gives each field; an unknown unit is refused
        recs = rows[msg]
        t = np.array([d["TimeUS"] for d in recs], dtype=float) * 1e-6
        un = units(msg)
        cols = []
        for f in fields:
            if recs and f not in recs[0]:
                raise FirmwareLogError(f"{path}: {msg} has no field {f} (fields: {', '.join(recs[0])})")
            known = KNOWN_UNITS.get((msg, f), "us" if msg == "RCOU" else None)
            unit = un.get(f, known if known is not None else "")
            if known is not None and f in un and _UNIT_SCALE.get(un[f]) != _UNIT_SCALE[known]:
                raise FirmwareLogError(f"{path}: {msg}.{f} is logged in {un[f]!r}; ArduPilot logs it in "
                                       f"{known!r}, so this is not the message this reader knows")
            if unit not in _UNIT_SCALE:
                raise FirmwareLogError(f"{path}: {msg}.{f} is in {unit!r}, which this reader does not convert")
            cols.append(np.array([d[f] for d in recs], dtype=float) * _UNIT_SCALE[unit])
        return t, np.stack(cols, axis=1) if cols else np.zeros((t.size, 0))

    looked = {
        "rpy_rad": "ATT.Roll/Pitch/Yaw", "rate_sp_frd_rad_s": "RATE.RDes/PDes/YDes",
        "rate_frd_rad_s": "RATE.R/P/Y", "torque_sp_norm": "RATE.ROut/POut/YOut", "thrust_sp_norm": "CTUN.ThO",
        "motor_norm": "RCOU.C<n> with SERVO<n>_FUNCTION 33..40", "innov_vel_ned_m_s": "XKF3.IVN/IVE/IVD (core 0)",
        "innov_pos_ned_m": "XKF3.IPN/IPE/IPD (core 0)", "unallocated_norm": "nothing: ArduPilot does not log it",
    }
    sig: dict[str, Signal] = {}
    if rows["ATT"]:
        t, v = series("ATT", ("Roll", "Pitch", "Yaw"))
        v[:, 2] = np.angle(np.exp(1j * v[:, 2]))  # 0..360 heading -> (-pi, pi], as the companion logs yaw
        sig["rpy_rad"] = Signal(t, v, "rad", looked["rpy_rad"], _RPY)
    if rows["RATE"]:
        t, v = series("RATE", ("RDes", "PDes", "YDes"))
        sig["rate_sp_frd_rad_s"] = Signal(t, v, "rad/s", looked["rate_sp_frd_rad_s"], _RPY)
        t, v = series("RATE", ("R", "P", "Y"))
        sig["rate_frd_rad_s"] = Signal(t, v, "rad/s", looked["rate_frd_rad_s"], _RPY)
        t, v = series("RATE", ("ROut", "POut", "YOut"))
        sig["torque_sp_norm"] = Signal(t, v, "1", looked["torque_sp_norm"], _RPY)
    if rows["CTUN"]:
        t, v = series("CTUN", ("ThO",))
        sig["thrust_sp_norm"] = Signal(t, v, "1", looked["thrust_sp_norm"], ("thrust",))
    if rows["RCOU"]:
        chans = [n for n in range(1, 15) if int(params.get(f"SERVO{n}_FUNCTION", -1)) in MOTOR_FUNCTIONS]
        if chans:
            lo, hi = params.get("MOT_PWM_MIN", 0.0), params.get("MOT_PWM_MAX", 0.0)
            if not hi > lo:  # 0 / 0: ArduPilot then uses the RC3 range
                lo, hi = params.get("RC3_MIN", 1000.0), params.get("RC3_MAX", 2000.0)
            t, pwm = series("RCOU", tuple(f"C{n}" for n in chans))
            order = np.argsort([int(params[f"SERVO{n}_FUNCTION"]) for n in chans])
            sig["motor_norm"] = Signal(t, ((pwm - lo) / (hi - lo))[:, order], "1", looked["motor_norm"],
                                       tuple(f"motor {int(params[f'SERVO{chans[i]}_FUNCTION']) - 32}" for i in order))
    if rows["XKF3"]:
        t, v = series("XKF3", ("IVN", "IVE", "IVD"))
        sig["innov_vel_ned_m_s"] = Signal(t, v, "m/s", looked["innov_vel_ned_m_s"], ("north", "east", "down"))
        t, v = series("XKF3", ("IPN", "IPE", "IPD"))
        sig["innov_pos_ned_m"] = Signal(t, v, "m", looked["innov_pos_ned_m"], ("north", "east", "down"))
    if not sig:
        raise FirmwareLogError(f"{path}: a dataflash log, but with none of {', '.join(MESSAGES[:5])}")
    return FirmwareLog(path, "ardupilot", version, sig, params, looked)
