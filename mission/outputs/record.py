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

The look (colours, blueprint) is recording_layout.py's, the flights as read flight_series.py's, the viewer
recording_viewer.py's.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mavshared.frames import geodetic_to_enu, ned_to_enu
from mavshared.geometry import point_to_polyline_distance
from mission.flight.report.tracking import ned_local_to_enu, setpoint_error_series
from mission.outputs.flight_series import (
    as_flight_logs,
    auto_time_map,
    flight_track_enu,
    home_of,
    inspection_start_s,
    trajectory_time,
    truth_arrays,
)
from mission.outputs.recording_layout import (
    APPLICATION_ID,
    COLORS_RGB,
    CORRIDOR_COLOR,
    CRANE_COLOR,
    FRUSTUM_LENGTH_M,
    LABEL_COLOR,
    MOTOR_COLORS,
    SAMPLE_HZ,
    TIMELINE,
    VEHICLE_HZ,
    blueprint,
    camera_rotation,
    current_target_index,
    face_of,
    part_label_points,
    quaternion_xyzw,
    speed_colors,
    z_to_axis_quaternion,
)
from mission.outputs.recording_viewer import spawn_viewer
from mission.outputs.units import length_unit
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene

# ---------------------------------------------------------------------------------------------------------
# Logging
# ---------------------------------------------------------------------------------------------------------


def _times(t_s: np.ndarray):
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=float))]


def _tracking_error_scale(seen: dict, err_m: np.ndarray) -> float:
    """The factor from metres to the tracking-error plot's unit, chosen by the first flight plotted (mm for the ideal
    flavour's millimetres, m for an autopilot's decimetres: no "1000 mm" axis) and kept in ``seen`` for its title."""
    if "tracking_error_unit" not in seen:
        seen["tracking_error_unit"] = length_unit(float(np.max(err_m)) if err_m.size else 0.0)
    seen["tracking_error"] = True
    return seen["tracking_error_unit"][1]


