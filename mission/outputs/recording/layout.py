"""How a recording looks: its timeline and colours, the camera and label geometry, the default eye and the viewer's
blueprint (the 3D view beside one plot per quantity). Shared by the recording (record.py) and the HTML report."""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene

if TYPE_CHECKING:
    import rerun.blueprint as rrb

TIMELINE = "sim_time"
APPLICATION_ID = "crane_mission"
SAMPLE_HZ = 10.0  # planned trajectory samples on the timeline
VEHICLE_HZ = 10.0  # moving vehicle markers on the timeline
FRUSTUM_LENGTH_M = 3.0  # the moving camera's frustum
CRANE_COLOR = (150, 150, 160, 255)
CORRIDOR_COLOR = (80, 200, 120, 60)
#: labels are drawn in this colour on the viewer's own backdrop, dark in the dark theme and light in the light one:
#: a mid-luminance orange reads on both (white and grey vanish on the light one)
LABEL_COLOR = (230, 100, 20)
#: one colour per thing, the same in the recording and the HTML report (mission.outputs.report.COLORS)
COLORS_RGB = {
    "planned": (31, 119, 180),
    "before": (127, 127, 127),
    "offboard": (255, 127, 14),
    "auto": (44, 160, 44),
    "astar": (188, 150, 0),
    "corrected": (148, 103, 189),
    "target": (214, 39, 40),
    "viewpoint": (23, 190, 207),
    "home": (140, 86, 75),
    "truth": (90, 90, 90),
}
MOTOR_COLORS = ((214, 39, 40), (31, 119, 180), (44, 160, 44), (148, 103, 189))  # motors 1-4
#: the viewer's play state as it opens (rerun's TimePanel): "paused" at the timeline's start, "following" at its end
PlayStateName = Literal["paused", "following", "playing"]


# Geometry helpers (pure)
# ---------------------------------------------------------------------------------------------------------


