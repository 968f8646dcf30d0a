"""The jerk-limited trajectories both flight stacks fly a mission's legs on (pure).

**PX4 v1.16** (FlightTaskAuto + src/lib/motion_planning/PositionSmoothing.cpp, VelocitySmoothing,
src/lib/mathlib/math/TrajMath.hpp): the trajectory is not planned per leg; every control step
``_generateVelocitySetpoint`` asks for a velocity towards the target whose size is the largest that can still stop
there (``computeMaxSpeedFromDistance(jerk, accel, distance, v_final)``: ``v_final^2 = v^2 - 2 a (d - 2 v a / j)``,
a constant deceleration after a jerk delay of 2 a / j), horizontal and vertical each to their own limits
(MPC_XY_CRUISE or the mission's speed, MPC_Z_V_AUTO_UP/DN) with one 3D direction scaled to both, and the speed at a
waypoint it passes through ``computeMaxSpeedInWaypoint`` (sqrt(MPC_XY_TRAJ_P a R tan(alpha/2)), R its acceptance
radius; zero where it stops). ``VelocitySmoothing`` follows that velocity per axis with the jerk MPC_JERK_AUTO and
the accelerations MPC_ACC_HOR / MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX, the axes time-synchronised
(``timeSynchronization``: a straight leg stays straight). ``_generateTrajectory`` integrates it with its time
slowed by the vehicle's horizontal lag behind it: ``1 - |e_xy| / MPC_XY_ERR_MAX`` while the vehicle is behind.
``Px4Smoother`` is that loop; the axes' synchronisation is modelled by scaling each axis's limits so that it needs
the time the slowest axis needs (acceleration by k, jerk by k^2: its profile time divides by k).

**ArduCopter** (libraries/AC_WPNav/AC_WPNav.cpp, libraries/AP_Math/SCurve.cpp): each leg is a pre-computed S-curve
from rest to rest along the line, its jerk WPNAV_JERK (``calc_scurve_jerk_and_snap``: min(WPNAV_JERK, the attitude
rate limits x g)), its acceleration WPNAV_ACCEL / WPNAV_ACCEL_Z and speed WPNAV_SPEED (or the mission's) /
WPNAV_SPEED_UP / DN along the line (``SCurve::set_kinematic_limits``). ``scurve_profile`` is that profile with
constant-jerk pulses; SCurve's raised-cosine jerk (snap-limited, jerk rise time pi Jm / 2 Sm, 0.3 s at the
defaults) is not modelled. At a waypoint without a hold the next leg's curve is summed in before the corner
(sitl/mission/navigation.py ``_ap_turn_time``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def px4_max_speed_from_distance(jerk: float, accel: float, distance_m: float, final_speed_m_s: float) -> float:
    """TrajMath.hpp ``computeMaxSpeedFromDistance``: the largest speed from which the trajectory still reaches
    ``final_speed_m_s`` within ``distance_m`` (constant deceleration ``accel`` after a jerk delay of 2 accel / jerk)."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * max(distance_m, 0.0) - final_speed_m_s * final_speed_m_s
    return 0.5 * (-b + math.sqrt(b * b - 4.0 * c))


def px4_max_speed_in_waypoint(alpha_rad: float, accel: float, radius_m: float) -> float:
    """TrajMath.hpp ``computeMaxSpeedInWaypoint``: the tangential speed on the circle tangent to two legs that meet
    at ``alpha_rad`` (pi: straight on), ``radius_m`` from the corner, at lateral acceleration ``accel``."""
    return math.sqrt(max(accel * radius_m * math.tan(alpha_rad / 2.0), 0.0))


def _profile_time(dv: float, accel: float, jerk: float) -> float:
    """Time of a jerk-limited change of velocity ``dv`` from zero acceleration to zero acceleration."""
    if dv <= 0.0:
        return 0.0
    if dv >= accel * accel / jerk:
        return dv / accel + accel / jerk
    return 2.0 * math.sqrt(dv / jerk)


