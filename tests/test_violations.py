"""Flight violations (issue #11): what went outside the plan's promises is listed, from the flown track itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from mission.config import parse_config
from mission.flight.report.tracking import TrackingErrors, ViewpointResult
from mission.flight.report.violations import closest_approach, flown_speeds_m_s, violations
from mission.planning.pipeline import plan_mission
from mission.planning.scene import CraneScene

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plan():
    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in ("L9", "L8")]
    data["route"]["order"] = ["L9", "L8"]
    data["route"]["optimise_order"] = False  # visited in that order, not reordered by the tour
    return plan_mission(parse_config(data, "short"))


def _tracking(max_error_m: float) -> TrackingErrors:
    return TrackingErrors(max_error_m, 0.0, 0.0, max_error_m, max_error_m / 3, 0.0, 0.0, 100)


def _vps(plan, reached=True, source="image"):
    return [ViewpointResult(v.name, reached, 0.1, plan.d_work_m, plan.d_work_m, source) for v in plan.viewpoints]


def test_the_planned_trajectory_flown_exactly_has_no_violations(plan):
    t = np.arange(0.0, plan.after.duration_s, 0.02)
    pos = plan.after.evaluate(t)
    everywhere = np.ones(len(t), bool)
    assert (
        violations(plan, t, pos, _tracking(0.05), _vps(plan), everywhere, closest_approach(plan, t, pos, everywhere))
        == []
    )


def test_each_violation_is_named(plan):
    t, pos = _pushed_to(plan, 1.0)  # 1 m from the crane where it passes closest, and 5 m/s somewhere
    fast = slice(len(t) // 3, len(t) // 3 + 100)
    pos[fast] = pos[fast.start] + np.outer(np.arange(100) * 0.02, [5.0, 0.0, 0.0])  # 5 m/s east for 2 s
    everywhere = np.ones(len(t), bool)
    out = violations(
        plan,
        t,
        pos,
        _tracking(1.0),
        _vps(plan, reached=False, source="none"),
        everywhere,
        closest_approach(plan, t, pos, everywhere),
    )
    text = " | ".join(out)
    assert "came within 1.00 m of the crane" in text
    assert "left the corridor: tracking error up to 1.00 m (corridor half-width 0.5 m)" in text
    assert "over the speed limit" in text
    assert "viewpoint(s) missed: L9, L8" in text and "no confirmed image at: L9, L8" in text


def _pushed_to(plan, distance_m: float):
    """The planned track with its closest point to the crane pushed to ``distance_m`` from the steel."""
    t = np.arange(0.0, plan.after.duration_s, 0.02)
    pos = plan.after.evaluate(t).copy()
    scene = CraneScene.from_config(plan.config)
    d = scene.signed_distance(pos)
    k = int(np.argmin(d))
    grad = scene.signed_distance(pos[k][None] + np.eye(3) * 1e-3) - d[k]
    pos[k - 5 : k + 5] -= (d[k] - distance_m) * grad / np.linalg.norm(grad)
    return t, pos


def test_the_tracking_allowance_near_the_crane_is_reported_not_a_violation(plan):
    """Margin 2 m, corridor half-width 0.5 m: 1.7 m from the steel is the allowance in use, 1.45 m breaks it."""
    assert (plan.config.planning.safety_margin_m, plan.config.planning.corridor_half_width_m) == (2.0, 0.5)
    for dist, broken in ((1.7, False), (1.45, True)):
        t, pos = _pushed_to(plan, dist)
        airborne = np.ones(len(t), bool)
        out = violations(plan, t, pos, _tracking(0.3), _vps(plan), airborne, closest_approach(plan, t, pos, airborne))
        assert any(v.startswith(f"came within {dist:.2f} m of the crane") for v in out) == broken, out
        assert closest_approach(plan, t, pos, airborne)[0] == pytest.approx(dist, abs=0.01)
    assert closest_approach(plan, t, pos, np.zeros(len(t), bool)) is None


def test_flown_speed_is_measured_over_windows_not_samples():
    t = np.arange(0.0, 10.0, 0.02)
    pos = np.column_stack([2.0 * t, np.zeros_like(t), np.zeros_like(t)])
    pos += np.random.default_rng(0).normal(0.0, 0.02, pos.shape)  # 2 cm estimate noise: 1.4 m/s per sample pair
    v = flown_speeds_m_s(t, pos)
    assert v.max() == pytest.approx(2.0, abs=0.25)  # 3.5 sigma of the window's noise (0.057 m/s)


def _auto_log(plan, late_current_s: float):
    """A PX4-like AUTO log of the short plan: the vehicle passes within 0.2 m of each viewpoint only in the first
    0.5 s after the item before that viewpoint's waypoint is reported reached; MISSION_CURRENT names the waypoint
    ``late_current_s`` after that (PX4 sends it up to 0.7 s of its time later)."""
    from mavshared.frames import enu_to_geodetic
    from mission.flight.items.build import build_mission
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.stream.setpoints import takeoff_ground_enu_m

    ms = build_mission(plan, end="land", flavour="px4")
    site, home = plan.config.site, takeoff_ground_enu_m(plan)
    lat, lon, alt = enu_to_geodetic(home, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m)
    log = FlightLog.create(None)
    log.record("meta", None, seq_offset=0, viewpoint_seqs=ms.viewpoint_seqs, capture_seqs=ms.capture_seqs)
    log.record(
        "meta",
        None,
        mission_home={
            "lat_deg": float(lat),
            "lon_deg": float(lon),
            "alt_m": float(alt),
            "local_ned_m": [0.0, 0.0, 0.0],
        },
    )
    t = 10.0
    for vp in plan.viewpoints:
        seq = ms.viewpoint_seqs[vp.name]
        log.record("reached", t, seq=seq - 1)  # the item before: the viewpoint's waypoint is current from now
        for dt, off_m in ((0.0, 0.2), (0.25, 0.2), (0.5, 0.6), (1.0, 0.9), (2.0, 0.9)):
            p = vp.position_enu_m + np.array([off_m, 0.0, 0.0])
            la, lo, _ = enu_to_geodetic(p, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m)
            log.record("gpos", t + dt, lla=[float(la), float(lo), 0.0], rel=float(p[2] - home[2]))
        log.record("cur", t + late_current_s, seq=seq)
        log.record("cur", t + 3.0, seq=seq + 1)
        t += 10.0
    log.record("pos", t, p=[0.0, 0.0, 0.0], v=[0.0, 0.0, 0.0])
    return log


def test_an_auto_viewpoint_is_judged_from_the_moment_its_waypoint_became_current(plan):
    """The reach window opens at the item before reported reached, when that comes before MISSION_CURRENT: with
    MISSION_CURRENT 0.7 s late the pass within 0.2 m still counts; with nothing within 0.3 m in the window, it is
    missed."""
    from mission.flight.report.mission_report import mission_report

    rep = mission_report(_auto_log(plan, late_current_s=0.7), plan)
    assert [(v.name, v.reached) for v in rep.viewpoints] == [("L9", True), ("L8", True)]
    assert all(abs(v.min_distance_m - 0.2) < 0.01 for v in rep.viewpoints)
    far = _auto_log(plan, late_current_s=0.7)
    for r in far.records:
        if r["k"] == "reached":
            r["t"] += 0.6  # reported after the pass: the window opens at 0.6 s, beyond the 0.2 m samples
    assert [v.reached for v in mission_report(far, plan).viewpoints] == [False, False]


def test_a_viewpoint_touched_between_two_telemetry_samples_is_reached():
    """The autopilot judges its reached rule every control cycle, the report by 10 Hz telemetry joined by lines: a
    chord that dips to 0.28 m between two samples at 0.32 m has reached a 0.3 m radius; one that stays at 0.32 m,
    or passes inside it 1 m too high, has not (CI under load, 2026-12-24: the built-in PX4 flavour held at L9 after
    its own reached check, the report's closest sample 0.308 m)."""
    from mission.flight.report.tracking import passes_within

    vp = np.array([10.0, 5.0, 20.0])
    chord = vp + np.array([[-0.12, 0.28, 0.0], [0.12, 0.28, 0.0]])  # ends 0.304 m off, middle 0.28 m
    assert np.linalg.norm(chord - vp, axis=1).min() > 0.3
    assert passes_within(chord, vp, 0.3, 0.8)
    assert not passes_within(vp + np.array([[-0.12, 0.32, 0.0], [0.12, 0.32, 0.0]]), vp, 0.3, 0.8)
    assert not passes_within(chord + np.array([0.0, 0.0, 1.0]), vp, 0.3, 0.8)
    assert passes_within(vp[None] + np.array([[0.1, 0.0, 0.5]]), vp, 0.3, 0.8)  # one sample inside


def test_a_second_image_of_a_viewpoint_is_not_taken_for_the_next_ones(plan):
    """The real PX4 once gave two images 1.0 s apart at R2 (2026-12-24), the second after R1's waypoint had become
    current: it was R1's image in the report (17.3 m from R1's target) and R1's own was dropped. An image within the
    hold time of a viewpoint's waypoint becoming current is never that viewpoint's: a second one of the viewpoint
    before it is counted, and given to neither."""
    from mavshared.frames import enu_to_geodetic
    from mission.flight.report.mission_report import mission_report

    log = _auto_log(plan, late_current_s=0.0)
    site = plan.config.site
    t_vp = sorted(r["t"] for r in log.records if r["k"] == "reached")  # each viewpoint's window opens here

    def image(t, vp):
        la, lo, al = enu_to_geodetic(
            vp.position_enu_m, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m
        )
        log.record("cam", t, lla=[float(la), float(lo), float(al)], rel=0.0, idx=len(log.captures()), ok=1)

    l9, l8 = plan.viewpoints
    image(t_vp[0] + 3.05, l9)
    image(t_vp[1] + 0.5, l9)  # the second image of L9, L8's waypoint already current
    image(t_vp[1] + 3.05, l8)
    log.records.sort(key=lambda r: (r["t"] is not None, r["t"] or 0.0))
    rep = mission_report(log, plan)
    assert rep.images_captured == 3
    assert [round(v.working_distance_m, 3) for v in rep.viewpoints] == [round(plan.d_work_m, 3)] * 2


def test_an_image_confirmed_after_its_capture_item_moved_on_is_its_viewpoints(plan):
    """PX4 runs a capture item and the items after it at once: the confirmation of L5's image came when
    MISSION_CURRENT already named the item after the capture (real PX4 SIH in CI), its geotag 0.71 m from L5 and
    0.70 m from L4, and the report gave it to L4 (L5: no confirmed image). The image of the last capture item run."""
    from mavshared.frames import enu_to_geodetic
    from mission.flight.items.build import build_mission
    from mission.flight.report.mission_report import mission_report

    ms = build_mission(plan, end="land", flavour="px4")
    site = plan.config.site
    l9, l8 = plan.viewpoints
    after_capture = ms.capture_seqs[l9.name] + 1
    assert after_capture < ms.viewpoint_seqs[l8.name]  # an item between the capture and the next viewpoint
    log = _auto_log(plan, late_current_s=0.0)
    t_vp = sorted(r["t"] for r in log.records if r["k"] == "reached")
    log.record("cur", t_vp[0] + 3.01, seq=after_capture)
    nearer_l8 = l9.position_enu_m + 0.55 * (l8.position_enu_m - l9.position_enu_m)  # the geotag alone: L8's
    for t, p in ((t_vp[0] + 3.02, nearer_l8), (t_vp[1] + 3.05, l8.position_enu_m)):
        la, lo, al = enu_to_geodetic(p, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m)
        rel = float(p[2] - takeoff_ground_up_m(plan))
        log.record("cam", t, lla=[float(la), float(lo), float(al)], rel=rel, idx=len(log.captures()), ok=1)
    log.records.sort(key=lambda r: (r["t"] is not None, r["t"] or 0.0))
    rep = mission_report(log, plan)
    assert [v.capture_source for v in rep.viewpoints] == ["image", "image"]


def test_an_image_taken_at_its_viewpoint_soon_after_its_waypoint_became_current_is_its_own(plan):
    """Under load PX4's MISSION_CURRENT came seconds late (real PX4 SIH beside two CPU burners): R5's image, taken
    at R5 2.4 s after R5's waypoint was reported current, was read as a second image of R6 and R5 had none. Taken
    where its own viewpoint is, it is that viewpoint's; taken at the one before, the one before's."""
    from mavshared.frames import enu_to_geodetic
    from mission.flight.report.mission_report import mission_report

    site = plan.config.site
    l9, l8 = plan.viewpoints
    for taken_at, expect in ((l8, [True, True]), (l9, [True, False])):
        log = _auto_log(plan, late_current_s=0.0)
        t_vp = sorted(r["t"] for r in log.records if r["k"] == "reached")
        for t, vp in ((t_vp[0] + 3.05, l9), (t_vp[1] + 1.0, taken_at)):
            la, lo, al = enu_to_geodetic(
                vp.position_enu_m, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m
            )
            rel = float(vp.position_enu_m[2] - takeoff_ground_up_m(plan))
            log.record("cam", t, lla=[float(la), float(lo), float(al)], rel=rel, idx=len(log.captures()), ok=1)
        log.records.sort(key=lambda r: (r["t"] is not None, r["t"] or 0.0))
        rep = mission_report(log, plan)
        assert [v.capture_source == "image" for v in rep.viewpoints] == expect, taken_at.name


def takeoff_ground_up_m(plan) -> float:
    from mission.flight.stream.setpoints import takeoff_ground_enu_m

    return float(takeoff_ground_enu_m(plan)[2])


def test_uncertainty_sources_in_order_and_per_axis():
    """ODOMETRY's covariance before ESTIMATOR_STATUS's accuracies before GPS_RAW_INT's; EKF2's pos_horiz_accuracy is
    sqrt(var_n + var_e), so one horizontal axis has h / sqrt 2; NED variances become ENU sigmas (east first)."""
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.report.uncertainty import uncertainty_of

    def log(*recs):
        out = FlightLog.create(None)
        for kind, t, data in recs:
            out.record(kind, t, **data)
        return out

    est = ("est", 1.0, {"h": 0.3, "v": 0.4})
    gps = ("gps", 1.0, {"fix": 3, "h": 0.9, "v": 1.78, "vel": 0.4})
    odo = ("odo", 1.0, {"pv": [0.04, 0.09, 0.16], "vv": [0.01, 0.04, float("nan")], "f": 1})
    u = uncertainty_of(log(est, gps))
    assert u.position.source.startswith("ESTIMATOR_STATUS")
    assert u.position.at(np.array([5.0]))[0] == pytest.approx([0.3 / 2**0.5, 0.3 / 2**0.5, 0.4])
    assert u.velocity.source == "GPS_RAW_INT vel_acc" and u.velocity.at(np.array([0.0]))[0][0] == 0.4
    u = uncertainty_of(log(est, gps, odo))
    assert u.position.source == "ODOMETRY pose_covariance"
    assert u.position.at(np.array([1.0]))[0] == pytest.approx([0.3, 0.2, 0.4])  # (E, N, U) of NED (0.2, 0.3, 0.4)
    assert u.velocity.source == "GPS_RAW_INT vel_acc"  # ODOMETRY's velocity has a NaN: not used
    assert uncertainty_of(log(("gps", 1.0, {"fix": 1, "h": 0.0, "v": 0.0, "vel": 0.0}))).position is None
