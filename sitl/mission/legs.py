"""Straight legs: a profile along the line from start to target (pure). The take-off climb and the land approach fly
an acceleration-limited trapezoid; ArduCopter's waypoint legs an S-curve (sitl/mission/smoothing.py), the PX4
flavour's waypoints PositionSmoothing's loop there."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sitl.mission.smoothing import SCurveProfile


@dataclass(frozen=True)
class TrapezoidProfile:
    """Acceleration-limited speed profile along a segment of length ``length_m``: accelerate (or decelerate) from
    ``v0`` to the peak speed, cruise, decelerate to ``v1``.  ``sample(t)`` gives (s_m, v_m_s, a_m_s2)."""

    length_m: float
    v0_m_s: float
    v_peak_m_s: float
    v1_m_s: float
    a1_m_s2: float  # signed acceleration of phase 1
    a3_m_s2: float  # signed acceleration of phase 3 (<= 0)
    t1_s: float
    t2_s: float
    t3_s: float

    @property
    def duration_s(self) -> float:
        return self.t1_s + self.t2_s + self.t3_s

    def sample(self, t_s: float) -> tuple[float, float, float]:
        if t_s <= 0.0:
            return 0.0, self.v0_m_s, self.a1_m_s2 if self.t1_s > 0 else 0.0
        if t_s < self.t1_s:
            return self.v0_m_s * t_s + 0.5 * self.a1_m_s2 * t_s**2, self.v0_m_s + self.a1_m_s2 * t_s, self.a1_m_s2
        s1 = self.v0_m_s * self.t1_s + 0.5 * self.a1_m_s2 * self.t1_s**2
        t = t_s - self.t1_s
        if t < self.t2_s:
            return s1 + self.v_peak_m_s * t, self.v_peak_m_s, 0.0
        s2 = s1 + self.v_peak_m_s * self.t2_s
        t -= self.t2_s
        if t < self.t3_s:
            return (
                s2 + self.v_peak_m_s * t + 0.5 * self.a3_m_s2 * t**2,
                self.v_peak_m_s + self.a3_m_s2 * t,
                self.a3_m_s2,
            )
        return self.length_m, self.v1_m_s, 0.0


def trapezoid_profile(
    length_m: float, v0_m_s: float, v1_m_s: float, v_max_m_s: float, a_max_m_s2: float
) -> TrapezoidProfile:
    """Time-optimal accel-limited profile over ``length_m`` from speed v0 to v1 with |v| <= v_max (v0 may exceed
    v_max: it then decelerates first); v1 is lowered/raised to what the length allows."""
    L = max(float(length_m), 0.0)
    a = max(float(a_max_m_s2), 1e-6)
    vmax = max(float(v_max_m_s), 1e-3)
    v0 = max(float(v0_m_s), 0.0)
    v1 = min(max(float(v1_m_s), 0.0), vmax)
    if L < 1e-9:
        return TrapezoidProfile(0.0, v0, v0, v0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # v1 reachable from v0 within L?
    if v1 < v0:
        v1 = max(v1, math.sqrt(max(v0**2 - 2 * a * L, 0.0)))
    else:
        v1 = min(v1, math.sqrt(v0**2 + 2 * a * L))
    if v0 > vmax:  # decelerate to v_max first (v1 was clamped so that (v0^2 - v1^2) / 2a <= L)
        v_peak = max(vmax, v1)
    else:  # triangle if the segment is too short to reach v_max
        v_peak = max(min(vmax, math.sqrt(max((2 * a * L + v0**2 + v1**2) / 2.0, 0.0))), v0, v1)
    a1 = a if v_peak >= v0 else -a
    t1 = abs(v_peak - v0) / a
    s1 = (v_peak**2 - v0**2) / (2 * a1) if t1 > 0 else 0.0
    t3 = (v_peak - v1) / a
    s3 = (v_peak**2 - v1**2) / (2 * a)
    s2 = L - s1 - s3
    if s2 < 0.0:  # numerical corner: shrink the deceleration phase
        s2 = 0.0
    t2 = s2 / v_peak if v_peak > 1e-9 else 0.0
    return TrapezoidProfile(L, v0, v_peak, v1, a1, -a, t1, t2, t3)


@dataclass
class Leg:
    """A straight line from start to target flown with a trapezoid profile, started at t0."""

    start_ned_m: np.ndarray
    target_ned_m: np.ndarray
    profile: TrapezoidProfile | SCurveProfile
    t0_s: float

    @property
    def direction(self) -> np.ndarray:
        d = self.target_ned_m - self.start_ned_m
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-9 else np.zeros(3)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        s, v, a = self.profile.sample(t_s - self.t0_s)
        u = self.direction
        done = (t_s - self.t0_s) >= self.profile.duration_s
        if done:
            return self.target_ned_m.copy(), np.zeros(3), np.zeros(3), True
        return self.start_ned_m + u * s, u * v, u * a, False
