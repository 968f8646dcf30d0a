"""Distances from points to polylines, vectorised: the plan's deviation (mission/planning/metrics.py) and a fence
polygon's edge (mavshared/fence.py) are both this."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def point_to_polyline_distance(
    points_m: ArrayLike, polyline_m: NDArray[np.float64], pairs_per_chunk: int = 1 << 16
) -> NDArray[np.float64]:
    """Distance (M,) from each point to the nearest point of the polyline (K+1 vertices). Vectorised over blocks of
    points sized so that a block holds about ``pairs_per_chunk`` point-segment pairs (~0.5 MB per temporary array, so
    the dozen temporaries stay in the CPU's cache: 4-5 times faster than 8 MB blocks on a plan's 20,000 samples); a
    12,000-sample flight against a 4,000-vertex trajectory would otherwise take gigabytes."""
    p = np.asarray(points_m, dtype=float)
    a, b = polyline_m[:-1], polyline_m[1:]
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    out = np.empty(len(p))
    chunk = max(1, pairs_per_chunk // max(len(a), 1))
    for i in range(0, len(p), chunk):
        # one (M, K) array per coordinate, not (M, K, D): contiguous in the segment axis the minimum runs over
        rel = [p[i : i + chunk, j, None] - a[None, :, j] for j in range(p.shape[1])]
        t = np.clip(sum(r * ab[:, j] for j, r in enumerate(rel)) / denom, 0.0, 1.0)
        d2 = sum((r - t * ab[:, j]) ** 2 for j, r in enumerate(rel))
        out[i : i + chunk] = np.sqrt(np.min(d2, axis=1))
    return out
