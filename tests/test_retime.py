"""Vertical limits in the config and the planner, the per-leg re-timing to a vehicle's limits, the vehicle-limit table
and the feedforward's identification (pure functions; the real autopilots: tests/test_real_tracking.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from mavshared.errors import ConfigError
from mission.config import DEFAULT_MAX_DESCENT_M_S, parse_config
from mission.flight.stream.feedforward import (
    body_z_ned,
    feedforward_acceleration,
    fit_acceleration_lag,
    fit_linear_drag,
    identification_direction_enu,
)
from mission.flight.stream.limits import BINDING, effective_limits
from mission.planning.minsnap import KinematicLimits, peak_kinematics, stretch, stretch_needed
from mission.planning.pipeline import plan_mission
from mission.planning.retime import leg_bounds_s, replay_retiming, retime_plan

REPO = Path(__file__).resolve().parents[1]


def _data(names=("L9", "R9")):
    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in names]
    data["route"]["order"] = list(names)
    data["route"]["optimise_order"] = False  # visited in that order, not reordered by the tour
    return data


@pytest.fixture(scope="module")
def plan():
    return plan_mission(parse_config(_data(), "short"))


# --- config -------------------------------------------------------------------------------------------------
def test_vertical_limits_default_and_validated():
    v = parse_config(_data(), "c").vehicle
    assert v.descent_m_s == DEFAULT_MAX_DESCENT_M_S and v.climb_m_s == 2.5
    assert v.vertical_acceleration_m_s2 == v.max_acceleration_m_s2
    for field, value in (("max_descent_m_s", 4.0), ("max_climb_m_s", -1.0), ("max_vertical_acceleration_m_s2", 9.0)):
        data = _data()
        data["vehicle"][field] = value
        with pytest.raises(ConfigError) as err:
            parse_config(data, "crane.yaml")
        assert field in str(err.value) and "\n" not in str(err.value) and err.value.exit_code == 2


def test_planner_respects_climb_and_descent(plan):
    pk = peak_kinematics(plan.after)
    veh = plan.config.vehicle
    assert pk["descent_m_s"] <= veh.descent_m_s * 1.001
    assert pk["climb_m_s"] <= veh.climb_m_s * 1.001
    assert pk["accel_up_m_s2"] <= veh.vertical_acceleration_m_s2 * 1.001
    assert pk["speed_m_s"] <= veh.max_speed_m_s * 1.001 and pk["accel_m_s2"] <= veh.max_acceleration_m_s2 * 1.001
    data = _data()
    data["vehicle"]["max_descent_m_s"] = 0.8
    slow = plan_mission(parse_config(data, "slow descent"))
    assert peak_kinematics(slow.after)["descent_m_s"] <= 0.8 * 1.001
    assert slow.after.duration_s > plan.after.duration_s


# --- re-timing ----------------------------------------------------------------------------------------------
def test_stretch_scales_each_derivative(plan):
    leg = plan.after.segment(0)
    k = 1.7
    s = stretch(leg, k)
    t = np.linspace(0, leg.duration_s, 50)
    for d in range(4):
        np.testing.assert_allclose(s.evaluate(t * k, d), leg.evaluate(t, d) / k**d, atol=1e-9)
    lim = KinematicLimits(jerk_xy_m_s3=peak_kinematics(leg)["jerk_xy_m_s3"] / 8.0)
    need, which = stretch_needed(leg, lim)
    assert which == "jerk_xy_m_s3" and need == pytest.approx(2.0, rel=1e-9)


def test_retime_only_the_legs_over_the_limit(plan):
    pk_legs = []
    for t0, t1 in leg_bounds_s(plan):
        m = np.linspace(t0, t1, 4000)
        pk_legs.append(float(np.max(-plan.after.evaluate(m, 1)[:, 2])))
    lim = KinematicLimits(descent_m_s=0.9 * max(pk_legs))
    new, rep = retime_plan(plan, lim)
    assert len(rep.legs) == len(plan.viewpoints) + 1
    for leg, pk in zip(rep.legs, pk_legs):
        if pk <= lim.descent_m_s:
            assert leg.factor == 1.0 and leg.bound_by is None
            assert leg.duration_after_s == pytest.approx(leg.duration_before_s, abs=1e-9)
        else:
            assert leg.factor == pytest.approx(pk / lim.descent_m_s, rel=2e-3) and leg.bound_by == "descent_m_s"
    assert peak_kinematics(new.after)["descent_m_s"] <= lim.descent_m_s * 1.001
    # same geometry, hovers unchanged, viewpoint times moved with the legs before them
    np.testing.assert_allclose(
        new.after.evaluate(new.viewpoint_times_s), plan.after.evaluate(plan.viewpoint_times_s), atol=1e-6
    )
    assert rep.duration_after_s == pytest.approx(new.after.duration_s)
    assert rep.duration_after_s - rep.duration_before_s == pytest.approx(
        sum(leg.duration_after_s - leg.duration_before_s for leg in rep.legs)
    )
    hold = plan.config.planning.hold_s
    vt = new.viewpoint_times_s
    for t in vt:  # at rest through each hover
        assert np.linalg.norm(new.after.evaluate(np.linspace(t, t + hold, 20), 1), axis=1).max() < 1e-6


def test_retime_within_limits_is_the_same_plan(plan):
    new, rep = retime_plan(plan, KinematicLimits(speed_m_s=100.0, jerk_xy_m_s3=1e3))
    assert new is plan and not rep.changed and rep.binding == []


def test_a_flight_logs_retiming_replays_to_the_plan_it_flew(plan):
    """A report made afterwards from a flight log judges the flight against the plan as flown: the leg factors the
    log records (``Retiming.as_dict``, rounded to 4 decimals) give back the re-timed plan."""
    new, rep = retime_plan(plan, KinematicLimits(descent_m_s=0.5, speed_m_s=2.0))
    assert rep.changed
    factors = [leg["factor"] for leg in rep.as_dict()["legs"]]
    replayed = replay_retiming(plan, factors)
    np.testing.assert_allclose(replayed.viewpoint_times_s, new.viewpoint_times_s, atol=0.01)
    assert replayed.after.duration_s == pytest.approx(new.after.duration_s, abs=0.01)
    with pytest.raises(ValueError, match="leg factors"):
        replay_retiming(plan, factors[:-1])


# --- vehicle limits -----------------------------------------------------------------------------------------
def test_px4_limits_from_params():
    vl = effective_limits(
        "px4", {"MPC_XY_VEL_MAX": 12.0, "MPC_Z_VEL_MAX_DN": 1.5, "MPC_ACC_HOR_MAX": 5.0, "MPC_TILTMAX_AIR": 45.0}
    )
    assert vl.limits.descent_m_s == pytest.approx(1.5 * 0.85)  # binds in offboard: 15 % margin
    assert vl.limits.accel_xy_m_s2 == pytest.approx(5.0 * 0.98)  # g tan 45 = 9.8 is looser than MPC_ACC_HOR_MAX
    assert vl.source["accel_xy_m_s2"] == "MPC_ACC_HOR_MAX"
    assert "MPC_Z_VEL_MAX_UP" in vl.missing and vl.limits.climb_m_s is None


def test_ardupilot_limits_from_params_in_si():
    vl = effective_limits(
        "ardupilot", {"WPNAV_SPEED_DN": 150.0, "WPNAV_ACCEL_Z": 100.0, "PSC_JERK_XY": 5.0, "ANGLE_MAX": 3000.0}
    )
    assert vl.limits.descent_m_s == pytest.approx(1.5 * 0.98)
    assert vl.limits.accel_up_m_s2 == vl.limits.accel_down_m_s2 == pytest.approx(0.98)
    assert vl.limits.jerk_xy_m_s3 == pytest.approx(5.0 * 0.85) and "PSC_JERK_XY" in BINDING
    assert vl.limits.accel_xy_m_s2 == pytest.approx(9.80665 * np.tan(np.radians(30)) * 0.85)


# --- feedforward --------------------------------------------------------------------------------------------
def _simulated_flight(c=0.8, lag_s=0.12, dt=0.02, seconds=12.0, wind_ned_m_s=(0.0, 0.0, 0.0)):
    """A point mass with linear drag c on its velocity through the air (ground velocity - wind) whose thrust
    acceleration follows a commanded one ``lag_s`` late: telemetry (velocity NED, roll/pitch/yaw) as the
    identification sees it."""
    t = np.arange(0, seconds, dt)
    cmd = np.stack([2.0 * np.sin(1.1 * t), 1.5 * np.sin(0.7 * t + 1), 0.3 * np.sin(0.5 * t)], 1)
    thrust_acc = np.stack([np.interp(t - lag_s, t, cmd[:, i]) for i in range(3)], 1)
    v = np.zeros_like(cmd)
    for k in range(1, len(t)):
        v[k] = v[k - 1] + (thrust_acc[k - 1] - c * (v[k - 1] - np.asarray(wind_ned_m_s))) * dt
    g = 9.80665
    f = np.column_stack([thrust_acc[:, :2], thrust_acc[:, 2] - g])  # -T b
    b = -f / np.linalg.norm(f, axis=1)[:, None]
    yaw = 0.3 * np.ones_like(t)
    # invert b = body z (ZYX): solve roll/pitch for the given yaw
    bx, by = b[:, 0] * np.cos(yaw) + b[:, 1] * np.sin(yaw), -b[:, 0] * np.sin(yaw) + b[:, 1] * np.cos(yaw)
    pitch = np.arctan2(bx, b[:, 2])
    roll = np.arcsin(np.clip(-by, -1, 1))
    np.testing.assert_allclose(body_z_ned(roll, pitch, yaw), b, atol=1e-9)
    return t, v, np.column_stack([roll, pitch, yaw]), cmd


def test_drag_and_lag_identified_from_telemetry():
    t, v, rpy, cmd = _simulated_flight(c=0.8, lag_s=0.12)
    fit = fit_linear_drag(t, v, t, rpy)
    assert fit is not None and fit.c_per_s == pytest.approx(0.8, abs=0.03)
    from mission.flight.stream.feedforward import thrust_acceleration_ned

    real = thrust_acceleration_ned(t, v, t, rpy, fit.c_per_s)
    lag, corr = fit_acceleration_lag(t, cmd, real)
    assert lag == pytest.approx(0.12, abs=0.015) and corr > 0.95
    assert fit_linear_drag(t[:10], v[:10], t, rpy) is None  # too little to say


def test_drag_is_identified_through_a_steady_wind():
    """Drag acts on the velocity through the air: in a 3.6 m/s wind the fit still reads c, and the wind beside it
    (a drag fitted on the ground velocity alone read 4.09 1/s for 1.0 in the built-in SITL's 5 m/s wind)."""
    t, v, rpy, _ = _simulated_flight(c=0.8, wind_ned_m_s=(-3.0, 2.0, 0.0))
    fit = fit_linear_drag(t, v, t, rpy)
    assert fit.c_per_s == pytest.approx(0.8, abs=0.03)
    assert fit.air_velocity_ned_m_s == pytest.approx((-3.0, 2.0), abs=0.1)
    t, v, rpy, _ = _simulated_flight(c=0.8)
    calm = fit_linear_drag(t, v, t, rpy)
    assert calm.air_velocity_ned_m_s == pytest.approx((0.0, 0.0), abs=0.05)


def test_feedforward_acceleration_leads_and_adds_drag():
    t = np.linspace(0, 2, 201)
    vel = np.column_stack([t, 0 * t, 0 * t])
    acc = np.column_stack([np.ones_like(t), 0 * t, 0 * t])
    out = feedforward_acceleration(t, vel, acc, 0.5, 0.1)
    np.testing.assert_allclose(out[:100, 0], 1.0 + 0.5 * (t[:100] + 0.1), atol=1e-9)
    assert out[-1, 0] == pytest.approx(1.0 + 0.5 * 2.0)  # held at the end


def test_identification_direction_keeps_clear_of_the_crane(plan):
    d = identification_direction_enu(plan)
    assert d is not None and abs(np.linalg.norm(d) - 1) < 1e-9 and d[2] == 0
