"""PX4's ULog (``rootfs/log/**/*.ulg`` in SITL, the SD card's ``log/`` on a vehicle), read
with pyulog into a :class:`FirmwareLog`.

The topics are those of PX4's own uORB messages (``msg/*.msg`` of the firmware tree):
``vehicle_attitude`` (q, FRD -> NED, w x y z), ``vehicle_rates_setpoint`` (roll / pitch / yaw,
rad/s), ``vehicle_angular_velocity`` (xyz, the rate controller's filtered gyro),
``vehicle_torque_setpoint`` / ``vehicle_thrust_setpoint`` (xyz, normalised: what
``mc_rate_control`` hands the control allocator), ``actuator_motors`` (control[0..11], 0..1,
NaN for an unused slot), ``control_allocator_status`` (unallocated_torque) and
``estimator_innovations`` (gps_hvel, gps_vvel, gps_hpos, gps_vpos). Timestamps are the
autopilot's boot clock in microseconds, the clock of MAVLink's ``time_boot_ms``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.fwlog.types import FirmwareLog, FirmwareLogError, Signal

TOPICS = ("vehicle_attitude", "vehicle_rates_setpoint", "vehicle_angular_velocity", "vehicle_torque_setpoint",
          "vehicle_thrust_setpoint", "actuator_motors", "control_allocator_status", "estimator_innovations")

_XYZ = ("x", "y", "z")
_RPY = ("roll", "pitch", "yaw")


def _rpy_from_q(q: np.ndarray) -> np.ndarray:
    """(n, 4) w x y z (FRD -> NED) -> (n, 3) roll, pitch, yaw (rad), ZYX Euler angles."""
    w, x, y, z = q.T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack((roll, pitch, yaw), axis=1)


def read_ulog(path: str | Path) -> FirmwareLog:
    """The signals of :mod:`companion.fwlog.types` from one ULog; raises
    :class:`FirmwareLogError` naming the file when it is not a ULog."""
    from pyulog import ULog

    path = Path(path)
    try:
        u = ULog(str(path), list(TOPICS))
    except Exception as exc:  # pyulog raises bare Exceptions on a bad header
        raise FirmwareLogError(f"{path}: not a readable ULog ({exc})") from None
    topics = {}
    for d in u.data_list:
        if d.multi_id == 0:  # the primary instance (e.g. the first EKF2)
            topics[d.name] = d.data

    def t_of(data) -> np.ndarray:
        return np.asarray(data["timestamp"], dtype=float) * 1e-6

    def cols(data, names) -> np.ndarray:
        return np.stack([np.asarray(data[n], dtype=float) for n in names], axis=1)

    sig: dict[str, Signal] = {}
    looked = {
        "rpy_rad": "vehicle_attitude.q", "rate_sp_frd_rad_s": "vehicle_rates_setpoint.roll/pitch/yaw",
        "rate_frd_rad_s": "vehicle_angular_velocity.xyz", "torque_sp_norm": "vehicle_torque_setpoint.xyz",
        "thrust_sp_norm": "vehicle_thrust_setpoint.xyz[2]", "motor_norm": "actuator_motors.control",
        "unallocated_norm": "control_allocator_status.unallocated_torque",
        "innov_vel_ned_m_s": "estimator_innovations.gps_hvel/gps_vvel",
        "innov_pos_ned_m": "estimator_innovations.gps_hpos/gps_vpos",
    }
    if (d := topics.get("vehicle_attitude")) is not None:
        sig["rpy_rad"] = Signal(t_of(d), _rpy_from_q(cols(d, [f"q[{i}]" for i in range(4)])), "rad",
                                looked["rpy_rad"], _RPY)
    if (d := topics.get("vehicle_rates_setpoint")) is not None:
        sig["rate_sp_frd_rad_s"] = Signal(t_of(d), cols(d, _RPY), "rad/s", looked["rate_sp_frd_rad_s"], _RPY)
    if (d := topics.get("vehicle_angular_velocity")) is not None:
        sig["rate_frd_rad_s"] = Signal(t_of(d), cols(d, [f"xyz[{i}]" for i in range(3)]), "rad/s",
                                       looked["rate_frd_rad_s"], _RPY)
    if (d := topics.get("vehicle_torque_setpoint")) is not None:
        sig["torque_sp_norm"] = Signal(t_of(d), cols(d, [f"xyz[{i}]" for i in range(3)]), "1",
                                       looked["torque_sp_norm"], _RPY)
    if (d := topics.get("vehicle_thrust_setpoint")) is not None:
        # body z is down: the collective thrust is -z
        sig["thrust_sp_norm"] = Signal(t_of(d), -np.asarray(d["xyz[2]"], dtype=float), "1",
                                       looked["thrust_sp_norm"], ("thrust",))
    if (d := topics.get("actuator_motors")) is not None:
        ctl = cols(d, [k for k in (f"control[{i}]" for i in range(12)) if k in d])
        used = ~np.all(np.isnan(ctl), axis=0)  # NaN: no motor in that slot
        if used.any():
            sig["motor_norm"] = Signal(t_of(d), ctl[:, used], "1", looked["motor_norm"],
                                       tuple(f"motor {i + 1}" for i in np.flatnonzero(used)))
    if (d := topics.get("control_allocator_status")) is not None:
        sig["unallocated_norm"] = Signal(t_of(d), cols(d, [f"unallocated_torque[{i}]" for i in range(3)]), "1",
                                         looked["unallocated_norm"], _RPY)
    if (d := topics.get("estimator_innovations")) is not None:
        sig["innov_vel_ned_m_s"] = Signal(t_of(d), cols(d, ["gps_hvel[0]", "gps_hvel[1]", "gps_vvel"]), "m/s",
                                          looked["innov_vel_ned_m_s"], ("north", "east", "down"))
        sig["innov_pos_ned_m"] = Signal(t_of(d), cols(d, ["gps_hpos[0]", "gps_hpos[1]", "gps_vpos"]), "m",
                                        looked["innov_pos_ned_m"], ("north", "east", "down"))
    if not sig:
        raise FirmwareLogError(f"{path}: a ULog, but with none of the topics {', '.join(TOPICS)}")
    version = u.msg_info_dict.get("ver_sw", "?")
    params = {k: float(v) for k, v in u.initial_parameters.items()}
    return FirmwareLog(path, "px4", str(version), sig, params, looked)
