"""The built-in AUTO's trajectory against the bounds each firmware's source gives it (sitl/mission/smoothing.py): the
executor flown on the quadrotor simulator (as tests/test_sitl_mission_exec.py), its setpoints checked.

- PX4 v1.16 (PositionSmoothing, VelocitySmoothing, TrajMath.hpp): along a straight leg the speed reaches the
  mission's speed and never exceeds it, the acceleration stays within MPC_ACC_HOR and the jerk within MPC_JERK_AUTO,
  and braking for a waypoint where it stops begins where ``computeMaxSpeedFromDistance`` falls below the speed; through a
  waypoint it passes (no hold) at a right angle the speed is the turn's ``computeMaxSpeedInWaypoint``
  (sqrt(MPC_XY_TRAJ_P MPC_ACC_HOR R tan(45 deg)), R the item's acceptance radius), not zero.
- ArduCopter (AC_WPNav S-curves, SCurve.cpp): the leg's speed within WPNAV_SPEED / the mission's, its acceleration
  within WPNAV_ACCEL, its jerk within WPNAV_JERK (1 m/s^3), and the leg takes the time-optimal rest-to-rest time
  under those three limits (a trapezoid, WPNAV_JERK unbounded, would be 2.2 s faster on this leg); at a waypoint
  without a hold it rounds the corner within WPNAV_RADIUS and does not stop (SCurve's fast waypoint).
The bounds are the sources' formulas written out here, not the model's functions.
"""

from __future__ import annotations

import math

import numpy as np
from test_sitl_mission_exec import EXEC_DIV, HOME, Capture, do, nav

from sitl.mission.executor import MissionExecutor
from sitl.vehicle.dynamics import QuadrotorParams
from sitl.vehicle.simulator import Simulator

SPEED = 3.0  # DO_CHANGE_SPEED, as our missions fly
PX4_ACC, PX4_JERK, PX4_TRAJ_P = 3.0, 4.0, 0.5  # MPC_ACC_HOR, MPC_JERK_AUTO, MPC_XY_TRAJ_P defaults
AP_ACC, AP_JERK = 2.5, 1.0  # WPNAV_ACCEL 250 cm/s^2, WPNAV_JERK 1 m/s^3


def _fly_setpoints(exe: MissionExecutor, t_max_s: float) -> list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray]]:
    """(t, current seq, setpoint position, velocity, acceleration) of every executor update (50 Hz)."""
    sim = Simulator(QuadrotorParams())
    sim.arm()
    out = []
    while sim.t_s < t_max_s and not exe.finished:
        sp = exe.update(sim.t_s, sim.estimate())
        acc = np.zeros(3) if sp.acc_ned_m_s2 is None else np.array(sp.acc_ned_m_s2, dtype=float)
        out.append((sim.t_s, exe.current_seq, np.array(sp.pos_ned_m), np.array(sp.vel_ned_m_s), acc))
        sim.step(sp, EXEC_DIV)
    return out


def _of(trace, seq):
    return [r for r in trace if r[1] == seq]


def _hspeed(v) -> float:
    return math.hypot(float(v[0]), float(v[1]))


def _jerks(rows) -> np.ndarray:
    """Horizontal jerk of the setpoint between consecutive updates."""
    t = np.array([r[0] for r in rows])
    a = np.array([r[4][:2] for r in rows])
    return np.linalg.norm(np.diff(a, axis=0), axis=1) / np.diff(t)


