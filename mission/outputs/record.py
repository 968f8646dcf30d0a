"""Rerun recordings (.rrd) of a plan and of its flights, for reviewers who want to look rather than read numbers.

Everything is in ENU metres about the crane site (``world`` is RIGHT_HAND_Z_UP) on one timeline, ``sim_time``:
the simulated (autopilot) clock of the flights; for a plan alone, the trajectory's own time. When an offboard
flight log is given, the planned trajectory is shifted to the time its inspection started (the flight log's
"inspection scheduled" event), so planned and flown positions line up on the timeline.

Entities (the tests read these back):
  world/crane/boxes (Boxes3D, rotated), world/crane/cylinders (Cylinders3D), world/voxels (optional Points3D),
  world/path/astar, world/path/corrected (LineStrips3D), world/corridors (Boxes3D, one per segment),
  world/trajectory/before, world/trajectory/after (LineStrips3D, one 2-point strip per sample interval, coloured
  by speed), world/trajectory/vehicle (Points3D over time), world/targets, world/viewpoints (Points3D, labelled),
  world/cameras/<name> (Transform3D + Pinhole frustum aimed at its vulnerable point, image plane at d_work),
  world/flights/<flight>/track, .../captures; plots/deviation/*, plots/speed/*, plots/working_distance/*,
  plots/tracking_error/*, plots/thrust/m1..m4 (Scalars).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mission.errors import MissionError
from mission.flight.setpoints import home_enu_of
from mission.flight.tracking import ned_local_to_enu, setpoint_error_series
from mission.frames import geodetic_to_enu, ned_to_enu
from mission.planning.metrics import point_to_polyline_distance
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene

TIMELINE = "sim_time"
APPLICATION_ID = "crane_mission"
SAMPLE_HZ = 10.0  # planned trajectory samples on the timeline
CRANE_COLOR = (150, 150, 160, 255)
CORRIDOR_COLOR = (80, 200, 120, 60)


# ---------------------------------------------------------------------------------------------------------
# Geometry helpers (pure)
# ---------------------------------------------------------------------------------------------------------

def quaternion_xyzw(rotation_matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices (columns = the body axes in ENU) to (..., 4) quaternions x, y, z, w."""
    return Rotation.from_matrix(np.asarray(rotation_matrix, dtype=float)).as_quat()


def z_to_axis_quaternion(axis: np.ndarray) -> np.ndarray:
    """(N, 3) unit axes -> (N, 4) quaternions (x, y, z, w) of the shortest rotation of +z onto each axis
    (Cylinders3D are along their local z)."""
    a = np.atleast_2d(np.asarray(axis, dtype=float))
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    cross = np.cross([0.0, 0.0, 1.0], a)
    q = np.column_stack([cross, 1.0 + a[:, 2]])  # (sin(t/2) n, cos(t/2)) scaled by 2 cos(t/2)
    flip = q[:, 3] < 1e-9  # axis = -z: half a turn about x
    q[flip] = [1.0, 0.0, 0.0, 0.0]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def camera_rotation(position_enu_m: np.ndarray, target_enu_m: np.ndarray) -> np.ndarray:
    """Columns right, down, forward (the RDF camera axes) in ENU for a camera at ``position`` looking at ``target``."""
    f = np.asarray(target_enu_m, dtype=float) - np.asarray(position_enu_m, dtype=float)
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    return np.column_stack([r, np.cross(f, r), f])


def speed_colors(speed_m_s: np.ndarray, v_max_m_s: float) -> np.ndarray:
    """(N, 4) uint8 RGBA from blue (hover) through green to red (at the speed limit)."""
    u = np.clip(np.asarray(speed_m_s) / max(v_max_m_s, 1e-9), 0.0, 1.0)
    r = np.clip(2 * u - 0.5, 0, 1)
    g = np.clip(1.5 - np.abs(2 * u - 1) * 1.5, 0, 1)
    b = np.clip(1.0 - 2 * u, 0, 1)
    return (np.column_stack([r, g, b, np.ones_like(u)]) * 255).astype(np.uint8)


