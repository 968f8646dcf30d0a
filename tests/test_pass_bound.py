"""The blur bound through a pass of a fly-through (issue #26): the speed and yaw rate the stream commands, the
autopilot's own P terms included (position_feedback.within_pass_speed / within_pass_heading, PassSpeedSource), the
capture gate's prediction (capture_gate.py), and the report's exposure frame and speed (exposures.py)."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from mavshared.frames import wrap_pi
from mission.flight.report.exposures import SPEED_HALF_WINDOW_S, track_speed_m_s
from mission.flight.report.flight_report import in_flown_frame
from mission.flight.report.flightlog import FlightLog
from mission.flight.stream.capture_gate import capture_ready, predicted_speed_m_s, predicted_yaw_rate_rad_s
from mission.flight.stream.position_feedback import within_pass_heading, within_pass_speed
from mission.flight.stream.setpoint_sources import PassSpeedSource, TableSource
from mission.planning.camera import CaptureBounds

#: PX4 v1.16's defaults (MPC_XY_P, MC_YAW_P), 1/s
PX4_XY_P, PX4_YAW_P = 0.95, 2.8


def test_the_pass_speed_bound_holds_the_total_the_vehicle_is_commanded():
    """Random planned velocities, errors and feedbacks: planned + PX4's own P term + our feedback never beyond the
    limit; a total already within it is left alone; and the part across the planned velocity keeps what room is
    left."""
    rng = np.random.default_rng(3)
    limit = 0.29
    for _ in range(2000):
        v_plan = rng.normal(size=3) * rng.uniform(0, 0.4)
        err = rng.normal(size=3) * rng.uniform(0, 0.5)
        fb = 3.0 * err  # the velocity form's K e
        base = v_plan + PX4_XY_P * err
        out = within_pass_speed(v_plan, base, fb, limit)
        total = base + out
        assert np.linalg.norm(total) <= limit + 1e-9
        if np.linalg.norm(base + fb) <= limit:
            np.testing.assert_allclose(out, fb)
    # 0.3 m behind on a 0.175 m/s pass: planned + K e + MPC_XY_P e = 1.36 m/s; held to the limit, along the pass
    v = np.array([0.175, 0.0, 0.0])
    e = np.array([0.3, 0.0, 0.0])
    out = within_pass_speed(v, v + PX4_XY_P * e, 3.0 * e, limit)
    np.testing.assert_allclose(v + PX4_XY_P * e + out, [limit, 0.0, 0.0], atol=1e-12)
    # sideways: the speed along the pass kept, the correction across shortened to the room the limit leaves
    e = np.array([0.0, 0.2, 0.0])
    out = within_pass_speed(v, v + PX4_XY_P * e, 3.0 * e, limit)
    total = v + PX4_XY_P * e + out
    assert total[0] == pytest.approx(0.175) and total[1] == pytest.approx(np.sqrt(limit**2 - 0.175**2))


def test_the_pass_heading_bound_counts_the_autopilots_own_heading_gain():
    """The yaw rate PX4 turns at (MC_YAW_P x the heading error it is sent + the rate sent) within the limit, for any
    heading error and feedback rate; with no own gain only the rate is capped and the heading goes as planned."""
    rng = np.random.default_rng(5)
    limit = 0.01
    for _ in range(2000):
        est = rng.uniform(-np.pi, np.pi)
        yaw_sp = est + rng.normal() * 0.05
        rate_sp = rng.normal() * 0.05
        yaw, rate = within_pass_heading(yaw_sp, rate_sp, est, 0.0, PX4_YAW_P, limit)
        assert PX4_YAW_P * abs(float(wrap_pi(yaw - est))) + abs(rate) <= limit + 1e-9
    assert within_pass_heading(0.3, 0.05, 0.0, 0.0, 0.0, limit) == (0.3, limit)
    # a stale estimate (beyond MAX_ESTIMATE_AGE_S): the planned heading, the rate capped
    assert within_pass_heading(0.3, -0.05, 0.0, 1.0, PX4_YAW_P, limit) == (0.3, -limit)


def test_the_pass_source_marks_the_setpoints_of_each_pass():
    t = np.linspace(0.0, 10.0, 501)
    vel = np.column_stack([np.full_like(t, 0.1), np.where(t < 5.0, 0.0, 0.5), np.zeros_like(t)])
    table = TableSource("inspection", t, np.cumsum(vel, axis=0) * 0.02, vel, np.zeros_like(vel), t * 0, t * 0)
    src = PassSpeedSource(table, [2.0, 6.0], 0.75, 0.29, 0.01)
    assert src.setpoint_at(1.0).pass_speed_limit_m_s is None
    sp = src.setpoint_at(2.5)
    assert sp.pass_speed_limit_m_s == pytest.approx(0.29) and sp.pass_yaw_rate_limit_rad_s == pytest.approx(0.01)
    assert src.setpoint_at(2.8).pass_speed_limit_m_s is None
    # faster than the limit there: the plan's own speed (the pass decelerating into it is not slowed further)
    assert src.setpoint_at(5.5).pass_speed_limit_m_s == pytest.approx(np.hypot(0.1, 0.5))


def _bounds() -> CaptureBounds:
    """The default camera's bounds (mission/planning/camera.py): 0.5848 m/s, 0.1005 rad/s for 1 px."""
    return CaptureBounds(5.848e-4, 9950.0, 0.001, 1.0, 0.5848, 0.1005, 0.0)