@dataclass
class Px4Limits:
    """The limits PositionSmoothing flies a leg with (FlightTaskAuto::_updateTrajConstraints)."""

    cruise_m_s: float  # MPC_XY_CRUISE or the mission's DO_CHANGE_SPEED
    up_m_s: float  # MPC_Z_V_AUTO_UP (the take-off climb: MPC_TKO_SPEED)
    down_m_s: float  # MPC_Z_V_AUTO_DN
    acc_xy_m_s2: float  # MPC_ACC_HOR
    acc_up_m_s2: float  # MPC_ACC_UP_MAX
    acc_down_m_s2: float  # MPC_ACC_DOWN_MAX
    jerk_m_s3: float  # MPC_JERK_AUTO
    xy_err_max_m: float  # MPC_XY_ERR_MAX: the lag at which the trajectory's time stops
    traj_gain: float = 0.5  # MPC_XY_TRAJ_P: share of MPC_ACC_HOR used in a turn


@dataclass
class Px4Smoother:
    """PX4's PositionSmoothing as a loop: ``step`` once per control period towards the current target."""

    limits: Px4Limits
    pos: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def target_speeds(self, target: np.ndarray, speed_at_target_m_s: float) -> tuple[float, float]:
        """(horizontal, vertical) speed limits towards ``target`` (``_getMaxXYSpeed``, ``_getMaxZSpeed``)."""
        lim = self.limits
        d = target - self.pos
        xy = min(lim.cruise_m_s, px4_max_speed_from_distance(lim.jerk_m_s3, lim.acc_xy_m_s2, math.hypot(d[0], d[1]),
                                                             speed_at_target_m_s))  # fmt: skip
        acc_z = lim.acc_down_m_s2 if d[2] > 0 else lim.acc_up_m_s2
        v_z = lim.down_m_s if d[2] > 0 else lim.up_m_s
        z = min(v_z, px4_max_speed_from_distance(lim.jerk_m_s3, acc_z, abs(d[2]), 0.0))
        return xy, z

    def step(
        self, dt_s: float, target: np.ndarray, vehicle_pos: np.ndarray, speed_at_target_m_s: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``dt_s`` towards ``target`` (NED); returns (position, velocity, acceleration) setpoints."""
        lim = self.limits
        d = np.asarray(target, dtype=float) - self.pos
        n = float(np.linalg.norm(d))
        vel_sp = np.zeros(3)
        if n > 1e-6:
            xy, z = self.target_speeds(target, speed_at_target_m_s)
            v = d / n * math.hypot(xy, z)  # one 3D direction scaled to both limits
            h = math.hypot(v[0], v[1])
            if h > xy:
                v *= xy / h
            if abs(v[2]) > z:
                v *= z / abs(v[2])
            vel_sp = v
        up = vel_sp[2] < 0.0
        acc_lim = np.array([lim.acc_xy_m_s2, lim.acc_xy_m_s2, lim.acc_up_m_s2 if up else lim.acc_down_m_s2])
        jerk = lim.jerk_m_s3
        err = vel_sp - self.vel
        times = [_profile_time(abs(float(err[i])), float(acc_lim[i]), jerk) for i in range(3)]
        t_max = max(times)
        # time stretch (PositionSmoothing::_generateTrajectory): slower while the vehicle is behind the trajectory
        lag = self.pos[:2] - np.asarray(vehicle_pos, dtype=float)[:2]
        stretch = 1.0
        if lim.xy_err_max_m > 0 and float(np.dot(lag, self.vel[:2])) >= 0.0:
            stretch = 1.0 - min(max(float(np.hypot(lag[0], lag[1])) / lim.xy_err_max_m, 0.0), 1.0)
        dt = dt_s * stretch
        for i in range(3):
            k = times[i] / t_max if t_max > 1e-9 else 1.0
            a_max, j_max = max(k * acc_lim[i], 1e-6), max(k * k * jerk, 1e-6)
            e, a = float(err[i]), float(self.acc[i])
            # the acceleration from which ramping down at the jerk limit lands on the velocity wanted
            a_des = math.copysign(min(a_max, math.sqrt(2.0 * j_max * abs(e))), e)
            a_new = a + min(max(a_des - a, -j_max * dt), j_max * dt)
            if a_new * e > 0.0:
                # no more than lands there from the step's end at the axis's own jerk (the synchronisation slows
                # the rise only): |a_new|^2 = 2 J (|e| - (|a| + |a_new|) dt / 2)
                jd, sa = jerk * dt, abs(a) if a * e > 0 else -abs(a)
                land = 0.5 * (-jd + math.sqrt(max(jd * jd - 4.0 * (jd * sa - 2.0 * jerk * abs(e)), 0.0)))
                if abs(a_new) > land:
                    a_new = math.copysign(max(land, abs(a) - jd if a * e > 0 else 0.0), e)
            v_new = float(self.vel[i]) + 0.5 * (float(self.acc[i]) + a_new) * dt
            if abs(a) <= jerk * dt and abs(e) <= abs(a) * dt + jerk * dt * dt:  # within a step of it: settled
                v_new, a_new = float(vel_sp[i]), 0.0
            self.pos[i] += 0.5 * (float(self.vel[i]) + v_new) * dt
            self.vel[i], self.acc[i] = v_new, a_new
        if n < 0.005 and float(np.linalg.norm(self.vel)) < 0.02:
            self.pos = np.asarray(target, dtype=float).copy()
            self.vel[:] = 0.0
            self.acc[:] = 0.0
        return self.pos.copy(), self.vel.copy(), self.acc.copy()


# ---------------------------------------------------------------------------------------------- ArduCopter
@dataclass(frozen=True)
class SCurveProfile:
    """A rest-to-rest jerk-limited profile along a segment of ``length_m``: jerk +J, 0, -J (accelerate), cruise,
    -J, 0, +J (decelerate). ``sample(t)`` gives (s_m, v_m_s, a_m_s2), the interface of legs.TrapezoidProfile."""

    length_m: float
    v_peak_m_s: float
    jerk_m_s3: float
    tj_s: float  # jerk pulse
    ta_s: float  # constant-acceleration part of the acceleration phase
    tv_s: float  # cruise

    @property
    def v1_m_s(self) -> float:
        return 0.0

    @property
    def accel_phase_s(self) -> float:
        return 2.0 * self.tj_s + self.ta_s

    @property
    def duration_s(self) -> float:
        return 2.0 * self.accel_phase_s + self.tv_s

    def _phases(self) -> list[tuple[float, float]]:
        j, tj, ta, tv = self.jerk_m_s3, self.tj_s, self.ta_s, self.tv_s
        return [(tj, j), (ta, 0.0), (tj, -j), (tv, 0.0), (tj, -j), (ta, 0.0), (tj, j)]

    def sample(self, t_s: float) -> tuple[float, float, float]:
        if t_s >= self.duration_s:
            return self.length_m, 0.0, 0.0
        s = v = a = 0.0
        t = max(t_s, 0.0)
        for dur, j in self._phases():
            h = min(t, dur)
            s += v * h + a * h * h / 2.0 + j * h**3 / 6.0
            v += a * h + j * h * h / 2.0
            a += j * h
            t -= h
            if t <= 0.0:
                break
        return min(s, self.length_m), max(v, 0.0), a


def _scurve_parts(v: float, a_max: float, jerk: float) -> tuple[float, float, float]:
    """(jerk pulse, constant-acceleration time, distance of the acceleration phase) to reach ``v`` from rest."""
    if v * jerk >= a_max * a_max:
        tj = a_max / jerk
        ta = v / a_max - tj
    else:
        tj = math.sqrt(v / jerk)
        ta = 0.0
    return tj, ta, v * (2.0 * tj + ta) / 2.0


def scurve_profile(length_m: float, v_max_m_s: float, a_max_m_s2: float, jerk_m_s3: float) -> SCurveProfile:
    """The S-curve over ``length_m`` with |v| <= v_max, |a| <= a_max, |jerk| <= jerk, at rest at both ends; a
    segment too short for v_max peaks at the speed whose acceleration and deceleration fill it."""
    L = max(float(length_m), 0.0)
    j, a = max(float(jerk_m_s3), 1e-6), max(float(a_max_m_s2), 1e-6)
    v = max(float(v_max_m_s), 1e-3)
    if L < 1e-9:
        return SCurveProfile(0.0, 0.0, j, 0.0, 0.0, 0.0)
    tj, ta, s_acc = _scurve_parts(v, a, j)
    if 2.0 * s_acc > L:  # bisect the peak speed whose two phases fill the segment
        lo, hi = 0.0, v
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if 2.0 * _scurve_parts(mid, a, j)[2] > L:
                hi = mid
            else:
                lo = mid
        v = lo
        tj, ta, s_acc = _scurve_parts(v, a, j)
    tv = max(L - 2.0 * s_acc, 0.0) / v if v > 1e-9 else 0.0
    return SCurveProfile(L, v, j, tj, ta, tv)
