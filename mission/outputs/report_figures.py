"""The report's figures after the paper: plan and side views with the crane, paths and trajectories (Fig. 8), deviation
from the A* path (Fig. 9), tracking errors and thrust of a flight (Fig. 12), and the flight data they read."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from mavshared.errors import MissionError
from mavshared.geometry import point_to_polyline_distance
from mission.crane_frame import crane_to_enu_rotation
from mission.flight.report import flight_report, mission_report, tracking
from mission.outputs.report_svg import COLORS, SvgPlot
from mission.outputs.units import fmt_length, length_unit
from mission.planning.camera import Viewpoint
from mission.planning.corridor import CorridorBox
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene
from mission.planning.surfaces import MeshPart

#: the most mesh triangles a view draws (all parts together, those facing the viewer); past it each part is drawn as
#: its convex outline
MAX_DRAWN_TRIANGLES = 6000


def _solid_outlines(scene: CraneScene, axes: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The solids projected onto the 2 rows of ``axes`` (2, 3): (convex outlines (K, 2) of the boxes, cylinders and
    scans, and of the mesh parts when they have too many triangles to draw; the mesh parts' triangles (T, 3, 2))."""
    from mission.outputs.export import solid_point_sets_enu_m

    sets = solid_point_sets_enu_m(scene)
    meshes = _mesh_triangles(scene, axes)
    first_mesh = scene.num_primitives
    outlines = [
        _hull(pts @ axes.T)
        for k, pts in enumerate(sets)
        if not (meshes and k >= first_mesh and isinstance(scene.surfaces[k - first_mesh], MeshPart))
    ]
    return outlines, meshes


def _mesh_triangles(scene: CraneScene, axes: np.ndarray) -> list[np.ndarray]:
    """Per mesh part, the triangles (T, 3, 2) whose union is its projection, wound alike: a closed part's facing the
    viewer (the others lie behind them), an open part's all; a part's planar proxy's where it has one (the same
    surface, in fewer triangles). Empty when they would be more than ``MAX_DRAWN_TRIANGLES``."""
    toward_viewer = np.cross(axes[0], axes[1])
    drawn = []
    for part in scene.surfaces:
        if not isinstance(part, MeshPart):
            continue
        proxy = part.mesh.proxy()
        v, f = (proxy.vertices_enu_m, proxy.faces) if proxy is not None else (part.vertices_enu_m, part.faces)
        tri3 = v[f]
        normal = np.cross(tri3[:, 1] - tri3[:, 0], tri3[:, 2] - tri3[:, 0])
        # the cosine of the angle to the viewer; a triangle seen edge-on (rounding's cosine) covers nothing
        facing = (normal @ toward_viewer) / np.maximum(np.linalg.norm(normal, axis=1), np.finfo(float).tiny)
        tri = tri3 @ axes.T
        tri = np.where((facing < 0)[:, None, None], tri[:, ::-1], tri)  # an open part's back faces turned round
        drawn.append(tri[facing > 1e-9] if part.closed else tri[np.abs(facing) > 1e-9])
    if sum(len(t) for t in drawn) > MAX_DRAWN_TRIANGLES:
        return []
    return drawn