def current_target_index(plan: Plan, tau_s: np.ndarray) -> np.ndarray:
    """Index of the viewpoint being approached or photographed at trajectory time ``tau_s``."""
    hover_end = np.asarray(plan.viewpoint_times_s, dtype=float) + plan.config.planning.hold_s
    return np.clip(np.searchsorted(hover_end, tau_s, side="left"), 0, len(plan.viewpoints) - 1)


def working_distance_m(plan: Plan, tau_s: np.ndarray, pos_enu_m: np.ndarray) -> np.ndarray:
    """Distance from ``pos`` to the vulnerable point of the current viewpoint (d_work while hovering there)."""
    targets = np.array([v.target_enu_m for v in plan.viewpoints])
    return np.linalg.norm(pos_enu_m - targets[current_target_index(plan, tau_s)], axis=1)


# ---------------------------------------------------------------------------------------------------------
# Flight logs (mission.flight.flightlog.FlightLog), read defensively: the format is the flight stage's
# ---------------------------------------------------------------------------------------------------------

def _as_flight_logs(flight_logs: Any) -> list[tuple[str, Any]]:
    """None | FlightLog | path | list | dict -> [(name, FlightLog)]."""
    if flight_logs is None:
        return []
    if isinstance(flight_logs, dict):
        items = list(flight_logs.items())
    elif isinstance(flight_logs, (list, tuple)):
        items = [(None, f) for f in flight_logs]
    else:
        items = [(None, flight_logs)]
    out = []
    for k, (name, log) in enumerate(items):
        if isinstance(log, (str, Path)):
            from mission.flight.flightlog import FlightLog

            log = FlightLog.load(log)
        if hasattr(log, "log") and not hasattr(log, "records"):  # a FlightResult
            log = log.log
        if not getattr(log, "records", None) and getattr(log, "path", None) is not None:
            from mission.flight.flightlog import FlightLog  # written to its file only (not kept in memory)

            log = FlightLog.load(log.path)
        meta = getattr(log, "meta", {}) or {}
        out.append((name or f"{meta.get('what', 'flight')}_{k + 1}", log))
    return out