def test_px4_leg_speed_acceleration_jerk_and_braking_within_position_smoothing():
    items = [
        nav(0, 22, alt=10.0),
        do(1, 178, p1=1.0, p2=SPEED, p3=-1.0),
        nav(2, 16, n=40.0, alt=10.0, p1=0.5, p2=1.0),  # stop (hold 0.5 s), 1 m acceptance
        nav(3, 16, n=40.0, e=30.0, alt=10.0, p1=0.0, p2=1.0),  # passed through: a right angle, 1 m acceptance
        nav(4, 16, n=10.0, e=30.0, alt=10.0, p1=1.0, p2=1.0),
    ]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, "px4", cap, cap.mav)
    trace = _fly_setpoints(exe, 120.0)
    assert exe.finished
    leg = _of(trace, 2)
    speeds = [_hspeed(v) for _, _, _, v, _ in leg]
    assert SPEED * 0.98 <= max(speeds) <= SPEED + 0.01  # the mission's speed on 40 m, never over it
    assert max(_hspeed(a) for *_, a in leg) <= PX4_ACC * 1.02
    assert _jerks(leg).max() <= PX4_JERK * 1.05  # jerk-limited (a trapezoid's steps would be 150 m/s^3 here)
    # braking: the velocity asked for is TrajMath's computeMaxSpeedFromDistance(j, a, d, 0), so braking starts
    # where it falls below the cruise speed: 2 a d = v^2 + 4 a^2 v / j, 6.0 m out at 3 m/s (a time-optimal
    # jerk-limited stop would start 2.6 m out, a trapezoid's 1.5 m); it stops on the waypoint without overshoot
    d_brake = (SPEED**2 + 4.0 * PX4_ACC**2 * SPEED / PX4_JERK) / (2.0 * PX4_ACC)
    first_slow = next(p for _, _, p, v, _ in leg if p[0] > 20.0 and _hspeed(v) < SPEED - 0.02)
    assert abs((40.0 - first_slow[0]) - d_brake) <= 0.5, (40.0 - first_slow[0], d_brake)
    assert max(p[0] for _, _, p, _, _ in leg) <= 40.0 + 0.01
    # through the corner at 40 N 30 E: at the turn's speed, not stopped
    corner = np.array([40.0, 30.0])
    near = [(float(np.linalg.norm(corner - p[:2])), _hspeed(v)) for _, _, p, v, _ in trace]
    d_min, v_corner = min(near)
    turn = math.sqrt(PX4_TRAJ_P * PX4_ACC * 1.0 * math.tan(math.pi / 4))  # 1.22 m/s
    assert d_min < 1.0 and 0.6 * turn <= v_corner <= turn + 0.1, (d_min, v_corner)


def test_ardupilot_leg_is_a_jerk_limited_s_curve_of_the_time_optimal_length():
    items = [
        nav(0, 16, alt=0.0),  # home slot
        nav(1, 22, alt=10.0),
        do(2, 178, p1=1.0, p2=SPEED, p3=-1.0),
        nav(3, 16, n=30.0, alt=10.0, p1=1.0),
        nav(4, 16, n=30.0, e=5.0, alt=10.0, p1=1.0),
    ]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, "ardupilot", cap, cap.mav)
    trace = _fly_setpoints(exe, 120.0)
    assert exe.finished
    leg = _of(trace, 3)
    moving = [r for r in leg if _hspeed(r[3]) > 1e-6]
    assert max(_hspeed(v) for *_, v, _ in moving) <= SPEED + 0.01
    assert max(_hspeed(a) for *_, a in moving) <= AP_ACC + 0.01
    assert _jerks(moving).max() <= AP_JERK * 1.05
    # rest to rest over L with |v| <= V, |a| <= A, |jerk| <= J: with V J < A^2 the acceleration peaks at sqrt(V J)
    # and each of the two speed changes takes 2 sqrt(V / J); cruising the rest: T = L / V + 2 sqrt(V / J)
    L = 30.0
    t_opt = L / SPEED + 2.0 * math.sqrt(SPEED / AP_JERK)
    t_leg = moving[-1][0] - moving[0][0]
    assert abs(t_leg - t_opt) <= 0.1, (t_leg, t_opt)
    # the short leg (5 m: too short for 3 m/s) peaks lower: v^(3/2) = L sqrt(J) / 2 with jerk pulses of sqrt(v / J)
    short = [r for r in _of(trace, 4) if _hspeed(r[3]) > 1e-6]
    v_peak = (5.0 * math.sqrt(AP_JERK) / 2.0) ** (2.0 / 3.0)
    assert abs(max(_hspeed(v) for *_, v, _ in short) - v_peak) <= 0.05


def test_ardupilot_rounds_a_corner_without_a_hold_within_wpnav_radius():
    """At a waypoint without a hold followed by another (AC_WPNav fast waypoint), SCurve starts the next leg before
    the corner and sums both: the target passes within WPNAV_RADIUS (2 m) of the corner without stopping there."""
    items = [
        nav(0, 16, alt=0.0),  # home slot
        nav(1, 22, alt=10.0),
        do(2, 178, p1=1.0, p2=SPEED, p3=-1.0),
        nav(3, 16, n=30.0, alt=10.0, p1=0.0),
        nav(4, 16, n=30.0, e=20.0, alt=10.0, p1=1.0),
    ]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, "ardupilot", cap, cap.mav)
    trace = _fly_setpoints(exe, 120.0)
    assert exe.finished and 3 in exe.reached_seqs
    corner = np.array([30.0, 0.0])
    near = [(float(np.linalg.norm(corner - p[:2])), _hspeed(v)) for _, _, p, v, _ in trace if 5 < p[0] and p[1] < 15]
    d_min = min(d for d, _ in near)
    assert 0.05 < d_min <= 2.0, d_min  # rounded, within WPNAV_RADIUS
    assert min(v for d, v in near if d < 5.0) > 0.3  # never stopped at the corner
