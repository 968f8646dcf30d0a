"""Segment times for minimum snap from a vehicle's limits, and uniform re-timing.

A rest-to-rest minimum-snap curve stretched uniformly in time by k is the minimum-snap curve of the stretched
durations, with velocity / k, acceleration / k^2 and jerk / k^3, so a first guess of the durations is scaled once to
the limit that binds instead of re-solved. Limits are in ENU (z up): 3D and horizontal norms, climb and descent,
vertical acceleration and jerk separately, as PX4 (MPC_Z_VEL_MAX_UP / _DN) and ArduCopter (WPNAV_SPEED_UP / _DN,
PSC_JERK_XY / _Z) bound them (mission/flight/stream/limits.py reads them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mission.planning.minsnap.closed_form import check_waypoints, min_snap
from mission.planning.trajectory import PiecewisePolynomial


@dataclass(frozen=True)
class KinematicLimits:
    """Speed, acceleration and jerk limits a trajectory must respect (None: no limit). Frame: ENU, z up.

    ``speed_m_s`` / ``accel_m_s2`` bound the 3D norm; ``*_xy_*`` the horizontal norm; climb/descent the vertical
    speed up/down (both positive numbers); ``accel_up``/``accel_down`` the vertical acceleration up/down; jerk the
    horizontal norm and the vertical magnitude (ArduCopter shapes its target with PSC_JERK_XY / PSC_JERK_Z)."""

    speed_m_s: float | None = None
    speed_xy_m_s: float | None = None
    climb_m_s: float | None = None
    descent_m_s: float | None = None
    accel_m_s2: float | None = None
    accel_xy_m_s2: float | None = None
    accel_up_m_s2: float | None = None
    accel_down_m_s2: float | None = None
    jerk_xy_m_s3: float | None = None
    jerk_z_m_s3: float | None = None

    def __post_init__(self) -> None:
        for name, val in self.items():
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {val}")

    def items(self) -> list[tuple[str, float]]:
        """The limits that are set, (name, value)."""
        return [(k, float(v)) for k, v in self.__dict__.items() if v is not None]

    def scaled(self, factor: float) -> KinematicLimits:
        """Every limit times ``factor`` (a margin: 0.9 keeps 10 % below each)."""
        return KinematicLimits(**{k: v * factor for k, v in self.items()})

    def tightest(self, other: KinematicLimits) -> KinematicLimits:
        """The smaller of both, limit by limit."""
        out: dict[str, float | None] = {}
        for k in self.__dict__:
            a, b = getattr(self, k), getattr(other, k)
            out[k] = b if a is None else (a if b is None else min(a, b))
        return KinematicLimits(**out)


#: how each limit scales with a uniform time stretch k: speed 1/k, acceleration 1/k^2, jerk 1/k^3
_LIMIT_ORDER = {
    "speed_m_s": 1,
    "speed_xy_m_s": 1,
    "climb_m_s": 1,
    "descent_m_s": 1,
    "accel_m_s2": 2,
    "accel_xy_m_s2": 2,
    "accel_up_m_s2": 2,
    "accel_down_m_s2": 2,
    "jerk_xy_m_s3": 3,
    "jerk_z_m_s3": 3,
}


def peak_kinematics(traj: PiecewisePolynomial, samples_per_segment: int = 64) -> dict[str, float]:
    """Peaks of the quantities ``KinematicLimits`` bounds, from a dense uniform per-segment sampling (joints
    included). Sampling can only under-estimate a peak; on random 40-segment problems 64 samples per segment came
    within 5e-4 (relative) of a 20,000-sample reference, which the margins of the callers cover."""
    u = np.linspace(0.0, 1.0, samples_per_segment)
    t = (traj.segment_times_s[:-1, None] + u[None, :] * traj.durations_s[:, None]).ravel()
    v, a, j = traj.evaluate(t, 1), traj.evaluate(t, 2), traj.evaluate(t, 3)
    return {
        "speed_m_s": float(np.linalg.norm(v, axis=1).max()),
        "speed_xy_m_s": float(np.linalg.norm(v[:, :2], axis=1).max()),
        "climb_m_s": float(max(v[:, 2].max(), 0.0)),
        "descent_m_s": float(max(-v[:, 2].min(), 0.0)),
        "accel_m_s2": float(np.linalg.norm(a, axis=1).max()),
        "accel_xy_m_s2": float(np.linalg.norm(a[:, :2], axis=1).max()),
        "accel_up_m_s2": float(max(a[:, 2].max(), 0.0)),
        "accel_down_m_s2": float(max(-a[:, 2].min(), 0.0)),
        "jerk_xy_m_s3": float(np.linalg.norm(j[:, :2], axis=1).max()),
        "jerk_z_m_s3": float(np.abs(j[:, 2]).max()),
    }


def stretch_needed(traj: PiecewisePolynomial, limits: KinematicLimits) -> tuple[float, str | None]:
    """(k, limit) : the uniform time stretch k that brings every peak of ``traj`` to its limit or below (the
    largest of peak/limit, sqrt and cbrt of it for acceleration and jerk), and the name of the limit that needs it.
    k < 1 means there is room to speed up; k = 0 for a trajectory that does not move."""
    peaks = peak_kinematics(traj)
    k, which = 0.0, None
    for name, lim in limits.items():
        r = (peaks[name] / lim) ** (1.0 / _LIMIT_ORDER[name])
        if r > k:
            k, which = r, name
    return k, which


def stretch(traj: PiecewisePolynomial, k: float) -> PiecewisePolynomial:
    """``traj`` run k times slower (same geometry): durations x k, the coefficient of tau^n / k^n. For rest-to-rest
    minimum snap the stretched curve is exactly the minimum-snap solution for the stretched durations."""
    powers = np.arange(traj.coeffs.shape[1])
    return PiecewisePolynomial(traj.coeffs / k ** powers[None, :, None], traj.durations_s * k)


def _check_limits(v_max_m_s: float, a_max_m_s2: float) -> None:
    for name, val in (("v_max_m_s", v_max_m_s), ("a_max_m_s2", a_max_m_s2)):
        if not np.isfinite(val) or val <= 0:
            raise ValueError(f"{name} must be finite and > 0, got {val}")


def _limits_of(v_max_m_s: float, a_max_m_s2: float, vertical: KinematicLimits | None) -> KinematicLimits:
    base = KinematicLimits(speed_m_s=v_max_m_s, accel_m_s2=a_max_m_s2)
    return base if vertical is None else base.tightest(vertical)


def scale_to_limits(
    traj: PiecewisePolynomial,
    v_max_m_s: float,
    a_max_m_s2: float,
    margin: float = 0.01,
    vertical: KinematicLimits | None = None,
) -> PiecewisePolynomial:
    """Uniformly time-scale traj so its peak speed and acceleration just meet the limits (with margin).

    Stretching all durations by k divides velocity by k and acceleration by k^2; for rest-to-rest minimum snap
    the stretched curve is exactly the minimum-snap solution for the stretched durations, so no re-solve is
    needed. k = (1 + margin) * max(v_peak / v_max, sqrt(a_peak / a_max), and the same for every limit of
    ``vertical``: climb, descent, vertical acceleration); k < 1 speeds the trajectory up.
    """
    _check_limits(v_max_m_s, a_max_m_s2)
    k, _ = stretch_needed(traj, _limits_of(v_max_m_s, a_max_m_s2, vertical))
    if k <= 0:  # all waypoints identical: nothing moves
        return traj
    return stretch(traj, (1.0 + margin) * k)


def vertical_limits(climb_m_s: float, descent_m_s: float, accel_z_m_s2: float) -> KinematicLimits:
    """The vertical part of a ``KinematicLimits`` (config.vehicle's climb, descent and vertical acceleration)."""
    return KinematicLimits(
        climb_m_s=climb_m_s, descent_m_s=descent_m_s, accel_up_m_s2=accel_z_m_s2, accel_down_m_s2=accel_z_m_s2
    )


def allocate_durations(
    waypoints_m: ArrayLike,
    v_max_m_s: float,
    a_max_m_s2: float,
    min_distance_m: float = 1e-3,
    vertical: KinematicLimits | None = None,
) -> NDArray[np.float64]:
    """Segment durations (N,) s so that min_snap(waypoints_m, durations) respects v_max and a_max (and the
    climb / descent / vertical acceleration limits of ``vertical``).

    Rule: each segment first gets the time of a rest-to-rest trapezoidal (bang-coast-bang) profile over its
    length d: d/v + v/a if d >= v^2/a, else 2 sqrt(d/a) (the relative times), where v and a are the limits along
    the segment's direction (a climbing or descending segment: the vertical limit divided by the vertical share
    |dz|/d, if that is tighter); lengths below min_distance_m are raised to it so no duration is zero. The min-snap
    curve with those times is then uniformly time-scaled (scale_to_limits) so the peak of whichever limit binds
    sits 1% under it.
    """
    wp = check_waypoints(waypoints_m)
    _check_limits(v_max_m_s, a_max_m_s2)
    delta = np.diff(wp, axis=0)
    d = np.maximum(np.linalg.norm(delta, axis=1), min_distance_m)
    v_seg = np.full(len(d), float(v_max_m_s))
    a_seg = np.full(len(d), float(a_max_m_s2))
    if vertical is not None:
        share = np.abs(delta[:, 2]) / d  # vertical share of the direction
        up = delta[:, 2] > 0
        for lim_v, lim_a, mask in (
            (vertical.climb_m_s, vertical.accel_up_m_s2, up),
            (vertical.descent_m_s, vertical.accel_down_m_s2, ~up),
        ):
            with np.errstate(divide="ignore"):
                if lim_v is not None:
                    v_seg = np.where(mask & (share > 0), np.minimum(v_seg, lim_v / np.maximum(share, 1e-9)), v_seg)
                if lim_a is not None:
                    a_seg = np.where(mask & (share > 0), np.minimum(a_seg, lim_a / np.maximum(share, 1e-9)), a_seg)
    d_ramp = v_seg**2 / a_seg
    durations_s = np.where(d >= d_ramp, d / v_seg + v_seg / a_seg, 2.0 * np.sqrt(d / a_seg))
    return scale_to_limits(min_snap(wp, durations_s), v_max_m_s, a_max_m_s2, vertical=vertical).durations_s
