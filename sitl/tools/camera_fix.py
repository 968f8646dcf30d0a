"""The vehicle's position and attitude as a camera last heard them (GLOBAL_POSITION_INT, ATTITUDE), carried forward on
the vehicle's velocity to the capture moment: the geotag of an image."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleFix:
    """The vehicle's estimate as last received: GLOBAL_POSITION_INT and the attitude (w, x, y, z, NED)."""

    time_boot_ms: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    rel_alt_m: float
    quat_wxyz: tuple[float, float, float, float]


@dataclass(frozen=True)
class Image:
    """One image taken: its index, where the vehicle was (the geotag), its file URL."""

    index: int
    fix: VehicleFix
    file_url: str


def euler_to_quat_wxyz(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles (ATTITUDE) -> quaternion w, x, y, z (the same rotation as ATTITUDE_QUATERNION)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


#: the longest a geotag is carried forward on the vehicle's velocity (older: the last position as it is)
MAX_PROPAGATION_S = 0.5


EARTH_RADIUS_M = 6_378_137.0


def propagate_fix(fix: VehicleFix, vel_ned_m_s: tuple[float, float, float], t_ms: int) -> VehicleFix:
    """The fix carried from its own time to the vehicle time ``t_ms`` (the newest telemetry time: the capture moment)
    on GLOBAL_POSITION_INT's NED velocity. PX4's onboard link sends GLOBAL_POSITION_INT at ~7 Hz of vehicle time
    while ATTITUDE comes at ~14 Hz, so the newest position can be 0.1-0.2 s older than the capture; at the 0.7 m/s
    a vehicle can still have at a hover's end that is 0.1 m. Propagation is capped at MAX_PROPAGATION_S."""
    dt = (int(t_ms) - fix.time_boot_ms) / 1000.0
    if not 0.0 < dt <= MAX_PROPAGATION_S:
        return fix
    vn, ve, vd = vel_ned_m_s
    dlat = math.degrees(vn * dt / EARTH_RADIUS_M)
    dlon = math.degrees(ve * dt / (EARTH_RADIUS_M * math.cos(math.radians(fix.lat_deg))))
    return VehicleFix(
        int(t_ms),
        fix.lat_deg + dlat,
        fix.lon_deg + dlon,
        fix.alt_amsl_m - vd * dt,
        fix.rel_alt_m - vd * dt,
        fix.quat_wxyz,
    )
