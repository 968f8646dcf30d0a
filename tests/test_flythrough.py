"""Capture on the move (``planning.capture: fly_through``, issue #26): the blur bound from the optics, the corridor QP
passing its viewpoints within it, the re-timing keeping the passes, and a fly-through flown on the built-in SITL."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from harness.fidelity import fly_builtin
from mission.config import parse_config
from mission.planning.camera import PASS_SPEED_SHARE, capture_bounds
from mission.planning.corridor import segment_box
from mission.planning.minsnap import KinematicLimits, control_points_m, corridor_min_snap, peak_kinematics
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import load_plan, save_plan
from mission.planning.retime import retime_plan

REPO = Path(__file__).resolve().parents[1]


def assert_exposures_within_bounds(plan, exposures: list[dict], blur: bool = True) -> None:
    """Each exposure of a flight report within the corridor's half-width of its viewpoint, within 10 % of d_work
    and (``blur``) within the camera's blur bound."""
    half = plan.config.planning.corridor_half_width_m
    for e in exposures:
        assert e["position_error_m"] <= half, e
        assert abs(e["working_distance_m"] - plan.d_work_m) <= 0.1 * plan.d_work_m, e
        if blur:
            assert e["blur_px"] is not None and e["blur_px"] <= plan.config.camera.max_blur_px, e


def _data(names: tuple[str, ...] | None = None, capture: str = "fly_through") -> dict:
    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["planning"]["capture"] = capture
    if names is not None:
        data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in names]
        data["route"]["order"] = list(names)
        data["route"]["optimise_order"] = False
    return data


@pytest.fixture(scope="module")
def crane():
    """The default crane planned both ways."""
    return plan_mission(parse_config(_data(), "fly")), plan_mission(parse_config(_data(capture="hover"), "hover"))


def test_the_blur_bound_comes_from_the_optics():
    """configs/portal_crane.yaml's 1-inch camera by hand: Om = 13.2 mm / 3.2 m, d_work = 24 mm / Om = 5.818 m; a
    pixel covers 3.2 m / 5472 = 0.5848 mm there, so 1 px of smear in 1 ms is 0.5848 m/s; the focal length is
    24 mm x 5472 px / 13.2 mm = 9949 px, so 1 px in 1 ms is 1 / 9.949 = 0.1005 rad/s of heading turn."""
    cam = parse_config(_data(), "c").camera
    assert (cam.resolution_px, cam.exposure_s, cam.max_blur_px) == ((5472, 3648), 0.001, 1.0)
    b = capture_bounds(cam)
    assert b.gsd_m == pytest.approx(3.2 / 5472, rel=1e-12)
    assert b.speed_m_s == pytest.approx(0.58480, abs=1e-5)
    assert b.focal_px == pytest.approx(9949.09, abs=0.01)
    assert b.yaw_rate_rad_s == pytest.approx(0.100512, abs=1e-6)
    # half the exposure doubles both; a 2 px budget too
    fast = capture_bounds(cam.model_copy(update={"exposure_s": 0.0005, "max_blur_px": 2.0}))
    assert fast.speed_m_s == pytest.approx(4 * 0.58480, abs=1e-4)
    assert b.blur_px(0.5848, 0.0) == pytest.approx(1.0, abs=1e-3)
    assert b.blur_px(0.0, 0.1005) == pytest.approx(1.0, abs=1e-3)


