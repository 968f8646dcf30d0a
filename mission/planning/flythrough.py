"""Capture on the move (``planning.capture: fly_through``): the inspection's legs joined in motion at the viewpoints.

Each viewpoint is passed, not stopped at: at a velocity along the bisector of the corrected path's directions into
and out of it, as fast as the camera allows without blur (``CaptureBounds.pass_speed_m_s``, mission/planning/
camera.py), with zero acceleration and jerk, so the speed and heading are steady through the exposure. A bend of
more than 180 degrees less a little (a path that turns back) has no such direction: the viewpoint is a stop there.

Every leg is the corridor QP (eq. 15, mission/planning/minsnap/corridor_qp.py) with those end velocities as
waypoint velocity constraints. A velocity at a joint fixes three control points on each side of it, which the QP no
longer moves, so the speed is also capped where the corridor box would not hold them (``CORRIDOR_SHARE`` of the
room along the ray, for legs up to ``RETIME_ROOM`` times as long). A leg with moving ends stretched in time is no
longer the minimum-snap leg of its stretched durations (its end speeds would drop), so its durations are found by
re-solving: the duration scale is iterated on the limit that binds (``stretch_needed``) until its peak sits within
``TIMING_TOLERANCE`` under the limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavshared.errors import MissionError
from mission.planning.corridor import CorridorBox
from mission.planning.minsnap import (
    DEGREE,
    CorridorInfeasibleError,
    CorridorReport,
    KinematicLimits,
    corridor_min_snap,
    stretch_needed,
)
from mission.planning.trajectory import PiecewisePolynomial

#: the share of the corridor's room along the pass direction that the fixed control points may use
CORRIDOR_SHARE = 0.9
#: the velocities' control points stay in the corridor for legs up to this many times as long: the re-timing to an
#: autopilot's own limits (mission/planning/retime.py) solves a leg again at longer times with the same velocities
RETIME_ROOM = 1.5
#: a leg's binding peak ends within this share under its limit
TIMING_TOLERANCE = 0.03
#: the limits a leg is timed to, as scale_to_limits keeps them: 1 % under
_LIMIT_MARGIN = 0.99
_MAX_TIMING_STEPS = 12
_MAX_ROUNDS = 6
#: directions into and out of a viewpoint closer than this to opposite (|u_in + u_out|): a stop
_TURN_BACK = 0.05


@dataclass(frozen=True)
class PassLeg:
    """One leg of a fly-through: its trajectory, its corridor report and its end velocities (ENU m/s)."""

    trajectory: PiecewisePolynomial
    report: CorridorReport
    start_velocity_enu_m_s: NDArray[np.float64]
    end_velocity_enu_m_s: NDArray[np.float64]


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else np.zeros(3)


def ray_room_m(box: CorridorBox, point_enu_m: NDArray[np.float64], direction: NDArray[np.float64]) -> float:
    """How far from ``point_enu_m`` (inside ``box``) along the unit ``direction`` the box reaches."""
    a, b = box.halfspaces()
    rate = a @ direction
    slack = b - a @ point_enu_m
    out = rate > 1e-12
    return float(np.min(np.maximum(slack[out], 0.0) / rate[out])) if out.any() else float("inf")


def pass_velocities(
    paths: list[NDArray[np.float64]],
    corridors: list[list[CorridorBox]],
    durations: list[NDArray[np.float64]],
    speed_m_s: float,
    stops: set[int],
) -> NDArray[np.float64]:
    """(V, 3) the velocity at each viewpoint (the joint after leg k, k < V), see the module docstring; viewpoints
    in ``stops`` (and those the path turns back at) get zero."""
    out = np.zeros((len(paths) - 1, 3))
    for k in range(len(paths) - 1):
        wp = paths[k][-1]
        u_in, u_out = _unit(wp - paths[k][-2]), _unit(paths[k + 1][1] - wp)
        bisector = u_in + u_out
        if k in stops or np.linalg.norm(bisector) < _TURN_BACK:
            continue
        d = _unit(bisector)
        # the farthest fixed control point is 3 v T / 7 from the joint, T the adjacent segment's duration
        # (with the room for a re-timing RETIME_ROOM times as long: mission/planning/retime.py keeps the velocities)
        room_in = ray_room_m(corridors[k][-1], wp, -d) / (3 * RETIME_ROOM * durations[k][-1] / DEGREE)
        room_out = ray_room_m(corridors[k + 1][0], wp, d) / (3 * RETIME_ROOM * durations[k + 1][0] / DEGREE)
        out[k] = d * min(speed_m_s, CORRIDOR_SHARE * room_in, CORRIDOR_SHARE * room_out)
    return out


def _solve(
    path: NDArray[np.float64],
    durations: NDArray[np.float64],
    boxes: list[CorridorBox],
    v0: NDArray[np.float64],
    v1: NDArray[np.float64],
) -> tuple[PiecewisePolynomial, CorridorReport]:
    """The corridor QP with end velocities, continuous through snap, else through jerk (as the hover legs)."""
    halfspaces = [b.halfspaces() for b in boxes]
    try:
        return corridor_min_snap(path, durations, halfspaces, 4, end_velocities_m_s=(v0, v1))
    except CorridorInfeasibleError:
        return corridor_min_snap(path, durations, halfspaces, 3, end_velocities_m_s=(v0, v1))


def timed_leg(
    path: NDArray[np.float64],
    durations: NDArray[np.float64],
    boxes: list[CorridorBox],
    v0: NDArray[np.float64],
    v1: NDArray[np.float64],
    limits: KinematicLimits,
) -> tuple[PiecewisePolynomial, CorridorReport] | None:
    """The leg through ``path`` with end velocities v0, v1 at the shortest duration scale (of ``durations``) whose
    peaks meet ``limits`` (within ``TIMING_TOLERANCE``) and whose control points stay in the corridor; None if no
    step found one."""
    lim = limits.scaled(_LIMIT_MARGIN)
    scale, best = 1.0, None
    for _ in range(_MAX_TIMING_STEPS):
        try:
            traj, report = _solve(path, durations * scale, boxes, v0, v1)
        except CorridorInfeasibleError:
            traj, report = None, None
        k = stretch_needed(traj, lim)[0] if traj is not None else 2.0
        if traj is not None and report is not None and report.contained and k <= 1.0:
            if best is None or traj.duration_s < best[0].duration_s:
                best = (traj, report)
            if k >= 1.0 - TIMING_TOLERANCE:
                break
        scale *= min(max(k, 0.5), 2.0) if k > 0 else 1.0
        if traj is not None and report is not None and not report.contained and k <= 1.0:
            break  # longer would not help: the end velocities' control points are outside the corridor
    return best


def fly_through_legs(
    paths: list[NDArray[np.float64]],
    corridors: list[list[CorridorBox]],
    durations: list[NDArray[np.float64]],
    speed_m_s: float,
    limits: KinematicLimits,
    names: list[str],
) -> list[PassLeg]:
    """Every leg of the inspection flown through its viewpoints (see the module docstring). ``durations``: each
    leg's rest-to-rest allocation, the first guess; ``names``: the stops' names, for the error. A viewpoint whose
    legs cannot be timed with its velocity becomes a stop, and its neighbours are solved again."""
    stops: set[int] = set()
    durs = [np.asarray(d, dtype=float) for d in durations]
    for _ in range(_MAX_ROUNDS):
        vel = pass_velocities(paths, corridors, durs, speed_m_s, stops)
        ends = np.vstack([np.zeros(3), vel, np.zeros(3)])
        legs: list[PassLeg | None] = []
        for k, (path, boxes) in enumerate(zip(paths, corridors)):
            got = timed_leg(path, durs[k], boxes, ends[k], ends[k + 1], limits)
            legs.append(None if got is None else PassLeg(got[0], got[1], ends[k], ends[k + 1]))
        failed = [k for k, leg in enumerate(legs) if leg is None]
        if not failed:  # a leg is kept only when contained: its velocities' control points are in its corridor
            return [leg for leg in legs if leg is not None]
        for k in failed:
            ends_k = {j for j in (k - 1, k) if 0 <= j < len(vel)} - stops
            if not ends_k:
                raise MissionError(f"fly_through: leg {names[k]}->{names[k + 1]}: no timing keeps it in its corridor")
            stops.update(ends_k)
        durs = [leg.trajectory.durations_s if leg is not None else durs[k] for k, leg in enumerate(legs)]
    raise MissionError("fly_through: the legs' timings did not settle; fly this crane with planning.capture: hover")