def _home_of(plan: Plan, meta: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """(home ENU about the site, home in the vehicle's local NED) from a flight log's meta records."""
    home_local = np.asarray(meta.get("home_local_ned_m", np.zeros(3)), dtype=float)
    if "home_enu_m" in meta:
        return np.asarray(meta["home_enu_m"], dtype=float), home_local
    home = meta.get("home") or meta.get("mission_home")
    if not isinstance(home, dict) or "lat_deg" not in home:
        return None
    local = np.asarray(home.get("local_ned_m", home_local), dtype=float)
    return home_enu_of({"alt_m": plan.config.site.ground_altitude_amsl_m, **home}, plan), local


def flight_track_enu(plan: Plan, log: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(t_s, pos_enu_m) of a flight log's LOCAL_POSITION_NED track in site ENU, or None without a home."""
    t, p_ned, _ = log.positions_ned()
    homes = _home_of(plan, log.meta)
    if homes is None or len(t) == 0:
        return None
    home_enu, home_local = homes
    return np.asarray(t, dtype=float), home_enu + ned_to_enu(p_ned - home_local)


def inspection_start_s(log: Any) -> float | None:
    """Autopilot time at which the offboard inspection trajectory (tau = 0) started, if the log has it."""
    for r in log.of("event"):
        if r.get("text") == "inspection scheduled" and r.get("t_inspection_s") is not None:
            return float(r["t_inspection_s"])
    return None


def inspection_window(plan: Plan, log: Any, t_s: np.ndarray, pos_enu_m: np.ndarray) -> np.ndarray:
    """Mask of a mission flight's samples from the end of its take-off item to the start of its last item (RTL or
    LAND), by MISSION_CURRENT: the inspection proper, without take-off, RTL climb and landing, which the plan leaves
    to the autopilot. Without MISSION_CURRENT records: between the first and last pass within 1 m of the
    trajectory's start/end point; all samples if neither is known."""
    meta = log.meta
    cur = [(r["t"], int(r["seq"]) - int(meta.get("seq_offset", 0))) for r in log.of("cur") if r.get("t") is not None]
    n = meta.get("n_items")
    if cur and n:
        t0 = next((t for t, s in cur if s >= 1), None)
        t1 = next((t for t, s in cur if s >= int(n) - 1), None)
        if t0 is not None:
            return (t_s >= t0) & (t_s <= (t1 if t1 is not None else np.inf))
    near = np.flatnonzero(np.linalg.norm(pos_enu_m - plan.start_enu_m, axis=1) <= 1.0)
    if len(near) < 2:
        return np.ones(len(t_s), dtype=bool)
    mask = np.zeros(len(t_s), dtype=bool)
    mask[near[0]:near[-1] + 1] = True
    return mask


def _truth_arrays(truth_log: Any) -> dict | None:
    if truth_log is None:
        return None
    if isinstance(truth_log, (str, Path)):  # an .npz of TruthLog.as_arrays()
        try:
            with np.load(truth_log) as z:
                return {k: z[k] for k in z.files}
        except OSError as exc:
            raise MissionError(f"truth log {truth_log}: cannot read ({exc})") from None
    if isinstance(truth_log, dict):
        return truth_log
    if hasattr(truth_log, "as_arrays"):
        return truth_log.as_arrays()
    raise MissionError(f"truth_log: expected a sitl TruthLog or its as_arrays() dict, got {type(truth_log).__name__}")


# ---------------------------------------------------------------------------------------------------------
# Logging
# ---------------------------------------------------------------------------------------------------------

def _times(t_s: np.ndarray):
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=float))]