def _hull(q: np.ndarray) -> np.ndarray:
    """Convex outline (K, 2) of 2-D points; a thin box for a degenerate set (a solid seen edge-on)."""
    from scipy.spatial import ConvexHull

    try:
        return q[ConvexHull(q).vertices]
    except Exception:
        lo, hi = q.min(axis=0), q.max(axis=0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def corridor_corners_enu_m(box: CorridorBox) -> np.ndarray:
    """The 8 corners (8, 3) of a corridor box (mission.planning.corridor.CorridorBox)."""
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    corners: np.ndarray = box.center_enu_m + (signs * box.half_extent_m) @ np.asarray(box.axes_enu)
    return corners


def frustum_corners_enu_m(plan: Plan, vp: Viewpoint) -> np.ndarray:
    """The camera at ``vp`` (5, 3): its position, then the 4 corners of its image plane at the working distance."""
    from mission.outputs.recording.layout import camera_rotation

    r = camera_rotation(vp.position_enu_m, vp.target_enu_m)  # columns right, down, forward
    d = vp.working_distance_m
    tx, ty = math.tan(plan.camera.hfov_rad / 2) * d, math.tan(plan.camera.vfov_rad / 2) * d
    corners = [
        vp.position_enu_m + r @ np.array([sx * tx, sy * ty, d]) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    return np.vstack([vp.position_enu_m, corners])


def _view(
    plan: Plan,
    axes: np.ndarray,
    title: str,
    xlabel: str,
    ylabel: str,
    flights: list[FlightData],
    fence_enu: np.ndarray | None = None,
) -> str:
    scene = CraneScene.from_config(plan.config)
    t = np.linspace(0.0, plan.after.duration_s, 3000)
    after = plan.after.evaluate(t) @ axes.T
    before = plan.before.evaluate(np.linspace(0.0, plan.before.duration_s, 3000)) @ axes.T
    outlines, meshes = _solid_outlines(scene, axes)
    fence = None
    if fence_enu is not None:
        f3 = np.column_stack([fence_enu[:, :2], np.zeros(len(fence_enu))])
        fence = np.vstack([f3, f3[:1]]) @ axes.T
    home = (plan.start_enu_m - np.array([0.0, 0.0, plan.config.route.takeoff_altitude_m])) @ axes.T
    allpts = np.vstack(
        outlines
        + [t.reshape(-1, 2) for t in meshes]
        + [after, before, home[None]]
        + [f.pos_enu_m @ axes.T for f in flights]
        + ([fence] if fence is not None else [])
    )
    lo, hi = allpts.min(axis=0) - 3, allpts.max(axis=0) + 3
    plot = SvgPlot(
        (lo[0], hi[0]), (lo[1], hi[1]), width=1000, height=560, equal=True, title=title, xlabel=xlabel, ylabel=ylabel
    )
    if fence is not None:
        plot.line(fence[:, 0], fence[:, 1], COLORS["fence"], 1.0, "geofence", dash="4 3")
    boxes = [b for leg in plan.corridors for b in leg]
    for k, box in enumerate(boxes):  # under everything: a light band around the planned trajectory
        o = _hull(corridor_corners_enu_m(box) @ axes.T)
        plot.polygon(o[:, 0], o[:, 1], COLORS["corridor"], "none", 0.10, "corridor (safe boxes)" if k == 0 else None)
    for k, o in enumerate(outlines):
        plot.polygon(o[:, 0], o[:, 1], COLORS["crane"], COLORS["crane"], 0.45, "crane" if k == 0 else None)
    for k, tri in enumerate(meshes):  # a mesh part as itself: its triangles' union, painted once
        plot.triangles(tri, COLORS["crane"], 0.45, "crane" if k == 0 and not outlines else None)
    for k, vp in enumerate(plan.viewpoints):  # camera frusta: what each image sees, at the working distance
        f = frustum_corners_enu_m(plan, vp) @ axes.T
        o = _hull(f)
        plot.polygon(o[:, 0], o[:, 1], COLORS["frustum"], "none", 0.10, "camera frustum" if k == 0 else None)
    vp = np.array([v.position_enu_m for v in plan.viewpoints]) @ axes.T
    tg = np.array([v.target_enu_m for v in plan.viewpoints]) @ axes.T
    plot.segments(vp, tg, COLORS["frustum"], 0.8, "viewing direction", dash="2 2")
    # the planned trajectory wide and pale underneath; the thin lines on top of it stay visible
    plot.line(after[:, 0], after[:, 1], COLORS["after"], 4.0, "after: corrected + corridor (planned)", opacity=0.45)
    plot.line(before[:, 0], before[:, 1], COLORS["before"], 1.0, "before: min snap on A*")
    astar = plan.astar_path_enu_m @ axes.T
    corrected = plan.corrected_path_enu_m @ axes.T
    plot.line(astar[:, 0], astar[:, 1], COLORS["astar"], 1.2, "A* path (pruned)", dash="6 3")
    plot.line(corrected[:, 0], corrected[:, 1], COLORS["corrected"], 1.2, "corrected path", dash="2 2")
    for f in flights:
        fl = f.pos_enu_m[f.inspection if f.inspection is not None else slice(None)] @ axes.T
        plot.line(
            fl[:, 0],
            fl[:, 1],
            COLORS["offboard" if f.kind == "offboard" else "auto"],
            1.0,
            f"flown ({'offboard' if f.kind == 'offboard' else 'AUTO'})",
        )
    plot.points(tg[:, 0], tg[:, 1], COLORS["target"], 2.5, label="vulnerable point")
    plot.points(vp[:, 0], vp[:, 1], COLORS["viewpoint"], 3.0, [v.name for v in plan.viewpoints], "viewpoint")
    plot.points([home[0]], [home[1]], COLORS["home"], 4.0, ["take-off / home"], "take-off / home", shape="square")
    return plot.svg()


_Flight = TypeVar("_Flight")


def _flights(flight: _Flight | list[_Flight] | tuple[_Flight, ...] | None) -> list[_Flight]:
    return [] if flight is None else list(flight) if isinstance(flight, (list, tuple)) else [flight]


def plan_and_side_views(
    plan: Plan,
    flown: FlightData | list[FlightData] | tuple[FlightData, ...] | np.ndarray | None = None,
    fence_enu: np.ndarray | None = None,
) -> str:
    """Fig. 8: plan view (east/north) and side view (along the boom / up), with corridors, camera frusta and viewing
    directions, take-off point and the flown tracks (``flown``: FlightData, a list of them, or an (N, 3) track)."""
    if isinstance(flown, np.ndarray):
        flights = [FlightData("offboard", np.zeros(len(flown)), np.asarray(flown), None, None, None, None)]
    else:
        flights = _flights(flown)
    top = _view(plan, np.array([[1.0, 0, 0], [0, 1.0, 0]]), "Plan view", "east (m)", "north (m)", flights, fence_enu)
    boom = crane_to_enu_rotation(plan.config.site.heading_deg)[:, 0]
    side = _view(
        plan,
        np.vstack([boom, [0.0, 0.0, 1.0]]),
        "Side view (along the boom)",
        f"along the boom, heading {plan.config.site.heading_deg:g} deg (m)",
        "up (m)",
        flights,
    )
    return top + "\n" + side


def length_mean(pos_enu_m: np.ndarray, values: np.ndarray) -> float:
    """Mean of ``values`` over path length (trapezoids weighted by the step length): Table 3's average
    (mission.planning.metrics.trajectory_metrics), in which hovering counts for nothing."""
    step = np.linalg.norm(np.diff(pos_enu_m, axis=0), axis=1)
    if step.sum() <= 0:
        return float(np.mean(values)) if len(values) else float("nan")
    return float((0.5 * (values[1:] + values[:-1]) * step).sum() / step.sum())


def deviation_figure(plan: Plan, flights: FlightData | list[FlightData] | tuple[FlightData, ...] | None = None) -> str:
    """Fig. 9: distance to the pruned A* path over trajectory time, before and after, and flown: offboard on its
    setpoints' trajectory time, AUTO re-timed onto it (mission.outputs.flight_series.auto_time_map). Means are over path
    length, as Table 3's."""
    series: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, str]] = []
    for label, traj, color in (("before", plan.before, COLORS["before"]), ("after", plan.after, COLORS["after"])):
        t = np.linspace(0.0, traj.duration_s, 3000)
        pos = traj.evaluate(t)
        series.append((label, t, pos, point_to_polyline_distance(pos, plan.astar_path_enu_m), color))
    for f in _flights(flights):
        if f.tau_s is None:
            continue
        m = f.inspection if f.inspection is not None else np.ones(len(f.t_s), dtype=bool)
        if m.any():
            auto = f.kind != "offboard"
            series.append(
                (
                    "AUTO (re-timed)" if auto else "offboard",
                    f.tau_s[m],
                    f.pos_enu_m[m],
                    point_to_polyline_distance(f.pos_enu_m[m], plan.astar_path_enu_m),
                    COLORS["auto" if auto else "offboard"],
                )
            )
    tmax = max(s[1][-1] for s in series)
    ymax = max(float(np.max(s[3])) for s in series) * 1.1 + 1e-3
    unit, k = length_unit(ymax)
    plot = SvgPlot(
        (0.0, tmax),
        (0.0, ymax * k),
        width=1000,
        height=320,
        title="Deviation from the A* path (Fig. 9)",
        xlabel="trajectory time (s)",
        ylabel=f"deviation ({unit})",
    )
    for label, t, pos, d, color in series:
        plot.line(t, d * k, color, 1.3, f"{label}: mean {fmt_length(length_mean(pos, d))}, max {fmt_length(d.max())}")
    return plot.svg()


