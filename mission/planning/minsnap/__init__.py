"""Minimum-snap trajectories through fixed waypoints (Tang et al. 2022, eqs. 7-15), one concept per module:

- `closed_form`: the unconstrained problem of eqs. 10-14 (`min_snap`, `snap_cost`). The paper removes the
  equality constraints by the A^-1 b substitution of Richter et al. 2016 (eq. 13), which needs a dense solve; we use
  the equivalent optimality conditions of Wang et al. 2022 (MINCO, Thm. 2 for s = 4), one banded linear system whose
  cost is linear in the number of segments.
- `time_allocation`: segment times from speed, acceleration and jerk limits (`KinematicLimits`,
  `allocate_durations`, `scale_to_limits`) and uniform re-timing (`stretch_needed`, `stretch`).
- `corridor_qp`: eq. 15 generalised to 3D convex polytopes per segment, a sparse QP solved with OSQP
  (`corridor_min_snap`); containment holds for the whole curve through Bernstein control points.

All positions are in the frame of the waypoints (the planner uses local ENU metres), times in seconds.
"""

from mission.planning.minsnap.closed_form import DEGREE, min_snap, snap_cost
from mission.planning.minsnap.corridor_qp import (
    CorridorInfeasibleError,
    CorridorReport,
    control_points_m,
    corridor_min_snap,
)
from mission.planning.minsnap.time_allocation import (
    KinematicLimits,
    allocate_durations,
    peak_kinematics,
    scale_to_limits,
    stretch,
    stretch_needed,
    vertical_limits,
)

__all__ = [
    "DEGREE",
    "CorridorInfeasibleError",
    "CorridorReport",
    "KinematicLimits",
    "allocate_durations",
    "control_points_m",
    "corridor_min_snap",
    "min_snap",
    "peak_kinematics",
    "scale_to_limits",
    "snap_cost",
    "stretch",
    "stretch_needed",
    "vertical_limits",
]
