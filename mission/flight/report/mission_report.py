"""The flight report of the uploaded mission flown in AUTO, from its flight log (pure functions): the track in the
frame of the mission items, the inspection window by MISSION_CURRENT, every viewpoint's waypoint reached, its image
and working distance, the path's deviation from the planned lines, closest approach, violations, exposures."""

from __future__ import annotations

import numpy as np

from mavshared.frames import geodetic_to_enu, ned_to_enu, yaw_ned_to_enu
from mavshared.geometry import point_to_polyline_distance
from mission.flight.items.build import VIEWPOINT_ACCEPTANCE_M  # a viewpoint reached: within this horizontally
from mission.flight.report.exposures import exposures, summary
from mission.flight.report.flight_report import FlightReport, capture_enu, capture_source, judged
from mission.flight.report.flightlog import FlightLog
from mission.flight.report.tracking import (
    ViewpointResult,
    flown_length,
    ned_local_to_enu,
    passes_within,
)
from mission.flight.report.violations import closest_approach
from mission.flight.stream.setpoints import home_enu_of

#: vertical acceptance of a viewpoint waypoint in AUTO: PX4 judges the acceptance radius horizontally and the altitude
#: within NAV_MC_ALT_RAD (default 0.8 m; navigator MissionBlock::is_mission_item_reached_or_completed); ArduCopter
#: judges WPNAV_RADIUS in 3D. A mission is judged as the autopilot flies it (docs/flight.md).
VIEWPOINT_ALT_ACCEPTANCE_M = 0.8


def _nearer_to(capture: dict, a, b, site, up_m: float | None) -> bool:
    """Whether ``capture`` was taken nearer to viewpoint ``a`` than to viewpoint ``b``; ``up_m``: its height in the
    mission's frame (``mission_frame_positions``), else the geotag's altitude is used."""
    p = capture_enu(capture, site)
    if up_m is not None:
        p[2] = up_m
    return bool(np.linalg.norm(a.position_enu_m - p) < np.linalg.norm(b.position_enu_m - p))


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


