"""A GNSS receiver profile (``configs/gnss/*.yaml``) for the physics backend: its fix's noise,
rate and latency. PX4's fixes come from the backend (HIL_GPS, held back ``latency_s``);
ArduPilot's SITL simulates its own receiver from the backend's position, told the rate and lag
by its SIM_GPS1_* parameters (:func:`firmware_params`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from aerial_common.yamlio import Reader, load_yaml


@dataclass(frozen=True)
class GnssProfile:
    source: str
    position_noise_m: float  # 1 sigma per axis (the position channel's: baro altitude too)
    rate_hz: float
    latency_s: float


def load_gnss_profile(path: str | Path) -> GnssProfile:
    doc = load_yaml(path)
    r = Reader(doc)
    r.unknown_keys((), ("position_noise_m", "rate_hz", "latency_s"))
    return GnssProfile(str(path), r.number(("position_noise_m",), positive=True),
                       r.number(("rate_hz",), minimum=1.0, maximum=50.0),
                       r.number(("latency_s",), nonnegative=True, maximum=0.5))


def firmware_params(firmware: str, g: GnssProfile) -> str:
    """The firmware told of the receiver, as a pilot sets it up for this receiver: its delay and
    its noise (each at the parameter's own floor where the receiver is better); ArduPilot's SITL
    receiver given the rate and lag."""
    ms = round(1000 * g.latency_s)
    if firmware == "px4":
        return (f"EKF2_GPS_DELAY   {ms}    # ms: the receiver's latency ({g.source})\n"
                f"EKF2_GPS_P_NOISE {max(g.position_noise_m, 0.01):g}  # m; the parameter's floor is 0.01\n")
    return (f"SIM_GPS1_HZ      {g.rate_hz:g}    # Hz: SITL's receiver ({g.source})\n"
            f"SIM_GPS1_LAG_MS  {ms}    # ms: SITL's receiver's lag\n"
            f"GPS1_DELAY_MS    {ms}    # ms: EKF3 told the receiver's lag\n"
            f"GPS1_RATE_MS     {round(1000 / g.rate_hz)}    # ms between fixes\n")
