"""A mocap fix as the autopilot's external-vision input: MAVLink ``VISION_POSITION_ESTIMATE``.

Both firmwares read it (PX4 ``mavlink_receiver.cpp`` into ``vehicle_visual_odometry``, NED;
ArduPilot ``GCS_Common.cpp`` into ``AP_VisualOdom``). Position NED (m), Z-Y-X Euler (rad),
``usec`` the companion's clock when the frame arrived (PX4 maps it through TIMESYNC, ArduPilot
through its jitter correction; the lab's own latency is the firmware's delay parameter,
``EKF2_EV_DELAY`` / ``VISO_DELAY_MS``), the pose covariance's diagonal (the upper triangle of
the 6 x 6 matrix row by row: entries 0, 6, 11 are x, y, z, entries 15, 18, 20 roll, pitch,
yaw) and the reset counter, which moves when the pose jumped.
"""

from __future__ import annotations

import math

from companion.mocap.track import MocapFix

#: the diagonal's places in MAVLink's 21-entry upper-triangle pose covariance
COV_DIAGONAL = (0, 6, 11, 15, 18, 20)


def pose_covariance(position_std_m: float, rotation_std_rad: float) -> list[float]:
    cov = [0.0] * 21
    for i, k in enumerate(COV_DIAGONAL):
        cov[k] = (position_std_m if i < 3 else rotation_std_rad) ** 2
    return cov


def vision_fields(fix: MocapFix, reset_counter: int, covariance: list[float]) -> tuple:
    """``VISION_POSITION_ESTIMATE``'s fields for ``fix``, in the order of its ``*_encode``:
    for ``MavLink.send_fields`` (packed straight into a frame, 100 times a second)."""
    x, y, z = fix.pos_ned_m
    roll, pitch, yaw = fix.rpy_rad
    return int(fix.t_rx_s * 1e6), x, y, z, roll, pitch, yaw, covariance, reset_counter


def vision_sender(link, position_std_m: float, rotation_std_rad: float):
    """``send(fix, reset_counter)`` for :class:`~companion.mocap.service.MocapService`: each fix as
    ``VISION_POSITION_ESTIMATE`` on ``link`` (a :class:`~companion.link.mav.MavLink`), packed
    straight into its frame (``send_fields``), with the covariance of the lab's noise."""
    from companion.link.mav import mavlink

    cls = mavlink.MAVLink_vision_position_estimate_message
    cov = pose_covariance(position_std_m, rotation_std_rad)
    return lambda fix, rc: link.send_fields(cls, *vision_fields(fix, rc, cov))


def global_origin(mav, target_system: int, lat_deg: float, lon_deg: float, alt_m: float):
    """``SET_GPS_GLOBAL_ORIGIN``: where the lab is on Earth. ArduPilot's EKF3 needs an origin
    before it navigates on external vision alone (it has no GNSS to take one from)."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg) and math.isfinite(alt_m)):
        raise ValueError("the lab's origin must be finite")
    return mav.set_gps_global_origin_encode(target_system, int(round(lat_deg * 1e7)), int(round(lon_deg * 1e7)),
                                            int(round(alt_m * 1000)))
