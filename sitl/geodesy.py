"""Geodetic <-> local NED about the vehicle's fixed origin (the initial home on the ground): a fast tangent-plane map
for the 50 Hz telemetry and pymap3d's exact conversion for everything else."""

from __future__ import annotations

import math

import numpy as np
import pymap3d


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

    def ned_to_geodetic(self, ned) -> tuple[float, float, float]:
        n, e, d = float(ned[0]), float(ned[1]), float(ned[2])
        k = 1.0 / (1.0 - d / 6.371e6)  # higher up, a metre spans a smaller angle
        # a straight east line on the tangent plane leaves the parallel towards the equator: e^2 tan(lat0) / 2R
        lat = self.lat0_deg + (n - e * e * self._tan_lat0_2r) * self._deg_per_m_n * k
        # meridians converge: scale the east step with cos(lat0)/cos(lat)
        lon = self.lon0_deg + e * self._deg_per_m_e * k * self._cos_lat0 / math.cos(math.radians(lat))
        return lat, lon, self.alt0_m - d + (n * n + e * e) * self._inv_2r_m

    def ned_to_geodetic_exact(self, ned) -> tuple[float, float, float]:
        lat, lon, alt = pymap3d.ned2geodetic(
            float(ned[0]), float(ned[1]), float(ned[2]), self.lat0_deg, self.lon0_deg, self.alt0_m
        )
        return float(lat), float(lon), float(alt)

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_amsl_m, self.lat0_deg, self.lon0_deg, self.alt0_m)
        return np.array([float(n), float(e), float(d)])
