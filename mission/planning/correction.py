"""Trajectory correction at the corners of the pruned A* path (paper Sec. 3.3.1, Fig. 5).

At each turn B between A and C the corner is replaced by E on AB and F on BC with |EB| = |BF| = d, so
A -> B -> C becomes A -> E -> F -> C. The cut d is the largest value that
- is at most ``max_cut_m`` and 45 % of either neighbouring segment (so consecutive cuts never overlap),
- keeps the cut within ``max_offset_m`` of the corner's two segments: EF's midpoint lies (d/2) sin(angle ABC)
  from line AB, the largest distance of the cut from the original path, and
- keeps EF collision-free (certified clearance >= ``margin_m``); d is halved until it is.
The stops (viewpoints) at the ends of each leg are never cut: the UAV must reach them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mission.planning.scene import CraneScene, segment_clearance_lower_bound

_MIN_CUT_M = 0.05


def correct_corners(
    scene: CraneScene, path_enu_m: NDArray[np.float64], margin_m: float, max_cut_m: float, max_offset_m: float
) -> NDArray[np.float64]:
    """The corrected polyline (P', 3) of one leg: interior corners replaced by E, F pairs."""
    pts = np.asarray(path_enu_m, dtype=float)
    if len(pts) < 3:
        return pts.copy()
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        a, b, c = pts[k - 1], pts[k], pts[k + 1]
        ba, bc = a - b, c - b
        la, lc = np.linalg.norm(ba), np.linalg.norm(bc)
        cos_abc = float(np.clip(ba @ bc / (la * lc), -1.0, 1.0))
        sin_abc = np.sqrt(1.0 - cos_abc**2)
        if sin_abc < 1e-6:  # straight through B (or a reversal): nothing to cut
            out.append(b)
            continue
        d = min(max_cut_m, 0.45 * la, 0.45 * lc, 2.0 * max_offset_m / sin_abc)
        while d >= _MIN_CUT_M:
            e, f = b + d * ba / la, b + d * bc / lc
            if segment_clearance_lower_bound(scene, e, f, step_m=0.05)[0] >= margin_m:
                out.extend([e, f])
                break
            d /= 2
        else:
            out.append(b)
    out.append(pts[-1])
    return np.array(out)
