"""Frame conversions both the mission and the vehicle use: local ENU <-> local NED, yaw in each, WGS84 <-> local.

The crane frame -> ENU is the mission's (``mission/crane_frame.py``).
- *ENU* (planning frame): east, north, up, metres, about the crane's geodetic origin (``site``).
- *NED* (MAVLink local frames, MAV_FRAME_LOCAL_NED): north, east, down, metres.
- *WGS84* (mission items): latitude/longitude in degrees, altitude in metres (AMSL, or relative to home).
Geodesy goes through pymap3d; the vehicle's telemetry rate takes the tangent-plane map its coefficients give
(``LocalTangentPlane``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pymap3d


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
    """Wrap angles to (-pi, pi], as ArduPilot's ``wrap_PI`` (AP_Math/AP_Math.cpp); a float stays a float, without
    numpy's per-call cost, for the vehicle's control loops."""
    if isinstance(angle_rad, float | int):
        return math.pi - (math.pi - angle_rad) % (2.0 * math.pi)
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


class LocalTangentPlane:
    """WGS84 latitude, longitude, altitude AMSL <-> north, east, down metres about ``(lat0_deg, lon0_deg, alt0_m)``."""

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_m: float):
        """Local tangent-plane coefficients at the origin, taken from pymap3d by central differences.

        pymap3d's exact ned2geodetic costs ~0.4 ms (iterative ecef2geodetic), too slow for 50 Hz
        GLOBAL_POSITION_INT at 10x+ speed-up. The tangent-plane map with altitude scaling, meridian convergence and
        the curvature drop (n^2+e^2)/(2R) agrees with pymap3d to < 1 cm within 2 km of home
        (tests/test_sitl_endpoint.py checks it)."""
        self.lat0_deg, self.lon0_deg, self.alt0_m = lat0_deg, lon0_deg, alt0_m
        lat0, lon0, h0 = lat0_deg, lon0_deg, alt0_m
        step = 100.0
        la_n, _, _ = pymap3d.ned2geodetic(step, 0.0, 0.0, lat0, lon0, h0)
        la_s, _, _ = pymap3d.ned2geodetic(-step, 0.0, 0.0, lat0, lon0, h0)
        _, lo_e, _ = pymap3d.ned2geodetic(0.0, step, 0.0, lat0, lon0, h0)
        _, lo_w, _ = pymap3d.ned2geodetic(0.0, -step, 0.0, lat0, lon0, h0)
        self._deg_per_m_n = float(la_n - la_s) / (2 * step)
        self._deg_per_m_e = float(lo_e - lo_w) / (2 * step)
        _, _, h_n = pymap3d.ned2geodetic(1000.0, 0.0, 0.0, lat0, lon0, h0)
        self._inv_2r_m = float(h_n - h0) / 1000.0**2  # negative: the surface falls away
        self._cos_lat0 = math.cos(math.radians(lat0))
        self._tan_lat0_2r = math.tan(math.radians(lat0)) / (2.0 * 6.371e6)

    def ned_to_geodetic(self, ned: Sequence[float] | npt.NDArray[np.float64]) -> tuple[float, float, float]:
        n, e, d = float(ned[0]), float(ned[1]), float(ned[2])
        k = 1.0 / (1.0 - d / 6.371e6)  # higher up, a metre spans a smaller angle
        # a straight east line on the tangent plane leaves the parallel towards the equator: e^2 tan(lat0) / 2R
        lat = self.lat0_deg + (n - e * e * self._tan_lat0_2r) * self._deg_per_m_n * k
        # meridians converge: scale the east step with cos(lat0)/cos(lat)
        lon = self.lon0_deg + e * self._deg_per_m_e * k * self._cos_lat0 / math.cos(math.radians(lat))
        return lat, lon, self.alt0_m - d + (n * n + e * e) * self._inv_2r_m

    def ned_to_geodetic_exact(self, ned: Sequence[float] | npt.NDArray[np.float64]) -> tuple[float, float, float]:
        lat, lon, alt = pymap3d.ned2geodetic(
            float(ned[0]), float(ned[1]), float(ned[2]), self.lat0_deg, self.lon0_deg, self.alt0_m
        )
        return float(lat), float(lon), float(alt)

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_amsl_m, self.lat0_deg, self.lon0_deg, self.alt0_m)
        return np.array([float(n), float(e), float(d)])
