"""The planning pipeline: crane config -> ``Plan``.

scene -> viewpoints (eqs. 1-2) -> voxel map -> A* route -> pruning -> corner correction (Fig. 5) ->
corridor (eq. 15) -> minimum snap (eqs. 7-14) with and without the corridor -> metrics (Table 3).

With ``planning.capture: hover`` the UAV stops at every viewpoint to take its picture, so the trajectory is one
rest-to-rest minimum-snap leg per pair of consecutive stops, joined by hover segments of ``planning.hold_s``; with
``fly_through`` the legs are joined in motion at the viewpoints (mission/planning/flythrough.py). "Before" is the
paper's baseline: minimum snap through the pruned A* waypoints, no correction, no corridor. "After" is ours: corrected
corners and the corridor-constrained minimum snap.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mavshared.errors import ConfigError, MissionError
from mission.config import TAKEOFF_NAME, CraneConfig
from mission.crane_frame import crane_to_enu
from mission.planning.camera import (
    CameraModel,
    Viewpoint,
    camera_model,
    capture_bounds,
    check_points_on_surfaces,
    place_viewpoints,
)
from mission.planning.correction import correct_corners
from mission.planning.corridor import CorridorBox, build_corridor
from mission.planning.energy import EnergyBudget, SortieSplit, energy_budget
from mission.planning.flythrough import fly_through_legs
from mission.planning.metrics import TrajectoryMetrics, trajectory_metrics
from mission.planning.minsnap import (
    CorridorInfeasibleError,
    CorridorReport,
    KinematicLimits,
    allocate_durations,
    corridor_min_snap,
    min_snap,
    scale_to_limits,
    vertical_limits,
)
from mission.planning.route import Leg, plan_route
from mission.planning.scene import CraneScene
from mission.planning.tour import LegCosts, Tour, tour_on_flight_times
from mission.planning.trajectory import PiecewisePolynomial
from mission.planning.voxel import build_voxel_map


@dataclass
class Plan:
    """Everything a flight, an export or a review needs. Positions in ENU metres about the crane's site."""

    config: CraneConfig
    camera: CameraModel
    viewpoints: list[Viewpoint]  # in visit order
    start_enu_m: NDArray[np.float64]  # the take-off point at take-off altitude: where the trajectory starts and ends
    legs: list[Leg]
    corrected_legs: list[NDArray[np.float64]]
    corridors: list[list[CorridorBox]]
    before: PiecewisePolynomial
    after: PiecewisePolynomial
    before_metrics: TrajectoryMetrics
    after_metrics: TrajectoryMetrics
    corridor_contained: bool
    viewpoint_times_s: NDArray[np.float64]  # (V,) start of the hover at (or the pass of) each viewpoint on ``after``
    timings_ms: dict[str, float] = field(default_factory=dict)
    tour: Tour | None = None  # the order on flight times and the straight-line baseline's cost (route.optimise_order)
    warnings: list[str] = field(default_factory=list)  # plausibility: the plan is made, but a person should look
    energy: EnergyBudget | None = None  # ``after`` against the battery (mission/planning/energy.py)
    sorties: list[Plan] = field(default_factory=list)  # when it does not fit: the sorties that do (sorties.py)
    split: SortieSplit | None = None  # why it was split, and the lower bound on the count

    @property
    def astar_path_enu_m(self) -> NDArray[np.float64]:
        """The whole pruned A* path as one polyline."""
        return _join([leg.pruned_enu_m for leg in self.legs])

    @property
    def corrected_path_enu_m(self) -> NDArray[np.float64]:
        return _join(self.corrected_legs)

    @property
    def d_work_m(self) -> float:
        return self.camera.working_distance_m

    @property
    def hold_s(self) -> float:
        """The hover at each viewpoint on ``after``: ``planning.hold_s``, none when flown through."""
        return 0.0 if self.config.planning.capture == "fly_through" else self.config.planning.hold_s

    @property
    def exposure_times_s(self) -> NDArray[np.float64]:
        """(V,) when each viewpoint's image is taken on ``after``: the middle of its hover, or its pass."""
        times: NDArray[np.float64] = np.asarray(self.viewpoint_times_s, dtype=float) + self.hold_s / 2
        return times


