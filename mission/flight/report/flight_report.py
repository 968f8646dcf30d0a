"""The flight report of an offboard / GUIDED flight from its flight log (pure functions): tracking errors, viewpoints
reached and imaged, closest approach, violations, exposures, and the report's JSON form (also of an AUTO flight's,
``mission_report``)."""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np

from mavshared.frames import geodetic_to_enu, ned_to_enu, yaw_ned_to_enu
from mission.flight.items.build import VIEWPOINT_ACCEPTANCE_M  # a viewpoint reached: within this horizontally
from mission.flight.report.exposures import Exposure, exposures, summary
from mission.flight.report.flightlog import NO_CAMERA, FlightLog
from mission.flight.report.tracking import (
    TrackingErrors,
    ViewpointResult,
    best_time_shift,
    flown_length,
    ned_local_to_enu,
    path_deviation,
    tracking_errors,
)
from mission.flight.report.uncertainty import uncertainty_of
from mission.flight.report.violations import closest_approach, judge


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
    #: AUTO, told apart (mission_report.own_setpoint_deviation): the autopilot's own setpoint (the path its trajectory
    #: generator plans between the items) from those lines, and the track from that setpoint, max and RMS
    setpoint_line_deviation_max_m: float | None = None
    setpoint_line_deviation_rms_m: float | None = None
    off_setpoint_max_m: float | None = None
    off_setpoint_rms_m: float | None = None
    #: how speed and proximity were judged: per check the estimate's uncertainty source, k and the allowed value
    #: (mission/flight/report/violations.py ``judge``)
    judging: dict = dataclasses.field(default_factory=dict)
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
            "setpoint_line_deviation_max_m",
            "setpoint_line_deviation_rms_m",
            "off_setpoint_max_m",
            "off_setpoint_rms_m",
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


def capture_enu(rec: dict, site) -> np.ndarray:
    """A capture record's geotag (CAMERA_IMAGE_CAPTURED / CAMERA_FEEDBACK lat, lon, alt AMSL) in the site's ENU."""
    return geodetic_to_enu(
        np.array(rec["lla"], dtype=float), site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m
    )


def capture_source(capture: dict) -> str:
    """``capture_source`` of a confirmed image: ``image`` (CAMERA_IMAGE_CAPTURED) or ``feedback`` (CAMERA_FEEDBACK)."""
    return "feedback" if capture.get("k") == "camfb" else "image"


def judged(log: FlightLog, plan, t_pos, pos_enu, tracking, vps, airborne, closest) -> tuple[list[str], dict]:
    """``violations.judge`` of a flight, with the estimate's uncertainty its log reported."""
    images = log.meta.get("camera") != NO_CAMERA
    flown = (float(t_pos[airborne].min()), float(t_pos[airborne].max())) if airborne.any() else None
    return judge(plan, t_pos, pos_enu, tracking, vps, airborne, closest, images, uncertainty_of(log, flown))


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


def in_flown_frame(captures: list[dict], log: FlightLog, plan) -> list[dict]:
    """The captures of an offboard flight with their geotag's altitude in the frame the flight flew: less the home's
    altitude discrepancy (``home_altitude_discrepancy_m``: HOME_POSITION's altitude minus the plan's ground). The
    flight flies its altitudes relative to where the vehicle sat (setpoints.home_enu_of), and the geotag's AMSL
    altitude carries the same GPS altitude error as the home's: on the real PX4 SIH HOME_POSITION read 10.289 m for
    a 10.0 m ground, and every GLOBAL_POSITION_INT altitude was the local track's + 0.289 m (std below 1 mm). A log
    without the home's record: the geotags as they are."""
    home = log.meta.get("home")
    if not home or home.get("alt_m") is None:
        return captures
    from mission.flight.stream.setpoints import home_altitude_discrepancy_m

    dz = home_altitude_discrepancy_m(home, plan)
    out = []
    for c in captures:
        lla = c.get("lla")
        out.append(c if not lla else {**c, "lla": [lla[0], lla[1], float(lla[2]) - dz]})
    return out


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
    captures = in_flown_frame(log.captures(), log, plan)
    in_hover = [
        [c for c in captures if t_insp0 + t_vp - 0.5 <= c["t"] <= t_insp0 + t_vp + hold + 0.5]
        for t_vp in plan.viewpoint_times_s
    ]
    # an image that came late (asked for again after a lost datagram: VehicleSession.recover_images) belongs to
    # the viewpoint it was taken at: the nearest one, within a metre
    late = [c for c in captures if not any(c in cams for cams in in_hover)]
    for c in late:
        p = capture_enu(c, plan.config.site)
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
            wd, src = (
                float(np.linalg.norm(capture_enu(cams[0], plan.config.site) - vp.target_enu_m)),
                capture_source(cams[0]),
            )
        elif vp.name in requests and len(t_pos):
            k = int(np.argmin(np.abs(t_pos - requests[vp.name])))
            wd, src = float(np.linalg.norm(pos_enu[k] - vp.target_enu_m)), "telemetry"
        vps.append(ViewpointResult(vp.name, bool(dmin <= VIEWPOINT_ACCEPTANCE_M), dmin, wd, plan.d_work_m, src))
    airborne = m & (pos_enu[:, 2] > home_enu[2] + 0.5) if len(pos_enu) else np.zeros(0, bool)
    closest = closest_approach(plan, t_pos, pos_enu, airborne)
    found, judging = judged(log, plan, t_pos, pos_enu, raw, vps, airborne, closest)
    vel_enu = ned_to_enu(vel_ned) if len(t_pos) else np.zeros((0, 3))
    images = {vp.name: cams[0] for vp, cams in zip(plan.viewpoints, in_hover) if cams}
    shots = exposures(plan, images, requests, t_pos, pos_enu, vel_enu, t_yaw, yaw_enu)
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
        found,
        None if closest is None else closest[0],
        judging=judging,
        exposures=shots,
        exposure_summary=summary(shots, plan),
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
        if d["setpoint_line_deviation_max_m"] is not None:  # the autopilot's own path, and the track from it
            out["line_deviation_m"]["autopilot_setpoint"] = {
                "max": d["setpoint_line_deviation_max_m"],
                "rms": d["setpoint_line_deviation_rms_m"],
            }
            out["line_deviation_m"]["from_autopilot_setpoint"] = {
                "max": d["off_setpoint_max_m"],
                "rms": d["off_setpoint_rms_m"],
            }
    out["viewpoints"] = d["viewpoints"]
    out["exposures"] = [e.as_dict() for e in report.exposures]
    out["exposure_summary"] = d["exposure_summary"]
    out["violations"] = d["violations"]
    out["judging"] = d["judging"]
    return out
