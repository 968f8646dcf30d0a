"""Client-side position feedback (mission/flight/stream/position_feedback.py): on PX4 the velocity sent gains K (setpoint -
estimate) (``mission fly --position-feedback K``), on ArduPilot the position sent gains G (setpoint - estimate)
(``--position-offset G``), bounded and from a fresh estimate only; on the PX4 flavour, whose estimate wanders as
real PX4's does, it holds the vehicle closer to the trajectory. Its stability after a kick: test_feedback_kick.py."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from realutil import REPO, plan_short

from mission.flight.report.flightlog import FlightLog
from mission.flight.stream.position_feedback import (
    DEFAULT_LIMIT_M_S,
    DEFAULT_OFFSET_LIMIT_M,
    MAX_ESTIMATE_AGE_S,
    VELOCITY_BIAS_LIMIT_M_S,
    feedback_offset_ned,
    feedback_velocity_ned,
    feedback_yaw_rate_ned,
    velocity_estimate_bias_ned,
    within_speed,
)
from mission.planning.plan_io import load_plan


def test_feedback_is_the_gain_times_the_error_capped_and_only_from_a_fresh_estimate():
    sp, est = np.array([1.0, 2.0, -5.0]), np.array([0.9, 2.2, -5.0])
    assert np.allclose(feedback_velocity_ned(sp, est, 0.02, 3.0), [0.3, -0.6, 0.0])
    assert np.all(feedback_velocity_ned(sp, est, 0.02, 0.0) == 0.0)  # off
    assert np.all(feedback_velocity_ned(sp, None, 0.02, 3.0) == 0.0)  # no estimate yet
    assert np.all(feedback_velocity_ned(sp, est, MAX_ESTIMATE_AGE_S + 0.01, 3.0) == 0.0)  # stale telemetry
    # a few ms younger than the setpoint's grid time is fed back too; far from it either way is not (a clock reset)
    assert np.allclose(feedback_velocity_ned(sp, est, -0.01, 3.0), [0.3, -0.6, 0.0])
    assert np.all(feedback_velocity_ned(sp, est, -MAX_ESTIMATE_AGE_S - 0.01, 3.0) == 0.0)
    # the estimate is carried to the setpoint's moment with its velocity: 0.05 s old at 2 m/s north is 0.1 m on
    assert np.allclose(
        feedback_velocity_ned(sp, est, 0.05, 3.0, estimate_vel_ned_m_s=np.array([2.0, 0, 0])), [0.0, -0.6, 0.0]
    )
    assert np.allclose(
        feedback_velocity_ned(sp, est, -0.05, 3.0, estimate_vel_ned_m_s=np.array([2.0, 0, 0])), [0.6, -0.6, 0.0]
    )
    far = feedback_velocity_ned(sp, est + np.array([10.0, 0.0, 0.0]), 0.02, 3.0)
    assert np.isclose(np.linalg.norm(far), DEFAULT_LIMIT_M_S) and far[0] < 0  # capped, same direction
    assert np.all(feedback_velocity_ned(sp, np.array([np.nan, 0, 0]), 0.02, 3.0) == 0.0)


def test_offset_is_the_gain_times_the_error_capped_and_only_from_a_fresh_estimate():
    sp, est = np.array([1.0, 2.0, -5.0]), np.array([0.9, 2.2, -5.05])
    assert np.allclose(feedback_offset_ned(sp, est, 0.02, 0.8), [0.08, -0.16, 0.04])  # metres, not m/s
    assert np.all(feedback_offset_ned(sp, est, 0.02, 0.0) == 0.0)
    assert np.all(feedback_offset_ned(sp, None, 0.02, 0.8) == 0.0)
    assert np.all(feedback_offset_ned(sp, est, MAX_ESTIMATE_AGE_S + 0.01, 0.8) == 0.0)
    # carried to the setpoint's moment: 0.05 s old at 2 m/s north is 0.1 m on, no error left north
    assert np.allclose(feedback_offset_ned(sp, est, 0.05, 0.8, estimate_vel_ned_m_s=np.array([2.0, 0, 0]))[0], 0.0)
    far = feedback_offset_ned(sp, est + np.array([0.0, 0.0, 3.0]), 0.02, 0.8)
    assert np.isclose(np.linalg.norm(far), DEFAULT_OFFSET_LIMIT_M) and far[2] < 0  # capped, back up
    assert np.all(feedback_offset_ned(sp, np.array([0, np.inf, 0]), 0.02, 0.8) == 0.0)


def test_feedback_never_takes_the_sent_velocity_past_the_vehicle_speed():
    v, fb = np.array([2.9, 0.0, 0.0]), np.array([0.5, 0.5, 0.0])
    out = within_speed(v, fb, 3.0)
    # the part across the plan is kept, the part along it shortened to what is left of the limit
    assert np.isclose(np.linalg.norm(v + out), 3.0) and out[1] == 0.5 and 0.0 < out[0] < 0.1
    assert np.allclose(within_speed(v, -fb, 3.0), -fb)  # slowing down is always allowed
    assert np.allclose(within_speed(np.zeros(3), fb, 3.0), fb)  # well inside: untouched
    assert np.all(within_speed(np.array([3.0, 0, 0]), np.array([0.5, 0, 0]), 3.0) == 0.0)  # at the limit, adding
    # at the limit a vertical correction still goes out (it costs 0.015 m/s, second order), the speeding-up doesn't
    at_limit, up_and_on = np.array([2.97, 0.0, 0.0]), np.array([0.3, 0.0, -0.3])
    out = within_speed(at_limit, up_and_on, 3.0)
    assert out[2] == -0.3 and np.isclose(np.linalg.norm(at_limit + out), 3.0) and out[0] < 0.03
    # sideways more than the limit leaves: shortened too, never past the limit
    out = within_speed(np.array([2.9, 0.0, 0.0]), np.array([0.0, 2.0, 0.0]), 3.0)
    assert np.isclose(np.linalg.norm(np.array([2.9, 0.0, 0.0]) + out), 3.0) and out[0] == 0.0
    # a plan already over the limit: nothing that adds speed or sideways, slowing down kept
    out = within_speed(np.array([3.2, 0.0, 0.0]), np.array([-0.5, 0.4, 0.0]), 3.0)
    assert out[0] == -0.5 and np.linalg.norm(np.array([3.2, 0, 0]) + out) <= 3.0 + 1e-9
    rng = np.random.default_rng(7)
    for _ in range(500):  # whatever the directions: never past the limit unless the plan alone is
        v, fb = rng.normal(size=3) * 2.0, rng.normal(size=3)
        assert np.linalg.norm(v + within_speed(v, fb, 3.0)) <= max(3.0, np.linalg.norm(v) + 1e-9) + 1e-9


def test_velocity_estimate_bias_is_its_lead_over_its_own_position():
    t = np.arange(0.0, 2.0, 0.02)
    a = np.array([1.5, -0.5, 0.2])
    pos = 0.5 * t[:, None] ** 2 * a  # accelerating: a lag-free comparison reads no bias
    assert np.allclose(velocity_estimate_bias_ned(t, pos, t[:, None] * a), 0.0, atol=1e-9)
    ahead = np.array([0.4, 0.0, -0.1])  # the estimate's velocity 0.4 m/s north ahead of its position's rate
    assert np.allclose(velocity_estimate_bias_ned(t, pos, t[:, None] * a + ahead), ahead)
    jump = pos.copy()
    jump[-3:] += np.array([0.0, 3.0, 0.0])  # a position reset: capped, never a dash
    assert np.isclose(np.linalg.norm(velocity_estimate_bias_ned(t, jump, t[:, None] * a)), VELOCITY_BIAS_LIMIT_M_S)
    assert np.all(velocity_estimate_bias_ned(t[:10], pos[:10], t[:10, None] * a + ahead) == 0.0)  # 0.18 s: too short
    assert np.all(velocity_estimate_bias_ned(t[:2], pos[:2], t[:2, None] * a + ahead) == 0.0)


def test_yaw_feedback_is_the_gain_times_the_wrapped_error_capped():
    assert np.isclose(feedback_yaw_rate_ned(0.10, 0.08, 0.01, 2.0), 0.04)
    assert np.isclose(feedback_yaw_rate_ned(np.pi - 0.01, -np.pi + 0.01, 0.01, 2.0), -0.04)  # across +-pi
    assert np.isclose(feedback_yaw_rate_ned(0.10, 0.08, 0.05, 2.0, yaw_rate_estimate_rad_s=0.2), 0.02)  # carried on
    assert feedback_yaw_rate_ned(1.0, 0.0, 0.01, 5.0) == pytest.approx(0.2)  # capped
    assert feedback_yaw_rate_ned(0.1, None, 0.01, 2.0) == 0.0 and feedback_yaw_rate_ned(0.1, 0.0, 0.5, 2.0) == 0.0


def _fly(plan, tmp_path, gain: float) -> tuple[dict, FlightLog]:
    log = tmp_path / f"k{gain:g}.jsonl"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "fly",
            str(plan),
            "--sitl",
            "--json",
            "--log",
            str(log),
            "--position-feedback",
            f"{gain:g}",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )
    assert r.returncode in (0, 3), r.stderr[-2000:]
    return json.loads(r.stdout)["tracking"], FlightLog.load(log)


@pytest.mark.timeout(400)
def test_px4_flavour_tracks_closer_with_position_feedback(tmp_path):
    """Same plan, same seed: K = 3 1/s against none. Real PX4 SIH on this plan (3 flights each, docs/flight.md):
    RMS 0.36-0.50 m without, 0.16-0.22 m with; the built-in flavour 0.45 -> 0.21 m."""
    plan = plan_short(tmp_path, ("L9", "R9"))
    off, log_off = _fly(plan, tmp_path, 0.0)
    on, log_on = _fly(plan, tmp_path, 3.0)
    assert on["rms_error_m"] < 0.7 * off["rms_error_m"], (on, off)
    # the log keeps the planned velocity as v and the feedback apart as fb, only when it is on
    sp_on = [r for r in log_on.of("sp") if r.get("seg") == "inspection"]
    assert sp_on and all("fb" in r for r in sp_on[10:])
    assert (
        max(float(np.linalg.norm(r["fb"])) for r in sp_on if "fb" in r) <= DEFAULT_LIMIT_M_S + 1e-4
    )  # the log keeps 5 decimals
    assert not any("fb" in r for r in log_off.of("sp"))
    # the speed bound is on the position's speed: planned + feedback - the estimate's velocity bias (vb), logged
    limit = load_plan(plan).config.vehicle.max_speed_m_s
    biased = [r for r in sp_on if "vb" in r]
    assert len(biased) > 0.9 * len(sp_on) and max(np.linalg.norm(r["vb"]) for r in biased) > 0.01
    for r in biased:
        v, fb, vb = (np.array(r[k], dtype=float) for k in ("v", "fb", "vb"))
        assert np.linalg.norm(v + fb - vb) <= max(limit, np.linalg.norm(v - vb)) + 1e-4, r


@pytest.mark.parametrize(
    "flag,value", [("--position-feedback", "-1"), ("--position-offset", "1"), ("--send-ahead", "0.5")]
)
def test_feedback_out_of_range_is_one_line(tmp_path, flag, value):
    r = subprocess.run(
        [sys.executable, "-m", "mission", "fly", str(tmp_path), "--sitl", flag, value],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and flag in r.stderr, r.stderr


def test_velocity_form_is_refused_on_ardupilot_before_anything_is_sent(tmp_path):
    """ArduCopter's GUIDED shapes its target: K (setpoint - estimate) added to the velocity cycles there after a kick
    (test_feedback_kick.py), so the flight stops at the start, in one line, nothing armed or streamed."""
    plan = plan_short(tmp_path, ("L9", "L8"))
    log = tmp_path / "refused.jsonl"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "fly",
            str(plan),
            "--sitl",
            "--autopilot",
            "ardupilot",
            "--position-feedback",
            "3",
            "--log",
            str(log),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert r.returncode == 1 and r.stderr.strip().count("\n") == 0, r.stderr
    assert "--position-feedback" in r.stderr and "--position-offset" in r.stderr, r.stderr
    if log.exists():
        flight = FlightLog.load(log)
        assert not flight.of("sp") and not any("arm" in text for _, text in flight.events())
