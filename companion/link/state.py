"""Vehicle state from the autopilot's messages: ATTITUDE_QUATERNION (attitude, body rates),
LOCAL_POSITION_NED (position, velocity), HIGHRES_IMU (specific force). Each part keeps its
receive time and the autopilot's own timestamp; :meth:`StateAssembler.measurement` returns a
:class:`VehicleMeasurement` or raises :class:`StaleState` naming what is missing or old."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.estimation.types import VehicleMeasurement
from companion.model.frames import R_from_quat_wxyz, rpy_from_R


class StaleState(RuntimeError):
    pass


@dataclass
class _Part:
    t_rx: float = -1.0
    t_ap_s: float = -1.0
    data: tuple = ()


class StateAssembler:
    PARTS = ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "HIGHRES_IMU")

    def __init__(self, max_age_s: float = 0.05):
        self.max_age_s = max_age_s
        self.parts = {k: _Part() for k in self.PARTS}
        self.updates = 0

    def on_message(self, m, t_rx: float) -> None:
        kind = m.get_type()
        if kind == "ATTITUDE_QUATERNION":
            self.parts[kind] = _Part(t_rx, m.time_boot_ms / 1e3,
                                     (np.array([m.q1, m.q2, m.q3, m.q4]),
                                      np.array([m.rollspeed, m.pitchspeed, m.yawspeed])))
            self.updates += 1
        elif kind == "LOCAL_POSITION_NED":
            self.parts[kind] = _Part(t_rx, m.time_boot_ms / 1e3,
                                     (np.array([m.x, m.y, m.z]), np.array([m.vx, m.vy, m.vz])))
        elif kind == "HIGHRES_IMU":
            self.parts[kind] = _Part(t_rx, m.time_usec / 1e6, (np.array([m.xacc, m.yacc, m.zacc]),))

    def autopilot_time_s(self) -> float:
        return self.parts["ATTITUDE_QUATERNION"].t_ap_s

    def measurement(self, now: float) -> VehicleMeasurement:
        for k, p in self.parts.items():
            if p.t_rx < 0:
                raise StaleState(f"no {k} received yet")
            if now - p.t_rx > self.max_age_s:
                raise StaleState(f"{k} is {now - p.t_rx:.3f} s old (limit {self.max_age_s} s)")
        q, rates = self.parts["ATTITUDE_QUATERNION"].data
        pos, vel = self.parts["LOCAL_POSITION_NED"].data
        (f,) = self.parts["HIGHRES_IMU"].data
        rpy = rpy_from_R(R_from_quat_wxyz(q / np.linalg.norm(q)))
        return VehicleMeasurement(self.autopilot_time_s(), pos, vel, rpy, rates, f)
