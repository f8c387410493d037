"""External disturbances of the truth plant: timed, pure functions of time and state.

* :class:`StepForce` - a constant force at o (NED) from ``start_s`` (the paper's 3.75 N along
  +z at 15 s);
* :class:`PayloadGrasp` - a point mass picked up by the gripper at ``start_s`` (and released at
  ``end_s``): it changes the plant's mass and inertia, never the controller's model;
* :class:`WindGust` - a 1-cosine gust of wind velocity (NED) acting through linear rotor drag
  ``F = c (v_wind - v)``; linear drag is the usual first-order model of a multirotor's induced
  drag at low airspeed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepForce:
    force_ned_n: tuple[float, float, float]
    start_s: float
    end_s: float = math.inf

    def force(self, t_s: float) -> np.ndarray:
        return np.array(self.force_ned_n) if self.start_s <= t_s < self.end_s else np.zeros(3)


@dataclass(frozen=True)
class PayloadGrasp:
    mass_kg: float
    start_s: float
    end_s: float = math.inf

    def __post_init__(self):
        if not self.mass_kg > 0.0:
            raise ValueError(f"PayloadGrasp.mass_kg must be > 0, got {self.mass_kg}")

    def mass(self, t_s: float) -> float:
        return self.mass_kg if self.start_s <= t_s < self.end_s else 0.0


@dataclass(frozen=True)
class WindGust:
    peak_ned_m_s: tuple[float, float, float]
    start_s: float
    duration_s: float
    drag_n_per_m_s: float = 0.3  # chosen: ~0.3 N per m/s for a 0.55 m hexa (rotor drag)

    def wind(self, t_s: float) -> np.ndarray:
        if not self.start_s <= t_s < self.start_s + self.duration_s:
            return np.zeros(3)
        ph = 2.0 * math.pi * (t_s - self.start_s) / self.duration_s
        return 0.5 * (1.0 - math.cos(ph)) * np.array(self.peak_ned_m_s)


@dataclass(frozen=True)
class Disturbances:
    steps: tuple[StepForce, ...] = ()
    payloads: tuple[PayloadGrasp, ...] = ()
    gusts: tuple[WindGust, ...] = ()

    def force_ned_n(self, t_s: float, vel_ned_m_s: np.ndarray) -> np.ndarray:
        f = np.zeros(3)
        if not (self.steps or self.gusts):
            return f
        for s in self.steps:
            f = f + s.force(t_s)
        for g in self.gusts:
            w = g.wind(t_s)
            if w.any():
                f = f + g.drag_n_per_m_s * (w - vel_ned_m_s)
        return f

    def payload_kg(self, t_s: float) -> float:
        if not self.payloads:
            return 0.0
        return float(sum(p.mass(t_s) for p in self.payloads))