def own_setpoint_deviation(
    log: FlightLog,
    lines_enu_m: np.ndarray,
    home_enu_m: np.ndarray,
    home_local_ned_m: np.ndarray,
    local: tuple[np.ndarray, np.ndarray],
    mission_frame: tuple[np.ndarray, np.ndarray],
) -> tuple[float, float, float, float] | None:
    """Over the inspection: the autopilot's own setpoint's distance from ``lines_enu_m`` (max, RMS), and the track's
    distance from that setpoint (max, RMS); None without two ``tgt`` records in it (POSITION_TARGET_LOCAL_NED:
    in AUTO the path PX4's trajectory generator plans between the items, FlightTaskAuto / PositionSmoothing, with
    its turns and acceptance radii; ArduCopter sends none in AUTO). So a distance from the lines is told apart: the
    path the firmware chose, or the vehicle's following of it. The setpoint is local NED: it is moved into the
    mission's frame by the local track's offset from that frame at its moment (``local``: t_s and the local track
    in site ENU, ``mission_frame``: ``mission_frame_positions``)."""
    recs = [r for r in log.of("tgt") if r["t"] is not None]
    (t_loc, p_loc), (t_mis, p_mis) = local, mission_frame
    if len(recs) < 2 or len(t_loc) < 2 or len(t_mis) < 2:
        return None
    t = np.array([r["t"] for r in recs], dtype=float)
    window = mission_inspection_window(log, t)
    if window is None or window.sum() < 2:
        return None
    t = t[window]
    sp = ned_local_to_enu(np.array([r["p"] for r in recs], dtype=float)[window], home_enu_m, home_local_ned_m)
    track = np.stack([np.interp(t, t_mis, p_mis[:, i]) for i in range(3)], 1)
    sp = sp + track - np.stack([np.interp(t, t_loc, p_loc[:, i]) for i in range(3)], 1)
    d_lines = point_to_polyline_distance(sp, np.asarray(lines_enu_m, dtype=float))
    d_track = np.linalg.norm(track - sp, axis=1)
    rms = lambda d: float(np.sqrt(np.mean(d**2)))  # noqa: E731
    return float(d_lines.max()), rms(d_lines), float(d_track.max()), rms(d_track)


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
    hold = plan.config.planning.hold_s  # a hovered viewpoint's hold (a fly-through mission passes the others)
    anchor = meta.get("altitude_anchor_amsl_m")

    def capture_up_m(c: dict) -> float | None:
        """The capture's height as the mission's items count it (mission_frame_positions)."""
        if anchor is not None:
            return float(home_enu[2]) + float(c["lla"][2]) - float(anchor)
        return float(home_enu[2]) + float(c["rel"]) if c.get("rel") is not None else None

    for c in captures:
        s = seq_at(c["t"])
        name = next((n for n in cseq if s in (cseq[n], vseq[n])), None)
        if name is None and s is not None:
            # an item after a capture (PX4 runs the capture and the items after it at once: its confirmation can
            # come when MISSION_CURRENT names the next one): the image of the last capture item before it. Its
            # geotag cannot tell two viewpoints 1.2 m apart (real PX4 SIH: L5's image 0.71 m from L5, 0.70 m from L4)
            before = [n for n in cseq if cseq[n] <= s]
            name = max(before, key=lambda n: cseq[n]) if before else None
        if name is None:  # no MISSION_CURRENT to go by: the nearest viewpoint
            p = capture_enu(c, site)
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
        wd = None if captured is None else float(np.linalg.norm(capture_enu(captured, site) - vp.target_enu_m))
        source = capture_source(captured) if captured is not None else "none"
        vps.append(ViewpointResult(vp.name, reached, dmin, wd, plan.d_work_m, source))
    airborne = pos_enu[:, 2] > home_enu[2] + 0.5 if len(pos_enu) else np.zeros(0, bool)
    closest = closest_approach(plan, t_pos, pos_enu, airborne)
    found, judging = judged(log, plan, t_pos, pos_enu, None, vps, airborne, closest)
    inspection_s = dev_max = dev_rms = None
    own: tuple[float, float, float, float] | None = None
    window = mission_inspection_window(log, t_mis)
    if window is not None and window.sum() >= 2:
        inspection_s = float(t_mis[window][-1] - t_mis[window][0])
        lines = meta.get("checked_lines_enu_m")
        if lines is not None and len(lines) >= 2:
            d = point_to_polyline_distance(pos_mis[window], np.asarray(lines, dtype=float))
            dev_max, dev_rms = float(d.max()), float(np.sqrt(np.mean(d**2)))
            local_ned = np.array(home["local_ned_m"])
            own = own_setpoint_deviation(log, lines, home_enu, local_ned, (t_pos, pos_enu), (t_mis, pos_mis))
    t_yaw, yaw_ned = log.yaw_ned()
    vel_enu, yaw_enu = ned_to_enu(vel_ned), np.asarray(yaw_ned_to_enu(yaw_ned)) if len(t_yaw) else np.zeros(0)
    shots = exposures(plan, by_vp, {}, t_pos, pos_enu, vel_enu, t_yaw, yaw_enu)  # the capture items: no request times
    if own is not None and own[0] > plan.config.planning.corridor_half_width_m:
        found.append(
            f"the autopilot's own path left the corridor: its setpoint up to {own[0]:.2f} m from the mission's lines "
            f"(corridor half-width {plan.config.planning.corridor_half_width_m:g} m)"
        )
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
        found,
        None if closest is None else closest[0],
        inspection_s,
        dev_max,
        dev_rms,
        setpoint_line_deviation_max_m=None if own is None else own[0],
        setpoint_line_deviation_rms_m=None if own is None else own[1],
        off_setpoint_max_m=None if own is None else own[2],
        off_setpoint_rms_m=None if own is None else own[3],
        judging=judging,
        exposures=shots,
        exposure_summary=summary(shots, plan),
    )