def _join(polylines: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    return np.vstack([polylines[0]] + [p[1:] for p in polylines[1:]])


def concatenate(pieces: list[PiecewisePolynomial]) -> PiecewisePolynomial:
    """Join trajectories end to end (each must start where the previous one ends)."""
    return PiecewisePolynomial(
        np.concatenate([p.coeffs for p in pieces]), np.concatenate([p.durations_s for p in pieces])
    )


def hover(position_m: NDArray[np.float64], duration_s: float, order: int = 8) -> PiecewisePolynomial:
    """A constant-position segment (all derivatives zero) of ``duration_s``."""
    coeffs = np.zeros((1, order, 3))
    coeffs[0, 0] = position_m
    return PiecewisePolynomial(coeffs, np.array([duration_s]))


def _leg_trajectory(
    waypoints: NDArray[np.float64], v_max: float, a_max: float, vertical: KinematicLimits | None = None
) -> PiecewisePolynomial:
    return min_snap(waypoints, allocate_durations(waypoints, v_max, a_max, vertical=vertical))


def _assemble(
    legs: list[PiecewisePolynomial], stops: NDArray[np.float64], hold_s: float
) -> tuple[PiecewisePolynomial, NDArray[np.float64]]:
    """Legs with a hover at every intermediate stop (the viewpoints); returns the hover start times."""
    pieces, hover_t, t = [], [], 0.0
    for k, leg in enumerate(legs):
        pieces.append(leg)
        t += leg.duration_s
        if k < len(legs) - 1:  # every stop but the last is a viewpoint
            hover_t.append(t)
            if hold_s > 0:
                pieces.append(hover(stops[k + 1], hold_s))
                t += hold_s
    return concatenate(pieces), np.array(hover_t)


def _corridor_leg(
    path: NDArray[np.float64], durations: NDArray[np.float64], boxes: list[CorridorBox], name: str
) -> tuple[PiecewisePolynomial, CorridorReport]:
    """Corridor QP continuous through snap; where thin boxes at sharp corners leave no such curve, through jerk
    (eq. 14's requirement). Fails naming the leg if neither exists."""
    halfspaces = [b.halfspaces() for b in boxes]
    try:
        return corridor_min_snap(path, durations, halfspaces, continuity_order=4)
    except CorridorInfeasibleError:
        try:
            return corridor_min_snap(path, durations, halfspaces, continuity_order=3)
        except CorridorInfeasibleError as exc:
            raise MissionError(f"corridor: leg {name}: {exc}") from None


def plausibility_warnings(config: CraneConfig, viewpoints: list[Viewpoint]) -> list[str]:
    """What is legal to plan but probably a mistake: viewpoints above ``planning.max_altitude_agl_m`` over the
    ground (the site's ground level; ENU z), a heading written outside [0, 360)."""
    out = []
    ceiling = config.planning.max_altitude_agl_m
    high = [f"{v.name} ({v.position_enu_m[2]:.1f} m)" for v in viewpoints if v.position_enu_m[2] > ceiling]
    if high:
        out.append(
            f"{len(high)} viewpoint(s) above planning.max_altitude_agl_m = {ceiling:g} m over the ground: "
            + ", ".join(high[:5])
            + (" ..." if len(high) > 5 else "")
        )
    h = config.site.heading_deg
    if not 0.0 <= h < 360.0:
        out.append(f"site.heading_deg: {h:g} is outside [0, 360); read as {h % 360.0:g}")
    return out


def check_takeoff_point(
    config: CraneConfig, scene: CraneScene, start_m: ArrayLike, what: str = "route.start_m"
) -> None:
    """The take-off column (the ground point ``start_m``, crane frame, up to the take-off altitude) must keep the
    safety margin from the structure: a ``ConfigError`` naming ``what`` and its coordinates otherwise."""
    start = np.asarray(start_m, dtype=float)
    z = np.linspace(0.0, config.route.takeoff_altitude_m, 16)
    column = np.column_stack([np.full_like(z, start[0]), np.full_like(z, start[1]), start[2] + z])
    d = scene.signed_distance(crane_to_enu(column, config.site.heading_deg))
    k = int(np.argmin(d))
    margin = config.planning.safety_margin_m
    if d[k] < margin:
        name, _ = scene.nearest_solid(crane_to_enu(column[k], config.site.heading_deg))
        where = "inside" if d[k] < 0 else f"{d[k]:.2f} m from"
        raise ConfigError(
            f"{what}: take-off point ({start[0]:g}, {start[1]:g}, {start[2]:g}) m is {where} "
            f"solid '{name}' at {z[k]:.1f} m up (planning.safety_margin_m {margin:g} m): move it"
        )


def plan_mission(
    config: CraneConfig, order: list[str] | None = None, start_m: tuple[float, float, float] | None = None
) -> Plan:
    """Plan the inspection of ``config``. ``order``/``start_m`` override the route (for the experiments)."""
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = round((now - clock) * 1000, 2)
        clock = now

    p = config.planning
    overrides = {k: v for k, v in (("order", order), ("start_m", start_m)) if v is not None}
    if overrides:  # the plan keeps the route it was made for
        config = config.model_copy(update={"route": config.route.model_copy(update=overrides)})
    start_crane = np.array(config.route.start_m, dtype=float)
    scene = CraneScene.from_config(config)
    check_takeoff_point(config, scene, start_crane, "route.start_m" if start_m is None else "start")
    cam = camera_model(config.camera)
    grid_inflation = p.safety_margin_m + p.voxel_m * np.sqrt(3) / 2
    warnings = check_points_on_surfaces(config, scene)
    viewpoints = place_viewpoints(config, scene, grid_inflation)
    warnings += plausibility_warnings(config, viewpoints)
    start = crane_to_enu(start_crane + np.array([0.0, 0.0, config.route.takeoff_altitude_m]), config.site.heading_deg)
    lap("viewpoints")

    points = np.vstack([start] + [v.position_enu_m for v in viewpoints])
    vmap = build_voxel_map(scene, p.voxel_m, p.safety_margin_m, p.min_altitude_m, points, p.map_padding_m)
    lap("voxel_map")
    # shortcuts keep room for the corridor around them (its boxes reach sqrt(2) w from the axis sideways)
    margins = (p.safety_margin_m, p.safety_margin_m + np.sqrt(2) * p.corridor_half_width_m)
    veh = config.vehicle
    v_max, a_max = veh.max_speed_m_s, veh.max_acceleration_m_s2
    vertical = vertical_limits(veh.climb_m_s, veh.descent_m_s, veh.vertical_acceleration_m_s2)
    tour: Tour | None = None
    known: dict[tuple[str, str], Leg] = {}
    if config.route.optimise_order:
        names = [TAKEOFF_NAME] + [v.name for v in viewpoints]
        costs = LegCosts(vmap, scene, points, names, margins, v_max, a_max, vertical)
        tour, known = tour_on_flight_times(costs), costs.legs
        viewpoints = [viewpoints[i] for i in tour.order]
        lap("tour")

    stops = np.vstack([start] + [v.position_enu_m for v in viewpoints] + [start])
    names = [TAKEOFF_NAME] + [v.name for v in viewpoints] + [TAKEOFF_NAME]
    legs = plan_route(vmap, scene, stops, names, *margins, known=known)
    lap("astar")
    before_legs = [_leg_trajectory(leg.pruned_enu_m, v_max, a_max, vertical) for leg in legs]
    before, _ = _assemble(before_legs, stops, p.hold_s)
    lap("minsnap_before")

    corrected, corridors, allocated, after_legs, contained = [], [], [], [], True
    for leg in legs:
        path = correct_corners(
            scene, leg.pruned_enu_m, p.safety_margin_m, p.max_corner_cut_m, p.corridor_half_width_m / 2
        )
        corrected.append(path)
        corridors.append(build_corridor(scene, path, p.corridor_half_width_m, p.safety_margin_m))
        allocated.append(allocate_durations(path, v_max, a_max, vertical=vertical))
    if p.capture == "fly_through":
        limits = KinematicLimits(speed_m_s=v_max, accel_m_s2=a_max).tightest(vertical)
        passes = fly_through_legs(
            corrected, corridors, allocated, capture_bounds(config.camera).pass_speed_m_s, limits, names
        )
        after_legs = [leg.trajectory for leg in passes]
        contained = all(leg.report.contained for leg in passes)
    else:
        for leg, path, boxes, durations in zip(legs, corrected, corridors, allocated):
            if len(path) > 2:
                traj, report = _corridor_leg(path, durations, boxes, f"{leg.start_name}->{leg.end_name}")
                contained &= report.contained
                # a time scaling keeps the geometry inside the corridor
                traj = scale_to_limits(traj, v_max, a_max, vertical=vertical)
            else:
                traj = min_snap(path, durations)  # a straight leg: the min-snap curve stays on the segment
            after_legs.append(traj)
    after, hover_t = _assemble(after_legs, stops, 0.0 if p.capture == "fly_through" else p.hold_s)
    lap("correction_corridor_qp")

    astar_path = _join([leg.pruned_enu_m for leg in legs])
    metrics = [trajectory_metrics(t, astar_path, scene, p.safety_margin_m, v_max, a_max) for t in (before, after)]
    lap("metrics")
    return Plan(
        config=config,
        camera=cam,
        viewpoints=viewpoints,
        start_enu_m=start,
        legs=legs,
        corrected_legs=corrected,
        corridors=corridors,
        before=before,
        after=after,
        before_metrics=metrics[0],
        after_metrics=metrics[1],
        corridor_contained=bool(contained),
        viewpoint_times_s=hover_t,
        timings_ms=timings,
        tour=tour,
        warnings=warnings,
        energy=energy_budget(after, veh.battery, config.route.takeoff_altitude_m, veh.climb_m_s, veh.descent_m_s),
    )