def tracking_figure(t_s: np.ndarray, err_enu_m: np.ndarray, title: str) -> str:
    """Fig. 12: tracking error per ENU axis and its norm over time, in mm when the errors are under 0.1 m."""
    t = np.asarray(t_s) - t_s[0]
    norm = np.linalg.norm(err_enu_m, axis=1)
    lim = max(float(np.max(np.abs(err_enu_m))), float(norm.max())) * 1.1 + 1e-6
    unit, k = length_unit(lim)
    plot = SvgPlot(
        (0.0, float(t[-1]) if len(t) > 1 else 1.0),
        (-lim * k, lim * k),
        width=1000,
        height=320,
        title=title,
        xlabel="time since the inspection start (s)",
        ylabel=f"error ({unit})",
    )
    for i, axis in enumerate("xyz"):
        plot.line(
            t,
            err_enu_m[:, i] * k,
            COLORS[axis],
            1.0,
            f"{axis} ({'east north up'.split()[i]}): max |e| {fmt_length(np.max(np.abs(err_enu_m[:, i])))}",
        )
    plot.line(
        t,
        norm * k,
        COLORS["norm"],
        1.0,
        f"|e|: max {fmt_length(norm.max())}, RMS {fmt_length(np.sqrt(np.mean(norm**2)))}",
    )
    return plot.svg()


