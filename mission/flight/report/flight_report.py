"""The flight report of an offboard / GUIDED flight or of a mission flown in AUTO, from its flight log (pure functions):
tracking errors, viewpoints reached and imaged, closest approach, violations, and its JSON form."""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np

from mavshared.frames import geodetic_to_enu, ned_to_enu, yaw_ned_to_enu
from mavshared.geometry import point_to_polyline_distance
from mission.flight.items.build import VIEWPOINT_ACCEPTANCE_M  # a viewpoint reached: within this horizontally
from mission.flight.report.exposures import Exposure, exposures, summary
from mission.flight.report.flightlog import NO_CAMERA, FlightLog
from mission.flight.report.tracking import (
    TrackingErrors,
    ViewpointResult,
    best_time_shift,
    flown_length,
    ned_local_to_enu,
    passes_within,
    path_deviation,
    tracking_errors,
)
from mission.flight.report.violations import closest_approach, violations
from mission.flight.stream.setpoints import home_enu_of

#: vertical acceptance of a viewpoint waypoint in AUTO: PX4 judges the acceptance radius horizontally and the altitude
#: within NAV_MC_ALT_RAD (default 0.8 m; navigator MissionBlock::is_mission_item_reached_or_completed); ArduCopter
#: judges WPNAV_RADIUS in 3D. A mission is judged as the autopilot flies it (docs/flight.md).
VIEWPOINT_ALT_ACCEPTANCE_M = 0.8


@dataclass(frozen=True)
class FlightReport:
    kind: str  # "offboard" or "mission"
    tracking: TrackingErrors | None
    tracking_shifted: TrackingErrors | None
    astar_deviation_mean_m: float | None
    astar_deviation_max_m: float | None
    flown_length_m: float
    planned_length_m: float | None
    images_captured: int
    viewpoints: list[ViewpointResult]
    violations: list[str] = dataclasses.field(default_factory=list)  # what a reviewer must look at (``violations``)
    closest_to_crane_m: float | None = None  # the airborne track's closest approach to the crane (``closest_approach``)
    #: AUTO: the inspection proper (end of the take-off item to the start of the last item, by MISSION_CURRENT) and the
    #: track's distance from the straight lines the items fly (MissionSet.checked_lines_enu_m) over it, max and RMS
    inspection_s: float | None = None
    line_deviation_max_m: float | None = None
    line_deviation_rms_m: float | None = None
    #: each image as a capture on the move (mission/flight/report/exposures.py) and the worst of them
    exposures: list[Exposure] = dataclasses.field(default_factory=list)
    exposure_summary: dict | None = None

    def as_dict(self) -> dict:
        d = asdict(self)
        for key in ("tracking", "tracking_shifted"):
            if d[key] is not None:
                d[key] = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in d[key].items()}
        for k in (
            "astar_deviation_mean_m",
            "astar_deviation_max_m",
            "flown_length_m",
            "planned_length_m",
            "closest_to_crane_m",
            "inspection_s",
            "line_deviation_max_m",
            "line_deviation_rms_m",
        ):
            if d[k] is not None:
                d[k] = round(d[k], 4)
        for v in d["viewpoints"]:
            for k in ("min_distance_m", "working_distance_m", "d_work_m"):
                if v[k] is not None:
                    v[k] = round(v[k], 4)
        return d