def _scalars(
    rec,
    path: str,
    t_s: np.ndarray,
    values: np.ndarray,
    name: str | None = None,
    points: bool = False,
    color=None,
    marker: str | None = None,
) -> None:
    import rerun as rr

    if len(t_s) == 0:
        return
    if points:
        style = rr.SeriesPoints(names=name, colors=color, markers=marker, marker_sizes=4.0)
    else:
        style = rr.SeriesLines(names=name, colors=color, widths=1.5)
    rec.log(path, style, static=True)
    rec.send_columns(path, indexes=_times(t_s), columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def _log_scene(rec, plan: Plan, voxels: bool) -> None:
    import rerun as rr

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    scene = CraneScene.from_config(plan.config)
    nb = scene.num_boxes
    # part names on hover/selection only (show_labels=False); one label per L/R group in world/labels/crane
    if nb:
        rec.log(
            "world/crane/boxes",
            rr.Boxes3D(
                centers=scene.box_center_enu_m,
                half_sizes=scene.box_half_m,
                quaternions=[rr.Quaternion(xyzw=q) for q in quaternion_xyzw(scene.box_axes_enu)],
                labels=list(scene.names[:nb]),
                show_labels=False,
                colors=CRANE_COLOR,
                fill_mode="solid",
            ),
            static=True,
        )
    if len(scene.cyl_radius_m):
        centers = scene.cyl_start_enu_m + scene.cyl_axis_enu * scene.cyl_length_m[:, None] / 2
        rec.log(
            "world/crane/cylinders",
            rr.Cylinders3D(
                lengths=scene.cyl_length_m,
                radii=scene.cyl_radius_m,
                centers=centers,
                quaternions=[rr.Quaternion(xyzw=q) for q in z_to_axis_quaternion(scene.cyl_axis_enu)],
                labels=list(scene.names[nb:]),
                show_labels=False,
                colors=CRANE_COLOR,
                fill_mode="solid",
            ),
            static=True,
        )
    pts, names = part_label_points(scene)
    rec.log(
        "world/labels/crane",
        rr.Points3D(pts + [0.0, 0.0, 1.5], labels=names, show_labels=True, colors=LABEL_COLOR, radii=0.05),
        static=True,
    )
    if voxels:
        from mission.planning.voxel import build_voxel_map

        p = plan.config.planning
        stops = np.vstack([plan.start_enu_m] + [v.position_enu_m for v in plan.viewpoints])
        vmap = build_voxel_map(scene, p.voxel_m, p.safety_margin_m, p.min_altitude_m, stops, p.map_padding_m)
        centers = _occupied_centers(vmap)
        if len(centers):
            rec.log("world/voxels", rr.Points3D(centers, radii=p.voxel_m / 2, colors=(200, 80, 80, 80)), static=True)
    rec.log(
        "world/path/astar",
        rr.LineStrips3D([plan.astar_path_enu_m], colors=COLORS_RGB["astar"], radii=0.03),
        static=True,
    )
    rec.log(
        "world/path/corrected",
        rr.LineStrips3D([plan.corrected_path_enu_m], colors=COLORS_RGB["corrected"], radii=0.03),
        static=True,
    )
    boxes = [b for leg in plan.corridors for b in leg]
    if boxes:
        rec.log(
            "world/corridors",
            rr.Boxes3D(
                centers=[b.center_enu_m for b in boxes],
                half_sizes=[b.half_extent_m for b in boxes],
                quaternions=[rr.Quaternion(xyzw=quaternion_xyzw(np.asarray(b.axes_enu).T)) for b in boxes],
                colors=CORRIDOR_COLOR,
                fill_mode="majorwireframe",
            ),
            static=True,
        )
    home = plan.start_enu_m - np.array([0.0, 0.0, plan.config.route.takeoff_altitude_m])
    rec.log(
        "world/takeoff",
        rr.Points3D([home], labels=["take-off / home"], colors=COLORS_RGB["home"], radii=0.4),
        static=True,
    )
    by_face: dict[str, list] = {}
    for vp in plan.viewpoints:
        by_face.setdefault(face_of(vp.name), []).append(vp)
    for face, vps in by_face.items():  # one entity per face: toggled per group; labels on hover/selection
        rec.log(
            f"world/targets/{face}",
            rr.Points3D(
                [v.target_enu_m for v in vps],
                labels=[v.name for v in vps],
                show_labels=False,
                colors=COLORS_RGB["target"],
                radii=0.25,
            ),
            static=True,
        )
        rec.log(
            f"world/viewpoints/{face}",
            rr.Points3D(
                [v.position_enu_m for v in vps],
                labels=[f"{v.name}: {v.part}" for v in vps],
                show_labels=False,
                colors=COLORS_RGB["viewpoint"],
                radii=0.2,
            ),
            static=True,
        )
    cam = plan.camera
    aspect = math.tan(cam.hfov_rad / 2) / math.tan(cam.vfov_rad / 2)
    for vp in plan.viewpoints:
        path = f"world/cameras/{vp.name}"
        rec.log(
            path,
            rr.Transform3D(translation=vp.position_enu_m, mat3x3=camera_rotation(vp.position_enu_m, vp.target_enu_m)),
            rr.TransformAxes3D(0.0),
            static=True,
        )  # no axis arrows: the frustum says where it looks
        rec.log(
            path,
            rr.Pinhole(
                fov_y=cam.vfov_rad,
                aspect_ratio=aspect,
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=vp.working_distance_m,
                line_width=1.0,
            ),
            static=True,
        )


def _occupied_centers(vmap: Any) -> np.ndarray:
    """Centres of the occupied (inflated) voxels on the surface of the occupied set: the inside adds nothing to
    look at and would be most of the points."""
    from scipy.ndimage import binary_erosion

    occupied = ~np.asarray(vmap.free, dtype=bool)
    surface = occupied & ~binary_erosion(occupied, border_value=0)
    return vmap.center(np.argwhere(surface))


def _log_vehicle(rec, plan: Plan, path: str, t_s: np.ndarray, pos_enu_m: np.ndarray, tau_s: np.ndarray, color) -> None:
    """A vehicle that moves with the time cursor: ``path`` (Transform3D over time, VEHICLE_HZ) with a body marker
    (a box and two arms) and ``path/camera`` (its frustum, aimed at the vulnerable point of the viewpoint being
    approached or photographed at trajectory time ``tau_s``)."""
    import rerun as rr

    if len(t_s) < 2:
        return
    keep = np.unique(np.searchsorted(t_s, np.arange(t_s[0], t_s[-1], 1.0 / VEHICLE_HZ)).clip(0, len(t_s) - 1))
    t, pos, tau = t_s[keep], pos_enu_m[keep], tau_s[keep]
    if t[0] > 0.0:  # from the timeline's start at its first place (else it would sit at the origin until then)
        t, pos, tau = np.r_[0.0, t], np.vstack([pos[:1], pos]), np.r_[tau[0], tau]
    rec.send_columns(path, indexes=_times(t), columns=rr.Transform3D.columns(translation=pos))
    arm = 0.8  # drawn larger than the vehicle, to be seen at the default zoom
    rec.log(
        f"{path}/body",
        rr.Boxes3D(half_sizes=[[0.3, 0.3, 0.15]], colors=color, fill_mode="solid"),
        rr.LineStrips3D([[[-arm, -arm, 0], [arm, arm, 0]], [[-arm, arm, 0], [arm, -arm, 0]]], colors=color, radii=0.08),
        static=True,
    )
    targets = np.array([v.target_enu_m for v in plan.viewpoints])[current_target_index(plan, tau)]
    rot = camera_rotation(pos, targets)
    rec.send_columns(f"{path}/camera", indexes=_times(t), columns=rr.Transform3D.columns(mat3x3=rot))
    cam = plan.camera
    math.tan(cam.hfov_rad / 2) / math.tan(cam.vfov_rad / 2)
    # the frustum as lines in the camera's RDF frame (rerun 0.41 draws a Pinhole's image plane as a filled disc
    # that hides the vehicle)
    d = FRUSTUM_LENGTH_M
    tx, ty = math.tan(cam.hfov_rad / 2) * d, math.tan(cam.vfov_rad / 2) * d
    c = [[-tx, -ty, d], [tx, -ty, d], [tx, ty, d], [-tx, ty, d]]
    rec.log(
        f"{path}/camera",
        rr.LineStrips3D([[[0, 0, 0], q] for q in c] + [c + c[:1]], colors=color, radii=0.03),
        rr.TransformAxes3D(0.0),
        static=True,
    )


def _log_trajectories(rec, plan: Plan, t_offset_s: float, seen: dict, until_s: float = math.inf) -> None:
    import rerun as rr

    v_max = plan.config.vehicle.max_speed_m_s
    for label, traj in (("before", plan.before), ("after", plan.after)):
        t = np.arange(0.0, traj.duration_s, 1.0 / SAMPLE_HZ)
        t = np.append(t, traj.duration_s)
        pos = traj.evaluate(t)
        speed = np.linalg.norm(traj.evaluate(t, 1), axis=1)
        color = COLORS_RGB["before" if label == "before" else "planned"]
        now = t + t_offset_s <= until_s  # the timed series up to ``until_s``; the whole path stays drawn
        # thick and under the flown tracks (radius 0.09 vs 0.035), so both show where they coincide
        rec.log(
            f"world/trajectory/{label}",
            rr.LineStrips3D([pos], colors=color, radii=0.09 if label == "after" else 0.04),
            static=True,
        )
        if label == "after":  # speed colouring, off by default (the blueprint hides it)
            strips = np.stack([pos[:-1], pos[1:]], axis=1)
            rec.log(
                "world/trajectory/after_speed",
                rr.LineStrips3D(strips, colors=speed_colors((speed[:-1] + speed[1:]) / 2, v_max), radii=0.1),
                static=True,
            )
            _log_vehicle(
                rec, plan, "world/trajectory/vehicle", t[now] + t_offset_s, pos[now], t[now], COLORS_RGB["planned"]
            )
            hover = np.asarray(plan.viewpoint_times_s, dtype=float) + plan.config.planning.hold_s / 2
            wd = [v.working_distance_m for v in plan.viewpoints]
            hover_now = hover + t_offset_s <= until_s
            _scalars(
                rec,
                "plots/working_distance/planned",
                hover[hover_now] + t_offset_s,
                np.asarray(wd)[hover_now],
                "planned (per viewpoint)",
                color=COLORS_RGB["planned"],
            )  # a line under the flights' points, not hidden by them
            seen.setdefault("working_distance", []).extend(wd)
        dev = point_to_polyline_distance(pos, plan.astar_path_enu_m)
        _scalars(rec, f"plots/deviation/{label}", t[now] + t_offset_s, dev[now], f"{label} (planned)", color=color)
        _scalars(rec, f"plots/speed/{label}", t[now] + t_offset_s, speed[now], f"{label} (planned)", color=color)
    seen["deviation"] = True
    _extend_time(seen, t_offset_s, min(t_offset_s + plan.after.duration_s, until_s))


def _flight_color(name: str, kind: str):
    return COLORS_RGB["offboard" if kind == "offboard" else "auto"]


def _log_flight(
    rec, plan: Plan, name: str, log: Any, samples: np.ndarray, seen: dict
) -> tuple[np.ndarray, np.ndarray] | None:
    """Flown track, moving vehicle, deviation, tracking error (offboard) or distance to the planned path (AUTO),
    working distance at capture and captures of one flight log."""
    import rerun as rr

    track = flight_track_enu(plan, log)
    if track is None:
        rec.log(f"world/flights/{name}", rr.TextDocument("no position track or home in this flight log"), static=True)
        return None
    t, pos = track
    _extend_time(seen, t[0], t[-1])
    tau, on, kind = trajectory_time(plan, log, t, pos)
    color = _flight_color(name, kind)
    label = {"offboard": "offboard", "mission": "AUTO mission"}.get(name, f"{name} ({kind})")
    rec.log(f"world/flights/{name}/track", rr.LineStrips3D([pos], colors=color, radii=0.035), static=True)
    _log_vehicle(rec, plan, f"world/flights/{name}/vehicle", t, pos, tau, color)
    # the deviation over the inspection proper only: take-off, landing and the ground are not the plan's
    _scalars(
        rec,
        f"plots/deviation/{name}",
        t[on],
        point_to_polyline_distance(pos[on], plan.astar_path_enu_m),
        label,
        color=color,
    )
    sp = log.setpoints("inspection") if hasattr(log, "setpoints") else {"t_s": np.zeros(0)}
    if (
        len(sp["t_s"]) >= 2
    ):  # offboard, as mission.flight.report.tracking defines it: flown - setpoint sent for that time
        sp_enu = ned_local_to_enu(sp["pos_ned_m"], *home_of(plan, log.meta))
        t_err, err = setpoint_error_series(t, pos, sp["t_s"], sp_enu)
        err_m = np.linalg.norm(err, axis=1)
        _scalars(
            rec,
            f"plots/tracking_error/{name}",
            t_err,
            _tracking_error_scale(seen, err_m) * err_m,
            f"{label} |flown - setpoint|",
            color=color,
        )
    elif kind == "offboard":  # offboard without setpoint records: the planned trajectory at the same time
        err_m = np.linalg.norm(pos[on] - plan.after.evaluate(tau[on]), axis=1)
        _scalars(
            rec,
            f"plots/tracking_error/{name}",
            t[on],
            _tracking_error_scale(seen, err_m) * err_m,
            f"{name} |flown - planned|",
            color=color,
        )
    else:  # AUTO: against its own reference, the planned trajectory re-timed to this flight (auto_time_map)
        ref = plan.after.evaluate(np.clip(tau[on], 0.0, plan.after.duration_s))
        _log_vehicle(rec, plan, f"world/flights/{name}/reference", t[on], ref, tau[on], COLORS_RGB["planned"])
        hover = np.asarray(plan.viewpoint_times_s, dtype=float) + plan.config.planning.hold_s / 2
        kt, ktau = auto_time_map(plan, t, pos, on)
        _scalars(
            rec,
            f"plots/working_distance/planned_{name}",
            np.interp(hover, ktau, kt),
            [v.working_distance_m for v in plan.viewpoints],
            f"planned, re-timed to {label}",
            color=COLORS_RGB["planned"],
        )
        _scalars(
            rec,
            f"plots/auto_path/{name}",
            t[on],
            point_to_polyline_distance(pos[on], samples),
            f"{label}: distance to the planned path",
            color=color,
        )
        seen["auto_path"] = True
    caps = [c for c in (log.captures() if hasattr(log, "captures") else []) if c.get("lla") and c.get("t") is not None]
    by_name = {v.name: k for k, v in enumerate(plan.viewpoints)}
    if caps:  # CAMERA_IMAGE_CAPTURED: the image's viewpoint is the nearest one
        # the camera is on the vehicle: its track at the capture time, in the same frame as the rest of the flight
        # (CAMERA_IMAGE_CAPTURED's lat/lon/alt only for a capture outside the track)
        t_cap = np.array([c["t"] for c in caps], dtype=float)
        s = plan.config.site
        cap_enu = geodetic_to_enu(
            np.array([c["lla"] for c in caps], dtype=float), s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m
        )
        inside = (t_cap >= t[0]) & (t_cap <= t[-1])
        cap_enu[inside] = np.column_stack([np.interp(t_cap[inside], t, pos[:, i]) for i in range(3)])
        vps = np.array([v.position_enu_m for v in plan.viewpoints])
        index = np.argmin(np.linalg.norm(cap_enu[:, None] - vps[None], axis=2), axis=1)
        source = "image"
    else:  # no camera answered (offboard without a camera): where the vehicle was when we asked for the image
        reqs = [
            r
            for r in log.of("event")
            if r.get("text") == "capture request"
            and r.get("viewpoint") in by_name
            and r.get("t") is not None
            and t[0] <= r["t"] <= t[-1]
        ]
        t_cap = np.array([r["t"] for r in reqs], dtype=float)
        cap_enu = np.column_stack([np.interp(t_cap, t, pos[:, i]) for i in range(3)]) if reqs else np.zeros((0, 3))
        index = np.array([by_name[r["viewpoint"]] for r in reqs], dtype=int)
        source = "request"
    if len(t_cap):
        targets = np.array([v.target_enu_m for v in plan.viewpoints])
        d = np.linalg.norm(cap_enu - targets[index], axis=1)
        rec.log(
            f"world/flights/{name}/captures",
            rr.Points3D(
                cap_enu,
                labels=[f"{label} {plan.viewpoints[k].name} {dk:.3f} m" for k, dk in zip(index, d)],
                show_labels=False,
                colors=color,
                radii=0.3,
            ),
            static=True,
        )
        _scalars(
            rec,
            f"plots/working_distance/{name}_at_capture",
            t_cap,
            d,
            f"{label} at {'image' if source == 'image' else 'capture request'}",
            points=True,
            color=color,
            marker="diamond" if kind == "offboard" else "square",
        )
        seen.setdefault("working_distance", []).extend(d.tolist())
    return t, pos


def _log_truth(rec, plan: Plan, truth: dict, homes: tuple[np.ndarray, np.ndarray] | None, seen: dict) -> None:
    import rerun as rr

    t = np.asarray(truth["t_s"], dtype=float)
    thrust = np.asarray(truth["motor_thrust_n"], dtype=float)
    for k in range(thrust.shape[1]):
        _scalars(
            rec, f"plots/thrust/m{k + 1}", t, thrust[:, k], f"motor {k + 1}", color=MOTOR_COLORS[k % len(MOTOR_COLORS)]
        )
    seen["thrust"] = True
    if len(t):
        _extend_time(seen, t[0], t[-1])
    if homes is not None and "pos_ned_m" in truth:
        home_enu, home_local = homes
        pos = home_enu + ned_to_enu(np.asarray(truth["pos_ned_m"], dtype=float) - home_local)
        rec.log(
            "world/flights/truth/track",
            rr.LineStrips3D([pos[::5]], colors=COLORS_RGB["truth"], radii=0.015),
            static=True,
        )


def _extend_time(seen: dict, t0_s: float, t1_s: float) -> None:
    lo, hi = seen.get("t_range", (math.inf, -math.inf))
    seen["t_range"] = (min(lo, float(t0_s)), max(hi, float(t1_s)))


def _record(
    plan: Plan,
    out_path: str | Path,
    flight_logs: Any,
    truth_log: Any,
    spawn: bool,
    voxels: bool,
    play_state: str = "paused",
    until_s: float = math.inf,
) -> Path:
    import rerun as rr

    out = Path(out_path)
    if out.suffix != ".rrd":
        raise MissionError(f"{out}: a Rerun recording must end in .rrd")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MissionError(f"{out}: cannot write ({exc.strerror or exc})") from None
    logs = as_flight_logs(flight_logs)
    truth = truth_arrays(truth_log)
    offset = next((inspection_start_s(log) for _, log in logs if inspection_start_s(log) is not None), 0.0)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".rrd", dir=out.parent)
    os.close(fd)
    rec = rr.RecordingStream(APPLICATION_ID, make_default=False, make_thread_default=False)
    try:
        rec.save(tmp)
        seen: dict = {}  # which plots got data, and the working distances (the blueprint's views and ranges)
        _log_scene(rec, plan, voxels)
        _log_trajectories(rec, plan, offset, seen, until_s)
        samples = plan.after.evaluate(np.linspace(0.0, plan.after.duration_s, 4000))
        homes = None
        for name, log in logs:
            if _log_flight(rec, plan, name, log, samples, seen) is not None and homes is None:
                homes = home_of(plan, log.meta)
        if truth is not None:
            _log_truth(rec, plan, truth, homes, seen)
        rec.send_blueprint(
            blueprint(bool(logs), truth is not None, plan, seen, play_state), make_active=True, make_default=True
        )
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