def thrust_figure(truth: dict[str, np.ndarray]) -> str:
    """Fig. 10: the four motor thrusts (N) of the SITL's true state over the flight's clock."""
    t = np.asarray(truth["t_s"], dtype=float)
    f = np.asarray(truth["motor_thrust_n"], dtype=float)
    plot = SvgPlot(
        (float(t[0]), float(t[-1])),
        (0.0, float(f.max()) * 1.1 + 1e-3),
        width=1000,
        height=320,
        title="Motor thrusts (Fig. 10)",
        xlabel="autopilot time (s)",
        ylabel="thrust (N)",
    )
    for k in range(f.shape[1]):
        plot.line(
            t,
            f[:, k],
            COLORS[f"m{k % 4 + 1}"],
            0.8,
            f"motor {k + 1}: mean {f[:, k].mean():.2f} N, max {f[:, k].max():.2f} N",
        )
    return plot.svg()


@dataclass
class FlightData:
    kind: str
    t_s: np.ndarray
    pos_enu_m: np.ndarray
    t_inspection_s: float | None
    error_t_s: np.ndarray | None
    error_enu_m: np.ndarray | None
    report: Any | None  # mission.flight.report.flight_report.FlightReport
    inspection: np.ndarray | None = None  # (N,) mask of the samples of the inspection proper
    tau_s: np.ndarray | None = None  # (N,) trajectory time of each sample (AUTO: re-timed, record.auto_time_map)


def flight_data(plan: Plan, log: Any) -> FlightData:
    from mission.outputs.flight_series import flight_track_enu, home_of, trajectory_time

    plan = flight_report.plan_as_flown(plan, log)  # an offboard flight's re-timed legs (its log says which)
    track = flight_track_enu(plan, log)
    if track is None:
        raise MissionError(f"flight log {getattr(log, 'path', '')}: no position track with a home to place it")
    t, pos = track
    kind = log.meta.get("what", "flight")
    report = None
    try:
        report = (
            flight_report.offboard_report(log, plan) if kind == "offboard" else mission_report.mission_report(log, plan)
        )
    except (MissionError, KeyError):
        report = None
    err_t = err = None
    sp = log.setpoints("inspection")
    homes = home_of(plan, log.meta)
    assert homes is not None  # flight_track_enu placed the track with it
    if len(sp["t_s"]) >= 2:
        sp_enu = tracking.ned_local_to_enu(sp["pos_ned_m"], *homes)
        err_t, err = tracking.setpoint_error_series(t, pos, sp["t_s"], sp_enu)
    # offboard: the setpoints' trajectory time; AUTO (its own timing, from the end of its take-off item to its
    # RTL): the plan re-timed to the flight
    tau, window, _how = trajectory_time(plan, log, t, pos)
    t0 = float(t[window][0] - tau[window][0]) if window.any() else None
    return FlightData(kind, t, pos, t0, err_t, err, report, window, tau)
