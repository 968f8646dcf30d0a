"""MissionExecutor flown on the real quadrotor simulator (sitl.vehicle.simulator.Simulator, 500 Hz physics), executor at 50 Hz.

Checks: waypoints reached in order within the acceptance radius, captures emitted with positions, hold times in
simulated time, speed ~ cruise / DO_CHANGE_SPEED, ROI yaw, RTL / LAND hand-over flags, ArduPilot seq-0 home skip.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pymap3d
import pytest

from mavshared.mavlink import common as mavlink
from mavshared.mission_item import MissionItem
from sitl.mission.executor import MissionExecutor
from sitl.mission.legs import trapezoid_profile
from sitl.vehicle.dynamics import (
    QuadrotorParams,
    yaw_from_quat,
)
from sitl.vehicle.simulator import Simulator

HOME = (31.2304, 121.4737, 10.0)
EXEC_DIV = 10  # physics steps per executor update (500 Hz / 10 = 50 Hz)


def ll(n_m: float, e_m: float) -> tuple[int, int]:
    lat, lon, _ = pymap3d.ned2geodetic(n_m, e_m, 0.0, *HOME)
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def nav(seq, cmd, n=0.0, e=0.0, alt=0.0, p1=0.0, p2=0.0, p4=math.nan, frame=6) -> MissionItem:
    x, y = ll(n, e)
    return MissionItem(seq, frame, cmd, 0, 1, p1, p2, 0.0, p4, x, y, float(alt), 0)


def do(seq, cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0) -> MissionItem:
    return MissionItem(seq, 2, cmd, 0, 1, p1, p2, p3, p4, x, y, z, 0)


def fly(exe: MissionExecutor, t_max_s: float, stop=lambda e: e.finished):
    sim = Simulator(QuadrotorParams())
    sim.arm()
    trace = []  # (t, pos, vel, yaw, current_seq)
    while sim.t_s < t_max_s:
        est = sim.estimate()
        sp = exe.update(sim.t_s, est)
        trace.append(
            (sim.t_s, est.pos_ned_m.copy(), est.vel_ned_m_s.copy(), yaw_from_quat(est.quat_wxyz), exe.current_seq)
        )
        if stop(exe):
            break
        sim.step(sp, EXEC_DIV)
    return trace


def cruise_hspeed(trace, seq) -> float:
    """Median horizontal speed over the middle third of the time spent on item seq."""
    ts = [t for t, _, _, _, s in trace if s == seq]
    t0, t1 = ts[0] + (ts[-1] - ts[0]) / 3, ts[-1] - (ts[-1] - ts[0]) / 3
    return float(np.median([math.hypot(v[0], v[1]) for t, _, v, _, s in trace if s == seq and t0 <= t <= t1]))


def peak_hspeed(trace, seq) -> float:
    return max(math.hypot(v[0], v[1]) for _, _, v, _, s in trace if s == seq)


class Capture:
    def __init__(self):
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.msgs = []

    def __call__(self, msg):
        self.msgs.extend(self.parser.parse_buffer(msg.pack(self.mav)) or [])

    def of(self, t):
        return [m for m in self.msgs if m.get_type() == t]


def test_trapezoid_profile_limits():
    p = trapezoid_profile(40.0, 0.0, 0.0, 5.0, 3.0)
    ts = np.linspace(0, p.duration_s, 400)
    s, v, a = zip(*(p.sample(t) for t in ts))
    assert max(v) == pytest.approx(5.0) and max(abs(x) for x in a) <= 3.0 + 1e-9
    assert s[-1] == pytest.approx(40.0) and v[-1] == pytest.approx(0.0, abs=1e-6)
    assert np.all(np.diff(s) >= -1e-9)
    short = trapezoid_profile(2.0, 0.0, 0.0, 5.0, 3.0)  # triangle
    assert short.v_peak_m_s == pytest.approx(math.sqrt(3.0 * 2.0)) and short.t2_s == pytest.approx(0.0, abs=1e-12)


def test_px4_small_mission_on_simulator():
    roi_n, roi_e = 15.0, 60.0
    roi_x, roi_y = ll(roi_n, roi_e)
    items = [
        nav(0, 22, alt=10.0),  # takeoff 10 m
        nav(1, 16, n=30.0, e=0.0, alt=10.0, p2=1.0),  # WP1, acceptance 1 m
        do(2, 2000, p3=1.0),  # single capture
        nav(3, 16, n=30.0, e=40.0, alt=15.0, p1=3.0, p2=1.0),  # WP2, hold 3 s
        do(4, 178, p1=1.0, p2=2.0),  # DO_CHANGE_SPEED 2 m/s
        MissionItem(5, 6, 195, 0, 1, 0, 0, 0, 0, roi_x, roi_y, 0.0, 0),  # ROI on the ground
        nav(6, 16, n=0.0, e=40.0, alt=10.0, p2=1.0),  # WP3
        do(7, 203, x=1),  # DIGICAM shoot
        do(8, 20),  # RTL (frame 2, as PX4 requires)
    ]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, "px4", cap, cap.mav, params={})
    trace = fly(exe, 90.0)
    assert exe.finished and exe.wants_rtl and not exe.wants_land and exe.current_seq == 8
    assert exe.reached_seqs == [0, 1, 3, 6]
    targets = {0: (0.0, 0.0, -10.0), 1: (30.0, 0.0, -10.0), 3: (30.0, 40.0, -15.0), 6: (0.0, 40.0, -10.0)}
    for _t_s, seq, pos in exe.reached_log:
        tgt = np.array(targets[seq])
        if seq != 0:
            assert math.hypot(*(pos[:2] - tgt[:2])) <= 1.0 + 0.02, seq  # + degE7 rounding of the target
        assert abs(pos[2] - tgt[2]) <= 0.8, seq  # NAV_MC_ALT_RAD
    # MISSION_ITEM_REACHED for each position item, PX4 repeating the last one about once a second (recording)
    sent = [m.seq for m in cap.of("MISSION_ITEM_REACHED")]
    assert sorted(set(sent)) == [0, 1, 3, 6] and sent == sorted(sent)
    assert sent.count(3) >= 3  # reached, then repeated during the 3 s hold

    # captures: at WP1 (seq 2) and WP3 (seq 7), with the vehicle position
    assert [c[1] for c in exe.images_captured] == [2, 7]
    msgs = cap.of("CAMERA_IMAGE_CAPTURED")
    assert [m.image_index for m in msgs] == [0, 1] and all(m.capture_result == 1 for m in msgs)
    for m, (n, e, alt) in zip(msgs, [(30.0, 0.0, 10.0), (0.0, 40.0, 10.0)]):
        tn, te, td = pymap3d.geodetic2ned(m.lat * 1e-7, m.lon * 1e-7, m.alt / 1000.0, *HOME)
        assert math.hypot(tn - n, te - e) < 1.0 and abs(-td - alt) < 0.8
        assert m.relative_alt == pytest.approx(alt * 1000.0, abs=800)
        assert m.time_boot_ms > 0 and abs(sum(q * q for q in m.q) - 1.0) < 1e-5

    # hold 3 s at WP2 (simulated time): current_seq leaves 3 no earlier than 3 s after it was reached
    t_reach_2 = next(t for t, s, _ in exe.reached_log if s == 3)
    t_leave_2 = next(t for t, _, _, _, s in trace if s > 3)
    assert 3.0 <= t_leave_2 - t_reach_2 <= 3.0 + 0.05
    # stays at WP2 during the hold
    for t, p, _, _, _ in trace:
        if t_reach_2 + 0.5 <= t <= t_leave_2:
            assert math.hypot(p[0] - 30.0, p[1] - 40.0) < 1.0

    # speeds: leg to WP1 at MPC_XY_CRUISE (5 m/s), leg to WP3 after DO_CHANGE_SPEED at 2 m/s
    assert cruise_hspeed(trace, 1) == pytest.approx(5.0, abs=0.1)
    assert cruise_hspeed(trace, 6) == pytest.approx(2.0, abs=0.05)
    assert peak_hspeed(trace, 1) < 5.0 * 1.1 and peak_hspeed(trace, 6) < 2.0 * 1.15  # transient overshoot only

    # yaw faces the ROI on the leg to WP3 (after the yaw slew)
    for t, p, _, yaw, s in trace:
        if s == 6 and t > t_leave_2 + 4.0:
            bearing = math.atan2(roi_e - p[1], roi_n - p[0])
            assert abs((yaw - bearing + math.pi) % (2 * math.pi) - math.pi) < math.radians(8)


def test_ardupilot_recorded_mission_skips_home_and_lands():
    items = [
        MissionItem(0, 0, 16, 0, 1, 0, 0, 0, 0, int(HOME[0] * 1e7), int(HOME[1] * 1e7), HOME[2], 0),
        nav(1, 22, alt=10.0),
        nav(2, 16, n=40.0, alt=10.0, p4=0.0),
        nav(3, 16, n=40.0, e=40.0, alt=15.0, p4=0.0),
        nav(4, 16, n=0.0, e=40.0, alt=10.0, p4=0.0),
        nav(5, 21, n=0.0, e=0.0, alt=0.0, p4=0.0),
    ]
    # p4 = 0: a finite yaw of 0 (north) as pymavlink sent it -- ArduPilot Copter ignores WP yaw; we honour NaN only
    items[2:5] = [replace(it, param4=math.nan) for it in items[2:5]]
    cap = Capture()
    # WPNAV_JERK 20 m/s^3: with the default 1 m/s^3 an S-curve (AC_WPNav) needs 46 m to reach 8 m/s and back to
    # rest (jerk pulses of 2.5 s at WPNAV_ACCEL 2.5 m/s^2), more than this 40 m leg; at 20 it cruises from 27 m
    exe = MissionExecutor(items, *HOME, "ardupilot", cap, cap.mav, params={"WPNAV_SPEED": 800, "WPNAV_JERK": 20.0})
    assert exe.current_seq == 1  # seq 0 is home
    trace = fly(exe, 120.0)
    assert exe.finished and exe.wants_land and not exe.wants_rtl
    assert exe.reached_seqs == [1, 2, 3, 4]  # recording: MISSION_ITEM_REACHED 1..4, none for LAND
    assert [m.seq for m in cap.of("MISSION_ITEM_REACHED")] == [1, 2, 3, 4]
    assert exe.statustexts[:3] == ["Mission: 1 Takeoff", "Mission: 2 WP", "Reached command #2"]
    for _, seq, pos in exe.reached_log[1:]:
        tgt = {2: (40.0, 0.0, -10.0), 3: (40.0, 40.0, -15.0), 4: (0.0, 40.0, -10.0)}[seq]
        assert np.linalg.norm(pos - np.array(tgt)) <= 2.0  # WPNAV_RADIUS 200 cm
    assert cruise_hspeed(trace, 2) == pytest.approx(8.0, abs=0.15)  # WPNAV_SPEED 800 cm/s
    final = trace[-1][1]
    assert abs(final[2]) < 0.3 and math.hypot(final[0], final[1]) < 1.0  # landed at home
    # descent at LAND_SPEED (50 cm/s) below 5 m
    vz = [v[2] for _, p, v, _, s in trace if s == 5 and 1.0 < -p[2] < 5.0]
    assert np.median(vz) == pytest.approx(0.5, abs=0.05)


def test_interval_capture_and_gimbal_quaternion():
    items = [
        nav(0, 22, alt=5.0),
        do(1, 1000, p1=-90.0, p2=0.0),  # gimbal straight down
        do(2, 2000, p2=1.0, p3=3.0),  # 3 images, 1 s apart
        nav(3, 16, n=20.0, alt=5.0, p2=1.0),
    ]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, "px4", cap, cap.mav, params={"MPC_XY_CRUISE": 4.0})
    fly(exe, 40.0)
    ts = [c[0] for c in exe.images_captured]
    assert len(ts) == 3 and np.allclose(np.diff(ts), 1.0, atol=0.03)
    (m0, *_) = cap.of("CAMERA_IMAGE_CAPTURED")
    w, x, y, z = m0.q
    # camera x axis (optical axis) in NED = R * [1, 0, 0] points down
    r20 = 2 * (x * z - w * y)
    assert r20 == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_heading_from_waypoint_yaw_or_condition_yaw(flavour):
    """PX4 flies the waypoint's param4 yaw; ArduCopter ignores it (WP_YAW_BEHAVIOR faces the waypoint) unless a
    CONDITION_YAW precedes the leg."""
    if flavour == "px4":
        items = [nav(0, 22, alt=8.0), nav(1, 16, n=25.0, alt=8.0, p2=1.0, p4=90.0)]
    else:
        items = [
            MissionItem(0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0),
            nav(1, 22, alt=8.0),
            nav(2, 16, n=25.0, alt=8.0, p4=90.0),  # p4 ignored: faces north (travel)
            do(3, 115, p1=90.0, p2=0.0, p3=1.0, p4=0.0),  # CONDITION_YAW 90 deg absolute
            nav(4, 16, n=50.0, alt=8.0, p4=math.nan),
        ]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, flavour, cap, cap.mav)
    trace = fly(exe, 60.0)
    assert exe.finished

    def yaw_deg_near(n_m):
        return min((abs(p[0] - n_m), math.degrees(y)) for _, p, _, y, _ in trace)[1]

    if flavour == "px4":
        assert yaw_deg_near(20.0) == pytest.approx(90.0, abs=3.0)
    else:
        assert yaw_deg_near(20.0) == pytest.approx(0.0, abs=3.0)
        assert yaw_deg_near(45.0) == pytest.approx(90.0, abs=3.0)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_takeoff_climbs_where_it_is_then_px4_flies_to_the_item(flavour):
    """As the real binaries (2026-12-24, the crane mission from home 16.8 m from the take-off item): both climb where
    they armed; PX4 then flies to the take-off item's position and reports it reached there (navigator: its climb is
    a work item, then the item is a waypoint), ArduCopter's take-off is vertical only and it goes on to the next
    item from the top of its climb (the line that cut the crane before the start became a waypoint of its own)."""
    k = 0 if flavour == "px4" else 1  # ArduPilot: seq 0 is home
    items = [nav(k, 22, n=12.0, e=9.0, alt=6.0), nav(k + 1, 16, n=0.0, e=20.0, alt=6.0, p2=1.0, p4=0.0)]
    if k:
        items.insert(0, MissionItem(0, 0, 16, 0, 1, 0, 0, 0, 0, int(HOME[0] * 1e7), int(HOME[1] * 1e7), HOME[2], 0))
    cap = Capture()
    exe = MissionExecutor(items, *HOME, flavour, cap, cap.mav, params={})
    trace = fly(exe, 60.0)
    assert exe.reached_seqs == [k, k + 1]
    t_reached, _, at_takeoff = exe.reached_log[0]
    climb = [p for t, p, _, _, s in trace if s == k and -p[2] < 4.0]
    assert max(math.hypot(p[0], p[1]) for p in climb) < 0.3  # below 4 m: straight up over home
    if flavour == "px4":
        assert math.hypot(at_takeoff[0] - 12.0, at_takeoff[1] - 9.0) <= 2.0 + 0.05  # NAV_ACC_RAD
    else:
        assert math.hypot(at_takeoff[0], at_takeoff[1]) < 0.3
        leg = [p for t, p, _, _, s in trace if s == k + 1]
        assert max(p[0] for p in leg) < 0.5  # never went north towards the item


def test_takeoff_item_when_already_above_is_reached_without_descending():
    items = [nav(0, 22, alt=5.0), nav(1, 16, n=10.0, alt=12.0, p2=1.0)]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, "px4", cap, cap.mav)

    class Est:
        t_s = 0.0
        pos_ned_m = np.array([0.0, 0.0, -12.0])
        vel_ned_m_s = np.zeros(3)
        quat_wxyz = np.array([1.0, 0.0, 0.0, 0.0])

    sp = exe.update(0.0, Est())
    assert exe.reached_seqs == [0] and exe.current_seq == 1
    assert sp.pos_ned_m[2] == pytest.approx(-12.0)


def test_px4_loiters_at_the_last_waypoint_not_where_it_was_accepted():
    """With a large acceptance radius (param2 0 -> NAV_ACC_RAD, here 10 m: the parameter's own default) the last
    waypoint counts as reached 10 m early; PX4 then loiters at the waypoint itself, so the vehicle must settle there."""
    items = [nav(0, 22, alt=10.0), nav(1, 16, n=40.0, e=0.0, alt=10.0, p2=0.0)]
    cap = Capture()
    exe = MissionExecutor(items, *HOME, "px4", cap, cap.mav, params={"NAV_ACC_RAD": 10.0})
    done_at = []
    trace = fly(exe, 60.0, stop=lambda e: e.finished and (done_at.append(1) or len(done_at) > 50 * 12))
    final = trace[-1][1]
    assert exe.finished
    assert math.hypot(final[0] - 40.0, final[1]) < 0.3 and abs(final[2] + 10.0) < 0.3


def test_waypoints_are_flown_about_the_fixed_origin_when_home_has_moved():
    """Home moves to where the vehicle last armed; the local NED frame (the EKF origin) does not. A waypoint's
    position must come out the same whatever home is: only relative altitudes refer to home."""
    home_n = 30.0  # the vehicle armed 30 m north of the origin earlier (home), and now flies from the origin
    home_lat, home_lon, _ = pymap3d.ned2geodetic(home_n, 0.0, 0.0, *HOME)
    items = [nav(0, 22, alt=10.0), nav(1, 16, n=0.0, e=20.0, alt=10.0, p1=2.0, p2=0.5)]
    cap = Capture()
    exe = MissionExecutor(items, home_lat, home_lon, HOME[2], "px4", cap, cap.mav, params={}, origin=HOME)
    np.testing.assert_allclose(exe.item_ned_m(items[1]), [0.0, 20.0, -10.0], atol=0.01)
    fly(exe, 40.0)
    ((t_s, seq, pos),) = [r for r in exe.reached_log if r[1] == 1]
    assert math.hypot(pos[0] - 0.0, pos[1] - 20.0) <= 0.5 + 0.02
    lat, lon, _ = exe.ned_to_geodetic(np.array([0.0, 20.0, -10.0]))
    x, y = ll(0.0, 20.0)
    assert abs(lat * 1e7 - x) < 1 and abs(lon * 1e7 - y) < 1
