"""Speed and proximity judged with the estimate's own uncertainty (issue #23): the built-in SITL reports its
estimate's uncertainty in the messages the real autopilots use (PX4: ODOMETRY, ESTIMATOR_STATUS, GPS_RAW_INT;
ArduPilot: GPS_RAW_INT, EKF_STATUS_REPORT), the report says which source and k it judged with, and a flight whose
estimate error stays within k sigma of the limit is not a violation while one beyond it is. Flights over real UDP
against the built-in SITL in this process; the deliberate errors are put into a real flight's log."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness.builtin_sitl import start_sitl
from mission.commands.builtin_sitl import SITL_QUIET_STREAMS
from mission.config import parse_config
from mission.flight.report.flight_report import offboard_report, report_json
from mission.flight.report.flightlog import FlightLog
from mission.flight.report.tracking import ned_local_to_enu
from mission.flight.session.connect import connect
from mission.flight.session.flight_options import FlightOptions
from mission.flight.session.offboard import fly_offboard
from mission.planning.pipeline import plan_mission
from mission.planning.scene import CraneScene

REPO = Path(__file__).resolve().parents[1]
SPEEDUP = 5.0
#: the real PX4 SIH in flight (a whole-crane offboard flight, bench/real_autopilots.py --truth; the reference
#: recording agrees): ODOMETRY position sigma 0.20-0.21 m (N, E), 0.28-0.30 m (D), velocity 0.09-0.10 m/s (N, E),
#: 0.07 m/s (D); ESTIMATOR_STATUS pos_horiz_accuracy 0.28-0.30 m. Its error against SIH's truth: position RMS 0.75,
#: 1.13, 1.31 x those sigmas (N, E, D); velocity along the fast legs 0.253 m/s RMS, 2.7 x
REAL_PX4_POS_STD_M = ((0.19, 0.22), (0.19, 0.22), (0.27, 0.31))
REAL_PX4_VEL_STD_M_S = ((0.085, 0.105), (0.085, 0.105), (0.06, 0.08))
REAL_PX4_HORIZ_ACCURACY_M = (0.27, 0.31)


@pytest.fixture(scope="module")
def plan():
    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in ("L9", "L8")]
    data["route"]["order"] = ["L9", "L8"]
    data["route"]["optimise_order"] = False
    return plan_mission(parse_config(data, "short"))


def _fly(plan, flavour: str, path: Path):
    srv, url = start_sitl(plan, flavour, SPEEDUP, truth_log=True)
    link = connect(url, flavour=flavour, timeout_s=15.0)
    try:
        with FlightLog.create(path) as log:
            fly_offboard(link, plan, log, FlightOptions(speedup_hint=SPEEDUP, quiet_streams=SITL_QUIET_STREAMS))
        truth = srv.truth_log.as_arrays()
    finally:
        link.close()
        srv.stop()
    return FlightLog.load(path), truth


@pytest.fixture(scope="module")
def px4_flight(plan, tmp_path_factory):
    return _fly(plan, "px4", tmp_path_factory.mktemp("px4") / "flight.jsonl")


def test_the_builtin_px4_reports_its_uncertainty_as_the_real_one_does(px4_flight):
    """The same messages with the real PX4 SIH's values, and an error against the simulator's truth that relates to
    them as the real one's does: position within about its sigma, velocity larger (the real EKF2 reports less than
    its error)."""
    log, truth = px4_flight
    odo, est, gps = log.of("odo"), log.of("est"), log.of("gps")
    assert len(odo) > 100 and len(est) > 20 and len(gps) > 20, (len(odo), len(est), len(gps))
    h = [r["h"] for r in est]
    assert REAL_PX4_HORIZ_ACCURACY_M[0] <= min(h) and max(h) <= REAL_PX4_HORIZ_ACCURACY_M[1], (min(h), max(h))
    assert all((r["h"], r["v"], r["vel"]) == (0.9, 1.78, 0.4) for r in gps)  # PX4 SIH's receiver, as recorded
    pos_std = np.sqrt(np.array(odo[-1]["pv"]))  # NED
    vel_std = np.sqrt(np.array(odo[-1]["vv"]))
    for std, bounds in ((pos_std, REAL_PX4_POS_STD_M), (vel_std, REAL_PX4_VEL_STD_M_S)):
        assert all(lo <= x <= hi for x, (lo, hi) in zip(std, bounds)), (std, bounds)
    # ESTIMATOR_STATUS is the same covariance: horizontal = sqrt(var_n + var_e), vertical = sqrt(var_d)
    assert est[-1]["h"] == pytest.approx(math.hypot(pos_std[0], pos_std[1]), rel=1e-3)
    assert est[-1]["v"] == pytest.approx(pos_std[2], rel=1e-3)
    t, p_est, v_est = log.positions_ned()
    air = truth["pos_ned_m"][:, 2] < -1.0
    tt = truth["t_s"][air]
    m = (t > tt[0]) & (t < tt[-1])
    p_true = np.stack([np.interp(t[m], truth["t_s"], truth["pos_ned_m"][:, i]) for i in range(3)], axis=1)
    v_true = np.stack([np.interp(t[m], truth["t_s"], truth["vel_ned_m_s"][:, i]) for i in range(3)], axis=1)
    pos_ratio = np.sqrt(np.mean((p_est[m] - p_true) ** 2, axis=0)) / pos_std
    vel_ratio = np.sqrt(np.mean((v_est[m] - v_true) ** 2, axis=0)) / vel_std
    # one ~50 s flight is one draw of processes of 5 s memory: the real ratios (0.75-1.31, 2.7) with room for that
    assert np.all((pos_ratio > 0.3) & (pos_ratio < 2.5)), pos_ratio
    assert np.all(vel_ratio[:2] > 1.0) and np.all(vel_ratio < 6.0), vel_ratio


def test_the_report_says_how_it_judged(px4_flight, plan):
    log, _ = px4_flight
    out = report_json(offboard_report(log, plan))
    assert out["violations"] == []
    j = out["judging"]
    assert (j["speed"]["source"], j["speed"]["k"]) == ("ODOMETRY velocity_covariance", 3.0)
    assert (j["proximity"]["source"], j["proximity"]["k"]) == ("ODOMETRY pose_covariance", 3.0)
    assert j["speed"]["limit_m_s"] == plan.config.vehicle.max_speed_m_s
    json.dumps(out, allow_nan=False)  # the report's JSON is plain JSON


def _with_track(log: FlightLog, edit) -> FlightLog:
    """A copy of ``log`` whose LOCAL_POSITION_NED track (site ENU) went through ``edit(t, enu) -> enu``."""
    meta = log.meta
    home_enu, home_local = np.array(meta["home_enu_m"]), np.array(meta["home_local_ned_m"])
    t, p, _ = log.positions_ned()
    enu = edit(t, ned_local_to_enu(p, home_enu, home_local).copy())
    d = enu - home_enu
    ned = home_local + np.stack([d[:, 1], d[:, 0], -d[:, 2]], axis=1)
    recs, k = [], 0
    for r in log.records:
        if r["k"] == "pos":
            r = {**r, "p": ned[k].tolist()}
            k += 1
        recs.append(r)
    return FlightLog(None, recs)


def _inspection_window(log: FlightLog):
    sp = log.setpoints("inspection")
    return float(sp["t_s"][0]) + 5.0, float(sp["t_s"][-1]) - 5.0


@pytest.mark.parametrize("beyond", [False, True])
def test_a_speed_error_within_k_sigma_is_not_a_violation_one_beyond_is(px4_flight, plan, beyond):
    """2 s of the track replaced by a straight run east at the limit plus 0.5 (within) or 2 (beyond) times k sigma
    of the east velocity the vehicle reported (ODOMETRY velocity_covariance, NED: east is its second axis)."""
    log, _ = px4_flight
    limit = plan.config.vehicle.max_speed_m_s
    t0, _ = _inspection_window(log)
    odo = [r for r in log.of("odo") if r["t"] <= t0]
    sigma_east = math.sqrt(odo[-1]["vv"][1])
    speed = limit + (2.0 if beyond else 0.5) * 3.0 * sigma_east

    def edit(t, enu):
        w = (t >= t0) & (t <= t0 + 2.0)
        enu[w] = enu[w][0] + np.outer(t[w] - t[w][0], [speed, 0.0, 0.0])
        later = t > t0 + 2.0
        enu[later] += enu[w][-1] - enu[later][0]  # the rest of the track carries on from there, without a jump
        return enu

    rep = offboard_report(_with_track(log, edit), plan)
    over = [v for v in rep.violations if v.startswith("over the speed limit")]
    assert bool(over) == beyond, (speed, sigma_east, rep.violations, rep.judging["speed"])
    assert rep.judging["speed"]["flown_max_m_s"] == pytest.approx(speed, abs=0.02)


@pytest.mark.parametrize("beyond", [False, True])
def test_a_proximity_error_within_k_sigma_is_not_a_violation_one_beyond_is(px4_flight, plan, beyond):
    """The track's closest point to the crane pushed to the limit (margin less the corridor's half-width) less 0.5 x
    k x the smallest reported axis sigma (within, whatever the steel's direction) or 1.2 x k x the largest (beyond,
    still outside the steel)."""
    log, _ = px4_flight
    cfg = plan.config.planning
    limit = cfg.safety_margin_m - cfg.corridor_half_width_m
    std = np.sqrt(np.array(log.of("odo")[-1]["pv"]))
    target = limit - (1.2 * 3.0 * std.max() if beyond else 0.5 * 3.0 * std.min())
    assert target > 0.0
    scene = CraneScene.from_config(plan.config)
    t0, t1 = _inspection_window(log)

    def edit(t, enu):
        w = np.flatnonzero((t >= t0) & (t <= t1))
        d = scene.signed_distance(enu[w])
        k = int(w[np.argmin(d)])
        grad = (scene.signed_distance(enu[k][None] + np.eye(3) * 1e-3) - d.min()) / 1e-3
        enu[k] -= (d.min() - target) * grad / np.linalg.norm(grad)
        return enu

    rep = offboard_report(_with_track(log, edit), plan)
    assert rep.closest_to_crane_m == pytest.approx(target, abs=0.02)
    near = [v for v in rep.violations if v.startswith("came within")]
    assert bool(near) == beyond, (target, std, rep.violations, rep.judging["proximity"])


def test_without_a_reported_uncertainty_the_report_says_so(px4_flight, plan):
    log, _ = px4_flight
    bare = FlightLog(None, [r for r in log.records if r["k"] not in ("odo", "est", "gps", "ekf")])
    j = offboard_report(bare, plan).judging
    assert j["speed"]["k"] is None and j["speed"]["source"].startswith("none reported")
    assert j["speed"]["allowed_m_s"] == pytest.approx(1.1 * plan.config.vehicle.max_speed_m_s)
    assert j["proximity"]["k"] is None and j["proximity"]["allowed_m"] == j["proximity"]["limit_m"]


def test_the_builtin_ardupilot_reports_as_arducopter_does(plan, tmp_path):
    """ArduCopter SITL (real, default parameters): GPS_RAW_INT h_acc = v_acc = 0.3 m, vel_acc 0 (not reported),
    EKF_STATUS_REPORT test ratios well under 1; it refuses ODOMETRY and ESTIMATOR_STATUS. Judged by the
    receiver's accuracy and EKF3's assumed GNSS velocity noise."""
    log, _ = _fly(plan, "ardupilot", tmp_path / "ap.jsonl")
    assert not log.of("odo") and not log.of("est")
    gps, ekf = log.of("gps"), log.of("ekf")
    assert gps and ekf
    assert {(r["h"], r["v"], r["vel"]) for r in gps if r["fix"] >= 3} == {(0.3, 0.3, 0.0)}
    j = report_json(offboard_report(log, plan))["judging"]
    assert j["proximity"]["source"] == "GPS_RAW_INT h_acc/v_acc"
    assert j["speed"]["source"].startswith("EK3_VELNE_M_NSE default 0.3 m/s")
    assert all(0.0 <= v < 1.0 for v in j["ekf_test_ratio_max"].values()), j["ekf_test_ratio_max"]