def record_plan(plan: Plan, path: str | Path, *, voxels: bool = False, spawn: bool = False) -> Path:
    """Write the plan's recording (crane, voxels optionally, A* and corrected paths, corridors, trajectories,
    cameras, deviation/speed/working distance over trajectory time) to ``path`` (.rrd), atomically."""
    return _record(plan, path, None, None, spawn, voxels)


def record_demo(
    plan: Plan,
    out_path: str | Path,
    flight_logs: Any = None,
    truth_log: Any = None,
    spawn: bool = False,
    *,
    voxels: bool = False,
    play_state: str = "paused",
    until_s: float = math.inf,
) -> Path:
    """The plan plus its flights: ``flight_logs`` a FlightLog, a path to one, or a list/dict of them (dict keys
    name the flights); ``truth_log`` the SITL's TruthLog (or its ``as_arrays()``) for the motor thrusts and the
    true track (or a path to an .npz of it). Written atomically to ``out_path`` (.rrd); ``spawn`` then opens the
    viewer on it. ``play_state`` "following" opens the viewer at the recording's end instead of its start;
    ``until_s`` ends the plan's timed series there (with logs cut there too: a picture of the flight at that time)."""
    return _record(plan, out_path, flight_logs, truth_log, spawn, voxels, play_state, until_s)
