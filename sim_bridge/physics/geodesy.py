"""What the physics backends tell a firmware that wants a GPS and a barometer: the local NED
position as latitude / longitude / altitude about a home, and the ISA static pressure. The
companion never needs these (it flies in the local frame), so they live on the simulator's side."""

from __future__ import annotations

import math

import numpy as np

#: WGS-84 equatorial radius (m); the flat-earth conversions below are accurate to < 1 mm
#: within a few hundred metres of the origin, the scale of a bench or SITL flight.
EARTH_RADIUS_M = 6_378_137.0


def geodetic_from_ned(pos_ned_m: np.ndarray, origin_lat_deg: float, origin_lon_deg: float,
                      origin_alt_m: float) -> tuple[float, float, float]:
    """Local NED position (3,) m about an origin -> (lat deg, lon deg, alt m above MSL),
    flat-earth (tangent plane) approximation."""
    n, e, d = float(pos_ned_m[0]), float(pos_ned_m[1]), float(pos_ned_m[2])
    lat = origin_lat_deg + math.degrees(n / EARTH_RADIUS_M)
    lon = origin_lon_deg + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(origin_lat_deg))))
    return lat, lon, origin_alt_m - d


def isa_pressure_hpa(alt_msl_m: float) -> float:
    """International Standard Atmosphere static pressure (hPa) at an altitude (m, < 11 km)."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_msl_m) ** 5.25588
