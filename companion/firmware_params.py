"""The firmware's torque path, read from its own parameters over MAVLink: the rate loop (gains,
integrator and rate limits), the geometry its mixer uses (PX4 ``CA_ROTORn_*``, ArduPilot
``FRAME_CLASS / FRAME_TYPE``) and so its N m per unit torque, the arming delay and spool-up, the
hover thrust it assumes, and the attitude P gains for the attitude setpoint path. Firmware
settings the companion's mapping cannot invert come back as cautions (kept in flight.json).
The arithmetic of the mixers is :mod:`companion.control.torque_path`; this module only asks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.app_config import CompanionConfig
from companion.control.setpoint import RateLoopModel
from companion.control.torque_path import (
    TorquePathError,
    ardupilot_thrust_slope,
    ardupilot_torque_per_unit_nm,
    px4_torque_per_unit_nm,
)
from companion.link.mav import MavLink

#: ArduCopter/config.h ARMING_DELAY_SEC: motors held off this long after arming (compile time)
ARDUCOPTER_ARMING_DELAY_S = 2.0
#: waited past the firmware's own spool-up time before the mission clock starts
SPOOL_MARGIN_S = 0.5


class FirmwareParamsError(RuntimeError):
    """The firmware's parameters describe a vehicle the companion cannot fly (a rotor count or a
    frame unlike the vehicle file's)."""


@dataclass(frozen=True, eq=False)
class FirmwareTorquePath:
    """``rate_model``: the companion's model of the firmware's rate loop and mixer; ``spool_s``:
    the wait after arming before the mission clock starts (s); ``hover_param`` / ``autopilot_hover``:
    the firmware's hover-thrust parameter and its value; ``attitude_p``: its attitude P gains
    (the attitude setpoint path only, else None); ``facts``: what flight.json keeps of it;
    ``cautions``: settings the mapping cannot invert."""

    rate_model: RateLoopModel
    spool_s: float
    hover_param: str
    autopilot_hover: float
    attitude_p: np.ndarray | None
    facts: dict
    cautions: tuple[str, ...]