def quaternion_xyzw(rotation_matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices (columns = the body axes in ENU) to (..., 4) quaternions x, y, z, w."""
    quaternions: np.ndarray = Rotation.from_matrix(np.asarray(rotation_matrix, dtype=float)).as_quat()
    return quaternions


def z_to_axis_quaternion(axis: np.ndarray) -> np.ndarray:
    """(N, 3) unit axes -> (N, 4) quaternions (x, y, z, w) of the shortest rotation of +z onto each axis
    (Cylinders3D are along their local z)."""
    a = np.atleast_2d(np.asarray(axis, dtype=float))
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    cross = np.cross([0.0, 0.0, 1.0], a)
    q = np.column_stack([cross, 1.0 + a[:, 2]])  # (sin(t/2) n, cos(t/2)) scaled by 2 cos(t/2)
    flip = q[:, 3] < 1e-9  # axis = -z: half a turn about x
    q[flip] = [1.0, 0.0, 0.0, 0.0]
    unit: np.ndarray = q / np.linalg.norm(q, axis=1, keepdims=True)
    return unit


def camera_rotation(position_enu_m: np.ndarray, target_enu_m: np.ndarray) -> np.ndarray:
    """Columns right, down, forward (the RDF camera axes) in ENU for a camera at ``position`` looking at ``target``:
    (3, 3) for one camera, (N, 3, 3) for (N, 3) positions and targets; the identity where they coincide."""
    p, q = np.asarray(position_enu_m, dtype=float), np.asarray(target_enu_m, dtype=float)
    f = np.atleast_2d(q - p)
    n = np.linalg.norm(f, axis=1, keepdims=True)
    same = n[:, 0] <= 1e-6
    f = np.where(same[:, None], [0.0, 1.0, 0.0], f / np.where(same, 1.0, n[:, 0])[:, None])
    up = np.where((np.abs(f[:, 2]) < 0.99)[:, None], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    r = np.cross(f, up)
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    rot = np.stack([r, np.cross(f, r), f], axis=2)
    rot[same] = np.eye(3)
    out: np.ndarray = rot[0] if p.ndim == 1 and q.ndim == 1 else rot
    return out


def speed_colors(speed_m_s: np.ndarray, v_max_m_s: float) -> np.ndarray:
    """(N, 4) uint8 RGBA from blue (hover) through green to red (at the speed limit)."""
    u = np.clip(np.asarray(speed_m_s) / max(v_max_m_s, 1e-9), 0.0, 1.0)
    r = np.clip(2 * u - 0.5, 0, 1)
    g = np.clip(1.5 - np.abs(2 * u - 1) * 1.5, 0, 1)
    b = np.clip(1.0 - 2 * u, 0, 1)
    rgba: np.ndarray = (np.column_stack([r, g, b, np.ones_like(u)]) * 255).astype(np.uint8)
    return rgba


def current_target_index(plan: Plan, tau_s: np.ndarray) -> np.ndarray:
    """Index of the viewpoint being approached or photographed at trajectory time ``tau_s``."""
    hover_end = np.asarray(plan.viewpoint_times_s, dtype=float) + plan.hold_s
    return np.clip(np.searchsorted(hover_end, tau_s, side="left"), 0, len(plan.viewpoints) - 1)


def working_distance_m(plan: Plan, tau_s: np.ndarray, pos_enu_m: np.ndarray) -> np.ndarray:
    """Distance from ``pos`` to the vulnerable point of the current viewpoint (d_work while hovering there)."""
    targets = np.array([v.target_enu_m for v in plan.viewpoints])
    distance_m: np.ndarray = np.linalg.norm(pos_enu_m - targets[current_target_index(plan, tau_s)], axis=1)
    return distance_m


def face_of(viewpoint_name: str) -> str:
    """The face a viewpoint photographs, for grouping labels: its name's letters ("L4" -> "L"), else "other"."""
    m = re.match(r"[A-Za-z]+", viewpoint_name)
    return m.group(0) if m else "other"


def part_group(name: str) -> str:
    """A crane part's name without its side ("portal leg front-left" -> "portal leg"): one label per L/R pair."""
    return re.sub(r"\s+(front|rear)?-?(left|right)$|\s+(front|rear)$", "", name).strip() or name


def part_label_points(scene: CraneScene) -> tuple[np.ndarray, list[str]]:
    """One label point per part group (see ``part_group``): above the group's highest member centre."""
    centers = (
        list(scene.box_center_enu_m)
        + list(scene.cyl_start_enu_m + scene.cyl_axis_enu * scene.cyl_length_m[:, None] / 2)
        + [(part.lower_enu_m + part.upper_enu_m) / 2 for part in scene.surfaces]
    )
    groups: dict[str, list[np.ndarray]] = {}
    for name, c in zip(scene.names, centers):
        groups.setdefault(part_group(name), []).append(np.asarray(c, dtype=float))
    pts = []
    for members in groups.values():
        m = np.array(members)
        pts.append([*m[:, :2].mean(axis=0), m[:, 2].max()])
    return np.array(pts), list(groups)


def default_eye(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """(eye position, look target) in ENU m: the whole crane and the flight area in view, from above one corner
    (40 deg off the boom, 30 deg up), far enough for the legs to be in the picture."""
    scene = CraneScene.from_config(plan.config)
    pts = np.vstack(
        [
            scene.box_center_enu_m,
            scene.cyl_start_enu_m,
            scene.cyl_start_enu_m + scene.cyl_axis_enu * scene.cyl_length_m[:, None],
            np.array([p.lower_enu_m for p in scene.surfaces]).reshape(-1, 3),
            np.array([p.upper_enu_m for p in scene.surfaces]).reshape(-1, 3),
            [v.position_enu_m for v in plan.viewpoints],
            [plan.start_enu_m],
        ]
    )
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo[2] = 0.0  # the feet on the ground
    center = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2
    heading = math.radians(90.0 - plan.config.site.heading_deg)  # boom direction, ENU angle from east
    az, el = heading + math.radians(130.0), math.radians(28.0)
    d = 2.1 * radius
    eye = center + d * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return eye, center


def working_distance_range(values: list[float]) -> tuple[float, float]:
    """y-range of the working-distance plot: its values with 25 % (and at least 5 mm) to spare, so 5.813 and
    5.818 m are told apart."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    pad = max(0.25 * (hi - lo), 0.005)
    return lo - pad, hi + pad


def blueprint(
    with_flights: bool,
    with_thrust: bool,
    plan: Plan | None = None,
    seen: dict[str, Any] | None = None,
    play_state: PlayStateName = "paused",
) -> rrb.Blueprint:
    """3D view (the whole crane, from above a corner) on the left, one quantity per plot on the right, every plot
    over the whole timeline; side panels collapsed; speed colouring and the SITL's true track hidden (switch them
    on in the blueprint panel). ``play_state`` "paused" opens at the start of the timeline (the flight's start);
    "following" at its end."""
    import rerun as rr
    import rerun.blueprint as rrb

    seen = seen if seen is not None else {"deviation": True, "tracking_error": with_flights, "thrust": with_thrust}
    whole = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    legend = rrb.PlotLegend(corner="LeftTop", visible=True)
    axis_x = None
    if "t_range" in seen:  # the x axis over the whole timeline, not a window about the cursor
        lo, hi = seen["t_range"]
        axis_x = rrb.TimeAxis(
            view_range=rr.encodings.TimeRange(
                rrb.TimeRangeBoundary.absolute(seconds=lo), rrb.TimeRangeBoundary.absolute(seconds=hi)
            )
        )

    no_legend = rrb.PlotLegend(visible=False)

    def series(
        origin: str, name: str, axis_y: rrb.ScalarAxis | None = None, one_series: bool = False
    ) -> rrb.TimeSeriesView:
        """``one_series``: the title names it; no legend over the y axis's ticks."""
        return rrb.TimeSeriesView(
            origin=origin,
            name=name,
            time_ranges=whole,
            axis_y=axis_y,
            axis_x=axis_x,
            plot_legend=no_legend if one_series else legend,
        )

    plots = [series("plots/deviation", "Deviation from the A* path (m)")]
    if seen.get("tracking_error"):
        unit = seen.get("tracking_error_unit", ("m", 1.0))[0]
        plots.append(
            series("plots/tracking_error", f"Offboard tracking error |flown - setpoint| ({unit})", one_series=True)
        )
    if seen.get("auto_path"):
        plots.append(series("plots/auto_path", "AUTO: distance to the mission's lines (m)", one_series=True))
    if seen.get("working_distance"):
        lo, hi = working_distance_range(seen["working_distance"])
        plots.append(
            series(
                "plots/working_distance",
                "Working distance at the viewpoints (m)",
                rrb.ScalarAxis(range=(lo, hi), zoom_lock=False),
            )
        )
    if seen.get("exposure"):
        plots.append(series("plots/exposure", "Each image: off its viewpoint (m) and blur (px)"))
    plots.append(
        series("plots/thrust", "Motor thrusts (N)") if seen.get("thrust") else series("plots/speed", "Speed (m/s)")
    )
    eye = None
    if plan is not None:
        position, target = default_eye(plan)
        eye = rrb.EyeControls3D(position=position, look_target=target, eye_up=(0.0, 0.0, 1.0))
    view3d = rrb.Spatial3DView(
        origin="world",
        name="Crane, plan and flights",
        background=(235, 238, 242),
        eye_controls=eye,
        overrides={
            "world/trajectory/after_speed": rrb.EntityBehavior(visible=False),
            "world/flights/truth": rrb.EntityBehavior(visible=False),
            "world/path": rrb.EntityBehavior(visible=False),
            # 18 frusta reaching the crane hide it: the moving vehicle's own frustum shows where it looks
            "world/cameras": rrb.EntityBehavior(visible=False),
        },
    )
    return rrb.Blueprint(
        rrb.Horizontal(view3d, rrb.Vertical(*plots), column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state=play_state),
    )
