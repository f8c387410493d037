"""From the controller's thrust (N) and body torque (N m) to what an autopilot accepts:
SET_ATTITUDE_TARGET with body rates + normalised thrust (the torque path: docs/real_firmware.md
and docs/companion_app.md).

Rates + thrust: the autopilot's rate loop turns a rate error into a normalised torque,
``u = K (P (w_sp - w) + I + ...)``, and its mixer turns that into ``u x G`` N m. So the wanted
torque tau needs ``P e + i = tau / (G K)`` with ``e = w_sp - w``, K, P, I and the integrator
limit read over MAVLink (the autopilot's own parameters) and G from the firmware's own mixer
definition and geometry parameters (:mod:`companion.control.torque_path`). The
autopilot integrates every rate error it is given, so a torque held through a steady rate error
would ramp up; the companion therefore carries a model of that integrator (``i``, zero at
offboard entry, clamped like the autopilot's) and solves for e with it: the rate PID inverted.
Its D term (on the filtered measured rate) is left out: at the companion's rates it is a small
damping term, not a torque offset. ArduCopter adds its angle loop behind the rate input
(:class:`RateLoopState`).

Thrust: normalised = thrust_n / (hover thrust in N) x hover_norm, with hover_norm from the
autopilot's parameter and refined online by :class:`HoverThrustEstimate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class RateLoopState:
    """The companion's copy of the firmware's rate-loop states, per axis (3,): the rate
    integrator (normalised torque) and, for ArduCopter, the attitude target's lead over the
    vehicle (rad): its body-rate input is integrated into an attitude target that the angle P
    pulls the rate target back towards (``AC_AttitudeControl::input_rate_bf_roll_pitch_yaw_rads``
    then ``attitude_controller_run_quat``)."""

    integ: np.ndarray
    angle_err_rad: np.ndarray

    @staticmethod
    def zero() -> RateLoopState:
        return RateLoopState(np.zeros(3), np.zeros(3))


@dataclass(frozen=True, eq=False)
class RateLoopModel:
    """The firmware's rate loop as the companion models it, per axis (3,) in FRD roll, pitch,
    yaw: P, I, the multiplier K, the integrator limit (normalised torque), the rate limit
    (rad/s), N m per unit normalised torque (:mod:`companion.control.torque_path`), and the
    angle P through which an ArduCopter attitude target feeds back (0 for PX4, whose body-rate
    setpoint goes straight to the rate controller)."""

    p: np.ndarray  # normalised torque per rad/s of rate error (MC_*RATE_P, ATC_RAT_*_P)
    i: np.ndarray  # normalised torque per rad of integrated rate error, i.e. per (rad/s) s
    k: np.ndarray  # dimensionless multiplier of the PID's output (PX4's MC_*RATE_K; 1 on ArduCopter)
    int_limit: np.ndarray  # normalised torque
    torque_per_unit_nm: np.ndarray  # N m per unit normalised torque (the firmware's mixer)
    rate_limit_rad_s: np.ndarray
    angle_p: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad/s per rad of attitude error

    def rates_for_torque(self, rates_frd_rad_s: np.ndarray, torque_frd_nm: np.ndarray,
                         st: RateLoopState, dt_s: float) -> tuple[np.ndarray, RateLoopState]:
        """Rate setpoint (3,) rad/s for the wanted torque (3,) N m, and the states it leaves.
        The firmware's rate target is ``w_sp + angle_p a``; its torque ``P (target - w) + i``."""
        u = torque_frd_nm / (self.torque_per_unit_nm * self.k)  # wanted P e + i
        lead = self.angle_p * st.angle_err_rad
        w_sp = rates_frd_rad_s - lead + (u - st.integ) / self.p
        w_sp = np.clip(w_sp, -self.rate_limit_rad_s, self.rate_limit_rad_s)
        e = w_sp + lead - rates_frd_rad_s
        integ = np.clip(st.integ + self.i * e * dt_s, -self.int_limit, self.int_limit)
        angle_err = st.angle_err_rad + (w_sp - rates_frd_rad_s) * dt_s if self.angle_p.any() else st.angle_err_rad
        return w_sp, RateLoopState(integ, angle_err)


@dataclass(frozen=True, eq=False)
class HoverThrustEstimate:
    """Online hover thrust (normalised), a first-order filter of what the last command implied:
    ``h = u_norm * m g / T`` with T the thrust the vehicle actually needed, from the measured
    vertical acceleration ``T = m (g - a_z_ned) / cos(tilt)``. Bounded to +-range of the seed."""

    hover_norm: float
    seed: float
    range_norm: float = 0.2
    tau_s: float = 2.0

    def update(self, u_norm: float, acc_z_ned_m_s2: float, tilt_rad: float, g: float, dt_s: float) -> HoverThrustEstimate:
        need = (g - acc_z_ned_m_s2) / max(0.5, math.cos(tilt_rad))
        if u_norm <= 0.05 or need <= 0.5 * g:
            return self
        implied = u_norm * g / need
        h = self.hover_norm + (dt_s / self.tau_s) * (implied - self.hover_norm)
        h = min(self.seed + self.range_norm, max(self.seed - self.range_norm, h))
        return HoverThrustEstimate(h, self.seed, self.range_norm, self.tau_s)

    def normalised(self, thrust_n: float, mass_kg: float, g: float) -> float:
        return float(min(1.0, max(0.0, thrust_n / (mass_kg * g) * self.hover_norm)))


def attitude_for_rates(q_wxyz: np.ndarray, rates_sp_frd_rad_s: np.ndarray, att_p: np.ndarray) -> np.ndarray:
    """Attitude + thrust mapping: the attitude setpoint whose error the autopilot's attitude P
    (PX4 / ArduPilot: ``rate_sp = 2 K_att (q^-1 q_sp).xyz``) turns into exactly the wanted rate
    setpoint. ``u = rates_sp / (2 K_att)`` must be the vector part after normalisation, so
    ``q_sp = q (x) [1, u / sqrt(1 - |u|^2)]`` normalised (|u| kept below 0.9)."""
    u = rates_sp_frd_rad_s / (2.0 * att_p)
    n = float(np.linalg.norm(u))
    if n > 0.9:
        u = u * (0.9 / n)
        n = 0.9
    v = u / math.sqrt(1.0 - n * n)
    e = np.array((1.0, *v.tolist()))
    e /= np.linalg.norm(e)
    w0, x0, y0, z0 = q_wxyz.tolist()
    w1, x1, y1, z1 = e.tolist()
    return np.array((w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1, w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
                     w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1, w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1))