def test_end_velocities_are_kept_by_the_corridor_qp():
    """Two segments in their boxes, the ends passing at given velocities: v(0), v(T) are those, a and j zero there,
    and every control point (fixed or free) inside its box (eq. 15's containment through Bezier hulls)."""
    wp = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [4.0, 4.0, 1.0]])
    boxes = [segment_box(wp[0], wp[1], 0.5), segment_box(wp[1], wp[2], 0.5)]
    v0, v1 = np.array([0.4, 0.1, 0.0]), np.array([0.0, 0.3, 0.1])
    traj, rep = corridor_min_snap(wp, [3.0, 3.5], [b.halfspaces() for b in boxes], end_velocities_m_s=(v0, v1))
    assert rep.contained
    np.testing.assert_allclose(traj.evaluate(0.0, 1)[0], v0, atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(traj.duration_s, 1)[0], v1, atol=1e-9)
    for d in (2, 3):
        np.testing.assert_allclose(traj.evaluate(np.array([0.0, traj.duration_s]), d), 0.0, atol=1e-8)
    for cps, box in zip(control_points_m(traj), boxes):
        a, b = box.halfspaces()
        assert np.all(a @ cps.T <= b[:, None] + 1e-6)


def test_the_qp_passes_every_viewpoint_within_the_blur_bound(crane):
    """Default crane: at each exposure the trajectory is at its viewpoint, at most the pass share of the optics' bound
    fast and not accelerating; every control point of every leg in its corridor box; the config's limits kept; and
    the inspection at least 25 % shorter than the hover plan's (issue #26)."""
    fly, hover = crane
    bound = capture_bounds(fly.config.camera)
    t = fly.exposure_times_s
    assert len(t) == 18 and fly.hold_s == 0.0
    np.testing.assert_allclose(fly.after.evaluate(t), [v.position_enu_m for v in fly.viewpoints], atol=1e-6)
    speed = np.linalg.norm(fly.after.evaluate(t, 1), axis=1)
    assert speed.max() <= PASS_SPEED_SHARE * bound.speed_m_s + 1e-9
    assert speed.max() > 0.5 * PASS_SPEED_SHARE * bound.speed_m_s  # it does pass: not a stop renamed
    assert np.abs(fly.after.evaluate(t, 2)).max() < 1e-6
    legs_t = np.concatenate([[0.0], t, [fly.after.duration_s]])
    for k, boxes in enumerate(fly.corridors):
        m = (fly.after.segment_times_s[:-1] >= legs_t[k] - 1e-9) & (
            fly.after.segment_times_s[:-1] < legs_t[k + 1] - 1e-9
        )
        idx = np.flatnonzero(m)
        assert len(idx) == len(boxes)
        for i, box in zip(idx, boxes):
            a, b = box.halfspaces()
            assert np.all(a @ control_points_m(fly.after.segment(i))[0].T <= b[:, None] + 1e-6)
    veh = fly.config.vehicle
    peaks = peak_kinematics(fly.after)
    assert peaks["speed_m_s"] <= veh.max_speed_m_s and peaks["accel_m_s2"] <= veh.max_acceleration_m_s2
    assert peaks["descent_m_s"] <= veh.descent_m_s and peaks["climb_m_s"] <= veh.climb_m_s
    assert fly.after.duration_s <= 0.75 * hover.after.duration_s, (fly.after.duration_s, hover.after.duration_s)


def test_the_heading_is_held_through_each_pass(crane):
    """The yaw setpoints face each viewpoint's target at its exposure, at a rate under the optics' bound."""
    from mission.flight.stream.setpoints import HEADING_HELD_S, yaw_profile

    fly = crane[0]
    bound = capture_bounds(fly.config.camera)
    for dt in (-0.1, 0.0, 0.1):  # the exposure and a tenth of a second either side (a capture's timing error)
        yaw, rate = yaw_profile(fly, fly.exposure_times_s + dt)
        want = np.array([v.yaw_enu_rad for v in fly.viewpoints])
        assert np.abs(np.angle(np.exp(1j * (yaw - want)))).max() < 1e-9
        assert np.abs(rate).max() <= bound.yaw_rate_rad_s
    assert HEADING_HELD_S > 0.1


