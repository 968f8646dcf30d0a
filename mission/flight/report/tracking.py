"""The flight report, from a flight log (pure functions: arrays in, figures out).

Definitions (docs/flight.md):
- *Tracking error* (the paper's Fig. 12): at every LOCAL_POSITION_NED / ATTITUDE sample of the inspection (the
  trajectory proper, from its first to its last setpoint), the flown position/yaw minus the setpoint we sent for that
  moment of the autopilot's clock (sent setpoints linearly interpolated at the telemetry time). Reported per axis
  in ENU about the site (x east, y north, z up) as max |.|, the Euclidean max and RMS, and the max |yaw error|
  (wrapped). Once raw and once with the best constant time shift removed (the shift in [-1, 1] s minimising the RMS
  Euclidean error: a pure lag, e.g. link latency or a controller's phase lag, is not a path error).
- *Deviation from the A\\* path*: distance of each flown sample to the pruned A* polyline (mean, max), the paper's
  measure of the planned trajectories applied to the flown one.
- *Flown length*: sum of the distances between consecutive position samples of the inspection.
- *Per viewpoint*: reached = the flown track came within the acceptance radius of the viewpoint while hovering
  there (offboard: the planned hover window; AUTO: while its waypoint was the current item); working distance =
  |camera position at CAMERA_IMAGE_CAPTURED (or, from an autopilot that reports its triggers so, CAMERA_FEEDBACK)
  - vulnerable point| (offboard flights without a camera answer: the telemetry position at the capture request,
  ``capture_source`` says which), against ``d_work``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from mavshared.frames import geodetic_to_enu, ned_to_enu, wrap_pi, yaw_ned_to_enu
from mavshared.geometry import point_to_polyline_distance
from mission.flight.items.build import VIEWPOINT_ACCEPTANCE_M  # NAV_WAYPOINT param2 at the viewpoints
from mission.flight.report.flightlog import FlightLog
from mission.flight.stream.setpoints import home_enu_of

#: vertical acceptance of a viewpoint waypoint in AUTO: PX4 judges the acceptance radius horizontally and the altitude
#: within NAV_MC_ALT_RAD (default 0.8 m; navigator MissionBlock::is_mission_item_reached_or_completed); ArduCopter
#: judges WPNAV_RADIUS in 3D. A mission is judged as the autopilot flies it (docs/flight.md).
VIEWPOINT_ALT_ACCEPTANCE_M = 0.8

MAX_SHIFT_S = 1.0


@dataclass(frozen=True)
class TrackingErrors:
    max_x_m: float
    max_y_m: float
    max_z_m: float
    max_error_m: float
    rms_error_m: float
    max_yaw_error_rad: float
    time_shift_s: float
    samples: int


@dataclass(frozen=True)
class ViewpointResult:
    name: str
    reached: bool
    min_distance_m: float  # closest approach to the viewpoint during its hover
    working_distance_m: float | None
    d_work_m: float
    capture_source: str  # "image" (CAMERA_IMAGE_CAPTURED), "feedback" (CAMERA_FEEDBACK), "telemetry" or "none"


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
        ):
            if d[k] is not None:
                d[k] = round(d[k], 4)
        for v in d["viewpoints"]:
            for k in ("min_distance_m", "working_distance_m", "d_work_m"):
                if v[k] is not None:
                    v[k] = round(v[k], 4)
        return d


# ---------------------------------------------------------------------------------------------- pure math
def ned_local_to_enu(pos_ned_m: np.ndarray, home_enu_m: np.ndarray, home_local_ned_m: np.ndarray) -> np.ndarray:
    """Local NED positions of a vehicle whose local point ``home_local_ned_m`` is at ENU ``home_enu_m`` -> site ENU."""
    return np.asarray(home_enu_m, dtype=float) + ned_to_enu(
        np.asarray(pos_ned_m, dtype=float) - np.asarray(home_local_ned_m, dtype=float)
    )


def interp_rows(t: np.ndarray, tp: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Each column of ``rows`` (sampled at ``tp``) interpolated linearly at ``t``: (len(t), columns)."""
    return np.stack([np.interp(t, tp, rows[:, i]) for i in range(rows.shape[1])], axis=1)