async def read_torque_path(link: MavLink, cfg: CompanionConfig) -> FirmwareTorquePath:
    """Read it (a few dozen PARAM_REQUEST_READs). Raises :class:`FirmwareParamsError`."""
    facts: dict = {}
    att_p = None

    async def read(names):
        return np.array([await link.read_param(n) for n in names])

    rot = cfg.vehicle.rotors
    tmax, km = rot.max_thrust_per_rotor_n, rot.torque_coeff_nm_per_rad2_s2 / rot.thrust_coeff_n_per_rad2_s2
    angle_p = np.zeros(3)
    cautions = []
    if cfg.dialect == "px4":
        ax = ("ROLL", "PITCH", "YAW")
        p = await read([f"MC_{a}RATE_P" for a in ax])
        i = await read([f"MC_{a}RATE_I" for a in ax])
        k = await read([f"MC_{a}RATE_K" for a in ax])
        lim = await read(["MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM"])
        rmax = np.radians(await read([f"MC_{a}RATE_MAX" for a in ax]))
        n = int(await link.read_param("CA_ROTOR_COUNT"))
        if n != rot.count:
            raise FirmwareParamsError(f"PX4 CA_ROTOR_COUNT {n}, the vehicle file {cfg.vehicle.source} has {rot.count} rotors")
        geo = await read([f"CA_ROTOR{j}_{c}" for j in range(n) for c in ("PX", "PY", "KM")])
        geo = geo.reshape(n, 3)
        g = px4_torque_per_unit_nm(geo[:, :2], geo[:, 2], tmax, km_phys_m=km)
        facts["mixer"] = f"PX4 pseudo-inverse over CA_ROTOR0..{n - 1}"
        cutoff = await link.read_param("MC_YAW_TQ_CUTOFF")
        if cutoff > 0:
            cautions.append(f"MC_YAW_TQ_CUTOFF {cutoff:g} Hz low-passes the yaw torque: yaw torque lags")
    else:
        ax = ("RLL", "PIT", "YAW")
        p = await read([f"ATC_RAT_{a}_P" for a in ax])
        i = await read([f"ATC_RAT_{a}_I" for a in ax])
        k = np.ones(3)
        lim = await read([f"ATC_RAT_{a}_IMAX" for a in ax])
        # AC_AttitudeControl.cpp ang_vel_limit(): ATC_RATE_R/P/Y_MAX deg/s, 0 = no limit; the
        # companion's own safety limit (max_rates_rad_s) still applies
        rmax = np.radians(await read([f"ATC_RATE_{a}_MAX" for a in ("R", "P", "Y")]))
        rmax = np.where(rmax > 0, rmax, np.inf)
        angle_p = await read([f"ATC_ANG_{a}_P" for a in ax])
        fc, ft = int(await link.read_param("FRAME_CLASS")), int(await link.read_param("FRAME_TYPE"))
        try:
            g = ardupilot_torque_per_unit_nm(fc, ft, rot.arm_length_m, km, tmax)
        except TorquePathError as exc:
            raise FirmwareParamsError(str(exc)) from exc
        facts["mixer"] = f"ArduPilot matrix, FRAME_CLASS {fc} FRAME_TYPE {ft}"
        acc = await read([f"ATC_ACCEL_{a}_MAX" for a in ("R", "P", "Y")])
        if acc.any():
            cautions.append(f"ATC_ACCEL_R/P/Y_MAX {acc.tolist()} shape the body-rate input: torque lags")
        flte = await link.read_param("ATC_RAT_YAW_FLTE")
        if flte > 0:
            cautions.append(f"ATC_RAT_YAW_FLTE {flte:g} Hz low-passes the yaw rate error: yaw torque lags")
        smin, smax, expo = (float(v) for v in await read(["MOT_SPIN_MIN", "MOT_SPIN_MAX", "MOT_THST_EXPO"]))
        try:  # the firmware's thrust curve on the file's rotor, linearised at hover
            slope = ardupilot_thrust_slope(smin, smax, expo, float(await link.read_param("MOT_THST_HOVER")))
        except TorquePathError as exc:
            raise FirmwareParamsError(str(exc)) from exc
        g = g * slope
        facts["thrust_curve"] = {"MOT_SPIN_MIN": smin, "MOT_SPIN_MAX": smax, "MOT_THST_EXPO": expo,
                                 "slope_at_hover": round(slope, 4)}
    if cfg.dialect == "px4":
        # Commander: COM_SPOOLUP_TIME, the time after arming before the motors may lift off
        spool_s = float(await link.read_param("COM_SPOOLUP_TIME"))
    else:
        # ArduCopter/motors.cpp: no motor output for ARMING_DELAY_SEC (2 s, ArduCopter/config.h,
        # not a parameter) after arming; then GUIDED spools up over MOT_SPOOL_TIME once a
        # positive thrust is asked (mode_guided.cpp, land_complete && positive thrust)
        spool_s = ARDUCOPTER_ARMING_DELAY_S + float(await link.read_param("MOT_SPOOL_TIME"))
    spool_s += SPOOL_MARGIN_S
    hover_name = "MPC_THR_HOVER" if cfg.dialect == "px4" else "MOT_THST_HOVER"
    hover = await link.read_param(hover_name)
    # the rate limits a setpoint meets: the firmware's and the companion's own, the lower
    facts["rate_limits_rad_s"] = np.minimum(
        rmax, np.asarray(cfg.safety.max_rates_frd_rad_s, dtype=float)).tolist()
    facts.update({"rate_p": p.tolist(), "rate_i": i.tolist(), "rate_k": k.tolist(),
                  "torque_per_unit_nm": np.round(g, 5).tolist(), "angle_p": angle_p.tolist(),
                  hover_name: hover, "cautions": cautions})
    if cfg.setpoint_mode == "attitude":
        names = ([f"MC_{a}_P" for a in ("ROLL", "PITCH", "YAW")] if cfg.dialect == "px4"
                 else [f"ATC_ANG_{a}_P" for a in ("RLL", "PIT", "YAW")])
        att_p = await read(names)
        angle_p = np.zeros(3)  # the attitude setpoint is built from the vehicle's own attitude each cycle
    return FirmwareTorquePath(RateLoopModel(p, i, k, lim, g, rmax, angle_p), spool_s, hover_name, hover, att_p,
                              facts, tuple(cautions))
