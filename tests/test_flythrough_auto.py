"""Capture on the move in AUTO (issue #26, mission/flight/items/passes.py): where each firmware's capture item lands
and the items that put it at the viewpoint, and the boom's left face flown through in AUTO on the built-in SITL
(ArduPilot flavour: the PX4 flavour's estimate wanders by tenths of a metre, as the real PX4 SIH's does) with one
image per viewpoint within the corridor, d_work and the blur bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_flythrough import _data, assert_exposures_within_bounds

from mavshared.mission_item import CMD_DO_CHANGE_SPEED, CMD_IMAGE_START_CAPTURE, CMD_NAV_WAYPOINT
from mission.config import parse_config
from mission.flight.items.build import build_mission
from mission.flight.items.passes import (
    AP_MIN_LEG_M,
    ardupilot_brake_m,
    mission_passes,
    reach_offset_m,
    roi_pass_speed_m_s,
)
from mission.flight.items.px4_auto import PX4_ACCEPTANCE_RADIUS_M
from mission.planning.camera import PASS_SPEED_SHARE, capture_bounds
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan
from sitl.mission.smoothing import scurve_profile

NAMES = ("L6", "L5", "L4", "L7")


@pytest.fixture(scope="module")
def boom():
    return plan_mission(parse_config(_data(NAMES), "boom"))


@pytest.fixture(scope="module")
def crane():
    return plan_mission(parse_config(_data(), "crane"))


def test_the_roi_pass_speed_keeps_motion_and_turn_within_the_bound(boom):
    """Under an ROI the heading turns at v / d_work as the vehicle passes: the smear of both at the ROI pass speed
    is PASS_SPEED_SHARE of the budget (by hand: 1/GSD = f_px/d_work for this camera, so half the speed bound)."""
    b = capture_bounds(boom.config.camera)
    v = roi_pass_speed_m_s(boom)
    assert b.blur_px(v, v / boom.d_work_m) == pytest.approx(PASS_SPEED_SHARE * b.max_blur_px, rel=1e-9)
    assert v == pytest.approx(PASS_SPEED_SHARE * b.speed_m_s / 2, rel=1e-3)


def test_px4_reaches_the_pass_waypoint_at_the_viewpoint():
    """PX4 takes a waypoint as reached within its acceptance radius horizontally and NAV_MC_ALT_RAD vertically: coming
    along a line, at ``reach_offset_m`` before it, which is where the viewpoint is put."""
    for u in (np.array([1.0, 0.0, 0.0]), np.array([0.6, 0.0, 0.8]), np.array([0.0, 0.28, -0.96])):
        s = reach_offset_m(u, 1.0, 0.8)
        p = -s * u  # the point s before the waypoint at the origin
        assert math.hypot(p[0], p[1]) <= 1.0 + 1e-9 and abs(p[2]) <= 0.8 + 1e-9
        q = -(s + 0.01) * u  # a centimetre earlier it is not yet reached
        assert math.hypot(q[0], q[1]) > 1.0 or abs(q[2]) > 0.8


def test_arducopter_passes_after_its_brake_point_below_the_pass_speed(boom):
    """ArduCopter's S-curve over the brake leg after a viewpoint (rest to rest, WPNAV_JERK 1 m/s^3, WPNAV_ACCEL
    2.5 m/s^2) peaks at the ROI pass speed: its corner at the viewpoint is no faster."""
    v = roi_pass_speed_m_s(boom)
    prof = scurve_profile(ardupilot_brake_m(v), 10.0, 2.5, 1.0)
    assert prof.v_peak_m_s == pytest.approx(v, rel=1e-3)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_fly_through_items_pass_each_viewpoint(crane, flavour):
    """Each passed viewpoint's waypoint has no hold and its capture right after it. PX4: the approach point's
    DO_CHANGE_SPEED (the pass speed's horizontal part), the waypoint past the viewpoint by the reach offset along the
    approach, the cruise speed again after the capture. ArduCopter: no speed change, the brake point next."""
    ms = build_mission(crane, flavour=flavour)
    passes = mission_passes(crane, flavour)
    items = ms.mission
    cruise = crane.config.vehicle.max_speed_m_s
    speeds = np.linalg.norm(crane.after.evaluate(crane.exposure_times_s, 1), axis=1)
    for k, (vp, v) in enumerate(zip(crane.viewpoints, speeds)):
        pas = passes[vp.name]
        leg = float(np.linalg.norm(np.diff(crane.corrected_legs[k], axis=0), axis=1).sum())
        short = flavour == "ardupilot" and k > 0 and leg < AP_MIN_LEG_M
        assert (pas.hover is None) == (v >= 0.05 and not short), (pas, v)  # the plan's stops are hovered at
        if pas.hover is not None:
            assert items[ms.viewpoint_seqs[vp.name]].param1 >= crane.config.planning.hold_s
            continue
        seq = ms.viewpoint_seqs[vp.name]
        wp = items[seq]
        assert wp.command == CMD_NAV_WAYPOINT and wp.param1 == 0.0
        assert ms.capture_seqs[vp.name] == seq + 1 and items[seq + 1].command == CMD_IMAGE_START_CAPTURE
        if flavour == "px4":
            speed = items[seq - 1]
            assert speed.command == CMD_DO_CHANGE_SPEED
            u = vp.position_enu_m - pas.approach_enu_m
            u /= np.linalg.norm(u)
            assert speed.param2 == pytest.approx(pas.speed_m_s * math.hypot(u[0], u[1]), rel=1e-9)
            assert wp.param2 == PX4_ACCEPTANCE_RADIUS_M
            assert np.linalg.norm(pas.waypoint_enu_m - vp.position_enu_m) == pytest.approx(
                reach_offset_m(u, PX4_ACCEPTANCE_RADIUS_M)
            )
            assert items[seq + 2].command == CMD_DO_CHANGE_SPEED and items[seq + 2].param2 == cruise
        else:
            assert not any(it.command == CMD_DO_CHANGE_SPEED and it.param2 != cruise for it in items)
            brake = items[seq + 2]
            assert brake.command == CMD_NAV_WAYPOINT and brake.param1 == 0.0
            assert np.linalg.norm(pas.brake_enu_m - vp.position_enu_m) == pytest.approx(
                ardupilot_brake_m(pas.speed_m_s)
            )


def test_a_hover_plan_keeps_its_hover_items():
    """capture: hover (the default): every viewpoint holds hold_s, no pass."""
    plan = plan_mission(parse_config(_data(NAMES, capture="hover"), "hover"))
    for flavour in ("px4", "ardupilot"):
        ms = build_mission(plan, flavour=flavour)
        assert not ms.passes
        assert all(ms.mission[s].param1 >= plan.config.planning.hold_s for s in ms.viewpoint_seqs.values())


def test_a_fly_through_is_flown_in_auto_with_one_image_per_viewpoint(tmp_path):
    """The boom's first four points (L1, L3, L2 passed, L8 a stop of the plan) exported, uploaded and flown in AUTO
    on the built-in SITL (ArduPilot flavour, as the real ArduCopter flies it: see docs/flight.md): one image at each
    viewpoint, each within the corridor half-width of its viewpoint, within 10 % of d_work and under the speed bound
    (v <= max_blur_px GSD / t_e). The smear of speed and heading rate together is asserted on the real ArduCopter
    (tests/test_real_flythrough.py): the built-in flavour's heading overshoots the ROI's turn on the approach and still
    swings at 0.10 rad/s at L2's image (the real one 0.04 rad/s)."""
    from harness.fidelity_auto import fly_auto_builtin

    names = ("L1", "L3", "L2", "L8")
    plan = plan_mission(parse_config(_data(names), "four"))
    passed = [n for n, p in mission_passes(plan, "ardupilot").items() if p.hover is None]
    assert passed == ["L1", "L3", "L2"]
    save_plan(plan, tmp_path / "plan")
    flight = fly_auto_builtin(tmp_path / "plan", "ardupilot", 5.0, tmp_path / "f.jsonl", timeout_s=600)
    assert flight["exit"] == 0, flight["error"]
    rep = flight["report"]
    assert rep["images_captured"] == len(names)
    shots = rep["exposures"]
    assert sorted(e["name"] for e in shots) == sorted(names)
    assert_exposures_within_bounds(plan, shots, blur=False)
    b = capture_bounds(plan.config.camera)
    for e in shots:
        assert e["speed_m_s"] is not None and e["speed_m_s"] <= b.speed_m_s, str(e)


def test_mission_plan_says_which_viewpoints_auto_hovers_at(crane):
    """`mission plan` on a fly-through plan: per autopilot the viewpoints passed in AUTO and those hovered at, why."""
    from mission.commands.plan import capture_summary

    lines = capture_summary(crane)["auto"]
    assert set(lines) == {"px4", "ardupilot"}
    for flavour, line in lines.items():
        hovered = [n for n, p in mission_passes(crane, flavour).items() if p.hover]
        assert f"{len(crane.viewpoints) - len(hovered)} of {len(crane.viewpoints)} viewpoints passed" in line, line
        assert all(n in line for n in hovered) and "turns back" in line, line