def setpoint_error_series(
    t_pos_s: np.ndarray, pos_enu_m: np.ndarray, sp_t_s: np.ndarray, sp_pos_enu_m: np.ndarray, shift_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(times, flown - setpoint (K, 3) ENU) for the flown samples whose (time - ``shift_s``) is within the
    setpoints' span: the tracking error as the flight report defines it (setpoints interpolated linearly)."""
    tq = np.asarray(t_pos_s, dtype=float) - shift_s
    m = (tq >= float(sp_t_s[0])) & (tq <= float(sp_t_s[-1]))
    return np.asarray(t_pos_s, dtype=float)[m], np.asarray(pos_enu_m)[m] - interp_rows(tq[m], sp_t_s, sp_pos_enu_m)


def tracking_errors(
    t_pos_s: np.ndarray,
    pos_enu_m: np.ndarray,
    t_yaw_s: np.ndarray,
    yaw_enu_rad: np.ndarray,
    sp_t_s: np.ndarray,
    sp_pos_enu_m: np.ndarray,
    sp_yaw_enu_rad: np.ndarray,
    shift_s: float = 0.0,
) -> TrackingErrors:
    """Errors of the flown samples against the setpoints at (telemetry time - ``shift_s``), over the setpoints' span."""
    t_lo, t_hi = float(sp_t_s[0]), float(sp_t_s[-1])
    t_err, err = setpoint_error_series(t_pos_s, pos_enu_m, sp_t_s, sp_pos_enu_m, shift_s)
    ty = np.asarray(t_yaw_s) - shift_s
    my = (ty >= t_lo) & (ty <= t_hi)
    yaw_planned = np.interp(ty[my], sp_t_s, np.unwrap(sp_yaw_enu_rad))
    yaw_err = np.abs(np.asarray(wrap_pi(np.asarray(yaw_enu_rad)[my] - yaw_planned)))
    if not len(t_err):
        nan = float("nan")
        return TrackingErrors(nan, nan, nan, nan, nan, nan, shift_s, 0)
    e = np.linalg.norm(err, axis=1)
    ax = np.max(np.abs(err), axis=0)
    return TrackingErrors(
        float(ax[0]),
        float(ax[1]),
        float(ax[2]),
        float(e.max()),
        float(np.sqrt(np.mean(e**2))),
        float(yaw_err.max()) if yaw_err.size else float("nan"),
        float(shift_s),
        len(t_err),
    )


def best_time_shift(
    t_pos_s: np.ndarray,
    pos_enu_m: np.ndarray,
    sp_t_s: np.ndarray,
    sp_pos_enu_m: np.ndarray,
    max_shift_s: float = MAX_SHIFT_S,
) -> float:
    """The constant delay (s, positive = the vehicle lags) minimising the RMS Euclidean tracking error."""
    t_pos_s, pos_enu_m = np.asarray(t_pos_s), np.asarray(pos_enu_m)
    inner = (t_pos_s >= sp_t_s[0] + max_shift_s) & (t_pos_s <= sp_t_s[-1] - max_shift_s)  # same samples for all shifts
    tq, pq = t_pos_s[inner], pos_enu_m[inner]
    if len(tq) < 3:
        return 0.0

    def rms(shift: float) -> float:
        planned = interp_rows(tq - shift, sp_t_s, sp_pos_enu_m)
        return float(np.mean(np.sum((pq - planned) ** 2, axis=1)))

    # coarse grid (the RMS need not be unimodal over a second), then a bounded refinement around the best node
    grid = np.linspace(-max_shift_s, max_shift_s, 81)
    k = int(np.argmin([rms(g) for g in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(rms, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
    return float(res.x)


def passes_within(track_enu_m: np.ndarray, point_enu_m: np.ndarray, radius_h_m: float, band_v_m: float) -> bool:
    """Whether ``track`` comes within ``radius_h_m`` of ``point`` horizontally while within ``band_v_m`` of it
    vertically (PX4's reached rule: acceptance radius and NAV_MC_ALT_RAD), the track taken as the lines between its
    samples: the autopilot judges every control cycle, the telemetry we judge by comes at 10 Hz, and a vehicle
    that touches the radius between two samples has reached it (each line is judged at its closest horizontal
    approach)."""
    p = np.asarray(track_enu_m, dtype=float)
    if len(p) == 0:
        return False
    a, b = (p[:-1], p[1:]) if len(p) > 1 else (p, p)
    u = b - a
    uu = np.einsum("ij,ij->i", u[:, :2], u[:, :2])
    s = np.where(uu > 1e-12, np.einsum("ij,ij->i", point_enu_m[:2] - a[:, :2], u[:, :2]) / np.maximum(uu, 1e-12), 0.0)
    q = a + np.clip(s, 0.0, 1.0)[:, None] * u
    h = np.linalg.norm(q[:, :2] - point_enu_m[:2], axis=1)
    return bool(np.any((h <= radius_h_m) & (np.abs(q[:, 2] - point_enu_m[2]) <= band_v_m)))


def path_deviation(track_enu_m: np.ndarray, polyline_enu_m: np.ndarray) -> tuple[float, float]:
    """(mean, max) distance of the flown samples to a polyline (the A* path)."""
    if len(track_enu_m) == 0:
        return float("nan"), float("nan")
    d = point_to_polyline_distance(track_enu_m, polyline_enu_m)
    return float(d.mean()), float(d.max())


def flown_length(track_enu_m: np.ndarray) -> float:
    track = np.asarray(track_enu_m, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1))) if len(track) > 1 else 0.0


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


def _source(capture: dict) -> str:
    """``capture_source`` of a confirmed image: ``image`` (CAMERA_IMAGE_CAPTURED) or ``feedback`` (CAMERA_FEEDBACK)."""
    return "feedback" if capture.get("k") == "camfb" else "image"


#: a flown speed counts as over the limit above this factor of ``vehicle.max_speed_m_s`` (estimate noise)
SPEED_TOLERANCE = 1.10
#: the flown speed is measured over this window (s), not between single estimates
SPEED_WINDOW_S = 0.5


def flown_speeds_m_s(t_s: np.ndarray, pos_enu_m: np.ndarray) -> np.ndarray:
    """Speed (m/s) over ``SPEED_WINDOW_S`` windows of a track (a position estimate differentiated sample by sample
    is noise); pass ``pos_enu_m[:, :2]`` for the ground speed."""
    if len(t_s) < 2:
        return np.zeros(0)
    j = np.searchsorted(t_s, t_s + SPEED_WINDOW_S)
    ok = j < len(t_s)
    i, j = np.flatnonzero(ok), j[ok]
    dt = t_s[j] - t_s[i]
    good = dt > 0
    return np.linalg.norm(pos_enu_m[j[good]] - pos_enu_m[i[good]], axis=1) / dt[good]


def closest_approach(
    plan, t_pos_s: np.ndarray, pos_enu_m: np.ndarray, airborne: np.ndarray
) -> tuple[float, float] | None:
    """(distance m, time s) of the airborne track's closest point to the crane's surfaces; None on the ground."""
    from mission.planning.scene import CraneScene

    if not airborne.any():
        return None
    d = CraneScene.from_config(plan.config).signed_distance(pos_enu_m[airborne])
    k = int(np.argmin(d))
    return float(d[k]), float(t_pos_s[airborne][k])


def violations(
    plan,
    t_pos_s: np.ndarray,
    pos_enu_m: np.ndarray,
    tracking: TrackingErrors | None,
    viewpoints: list[ViewpointResult],
    airborne: np.ndarray,
    closest: tuple[float, float] | None,
) -> list[str]:
    """What went outside the plan's promises, one line each: the flown track closer to the crane than the safety
    margin less the corridor's half-width, a tracking error beyond that half-width, a speed over the vehicle's limit
    (the ground speed in AUTO, ``tracking`` None), a viewpoint missed or without its image.

    The safety margin is the clearance the plan keeps its trajectory at (``planning.safety_margin_m``: airframe plus
    an allowance for GNSS and tracking error, configs/portal_crane.yaml), and the vehicle may fly up to the
    corridor's half-width off that trajectory (the tracking promise, checked beside it). So the flown track breaks
    the plan's promise only closer than margin - half-width; between the two it is the allowance in use (real PX4
    SIH: 1.97 m by its estimate where the plan passes 2.21 m, 0.24 m of tracking error). The closest
    approach is reported in any case (``FlightReport.closest_to_crane_m``); ``closest`` is that approach,
    ``closest_approach`` of the same track, computed once by the report. ``mission fly`` exits with
    ``EXIT_VIOLATIONS`` when there are any."""
    cfg = plan.config
    out = []
    w = cfg.planning.corridor_half_width_m
    if closest is not None and closest[0] < cfg.planning.safety_margin_m - w:
        out.append(
            f"came within {closest[0]:.2f} m of the crane at t = {closest[1]:.1f} s (safety margin "
            f"{cfg.planning.safety_margin_m:g} m less the corridor's {w:g} m tracking allowance)"
        )
    if tracking is not None and tracking.max_error_m > w:
        out.append(
            f"left the corridor: tracking error up to {tracking.max_error_m:.2f} m (corridor half-width {w:g} m)"
        )
    # offboard: we command every component, so the 3D speed is ours to keep; AUTO: the mission sets the ground speed
    # (DO_CHANGE_SPEED) and the autopilot climbs and descends at its own limits (MPC_Z_V_AUTO_*, WPNAV_SPEED_UP/DN)
    ground_only = tracking is None
    track = pos_enu_m[airborne][:, :2] if ground_only else pos_enu_m[airborne]
    v = flown_speeds_m_s(t_pos_s[airborne], track)
    if len(v) and v.max() > SPEED_TOLERANCE * cfg.vehicle.max_speed_m_s:
        out.append(
            f"over the speed limit: {v.max():.2f} m/s {'ground speed ' if ground_only else ''}flown "
            f"(vehicle.max_speed_m_s {cfg.vehicle.max_speed_m_s:g})"
        )
    missed = [vp.name for vp in viewpoints if not vp.reached]
    if missed:
        out.append(f"viewpoint(s) missed: {', '.join(missed)}")
    no_image = [vp.name for vp in viewpoints if vp.capture_source in ("none", "telemetry")]
    if no_image:
        out.append(f"no confirmed image at: {', '.join(no_image)}")
    return out


def offboard_report(log: FlightLog, plan) -> FlightReport:
    """Report of an offboard flight of ``plan`` (see the module docstring for the definitions)."""
    home_enu, home_local = _frames(log)
    t_pos, pos_ned, _ = log.positions_ned()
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
    hold = plan.config.planning.hold_s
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
        w = (t_pos >= t_insp0 + t_vp) & (t_pos <= t_insp0 + t_vp + hold)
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
        violations(plan, t_pos, pos_enu, raw, vps, airborne, closest),
        None if closest is None else closest[0],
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


def mission_report(log: FlightLog, plan) -> FlightReport:
    """Report of the uploaded mission flown in AUTO: every viewpoint's waypoint, its capture and working distance."""
    meta = log.meta
    site = plan.config.site
    t_pos, pos_ned, _ = log.positions_ned()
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
    hold = plan.config.planning.hold_s
    for c in captures:
        s = seq_at(c["t"])
        name = next((n for n in cseq if s in (cseq[n], vseq[n])), None)
        if name is None:  # no MISSION_CURRENT to go by: the nearest viewpoint
            p = _capture_enu(c, site)
            name = min(plan.viewpoints, key=lambda v: float(np.linalg.norm(v.position_enu_m - p))).name
        # a camera's image is timed at receipt, and PX4 runs a capture item at once and moves on: MISSION_CURRENT
        # may already name the next viewpoint's waypoint when the image of this one arrives. An image within the
        # hold time of that waypoint becoming current cannot be of it (its own capture follows a hold there)
        k = order.index(name)
        started = [a for a, _ in windows(vseq[name])]
        if k > 0 and started and c["t"] - min(started) < hold:
            if order[k - 1] in by_vp:
                continue  # a second image of the one before (real PX4: two, 1.0 s apart, at R2)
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
        c = by_vp.get(vp.name)
        wd = None if c is None else float(np.linalg.norm(_capture_enu(c, site) - vp.target_enu_m))
        vps.append(ViewpointResult(vp.name, reached, dmin, wd, plan.d_work_m, _source(c) if c is not None else "none"))
    airborne = pos_enu[:, 2] > home_enu[2] + 0.5 if len(pos_enu) else np.zeros(0, bool)
    closest = closest_approach(plan, t_pos, pos_enu, airborne)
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
        violations(plan, t_pos, pos_enu, None, vps, airborne, closest),
        None if closest is None else closest[0],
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
    out["viewpoints"] = d["viewpoints"]
    out["violations"] = d["violations"]
    return out
