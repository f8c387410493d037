"""The firmware's own flight log, as named signals on the autopilot's boot clock.

Every PX4 and ArduPilot user reads the firmware's log first (PX4 ULog, ArduPilot dataflash
``.BIN``). The readers (:mod:`.ulog`, :mod:`.dataflash`) turn each into one :class:`FirmwareLog`
of the same named signals, so the report and the MCAP export do not care which firmware flew:

======================  =========================================================  ======
signal                  meaning                                                    unit
======================  =========================================================  ======
``rpy_rad``             the firmware's attitude estimate, roll / pitch / yaw       rad
``rate_sp_frd_rad_s``   the rate loop's setpoint, body FRD                         rad/s
``rate_frd_rad_s``      the rate loop's measured (filtered) body rate              rad/s
``torque_sp_norm``      the rate loop's output, normalised torque (the mixer's in) 1
``thrust_sp_norm``      the collective thrust the mixer was given                  1
``motor_norm``          each motor's output, 0 (min) .. 1 (max)                    1
``unallocated_norm``    torque the mixer could not give (PX4 only)                 1
``innov_vel_ned_m_s``   GNSS velocity innovation N / E / D                         m/s
``innov_pos_ned_m``     GNSS position innovation N / E / D                         m
======================  =========================================================  ======

A log that lacks a signal (a logging profile that leaves a topic out) simply has no entry for
it; :meth:`FirmwareLog.get` names the missing signal and the topics it was looked for in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class FirmwareLogError(ValueError):
    """A firmware log that cannot be read, or lacks what was asked of it; the message names
    the file and the signal or topic."""


@dataclass(frozen=True, eq=False)
class Signal:
    """One signal: ``t_boot_s`` (n,) the autopilot's boot clock, s, increasing; ``values``
    (n, k); ``unit``; ``source``: the firmware's topic or message and fields it came from."""

    t_boot_s: np.ndarray
    values: np.ndarray
    unit: str
    source: str
    labels: tuple[str, ...] = ()  # one per column, e.g. ("roll", "pitch", "yaw")

    def __post_init__(self):
        t, v = np.asarray(self.t_boot_s, dtype=float), np.asarray(self.values, dtype=float)
        if v.ndim == 1:
            v = v[:, None]
        if t.ndim != 1 or v.shape[0] != t.shape[0]:
            raise FirmwareLogError(f"{self.source}: {t.shape[0]} stamps for {v.shape[0]} rows")
        if t.size > 1 and not np.all(np.diff(t) >= 0.0):
            order = np.argsort(t, kind="stable")
            t, v = t[order], v[order]
        object.__setattr__(self, "t_boot_s", t)
        object.__setattr__(self, "values", v)

    @property
    def rate_hz(self) -> float:
        """Median sample rate (0 for fewer than two samples)."""
        if self.t_boot_s.size < 2:
            return 0.0
        dt = float(np.median(np.diff(self.t_boot_s)))
        return 1.0 / dt if dt > 0 else 0.0

    def at(self, t_boot_s: np.ndarray) -> np.ndarray:
        """Linear interpolation at ``t_boot_s`` (m,) -> (m, k); NaN outside the signal's span."""
        t = np.asarray(t_boot_s, dtype=float)
        out = np.empty((t.size, self.values.shape[1]))
        for j in range(self.values.shape[1]):
            out[:, j] = np.interp(t, self.t_boot_s, self.values[:, j], left=np.nan, right=np.nan)
        return out


@dataclass(frozen=True, eq=False)
class FirmwareLog:
    """A firmware log read into named :class:`Signal` s. ``firmware``: ``"px4"`` or
    ``"ardupilot"``; ``version``: what the log says of the build; ``params``: the parameter
    values it recorded (name -> value)."""

    path: Path
    firmware: str
    version: str
    signals: dict[str, Signal]
    params: dict[str, float] = field(default_factory=dict)
    looked_for: dict[str, str] = field(default_factory=dict)  # signal -> where it was looked for

    def has(self, name: str) -> bool:
        return name in self.signals

    def get(self, name: str) -> Signal:
        if name not in self.signals:
            where = self.looked_for.get(name, "no reader fills it")
            raise FirmwareLogError(f"{self.path}: no {name} in this {self.firmware} log (looked for {where})")
        return self.signals[name]
