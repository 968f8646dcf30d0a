"""Flight corridor (paper eq. 15, in 3D): an oriented box around each segment of the corrected path.

Each box is aligned with its segment, reaches ``w`` beyond both ends and ``w`` to each side (the paper's
X_min..X_max / Y_min..Y_max frame, turned with the segment and extended to the vertical). It is shrunk until it
is collision-free: every point of the box lies within sqrt(3) w of the segment, so with the segment's certified
clearance c the box keeps c - sqrt(3) w >= margin; w = min(half_width, (c - margin) / sqrt(3)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mission.planning.scene import CraneScene, segment_clearance_lower_bound

_MIN_HALF_WIDTH_M = 0.02


@dataclass(frozen=True)
class CorridorBox:
    center_enu_m: NDArray[np.float64]  # (3,)
    axes_enu: NDArray[np.float64]  # (3, 3) rows: along the segment, and two perpendiculars
    half_extent_m: NDArray[np.float64]  # (3,)

    def halfspaces(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(A (6, 3), b (6,)) with A p <= b exactly inside the box."""
        a = np.vstack([self.axes_enu, -self.axes_enu])
        b = np.concatenate([self.axes_enu @ self.center_enu_m, -(self.axes_enu @ self.center_enu_m)])
        return a, b + np.concatenate([self.half_extent_m, self.half_extent_m])

    def corners_enu_m(self) -> NDArray[np.float64]:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        corners: NDArray[np.float64] = self.center_enu_m + (signs * self.half_extent_m) @ self.axes_enu
        return corners


def _frame(direction: NDArray[np.float64]) -> NDArray[np.float64]:
    u = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(helper, u)
    v /= np.linalg.norm(v)
    return np.vstack([u, v, np.cross(u, v)])


def build_corridor(
    scene: CraneScene, path_enu_m: NDArray[np.float64], half_width_m: float, margin_m: float
) -> list[CorridorBox]:
    """One collision-free box per segment of the polyline ``path_enu_m`` (P, 3)."""
    pts = np.asarray(path_enu_m, dtype=float)
    a, b = pts[:-1], pts[1:]
    clearance = segment_clearance_lower_bound(scene, a, b, step_m=0.05)
    widths = np.clip((clearance - margin_m) / np.sqrt(3), _MIN_HALF_WIDTH_M, half_width_m)
    return [segment_box(p, q, w) for p, q, w in zip(a, b, widths)]


def segment_box(
    p0_m: NDArray[np.float64], p1_m: NDArray[np.float64], half_width_m: float, end_margin_m: float | None = None
) -> CorridorBox:
    """The box aligned with p0 -> p1: ``half_width_m`` to each side, ``end_margin_m`` (default the half-width)
    beyond both ends."""
    p0, p1 = np.asarray(p0_m, dtype=float), np.asarray(p1_m, dtype=float)
    end = half_width_m if end_margin_m is None else end_margin_m
    length = np.linalg.norm(p1 - p0)
    return CorridorBox((p0 + p1) / 2, _frame(p1 - p0), np.array([length / 2 + end, half_width_m, half_width_m]))
