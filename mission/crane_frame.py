"""The crane frame -> local ENU: x along the boom, y to the boom's left, z up, origin at the portal centre on rail level.

The ENU, NED and WGS84 conversions both the mission and the vehicle use live in ``mavshared/frames.py``.
"""

from __future__ import annotations

import numpy as np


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
