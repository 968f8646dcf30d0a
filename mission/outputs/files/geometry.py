"""Crane geometry the KML and the report draw, and where the vehicle's local NED origin is."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from mavshared.frames import geodetic_to_enu
from mission.flight.items.build import MissionSet
from mission.flight.stream.setpoints import takeoff_ground_enu_m
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene


def solid_point_sets_enu_m(scene: CraneScene, ring: int = 16) -> list[np.ndarray]:
    """Per solid (boxes, cylinders, surfaces), (K, 3) points whose convex hull holds the solid: box corners, points
    on each cylinder's end circles, a mesh part's vertices, a scan's points."""
    sets = []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    for c, axes, half in zip(scene.box_center_enu_m, scene.box_axes_enu, scene.box_half_m):
        sets.append(c + (signs * half) @ axes.T)
    ang = np.linspace(0, 2 * np.pi, ring, endpoint=False)
    for p0, a, length, r in zip(scene.cyl_start_enu_m, scene.cyl_axis_enu, scene.cyl_length_m, scene.cyl_radius_m):
        u = np.cross(a, [0.0, 0.0, 1.0] if abs(a[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(a, u)
        circle = r * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)
        sets.append(np.vstack([p0 + circle, p0 + a * length + circle]))
    from mission.planning.surfaces import MeshPart  # with the mesh libraries, only for a crane that has surfaces

    for part in scene.surfaces:  # a mesh part's vertices, a scan's points: their hull holds the part
        sets.append(part.vertices_enu_m if isinstance(part, MeshPart) else part.points_enu_m)
    return sets


def solid_outline_points_enu_m(scene: CraneScene, ring: int = 16) -> np.ndarray:
    """(K, 3) points on every solid's hull (all solids together)."""
    return np.vstack(solid_point_sets_enu_m(scene, ring))


def crane_footprint_enu_m(scene: CraneScene) -> np.ndarray:
    """Counter-clockwise (K, 2) east/north outline of the crane seen from above (convex hull of its solids)."""
    pts = solid_outline_points_enu_m(scene)[:, :2]
    return pts[ConvexHull(pts).vertices]


def home_enu_m(plan: Plan, mission_set: MissionSet | None) -> np.ndarray:
    """Where the vehicle's local NED origin is: the mission's home, else build_mission's default (on the ground
    below the take-off point)."""
    site = plan.config.site
    if mission_set is None:
        return takeoff_ground_enu_m(plan)
    lat, lon, alt = mission_set.home_lla
    e, n, _ = geodetic_to_enu(
        np.array([lat, lon, site.ground_altitude_amsl_m]),
        site.latitude_deg,
        site.longitude_deg,
        site.ground_altitude_amsl_m,
    )
    return np.array([e, n, alt - site.ground_altitude_amsl_m])  # altitudes as the mission items count them
