"""The firmware's log against the companion's: the offset between their clocks, measured.

Both logs should be on the autopilot's boot clock (the companion stamps its rows with the
``time_boot_ms`` / ``time_usec`` of the MAVLink state it flew on), so the offset should be a few
milliseconds: the firmware's own logging and telemetry latency. It is measured, not assumed:
the companion's roll and pitch (what the firmware sent it) against the firmware's logged
attitude, the offset that minimises their RMS difference over a +-``search_s`` window, found on
a 1 ms grid. A flight whose attitude hardly moved cannot pin the offset: the result says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.fwlog.types import FirmwareLog


@dataclass(frozen=True)
class ClockAlignment:
    """``offset_s``: add it to a firmware stamp to get the companion's clock (t_ap_s).
    ``rms_rad``: the roll / pitch RMS difference at that offset; ``rms_at_zero_rad``: the same at
    no offset; ``determined``: False where the attitude moved too little to pin the offset
    (then ``offset_s`` is 0 and ``reason`` says why)."""

    offset_s: float
    rms_rad: float
    rms_at_zero_rad: float
    samples: int
    determined: bool
    reason: str = ""

    def as_dict(self) -> dict:
        return {"offset_ms": round(self.offset_s * 1e3, 1), "rms_mrad": round(self.rms_rad * 1e3, 3),
                "rms_at_zero_mrad": round(self.rms_at_zero_rad * 1e3, 3), "samples": self.samples,
                "determined": self.determined, "reason": self.reason}


def align_clocks(t_ap_s: np.ndarray, roll_rad: np.ndarray, pitch_rad: np.ndarray, log: FirmwareLog,
                 search_s: float = 0.5, step_s: float = 0.001) -> ClockAlignment:
    """Offset of ``log``'s clock against the companion's rows (t_ap_s (n,), roll, pitch (n,))."""
    if not log.has("rpy_rad"):
        return ClockAlignment(0.0, float("nan"), float("nan"), 0, False, "the firmware log has no attitude")
    att = log.get("rpy_rad")
    t = np.asarray(t_ap_s, dtype=float)
    comp = np.stack((np.asarray(roll_rad, dtype=float), np.asarray(pitch_rad, dtype=float)), axis=1)
    # the firmware's samples inside the companion's span, away from its ends by the search window
    m = (att.t_boot_s > t[0] + search_s) & (att.t_boot_s < t[-1] - search_s)
    tf, vf = att.t_boot_s[m], att.values[m, :2]
    if tf.size < 20:
        return ClockAlignment(0.0, float("nan"), float("nan"), int(tf.size), False,
                              f"{tf.size} firmware attitude samples inside the companion's log")
    if float(np.std(vf, axis=0).max()) < 2e-3:
        return ClockAlignment(0.0, float("nan"), float("nan"), int(tf.size), False,
                              "the attitude moved less than 2 mrad: nothing to align on")

    def rms(off: float) -> float:
        c = np.stack([np.interp(tf + off, t, comp[:, j]) for j in range(2)], axis=1)
        return float(np.sqrt(np.mean((c - vf) ** 2)))

    offs = np.arange(-search_s, search_s + step_s / 2, step_s)
    r = np.array([rms(o) for o in offs])
    k = int(np.argmin(r))
    if float(r.max() - r.min()) < 0.01 * float(r.min()):
        return ClockAlignment(0.0, float(r[k]), rms(0.0), int(tf.size), False,
                              "the difference does not depend on the offset (the companion's attitude is flat)")
    at_edge = k in (0, offs.size - 1)
    return ClockAlignment(float(offs[k]), float(r[k]), rms(0.0), int(tf.size), not at_edge,
                          f"the best offset is at the edge of +-{search_s} s" if at_edge else "")
