"""Frame conversions, all in one place: crane frame -> local ENU -> local NED, and local ENU <-> WGS84.

- *Crane frame*: x along the boom, y to the boom's left, z up, origin at the portal centre on rail level.
- *ENU* (planning frame): east, north, up, metres, about the crane's geodetic origin (``site``).
- *NED* (MAVLink local frames, MAV_FRAME_LOCAL_NED): north, east, down, metres.
- *WGS84* (mission items): latitude/longitude in degrees, altitude in metres (AMSL, or relative to home).
Geodesy goes through pymap3d, not hand-rolled formulas.
"""

from __future__ import annotations

import numpy as np
import pymap3d


def crane_to_enu_rotation(heading_deg: float) -> np.ndarray:
    """Rotation matrix R (3x3) with p_enu = R @ p_crane, for a crane whose +x (boom) has compass heading
    ``heading_deg`` (clockwise from north). The crane's +y (left of the boom) is 90 deg counter-clockwise of it."""
    h = np.radians(heading_deg)
    x_axis = np.array([np.sin(h), np.cos(h), 0.0])  # east, north components of the heading
    y_axis = np.array([-np.cos(h), np.sin(h), 0.0])  # 90 deg to the left, seen from above
    return np.column_stack([x_axis, y_axis, [0.0, 0.0, 1.0]])


def crane_to_enu(points_crane_m: np.ndarray, heading_deg: float) -> np.ndarray:
    """Positions (..., 3) in the crane frame to local ENU (the crane frame's origin is the ENU origin)."""
    return np.asarray(points_crane_m, dtype=float) @ crane_to_enu_rotation(heading_deg).T


def enu_to_ned(vec_enu: np.ndarray) -> np.ndarray:
    """ENU (..., 3) to NED (..., 3): swap east/north, negate up. Works for positions, velocities, accelerations."""
    v = np.asarray(vec_enu, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(vec_ned: np.ndarray) -> np.ndarray:
    """NED (..., 3) to ENU (..., 3); the same swap is its own inverse up to the sign of the vertical."""
    v = np.asarray(vec_ned, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def yaw_enu_to_ned(yaw_enu_rad: np.ndarray | float) -> np.ndarray | float:
    """ENU yaw (0 = east, counter-clockwise positive) to NED yaw (0 = north, clockwise positive), wrapped to (-pi, pi]."""
    return wrap_pi(np.pi / 2 - np.asarray(yaw_enu_rad))


def yaw_ned_to_enu(yaw_ned_rad: np.ndarray | float) -> np.ndarray | float:
    """NED yaw to ENU yaw; the map is an involution (pi/2 - yaw)."""
    return wrap_pi(np.pi / 2 - np.asarray(yaw_ned_rad))


def wrap_pi(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(angle_rad, dtype=float)
    wrapped = np.pi - np.mod(np.pi - a, 2 * np.pi)
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def enu_to_geodetic(points_enu_m: np.ndarray, lat0_deg: float, lon0_deg: float, alt0_m: float) -> np.ndarray:
    """Local ENU (..., 3) about (lat0, lon0, alt0 AMSL on WGS84) to (..., 3) of latitude deg, longitude deg, altitude m."""
    p = np.asarray(points_enu_m, dtype=float)
    lat, lon, alt = pymap3d.enu2geodetic(p[..., 0], p[..., 1], p[..., 2], lat0_deg, lon0_deg, alt0_m)
    return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)], axis=-1)


def geodetic_to_enu(lla: np.ndarray, lat0_deg: float, lon0_deg: float, alt0_m: float) -> np.ndarray:
    """(..., 3) latitude deg, longitude deg, altitude m (WGS84) to local ENU metres about (lat0, lon0, alt0)."""
    g = np.asarray(lla, dtype=float)
    e, n, u = pymap3d.geodetic2enu(g[..., 0], g[..., 1], g[..., 2], lat0_deg, lon0_deg, alt0_m)
    return np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1)
