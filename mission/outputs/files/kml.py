"""KML for Google Earth (simplekml): the trajectory as a 3D LineString at absolute (AMSL) altitudes, one placemark
per viewpoint, the lines of sight, the take-off point, the crane footprint and the geofence."""

from __future__ import annotations

import numpy as np

from mavshared.frames import enu_to_geodetic
from mavshared.mission_item import CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
from mission.flight.items.build import MissionSet, fence_polygon_enu_m, heading_deg
from mission.outputs.files.geometry import crane_footprint_enu_m, home_enu_m
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene


def plan_lla(plan: Plan, p_enu: np.ndarray) -> np.ndarray:
    """(..., 3) ENU -> latitude, longitude (pymap3d) and altitude AMSL = ground + up, the convention of the mission
    items (relative altitude = up - home up), so the KML shows the heights the autopilot will fly (the difference
    from pymap3d's ellipsoidal height is Earth curvature, below 1 mm within 100 m of the site)."""
    s = plan.config.site
    p = np.asarray(p_enu, dtype=float)
    lla = enu_to_geodetic(p, s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m)
    lla[..., 2] = s.ground_altitude_amsl_m + p[..., 2]
    return lla


def _kml_coords(lla: np.ndarray) -> list[tuple[float, float, float]]:
    """KML is lon, lat, alt."""
    return [(float(lon), float(lat), float(alt)) for lat, lon, alt in np.atleast_2d(lla)]


def kml_text(
    plan: Plan, mission_set: MissionSet | None = None, samples_per_s: float = 2.0, fence_margin_m: float = 10.0
) -> str:
    """KML document: trajectory (absolute altitudes), viewpoints L1..R9 and their lines of sight, the take-off
    point, the crane footprint and the geofence."""
    import simplekml

    kml = simplekml.Kml(name=f"{plan.config.name}: crane inspection")
    ground = plan.config.site.ground_altitude_amsl_m
    t = np.linspace(0.0, plan.after.duration_s, max(2, int(plan.after.duration_s * samples_per_s) + 1))
    line = kml.newlinestring(
        name="trajectory (corridor-constrained minimum snap)",
        coords=_kml_coords(plan_lla(plan, plan.after.evaluate(t))),
    )
    line.altitudemode = simplekml.AltitudeMode.absolute
    line.extrude = 0
    line.style.linestyle.color = simplekml.Color.cyan
    line.style.linestyle.width = 3
    line.description = (
        f"{plan.after.duration_s:.1f} s, {plan.after_metrics.length_m:.1f} m; altitudes AMSL (ground {ground:g} m)"
    )
    folder = kml.newfolder(name="viewpoints")
    for k, vp in enumerate(plan.viewpoints):
        pm = folder.newpoint(name=vp.name, coords=_kml_coords(plan_lla(plan, vp.position_enu_m)))
        pm.altitudemode = simplekml.AltitudeMode.absolute
        tgt = plan_lla(plan, vp.target_enu_m)
        pm.description = (
            f"stop {k + 1}: {vp.part}. Vulnerable point at lat {tgt[0]:.8f}, lon {tgt[1]:.8f}, "
            f"alt {tgt[2]:.2f} m AMSL; working distance {vp.working_distance_m:.2f} m; "
            f"heading {heading_deg(vp.yaw_enu_rad):.1f} deg"
        )
    sight = kml.newfolder(name="lines of sight (viewpoint to vulnerable point)")
    for vp in plan.viewpoints:
        ends = plan_lla(plan, np.vstack([vp.position_enu_m, vp.target_enu_m]))
        ls = sight.newlinestring(name=f"{vp.name} line of sight", coords=_kml_coords(ends))
        ls.altitudemode = simplekml.AltitudeMode.absolute
        ls.style.linestyle.color = simplekml.Color.yellow
    home_enu = home_enu_m(plan, mission_set)
    home = plan_lla(plan, home_enu)
    takeoff = kml.newpoint(name="take-off (home)", coords=_kml_coords(home))
    takeoff.altitudemode = simplekml.AltitudeMode.absolute
    takeoff.description = (
        f"home at {home[2]:.2f} m AMSL; the trajectory starts and ends "
        f"{plan.start_enu_m[2] - home_enu[2]:.1f} m above it"
    )
    scene = CraneScene.from_config(plan.config)
    lo, hi = scene.bounds_enu_m()
    fp = crane_footprint_enu_m(scene)
    ring = np.column_stack([fp, np.zeros(len(fp))])
    crane = kml.newpolygon(
        name="crane footprint", outerboundaryis=_kml_coords(plan_lla(plan, np.vstack([ring, ring[:1]])))
    )
    crane.altitudemode = simplekml.AltitudeMode.clamptoground
    crane.description = f"convex hull of the crane's solids seen from above; top at {ground + hi[2]:.1f} m AMSL"
    crane.style.polystyle.color = simplekml.Color.changealphaint(120, simplekml.Color.orange)
    if mission_set is not None and mission_set.fence:
        fence_ll = [
            (it.y / 1e7, it.x / 1e7, 0.0)
            for it in mission_set.fence
            if it.command == CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        ]
    else:
        poly = fence_polygon_enu_m(plan, fence_margin_m)
        fence_ll = _kml_coords(plan_lla(plan, np.column_stack([poly, np.zeros(len(poly))])))
    fence = kml.newpolygon(name="geofence (inclusion)", outerboundaryis=fence_ll + fence_ll[:1])
    fence.altitudemode = simplekml.AltitudeMode.clamptoground
    fence.style.polystyle.fill = 0
    fence.style.linestyle.color = simplekml.Color.red
    fence.style.linestyle.width = 2
    return str(kml.kml())  # simplekml is untyped: the document as text
