"""Re-timing a plan to a vehicle's own limits, leg by leg (pure functions).

The inspection trajectory (``plan.after``) is a chain of rest-to-rest minimum-snap legs between consecutive stops
(take-off point, viewpoints, take-off point), joined by hovers of ``planning.hold_s`` at the viewpoints. Every leg
starts and ends at rest, so each one can be stretched in time by its own factor k >= 1 without touching its
neighbours: durations x k, velocity / k, acceleration / k^2, jerk / k^3, the same curve in space (so the corridor
containment and the clearances of the plan still hold), and a uniformly stretched minimum-snap leg is the
minimum-snap leg of the stretched durations (``minsnap.stretch``). Only the legs whose peaks exceed a limit get
slower, by just enough (the limits passed in already carry the caller's margin); the hovers keep their length and
the viewpoint times move with the legs before them. A plan flown through its viewpoints (no hovers, legs joined in
motion) is stretched as a whole, by one factor.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.planning.flythrough import timed_leg
from mission.planning.minsnap import KinematicLimits, peak_kinematics, stretch, stretch_needed, vertical_limits
from mission.planning.pipeline import Plan, concatenate
from mission.planning.trajectory import PiecewisePolynomial


@dataclass(frozen=True)
class LegTiming:
    """One leg of the re-timed plan: its name (``start->L9``), the stretch factor (1 = unchanged), the limit that
    needed it (None if none did), and its duration before and after."""

    name: str
    factor: float
    bound_by: str | None
    duration_before_s: float
    duration_after_s: float


@dataclass(frozen=True)
class Retiming:
    legs: list[LegTiming]
    duration_before_s: float
    duration_after_s: float

    @property
    def changed(self) -> bool:
        return any(leg.factor > 1.0 for leg in self.legs)

    @property
    def binding(self) -> list[str]:
        """The limits that made at least one leg slower, most legs first."""
        names = [leg.bound_by for leg in self.legs if leg.factor > 1.0 and leg.bound_by]
        return sorted(set(names), key=lambda n: (-names.count(n), n))

    def as_dict(self) -> dict[str, Any]:
        return {
            "duration_before_s": round(self.duration_before_s, 3),
            "duration_after_s": round(self.duration_after_s, 3),
            "legs": [
                {
                    "name": leg.name,
                    "factor": round(leg.factor, 4),
                    "bound_by": leg.bound_by,
                    "duration_before_s": round(leg.duration_before_s, 3),
                    "duration_after_s": round(leg.duration_after_s, 3),
                }
                for leg in self.legs
            ],
        }


def leg_bounds_s(plan: Plan) -> list[tuple[float, float]]:
    """(start, end) times of every leg of ``plan.after``: the moving parts between the hovers."""
    hold = plan.hold_s
    vt = np.asarray(plan.viewpoint_times_s, dtype=float)
    starts = np.concatenate([[0.0], vt + hold])
    ends = np.concatenate([vt, [plan.after.duration_s]])
    return list(zip(starts.tolist(), ends.tolist()))


def _segment_index(traj: PiecewisePolynomial, t_s: float) -> int:
    """Index of the segment boundary at time ``t_s`` (it must be one: legs and hovers are whole segments)."""
    bounds = traj.segment_times_s
    i = int(np.argmin(np.abs(bounds - t_s)))
    if abs(bounds[i] - t_s) > 1e-6 * max(1.0, t_s):
        raise ValueError(f"no segment boundary at t = {t_s:.6f} s: not a plan trajectory of legs and hovers")
    return i


def retime_plan(plan: Plan, limits: KinematicLimits) -> tuple[Plan, Retiming]:
    """``plan`` with every leg that exceeds ``limits`` stretched just enough to meet them (see the module
    docstring); returns the new plan (``after`` and ``viewpoint_times_s`` replaced) and what was done. Flown
    through (``planning.capture: fly_through``), the legs are joined in motion: every leg gets the factor the whole
    trajectory needs, so the speeds stay continuous and each pass only gets slower (within the blur bound)."""
    if plan.config.planning.capture == "fly_through":
        return _retime_passes(plan, limits)
    return _stretch_legs(plan, lambda k, leg: stretch_needed(leg, limits))


def _retime_passes(plan: Plan, limits: KinematicLimits) -> tuple[Plan, Retiming]:
    """A fly-through's legs re-timed: each leg over ``limits`` solved again (flythrough.timed_leg) with the same
    velocities at its ends, inside its corridor, at the shortest uniform scale of its durations that meets them and
    the plan's own limits; the factor is that scale. If some leg has no such timing, the whole trajectory is
    stretched by the one factor it needs instead (continuous too, every pass slower)."""
    veh = plan.config.vehicle
    own = KinematicLimits(speed_m_s=veh.max_speed_m_s, accel_m_s2=veh.max_acceleration_m_s2).tightest(
        vertical_limits(veh.climb_m_s, veh.descent_m_s, veh.vertical_acceleration_m_s2)
    )
    both = limits.tightest(own)
    solved: dict[int, tuple[PiecewisePolynomial, str | None]] = {}
    for k, (t0, t1) in enumerate(leg_bounds_s(plan)):
        i0, i1 = _segment_index(plan.after, t0), _segment_index(plan.after, t1)
        leg = PiecewisePolynomial(plan.after.coeffs[i0:i1], plan.after.durations_s[i0:i1])
        need, which = stretch_needed(leg, limits)
        if need <= 1.0:
            continue
        v0, v1 = leg.evaluate(0.0, 1)[0], leg.evaluate(leg.duration_s, 1)[0]
        got = timed_leg(plan.corrected_legs[k], leg.durations_s * need, plan.corridors[k], v0, v1, both)
        if got is None:
            k_all, which_all = stretch_needed(plan.after, limits)
            return _stretch_legs(plan, lambda _k, _leg: (k_all, which_all))
        solved[k] = (got[0], which)
    return _stretch_legs(
        plan,
        lambda k, leg: (solved[k][0].duration_s / leg.duration_s, solved[k][1]) if k in solved else (1.0, None),
        lambda k, leg, factor: solved[k][0],
    )


def replay_retiming(plan: Plan, factors: Sequence[float]) -> Plan:
    """``plan`` with its legs stretched by ``factors`` (one per leg, as ``Retiming.as_dict`` records them in a
    flight log): the plan as that flight flew it, for a report made from the log afterwards."""
    n_legs = len(plan.viewpoints) + 1
    if len(factors) != n_legs:
        raise ValueError(f"{len(factors)} leg factors for a plan of {n_legs} legs: not this plan's re-timing")
    return _stretch_legs(plan, lambda k, leg: (float(factors[k]), "recorded"))[0]


def _stretch_legs(
    plan: Plan,
    needed: Callable[[int, PiecewisePolynomial], tuple[float, str | None]],
    replace: Callable[[int, PiecewisePolynomial, float], PiecewisePolynomial] | None = None,
) -> tuple[Plan, Retiming]:
    """``plan`` with leg k stretched by ``max(1, needed(k, leg)[0])``; the second item names the limit. ``replace``:
    the leg that takes its place instead of the stretched one (a fly-through's leg solved again)."""
    traj = plan.after
    names = ["start"] + [v.name for v in plan.viewpoints] + ["start"]
    pieces: list[PiecewisePolynomial] = []
    legs: list[LegTiming] = []
    prev_end = 0
    new_vt = []
    t_new = 0.0
    for k, (t0, t1) in enumerate(leg_bounds_s(plan)):
        i0, i1 = _segment_index(traj, t0), _segment_index(traj, t1)
        if i0 > prev_end:  # the hover before this leg, unchanged
            hover = PiecewisePolynomial(traj.coeffs[prev_end:i0], traj.durations_s[prev_end:i0])
            pieces.append(hover)
            t_new += hover.duration_s
        leg = PiecewisePolynomial(traj.coeffs[i0:i1], traj.durations_s[i0:i1])
        need, which = needed(k, leg)
        factor = max(1.0, need)
        if factor > 1.0:
            leg = stretch(leg, factor) if replace is None else replace(k, leg, factor)
        pieces.append(leg)
        t_new += leg.duration_s
        if k < len(plan.viewpoints):
            new_vt.append(t_new)
        legs.append(
            LegTiming(f"{names[k]}->{names[k + 1]}", factor, which if factor > 1.0 else None, t1 - t0, leg.duration_s)
        )
        prev_end = i1
    if prev_end < traj.num_segments:  # nothing should follow the last leg, but keep whatever does
        pieces.append(PiecewisePolynomial(traj.coeffs[prev_end:], traj.durations_s[prev_end:]))
    after = concatenate(pieces)
    report = Retiming(legs, traj.duration_s, after.duration_s)
    if not report.changed:
        return plan, report
    return dataclasses.replace(plan, after=after, viewpoint_times_s=np.array(new_vt)), report


def plan_peaks(plan: Plan) -> dict[str, float]:
    """The peaks of ``plan.after`` that ``KinematicLimits`` bounds (what the plan had)."""
    return peak_kinematics(plan.after)