def _telemetry(speed_m_s: float, yaw_rate_rad_s: float, *, vel_bias_m_s: float = 0.0, rate_hz: float = 50.0):
    """A second of 50 Hz LOCAL_POSITION_NED and ATTITUDE of a vehicle flying north at ``speed_m_s`` through the
    origin at t = 1, its velocity estimate ``vel_bias_m_s`` ahead of its position's rate (EKF2's velocity error)."""
    t = np.arange(int(rate_hz) + 1) / rate_hz
    pos = collections.deque(
        (
            (float(x), np.array([speed_m_s * (x - 1.0), 0.0, -20.0]), np.array([speed_m_s + vel_bias_m_s, 0, 0]))
            for x in t
        ),
        maxlen=64,
    )
    yaw = collections.deque(((float(x), 0.3 + yaw_rate_rad_s * x) for x in t), maxlen=24)
    return pos, yaw


def test_the_capture_gate_predicts_the_speed_from_the_position_and_waits_for_a_quiet_moment():
    b = _bounds()
    vp = np.array([0.0, 0.0, -20.0])
    pos, yaw = _telemetry(0.2, 0.0)
    assert predicted_speed_m_s(pos) == pytest.approx(0.2, abs=1e-9)
    assert predicted_yaw_rate_rad_s(yaw) == pytest.approx(0.0, abs=1e-12)
    assert capture_ready(1.0, pos, yaw, vp, b, 0.6, 0.3)  # 0.34 px predicted
    # EKF2's velocity 0.4 m/s ahead of its position's rate: its velocity less the bias is what the position does
    pos_b, _ = _telemetry(0.2, 0.0, vel_bias_m_s=0.4)
    assert predicted_speed_m_s(pos_b) == pytest.approx(0.2, abs=1e-9)
    assert not capture_ready(1.0, *_telemetry(0.4, 0.0), vp, b, 0.6, 0.3)  # 0.68 px
    assert not capture_ready(1.0, *_telemetry(0.1, 0.05), vp, b, 0.6, 0.3)  # 0.17 + 0.50 px
    assert not capture_ready(1.0, pos, yaw, vp + [0.4, 0.0, 0.0], b, 0.6, 0.3)  # 0.4 m from its viewpoint
    assert not capture_ready(1.0, collections.deque(list(pos)[:2]), yaw, vp, b, 0.6, 0.3)  # no telemetry to tell
    assert not capture_ready(1.3, pos, yaw, vp, b, 0.6, 0.3)  # the newest 0.3 s old: a stalled stream


def test_an_exposure_is_judged_in_the_frame_flown_at_its_tracks_speed(tmp_path):
    """The geotag's altitude less the home's GPS altitude error (HOME_POSITION against the plan's ground), as the
    offboard flight flies its altitudes; and the exposure's speed the track's displacement over +-0.25 s."""
    from test_flythrough import _data

    from mission.config import parse_config
    from mission.flight.stream.setpoints import takeoff_ground_enu_m

    class _Plan:  # what in_flown_frame reads of a plan: its config and take-off point
        config = parse_config(_data(("L6",)), "x")
        start_enu_m = np.zeros(3) + [0.0, 0.0, config.route.takeoff_altitude_m]

    ground = _Plan.config.site.ground_altitude_amsl_m + float(takeoff_ground_enu_m(_Plan)[2])
    log = FlightLog.create(tmp_path / "f.jsonl", keep=True)
    log.record("meta", 1.0, home={"lat_deg": 31.2, "lon_deg": 121.4, "alt_m": ground + 0.289, "local_ned_m": [0, 0, 0]})
    caps = [{"k": "cam", "t": 5.0, "lla": [31.2, 121.4, ground + 20.289]}, {"k": "cam", "t": 6.0}]
    out = in_flown_frame(caps, log, _Plan)
    assert out[0]["lla"][2] == pytest.approx(ground + 20.0, abs=1e-9) and out[1] == caps[1]
    assert caps[0]["lla"][2] == pytest.approx(ground + 20.289)  # the records themselves untouched
    t = np.linspace(0.0, 2.0, 101)
    track = np.column_stack([0.3 * t, np.sin(8 * t) * 0.0, np.zeros_like(t)])
    assert track_speed_m_s(1.0, t, track) == pytest.approx(0.3)
    assert track_speed_m_s(2.0 - SPEED_HALF_WINDOW_S / 2, t, track) is None  # the track does not cover it
