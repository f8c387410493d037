"""From the controller's thrust (N) and body torque (N m) to what an autopilot accepts:
SET_ATTITUDE_TARGET with body rates + normalised thrust (design notes, "From controller torque
to what an autopilot accepts").

Rates + thrust: the autopilot's rate loop turns a rate error into a normalised torque,
``u = K (P (w_sp - w) + I + ...)``, and its allocator turns that into ``u x tau_max`` N m.
So the wanted torque tau needs ``P e + i = tau / (tau_max K)`` with ``e = w_sp - w``, K, P, I
and the integrator limit read over MAVLink (the autopilot's own parameters) and tau_max the
airframe's torque authority (from the rotor geometry of the companion's vehicle file). The
autopilot integrates every rate error it is given, so a torque held through a steady rate error
would ramp up; the companion therefore carries a model of that integrator (``i``, zero at
offboard entry, clamped like the autopilot's) and solves for e with it: the rate PID inverted.
Its D term (on the measured rate) is left out.

Thrust: normalised = thrust_n / (hover thrust in N) x hover_norm, with hover_norm from the
autopilot's parameter and refined online by :class:`HoverThrustEstimate` (design notes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.config.vehicle import RotorParams

_AZIMUTHS_DEG = {"quad_x": (45.0, 135.0, 225.0, 315.0),
                 "hexa_x": (30.0, 90.0, 150.0, 210.0, 270.0, 330.0)}
_SPIN = {"quad_x": (1, -1, 1, -1), "hexa_x": (1, -1, 1, -1, 1, -1)}


def torque_authority_frd_nm(r: RotorParams) -> np.ndarray:
    """Largest torque per body axis (N m) with half the rotors at full thrust, half at zero:
    what a normalised torque of 1 means to an autopilot's allocator for this airframe."""
    az = np.radians(_AZIMUTHS_DEG[r.frame])
    L = r.arm_length_m
    tmax = r.max_thrust_per_rotor_n
    x, y = L * np.cos(az), L * np.sin(az)
    km_kf = r.torque_coeff_nm_per_rad2_s2 / r.thrust_coeff_n_per_rad2_s2
    rows = (-y, x, np.array(_SPIN[r.frame], dtype=float) * km_kf)
    return np.array([np.clip(row, 0.0, None).sum() * tmax for row in rows])


@dataclass(frozen=True, eq=False)
class RateLoopModel:
    """The autopilot's rate loop as the companion models it, per axis: P, I, the multiplier K,
    the integrator limit (normalised torque), the rate limit, and the airframe's torque
    authority (N m per unit normalised torque)."""

    p: np.ndarray  # (3,)
    i: np.ndarray
    k: np.ndarray
    int_limit: np.ndarray
    torque_authority_nm: np.ndarray
    rate_limit_rad_s: np.ndarray

    def rates_for_torque(self, rates_frd_rad_s: np.ndarray, torque_frd_nm: np.ndarray,
                         integ: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Rate setpoint (3,) for the wanted torque, and the autopilot integrator it leaves."""
        u = torque_frd_nm / (self.torque_authority_nm * self.k)  # wanted P e + i
        e = (u - integ) / self.p
        w_sp = np.clip(rates_frd_rad_s + e, -self.rate_limit_rad_s, self.rate_limit_rad_s)
        e = w_sp - rates_frd_rad_s
        integ = np.clip(integ + self.i * e * dt_s, -self.int_limit, self.int_limit)
        return w_sp, integ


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