def test_the_retiming_keeps_the_passes(crane):
    """Re-timed to tighter limits (PX4's default descent less the 15 % margin, and half the acceleration), each pass
    keeps its velocity and stays at its viewpoint, the velocity is continuous at every joint, the limits hold."""
    fly = crane[0]
    limits = KinematicLimits(descent_m_s=1.275, accel_m_s2=1.0)
    re, timing = retime_plan(fly, limits)
    assert timing.changed
    np.testing.assert_allclose(
        re.after.evaluate(re.exposure_times_s), [v.position_enu_m for v in re.viewpoints], atol=1e-6
    )
    np.testing.assert_allclose(
        re.after.evaluate(re.exposure_times_s, 1), fly.after.evaluate(fly.exposure_times_s, 1), atol=1e-6
    )
    joints = re.after.segment_times_s[1:-1]
    assert np.abs(re.after.evaluate(joints - 1e-9, 1) - re.after.evaluate(joints + 1e-9, 1)).max() < 1e-5
    peaks = peak_kinematics(re.after)
    assert peaks["descent_m_s"] <= 1.275 * 1.001 and peaks["accel_m_s2"] <= 1.0 * 1.001


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_a_fly_through_is_flown_with_one_image_at_each_viewpoint(flavour, tmp_path):
    """Four viewpoints on the boom's left face (L6, L5, L4, L7) flown through on the built-in SITL (each program its
    own process; ArduPilot with its camera driver as CAM1_TYPE sets it up, PX4 with its EKF2 model's wandering
    estimate and its own P terms on top of our setpoints): one image each, every exposure's geotag within the
    corridor's half-width of its viewpoint, its working distance within 10 % of d_work and its blur within the
    camera's bound (issue #26's targets)."""
    names = ("L6", "L5", "L4", "L7")
    plan = plan_mission(parse_config(_data(names), "boom"))
    save_plan(plan, tmp_path / "plan")
    assert load_plan(tmp_path / "plan").config.planning.capture == "fly_through"
    flight = fly_builtin(tmp_path / "plan", flavour, 10.0, log=tmp_path / "f.jsonl", timeout_s=300)
    rep = flight["report"]
    if flavour == "px4":  # the tracking of the whole flight may leave the corridor a little, as on the real PX4 SIH
        assert flight["exit"] in (0, 3), flight["error"]
        assert all(v.startswith("left the corridor") for v in rep["violations"]), rep["violations"]
    else:
        assert flight["exit"] == 0, flight["error"]
    assert rep["images_captured"] == len(names)
    shots = rep["exposures"]
    assert [e["name"] for e in shots] == list(names)
    assert_exposures_within_bounds(plan, shots)
    # the HTML report's table and the recording's plots carry each image
    from test_record import read_rrd

    from mission.flight.report.flightlog import FlightLog
    from mission.outputs.recording.record import record_demo
    from mission.outputs.report import write_report

    html = write_report(tmp_path / "plan", tmp_path / "r.html", flight_log=tmp_path / "f.jsonl").read_text()
    table = html[html.index("<h2>Exposures</h2>") :]
    assert all(f"<td>{n}</td>" in table for n in names)
    ents = read_rrd(
        record_demo(plan, tmp_path / "f.rrd", flight_logs={"offboard": FlightLog.load(tmp_path / "f.jsonl")})
    )
    assert any(e.startswith("/plots/exposure/") and e.endswith("_off_viewpoint_m") for e in ents), sorted(ents)


@pytest.mark.parametrize(
    "where, value, field",
    [
        (("planning", "capture"), "fly", "planning.capture"),
        (("camera", "exposure_s"), 0.0, "camera.exposure_s"),
        (("camera", "resolution_px"), [5472], "camera.resolution_px"),
        (("camera", "max_blur_px"), -1.0, "camera.max_blur_px"),
    ],
)
def test_a_bad_capture_setting_is_one_line_naming_it(where, value, field):
    from mavshared.errors import ConfigError

    data = _data()
    data[where[0]][where[1]] = value
    with pytest.raises(ConfigError) as err:
        parse_config(data, "bad")
    assert field in str(err.value) and "\n" not in str(err.value)