def _scalars(rec, path: str, t_s: np.ndarray, values: np.ndarray, name: str | None = None, points: bool = False,
             color=None) -> None:
    import rerun as rr

    if len(t_s) == 0:
        return
    style = rr.SeriesPoints(names=name, colors=color) if points else rr.SeriesLines(names=name, colors=color)
    rec.log(path, style, static=True)
    rec.send_columns(path, indexes=_times(t_s), columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def _log_scene(rec, plan: Plan, voxels: bool) -> None:
    import rerun as rr

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    scene = CraneScene.from_config(plan.config)
    nb = scene.num_boxes
    if nb:
        rec.log("world/crane/boxes", rr.Boxes3D(
            centers=scene.box_center_enu_m, half_sizes=scene.box_half_m,
            quaternions=[rr.Quaternion(xyzw=q) for q in quaternion_xyzw(scene.box_axes_enu)],
            labels=list(scene.names[:nb]), colors=CRANE_COLOR, fill_mode="solid"), static=True)
    if len(scene.cyl_radius_m):
        centers = scene.cyl_start_enu_m + scene.cyl_axis_enu * scene.cyl_length_m[:, None] / 2
        rec.log("world/crane/cylinders", rr.Cylinders3D(
            lengths=scene.cyl_length_m, radii=scene.cyl_radius_m, centers=centers,
            quaternions=[rr.Quaternion(xyzw=q) for q in z_to_axis_quaternion(scene.cyl_axis_enu)],
            labels=list(scene.names[nb:]), colors=CRANE_COLOR, fill_mode="solid"), static=True)
    if voxels:
        from mission.planning.voxel import build_voxel_map

        p = plan.config.planning
        stops = np.vstack([plan.start_enu_m] + [v.position_enu_m for v in plan.viewpoints])
        vmap = build_voxel_map(scene, p.voxel_m, p.safety_margin_m, p.min_altitude_m, stops, p.map_padding_m)
        centers = _occupied_centers(vmap)
        if len(centers):
            rec.log("world/voxels", rr.Points3D(centers, radii=p.voxel_m / 2, colors=(200, 80, 80, 80)), static=True)
    rec.log("world/path/astar", rr.LineStrips3D([plan.astar_path_enu_m], colors=(255, 200, 0), radii=0.05),
            static=True)
    rec.log("world/path/corrected", rr.LineStrips3D([plan.corrected_path_enu_m], colors=(255, 120, 0), radii=0.05),
            static=True)
    boxes = [b for leg in plan.corridors for b in leg]
    if boxes:
        rec.log("world/corridors", rr.Boxes3D(
            centers=[b.center_enu_m for b in boxes], half_sizes=[b.half_extent_m for b in boxes],
            quaternions=[rr.Quaternion(xyzw=quaternion_xyzw(np.asarray(b.axes_enu).T)) for b in boxes],
            colors=CORRIDOR_COLOR, fill_mode="majorwireframe"), static=True)
    rec.log("world/targets", rr.Points3D([v.target_enu_m for v in plan.viewpoints],
                                         labels=[v.name for v in plan.viewpoints], colors=(255, 40, 40), radii=0.25),
            static=True)
    rec.log("world/viewpoints", rr.Points3D([v.position_enu_m for v in plan.viewpoints],
                                            labels=[v.name for v in plan.viewpoints], colors=(40, 160, 255),
                                            radii=0.2), static=True)
    cam = plan.camera
    aspect = math.tan(cam.hfov_rad / 2) / math.tan(cam.vfov_rad / 2)
    for vp in plan.viewpoints:
        path = f"world/cameras/{vp.name}"
        rec.log(path, rr.Transform3D(translation=vp.position_enu_m,
                                     mat3x3=camera_rotation(vp.position_enu_m, vp.target_enu_m)), static=True)
        rec.log(path, rr.Pinhole(fov_y=cam.vfov_rad, aspect_ratio=aspect, camera_xyz=rr.ViewCoordinates.RDF,
                                 image_plane_distance=vp.working_distance_m), static=True)


def _occupied_centers(vmap: Any) -> np.ndarray:
    """Centres of the occupied (inflated) voxels on the surface of the occupied set: the inside adds nothing to
    look at and would be most of the points."""
    from scipy.ndimage import binary_erosion

    occupied = ~np.asarray(vmap.free, dtype=bool)
    surface = occupied & ~binary_erosion(occupied, border_value=0)
    return vmap.center(np.argwhere(surface))


def _log_trajectories(rec, plan: Plan, t_offset_s: float) -> None:
    import rerun as rr

    v_max = plan.config.vehicle.max_speed_m_s
    for label, traj, color in (("before", plan.before, (160, 160, 160)), ("after", plan.after, None)):
        t = np.arange(0.0, traj.duration_s, 1.0 / SAMPLE_HZ)
        t = np.append(t, traj.duration_s)
        pos = traj.evaluate(t)
        speed = np.linalg.norm(traj.evaluate(t, 1), axis=1)
        strips = np.stack([pos[:-1], pos[1:]], axis=1)
        colors = color if color is not None else speed_colors((speed[:-1] + speed[1:]) / 2, v_max)
        rec.log(f"world/trajectory/{label}", rr.LineStrips3D(strips, colors=colors, radii=0.06), static=True)
        dev = point_to_polyline_distance(pos, plan.astar_path_enu_m)
        _scalars(rec, f"plots/deviation/{label}", t + t_offset_s, dev, f"{label}: distance to the A* path (m)")
        _scalars(rec, f"plots/speed/{label}", t + t_offset_s, speed, f"{label} speed (m/s)")
        if label == "after":
            rec.send_columns("world/trajectory/vehicle", indexes=_times(t + t_offset_s),
                             columns=rr.Points3D.columns(positions=pos).partition(np.ones(len(t), dtype=int)))
            _scalars(rec, "plots/working_distance/planned", t + t_offset_s, working_distance_m(plan, t, pos),
                     "planned distance to the current vulnerable point (m)")
    hover = np.asarray(plan.viewpoint_times_s, dtype=float) + plan.config.planning.hold_s / 2
    _scalars(rec, "plots/working_distance/d_work", hover + t_offset_s,
             [v.working_distance_m for v in plan.viewpoints], "d_work at each viewpoint (m)", points=True)


def _log_flight(rec, plan: Plan, name: str, log: Any, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Flown track, tracking error, deviation, working distance and captures of one flight log."""
    import rerun as rr

    track = flight_track_enu(plan, log)
    if track is None:
        rec.log(f"world/flights/{name}", rr.TextDocument("no position track or home in this flight log"), static=True)
        return None
    t, pos = track
    rec.log(f"world/flights/{name}/track", rr.LineStrips3D([pos], colors=(255, 0, 255), radii=0.05), static=True)
    rec.send_columns(f"world/flights/{name}/vehicle", indexes=_times(t),
                     columns=rr.Points3D.columns(positions=pos).partition(np.ones(len(t), dtype=int)))
    _scalars(rec, f"plots/deviation/{name}", t, point_to_polyline_distance(pos, plan.astar_path_enu_m),
             f"{name}: distance to the A* path (m)")
    t0 = inspection_start_s(log)
    sp = log.setpoints("inspection") if hasattr(log, "setpoints") else {"t_s": np.zeros(0)}
    if len(sp["t_s"]) >= 2:  # offboard, as mission.flight.tracking defines it: flown - setpoint sent for that time
        sp_enu = ned_local_to_enu(sp["pos_ned_m"], *_home_of(plan, log.meta))
        t_err, err = setpoint_error_series(t, pos, sp["t_s"], sp_enu)
        _scalars(rec, f"plots/tracking_error/{name}", t_err, np.linalg.norm(err, axis=1),
                 f"{name}: |flown - setpoint| (m)")
        t0 = float(sp["t_s"][0] - sp["tau_s"][0]) if t0 is None else t0
    elif t0 is not None:  # offboard without setpoint records: the planned trajectory at the same time
        tau = t - t0
        on = (tau >= 0) & (tau <= plan.after.duration_s)
        _scalars(rec, f"plots/tracking_error/{name}", t[on], np.linalg.norm(pos[on] - plan.after.evaluate(tau[on]), axis=1),
                 f"{name}: |flown - planned| at the same time (m)")
    else:  # a mission flown by the autopilot on its own timing: the distance to the planned path instead
        on = inspection_window(plan, log, t, pos)
        _scalars(rec, f"plots/tracking_error/{name}", t[on], point_to_polyline_distance(pos[on], samples),
                 f"{name}: distance to the planned trajectory (m)")
    if t0 is not None:
        tau = t - t0
        on = (tau >= 0) & (tau <= plan.after.duration_s)
        _scalars(rec, f"plots/working_distance/{name}", t[on], working_distance_m(plan, tau[on], pos[on]),
                 f"{name}: distance to the current vulnerable point (m)")
    caps = [c for c in (log.captures() if hasattr(log, "captures") else []) if c.get("lla") and c.get("t") is not None]
    by_name = {v.name: k for k, v in enumerate(plan.viewpoints)}
    if caps:  # CAMERA_IMAGE_CAPTURED: the image's viewpoint is the nearest one
        # the camera is on the vehicle: its track at the capture time, in the same frame as the rest of the flight
        # (CAMERA_IMAGE_CAPTURED's lat/lon/alt only for a capture outside the track)
        t_cap = np.array([c["t"] for c in caps], dtype=float)
        s = plan.config.site
        cap_enu = geodetic_to_enu(np.array([c["lla"] for c in caps], dtype=float), s.latitude_deg, s.longitude_deg,
                                  s.ground_altitude_amsl_m)
        inside = (t_cap >= t[0]) & (t_cap <= t[-1])
        cap_enu[inside] = np.column_stack([np.interp(t_cap[inside], t, pos[:, i]) for i in range(3)])
        vps = np.array([v.position_enu_m for v in plan.viewpoints])
        index = np.argmin(np.linalg.norm(cap_enu[:, None] - vps[None], axis=2), axis=1)
        source = "image"
    else:  # no camera answered (offboard without a camera): where the vehicle was when we asked for the image
        reqs = [r for r in log.of("event") if r.get("text") == "capture request" and r.get("viewpoint") in by_name
                and r.get("t") is not None and t[0] <= r["t"] <= t[-1]]
        t_cap = np.array([r["t"] for r in reqs], dtype=float)
        cap_enu = np.column_stack([np.interp(t_cap, t, pos[:, i]) for i in range(3)]) if reqs else np.zeros((0, 3))
        index = np.array([by_name[r["viewpoint"]] for r in reqs], dtype=int)
        source = "request"
    if len(t_cap):
        targets = np.array([v.target_enu_m for v in plan.viewpoints])
        d = np.linalg.norm(cap_enu - targets[index], axis=1)
        rec.log(f"world/flights/{name}/captures", rr.Points3D(
            cap_enu, labels=[f"{plan.viewpoints[k].name} {dk:.2f} m" for k, dk in zip(index, d)],
            colors=(255, 255, 255), radii=0.3), static=True)
        _scalars(rec, f"plots/working_distance/{name}_at_capture", t_cap, d,
                 f"{name}: working distance at capture ({'image' if source == 'image' else 'capture request'}) (m)",
                 points=True)
    return t, pos


def _log_truth(rec, plan: Plan, truth: dict, homes: tuple[np.ndarray, np.ndarray] | None) -> None:
    import rerun as rr

    t = np.asarray(truth["t_s"], dtype=float)
    thrust = np.asarray(truth["motor_thrust_n"], dtype=float)
    for k in range(thrust.shape[1]):
        _scalars(rec, f"plots/thrust/m{k + 1}", t, thrust[:, k], f"motor {k + 1} thrust (N)")
    if homes is not None and "pos_ned_m" in truth:
        home_enu, home_local = homes
        pos = home_enu + ned_to_enu(np.asarray(truth["pos_ned_m"], dtype=float) - home_local)
        rec.log("world/flights/truth/track", rr.LineStrips3D([pos[::5]], colors=(255, 255, 255), radii=0.02),
                static=True)


def blueprint(with_flights: bool, with_thrust: bool):
    """3D view on the left; deviation, tracking error, working distance and thrust plots on the right."""
    import rerun.blueprint as rrb

    plots = [rrb.TimeSeriesView(origin="plots/deviation", name="Deviation from the A* path (Fig. 9)")]
    if with_flights:
        plots.append(rrb.TimeSeriesView(origin="plots/tracking_error", name="Tracking error (Fig. 12)"))
    plots.append(rrb.TimeSeriesView(origin="plots/working_distance", name="Working distance"))
    plots.append(rrb.TimeSeriesView(origin="plots/thrust", name="Motor thrusts (Fig. 10)") if with_thrust
                 else rrb.TimeSeriesView(origin="plots/speed", name="Speed"))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Spatial3DView(origin="world", name="Crane, paths, corridors, trajectories"),
                       rrb.Vertical(*plots), column_shares=[3, 2]),
        rrb.TimePanel(state="expanded"), collapse_panels=False)


def _has_display() -> bool:
    if sys.platform != "linux":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _record(plan: Plan, out_path: str | Path, flight_logs: Any, truth_log: Any, spawn: bool, voxels: bool) -> Path:
    import rerun as rr

    out = Path(out_path)
    if out.suffix != ".rrd":
        raise MissionError(f"{out}: a Rerun recording must end in .rrd")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MissionError(f"{out}: cannot write ({exc.strerror or exc})") from None
    logs = _as_flight_logs(flight_logs)
    truth = _truth_arrays(truth_log)
    offset = next((inspection_start_s(log) for _, log in logs if inspection_start_s(log) is not None), 0.0)
    bp = blueprint(bool(logs), truth is not None)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".rrd", dir=out.parent)
    os.close(fd)
    rec = rr.RecordingStream(APPLICATION_ID, make_default=False, make_thread_default=False)
    try:
        rec.save(tmp, default_blueprint=bp)
        _log_scene(rec, plan, voxels)
        _log_trajectories(rec, plan, offset)
        samples = plan.after.evaluate(np.linspace(0.0, plan.after.duration_s, 4000))
        homes = None
        for name, log in logs:
            if _log_flight(rec, plan, name, log, samples) is not None and homes is None:
                homes = _home_of(plan, log.meta)
        if truth is not None:
            _log_truth(rec, plan, truth, homes)
        rec.flush()
        rec.disconnect()
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a recording is for sharing
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    if spawn:
        spawn_viewer(out)
    return out


def spawn_viewer(path: Path) -> bool:
    """Open the viewer on the written file, detached, without waiting. Streaming to the viewer while logging
    (rr.spawn + GrpcSink) is not used: without a working viewer the SDK's flush fails and the file would be lost
    with it. No viewer or no display: a note on stderr, and the file is still there for ``mission review``."""
    exe = shutil.which("rerun")
    if exe is None or not _has_display():
        why = "no 'rerun' viewer on PATH" if exe is None else "no display"
        print(f"mission: {why}: recording written to {path} (open it with 'mission review')", file=sys.stderr)
        return False
    subprocess.Popen([exe, str(path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                     start_new_session=True)
    return True


def record_plan(plan: Plan, path: str | Path, *, voxels: bool = False, spawn: bool = False) -> Path:
    """Write the plan's recording (crane, voxels optionally, A* and corrected paths, corridors, trajectories,
    cameras, deviation/speed/working distance over trajectory time) to ``path`` (.rrd), atomically."""
    return _record(plan, path, None, None, spawn, voxels)


def record_demo(plan: Plan, out_path: str | Path, flight_logs: Any = None, truth_log: Any = None,
                spawn: bool = False, *, voxels: bool = False) -> Path:
    """The plan plus its flights: ``flight_logs`` a FlightLog, a path to one, or a list/dict of them (dict keys
    name the flights); ``truth_log`` the SITL's TruthLog (or its ``as_arrays()``) for the motor thrusts and the
    true track (or a path to an .npz of it). Written atomically to ``out_path`` (.rrd); ``spawn`` then opens the
    viewer on it."""
    return _record(plan, out_path, flight_logs, truth_log, spawn, voxels)


def open_viewer(path: str | Path, web: bool = False) -> None:
    """``rerun FILE.rrd`` (``--web-viewer`` to serve it to a browser instead). Raises MissionError if the file or
    the viewer is missing, or there is no display for the native viewer."""
    path = Path(path)
    if not path.is_file():
        raise MissionError(f"{path}: no such recording")
    if path.suffix != ".rrd":
        raise MissionError(f"{path}: not a Rerun recording (.rrd)")
    exe = shutil.which("rerun")
    if exe is None:
        raise MissionError("the Rerun viewer ('rerun', from rerun-sdk) is not on PATH: pip install rerun-sdk")
    if not web and not _has_display():
        raise MissionError(f"no display for the Rerun viewer (DISPLAY/WAYLAND_DISPLAY unset): copy {path} to a machine "
                           f"with a screen and run 'mission review {path.name}', or use --web")
    cmd = [exe, str(path)] + (["--web-viewer"] if web else [])
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL)
        code = proc.wait()
    except OSError as exc:
        raise MissionError(f"cannot start the Rerun viewer: {exc.strerror or exc}") from None
    if code != 0:
        raise MissionError(f"the Rerun viewer exited with code {code}")


__all__ = ["blueprint", "camera_rotation", "flight_track_enu", "inspection_start_s", "open_viewer", "record_demo",
           "record_plan", "speed_colors", "working_distance_m"]