# ---------------------------------------------------------------------------------------------- from a log
def _frames(log: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    meta = log.meta
    if "home_enu_m" not in meta or "home_local_ned_m" not in meta:
        from mavshared.errors import MissionError

        raise MissionError(f"flight log {log.path}: no home (the flight stopped before the vehicle's home was read)")
    return np.array(meta["home_enu_m"], dtype=float), np.array(meta["home_local_ned_m"], dtype=float)


def _capture_enu(rec: dict, site) -> np.ndarray:
    return geodetic_to_enu(
        np.array(rec["lla"], dtype=float), site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m
    )


def _nearer_to(capture: dict, a, b, site, up_m: float | None) -> bool:
    """Whether ``capture`` was taken nearer to viewpoint ``a`` than to viewpoint ``b``; ``up_m``: its height in the
    mission's frame (``mission_frame_positions``), else the geotag's altitude is used."""
    p = _capture_enu(capture, site)
    if up_m is not None:
        p[2] = up_m
    return bool(np.linalg.norm(a.position_enu_m - p) < np.linalg.norm(b.position_enu_m - p))


def _source(capture: dict) -> str:
    """``capture_source`` of a confirmed image: ``image`` (CAMERA_IMAGE_CAPTURED) or ``feedback`` (CAMERA_FEEDBACK)."""
    return "feedback" if capture.get("k") == "camfb" else "image"


def plan_as_flown(plan, log: FlightLog):
    """``plan`` as the flight of ``log`` flew it: an offboard flight re-times the legs that exceed the vehicle's own
    limits (``mission.flight.stream.limits.fit_plan_to_vehicle``) and records each leg's factor and the viewpoint
    times it flew to in the log; the plan on disk is the un-re-timed one. Returns ``plan`` itself when its
    viewpoint times are already the flown ones (a plan re-timed before, or a flight that changed nothing)."""
    meta = log.meta
    flown_times = meta.get("viewpoint_times_s")
    legs = (meta.get("limits") or {}).get("legs") or []
    if flown_times is None or not legs or len(flown_times) != len(plan.viewpoint_times_s):
        return plan
    if np.allclose(plan.viewpoint_times_s, flown_times, rtol=0.0, atol=0.01):
        return plan
    from mission.planning.retime import replay_retiming

    return replay_retiming(plan, [leg["factor"] for leg in legs])


def offboard_report(log: FlightLog, plan) -> FlightReport:
    """Report of an offboard flight of ``plan`` (see the module docstring for the definitions); ``plan`` as on
    disk or as flown (``plan_as_flown``: the viewpoints' hover windows are the flown ones either way)."""
    plan = plan_as_flown(plan, log)
    home_enu, home_local = _frames(log)
    t_pos, pos_ned, vel_ned = log.positions_ned()
    pos_enu = ned_local_to_enu(pos_ned, home_enu, home_local) if len(t_pos) else np.zeros((0, 3))
    t_yaw, yaw_ned = log.yaw_ned()
    yaw_enu = np.asarray(yaw_ned_to_enu(yaw_ned)) if len(t_yaw) else np.zeros(0)
    sp = log.setpoints("inspection")
    if len(sp["t_s"]) < 2:
        from mavshared.errors import MissionError

        raise MissionError(f"flight log {log.path}: no inspection setpoints (the trajectory was not flown)")
    sp_pos_enu = ned_local_to_enu(sp["pos_ned_m"], home_enu, home_local)
    sp_yaw_enu = np.asarray(yaw_ned_to_enu(sp["yaw_ned_rad"]))
    raw = tracking_errors(t_pos, pos_enu, t_yaw, yaw_enu, sp["t_s"], sp_pos_enu, sp_yaw_enu)
    shift = best_time_shift(t_pos, pos_enu, sp["t_s"], sp_pos_enu)
    shifted = tracking_errors(t_pos, pos_enu, t_yaw, yaw_enu, sp["t_s"], sp_pos_enu, sp_yaw_enu, shift)
    m = (t_pos >= sp["t_s"][0]) & (t_pos <= sp["t_s"][-1])
    dev_mean, dev_max = path_deviation(pos_enu[m], plan.astar_path_enu_m)
    t_insp0 = float(sp["t_s"][0] - sp["tau_s"][0])
    hold = plan.hold_s
    requests = {r.get("viewpoint"): r["t"] for r in log.of("event") if r.get("text") == "capture request"}
    captures = log.captures()
    in_hover = [
        [c for c in captures if t_insp0 + t_vp - 0.5 <= c["t"] <= t_insp0 + t_vp + hold + 0.5]
        for t_vp in plan.viewpoint_times_s
    ]
    # an image that came late (asked for again after a lost datagram: VehicleSession.recover_images) belongs to
    # the viewpoint it was taken at: the nearest one, within a metre
    late = [c for c in captures if not any(c in cams for cams in in_hover)]
    for c in late:
        p = _capture_enu(c, plan.config.site)
        d = [float(np.linalg.norm(v.position_enu_m - p)) for v in plan.viewpoints]
        k = int(np.argmin(d))
        if d[k] <= 1.0 and not in_hover[k]:
            in_hover[k] = [c]
    vps = []
    for vp, t_vp, cams in zip(plan.viewpoints, plan.viewpoint_times_s, in_hover):
        pad = 0.0 if hold > 0 else 0.5  # flown through: the half second either side of the pass
        w = (t_pos >= t_insp0 + t_vp - pad) & (t_pos <= t_insp0 + t_vp + hold + pad)
        dmin = float(np.min(np.linalg.norm(pos_enu[w] - vp.position_enu_m, axis=1))) if w.any() else float("inf")
        wd, src = None, "none"
        if cams:
            wd, src = float(np.linalg.norm(_capture_enu(cams[0], plan.config.site) - vp.target_enu_m)), _source(cams[0])
        elif vp.name in requests and len(t_pos):
            k = int(np.argmin(np.abs(t_pos - requests[vp.name])))
            wd, src = float(np.linalg.norm(pos_enu[k] - vp.target_enu_m)), "telemetry"
        vps.append(ViewpointResult(vp.name, bool(dmin <= VIEWPOINT_ACCEPTANCE_M), dmin, wd, plan.d_work_m, src))
    airborne = m & (pos_enu[:, 2] > home_enu[2] + 0.5) if len(pos_enu) else np.zeros(0, bool)
    closest = closest_approach(plan, t_pos, pos_enu, airborne)
    vel_enu = ned_to_enu(vel_ned) if len(t_pos) else np.zeros((0, 3))
    images = {vp.name: cams[0] for vp, cams in zip(plan.viewpoints, in_hover) if cams}
    shots = exposures(plan, images, requests, t_pos, vel_enu, t_yaw, yaw_enu)
    return FlightReport(
        "offboard",
        raw,
        shifted,
        dev_mean,
        dev_max,
        flown_length(pos_enu[m]),
        float(plan.after_metrics.length_m),
        len(captures),
        vps,
        violations(plan, t_pos, pos_enu, raw, vps, airborne, closest, images_asked=log.meta.get("camera") != NO_CAMERA),
        None if closest is None else closest[0],
        exposures=shots,
        exposure_summary=summary(shots, plan),
    )


def mission_frame_positions(
    log: FlightLog, plan, home_enu_m: np.ndarray, anchor_amsl_m: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's track in the frame of its mission items: ENU from GLOBAL_POSITION_INT's latitude/longitude, and
    the height the autopilot flies the items by: relative items (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT), home +
    relative_alt; AMSL items (MAV_FRAME_GLOBAL_INT, ``anchor_amsl_m`` = MissionSet.altitude_anchor_amsl_m), home +
    (altitude AMSL - anchor). Not the local track: PX4 SIH's local frame drifts from the global one by up to 1.5 m
    over a flight (its origin altitude follows GPS). For a relative mission not the altitude AMSL either, though
    SIH's truth is nearer it (full crane: altitude - truth median -0.04 m, std 0.43; home +
    relative_alt - truth +0.61, 0.49): PX4 converts relative items with the home it republishes in flight, and
    reaches them by relative_alt (closest 0.04-0.36 m to the viewpoints, by the altitude 0.16-0.79 m); ArduCopter's
    two agree to 0.01 m. Where the images really were is their working distance, from the camera's geotag."""
    recs = [r for r in log.of("gpos") if r["t"] is not None]
    if not recs:
        return np.zeros(0), np.zeros((0, 3))
    t = np.array([r["t"] for r in recs], dtype=float)
    site = plan.config.site
    enu = geodetic_to_enu(
        np.array([r["lla"] for r in recs], dtype=float),
        site.latitude_deg,
        site.longitude_deg,
        site.ground_altitude_amsl_m,
    )
    if anchor_amsl_m is None:
        enu[:, 2] = float(home_enu_m[2]) + np.array([r["rel"] for r in recs], dtype=float)
    else:
        enu[:, 2] = float(home_enu_m[2]) + np.array([r["lla"][2] for r in recs], dtype=float) - float(anchor_amsl_m)
    return t, enu


def mission_inspection_window(log: FlightLog, t_s: np.ndarray) -> np.ndarray | None:
    """Mask of a mission flight's samples at ``t_s`` from the end of its take-off item (the item after it current;
    PX4's DO_CHANGE_SPEED comes before the take-off, ArduPilot's after it) to the start of its last item (RTL or
    LAND), by MISSION_CURRENT: the inspection proper, without take-off, RTL climb and landing, which the plan
    leaves to the autopilot. None without MISSION_CURRENT records or the mission's length."""
    meta = log.meta
    cur = [(r["t"], int(r["seq"]) - int(meta.get("seq_offset", 0))) for r in log.of("cur") if r.get("t") is not None]
    n = meta.get("n_items")
    if not cur or not n:
        return None
    first = int(meta["takeoff_seq"]) + 1 if meta.get("takeoff_seq") is not None else 1
    t0 = next((t for t, s in cur if s >= first), None)
    t1 = next((t for t, s in cur if s >= int(n) - 1), None)
    if t0 is None:
        return None
    window: np.ndarray = (t_s >= t0) & (t_s <= (t1 if t1 is not None else np.inf))
    return window


def mission_report(log: FlightLog, plan) -> FlightReport:
    """Report of the uploaded mission flown in AUTO: every viewpoint's waypoint, its capture and working distance."""
    meta = log.meta
    site = plan.config.site
    t_pos, pos_ned, vel_ned = log.positions_ned()
    home = meta.get("mission_home")
    if home is None:
        from mavshared.errors import MissionError

        raise MissionError(f"flight log {log.path}: no home recorded for the mission flight")
    home_enu = home_enu_of(home, plan)
    pos_enu = ned_local_to_enu(pos_ned, home_enu, np.array(home["local_ned_m"])) if len(t_pos) else np.zeros((0, 3))
    t_mis, pos_mis = mission_frame_positions(log, plan, home_enu, meta.get("altitude_anchor_amsl_m"))
    if not len(t_mis):  # no GLOBAL_POSITION_INT: the local track is the best there is
        t_mis, pos_mis = t_pos, pos_enu
    off = int(meta.get("seq_offset", 0))
    vseq = {k: int(v) + off for k, v in meta["viewpoint_seqs"].items()}
    cseq = {k: int(v) + off for k, v in meta["capture_seqs"].items()}
    cur = [(r["t"], r["seq"]) for r in log.of("cur") if r["t"] is not None]
    t_end = float(t_pos[-1]) if len(t_pos) else 0.0

    done_at: dict[int, float] = {}  # seq -> its first MISSION_ITEM_REACHED
    for r in log.of("reached"):
        if r["t"] is not None:
            done_at.setdefault(int(r["seq"]), float(r["t"]))

    def windows(seq: int) -> list[tuple[float, float]]:
        """When ``seq`` was the current item: from MISSION_CURRENT naming it, or from the item before it reported
        reached if that came first (PX4 sends MISSION_ITEM_REACHED as it moves on, MISSION_CURRENT up to 0.7 s of
        its time later: a viewpoint's arrival would be missed), to the next MISSION_CURRENT."""
        out = []
        for i, (t, s) in enumerate(cur):
            if s == seq:
                before = done_at.get(seq - 1)
                earliest = cur[i - 1][0] if i > 0 else -np.inf
                start = before if before is not None and earliest <= before < t else t
                out.append((start, cur[i + 1][0] if i + 1 < len(cur) else t_end))
        return out

    def seq_at(t: float) -> int | None:
        s = None
        for tc, sc in cur:
            if tc <= t:
                s = sc
        return s

    captures = log.captures()
    by_vp: dict[str, dict] = {}
    order = [v.name for v in plan.viewpoints]
    hold = plan.config.planning.hold_s  # the mission's viewpoints hover in either capture mode (items/build.py)
    anchor = meta.get("altitude_anchor_amsl_m")

    def capture_up_m(c: dict) -> float | None:
        """The capture's height as the mission's items count it (mission_frame_positions)."""
        if anchor is not None:
            return float(home_enu[2]) + float(c["lla"][2]) - float(anchor)
        return float(home_enu[2]) + float(c["rel"]) if c.get("rel") is not None else None

    for c in captures:
        s = seq_at(c["t"])
        name = next((n for n in cseq if s in (cseq[n], vseq[n])), None)
        if name is None:  # no MISSION_CURRENT to go by: the nearest viewpoint
            p = _capture_enu(c, site)
            name = min(plan.viewpoints, key=lambda v: float(np.linalg.norm(v.position_enu_m - p))).name
        # a camera's image is timed when taken, and PX4 runs a capture item at once and moves on: MISSION_CURRENT
        # may already name the next viewpoint's waypoint when the image of this one is taken. An image within the
        # hold time of that waypoint becoming current, and taken nearer to the viewpoint before, is of that one
        # (its own capture follows a hold there). Both: under load MISSION_CURRENT came seconds late (real PX4 SIH,
        # R5's own image then read as R6's), and a geotag can be 0.9 m off a viewpoint 1.2 m from the one before
        k = order.index(name)
        started = [a for a, _ in windows(vseq[name])]
        early = bool(started) and c["t"] - min(started) < hold
        if k > 0 and early and _nearer_to(c, plan.viewpoints[k - 1], plan.viewpoints[k], site, capture_up_m(c)):
            if order[k - 1] in by_vp:
                continue  # a second image of the one before (real PX4: two 0.4-1.0 s apart at one viewpoint)
            name = order[k - 1]
        by_vp.setdefault(name, c)
    vps = []
    for vp in plan.viewpoints:
        dmin, reached = float("inf"), False
        for a, b in windows(vseq[vp.name]):
            w = (t_mis >= a) & (t_mis <= b + 1.0)
            if w.any():
                track = pos_mis[w]
                dmin = min(
                    dmin,
                    float(point_to_polyline_distance(vp.position_enu_m[None], track)[0])
                    if len(track) > 1
                    else float(np.linalg.norm(track[0] - vp.position_enu_m)),
                )
                reached |= passes_within(track, vp.position_enu_m, VIEWPOINT_ACCEPTANCE_M, VIEWPOINT_ALT_ACCEPTANCE_M)
        captured = by_vp.get(vp.name)
        wd = None if captured is None else float(np.linalg.norm(_capture_enu(captured, site) - vp.target_enu_m))
        source = _source(captured) if captured is not None else "none"
        vps.append(ViewpointResult(vp.name, reached, dmin, wd, plan.d_work_m, source))
    airborne = pos_enu[:, 2] > home_enu[2] + 0.5 if len(pos_enu) else np.zeros(0, bool)
    closest = closest_approach(plan, t_pos, pos_enu, airborne)
    inspection_s = dev_max = dev_rms = None
    window = mission_inspection_window(log, t_mis)
    if window is not None and window.sum() >= 2:
        inspection_s = float(t_mis[window][-1] - t_mis[window][0])
        lines = meta.get("checked_lines_enu_m")
        if lines is not None and len(lines) >= 2:
            d = point_to_polyline_distance(pos_mis[window], np.asarray(lines, dtype=float))
            dev_max, dev_rms = float(d.max()), float(np.sqrt(np.mean(d**2)))
    t_yaw, yaw_ned = log.yaw_ned()
    vel_enu, yaw_enu = ned_to_enu(vel_ned), np.asarray(yaw_ned_to_enu(yaw_ned)) if len(t_yaw) else np.zeros(0)
    shots = exposures(plan, by_vp, {}, t_pos, vel_enu, t_yaw, yaw_enu)  # the capture items: no request times
    return FlightReport(
        "mission",
        None,
        None,
        None,
        None,
        flown_length(pos_enu[airborne]),
        None,
        len(captures),
        vps,
        violations(
            plan, t_pos, pos_enu, None, vps, airborne, closest, images_asked=log.meta.get("camera") != NO_CAMERA
        ),
        None if closest is None else closest[0],
        inspection_s,
        dev_max,
        dev_rms,
        shots,
        summary(shots, plan),
    )


def report_json(report: FlightReport) -> dict:
    """The ``mission fly --json`` layout: tracking {max_x_m, max_y_m, max_z_m, max_error_m, max_yaw_error_rad},
    flown_length_m, images_captured, viewpoints [{name, reached, working_distance_m, d_work_m}] (plus more keys)."""
    d = report.as_dict()
    out = {"kind": d["kind"]}
    if d["tracking"] is not None:
        out["tracking"] = d["tracking"]
        out["tracking_time_shifted"] = d["tracking_shifted"]
        out["astar_deviation_m"] = {"mean": d["astar_deviation_mean_m"], "max": d["astar_deviation_max_m"]}
    out["flown_length_m"] = d["flown_length_m"]
    if d["planned_length_m"] is not None:
        out["planned_length_m"] = d["planned_length_m"]
    out["images_captured"] = d["images_captured"]
    out["closest_to_crane_m"] = d["closest_to_crane_m"]
    if d["kind"] == "mission":
        out["inspection_s"] = d["inspection_s"]
        out["line_deviation_m"] = {"max": d["line_deviation_max_m"], "rms": d["line_deviation_rms_m"]}
    out["viewpoints"] = d["viewpoints"]
    out["exposures"] = [e.as_dict() for e in report.exposures]
    out["exposure_summary"] = d["exposure_summary"]
    out["violations"] = d["violations"]
    return out
