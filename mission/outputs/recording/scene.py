"""The plan in a recording: the crane's solids, voxels, A* and corrected paths, corridors, both trajectories coloured by
speed, the vehicle moving along them, targets, viewpoints and camera frustums."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from mavshared.geometry import point_to_polyline_distance
from mission.outputs.recording.columns import extend_time, log_scalars, log_vehicle
from mission.outputs.recording.layout import (
    COLORS_RGB,
    CORRIDOR_COLOR,
    CRANE_COLOR,
    LABEL_COLOR,
    SAMPLE_HZ,
    camera_rotation,
    face_of,
    part_label_points,
    quaternion_xyzw,
    speed_colors,
    z_to_axis_quaternion,
)
from mission.planning.camera import Viewpoint
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene

if TYPE_CHECKING:
    import rerun as rr

    from mission.planning.voxel import VoxelMap


def log_surfaces(rec: rr.RecordingStream, scene: CraneScene) -> None:
    """The mesh parts as the meshes themselves (one entity per part, named as in the config) and the scans as their
    points, in the crane's colour."""
    import rerun as rr

    from mission.planning.surfaces import MeshPart

    for k, part in enumerate(scene.surfaces):
        path = f"world/crane/surfaces/{k}"
        if isinstance(part, MeshPart):
            rec.log(
                path,
                rr.Mesh3D(
                    vertex_positions=part.vertices_enu_m,
                    triangle_indices=part.faces,
                    vertex_normals=part.mesh.vertex_normals,
                    albedo_factor=CRANE_COLOR,
                ),
                static=True,
            )
        else:
            rec.log(path, rr.Points3D(part.points_enu_m, colors=CRANE_COLOR, radii=part.allowance_m / 2), static=True)
        rec.log(path, rr.AnyValues(part_name=part.name), static=True)


def log_scene(rec: rr.RecordingStream, plan: Plan, voxels: bool) -> None:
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
    log_surfaces(rec, scene)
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
    by_face: dict[str, list[Viewpoint]] = {}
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


def _occupied_centers(vmap: VoxelMap) -> np.ndarray:
    """Centres of the occupied (inflated) voxels on the surface of the occupied set: the inside adds nothing to
    look at and would be most of the points."""
    from scipy.ndimage import binary_erosion

    occupied = ~np.asarray(vmap.free, dtype=bool)
    surface = occupied & ~binary_erosion(occupied, border_value=0)
    return vmap.center(np.argwhere(surface))


def log_trajectories(
    rec: rr.RecordingStream, plan: Plan, t_offset_s: float, seen: dict[str, Any], until_s: float = math.inf
) -> None:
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
                # rerun takes any float array here (sent as float32); its hint names float32 arrays only
                rr.LineStrips3D(
                    strips,  # type: ignore[arg-type]
                    colors=speed_colors((speed[:-1] + speed[1:]) / 2, v_max),
                    radii=0.1,
                ),
                static=True,
            )
            log_vehicle(
                rec, plan, "world/trajectory/vehicle", t[now] + t_offset_s, pos[now], t[now], COLORS_RGB["planned"]
            )
            hover = np.asarray(plan.viewpoint_times_s, dtype=float) + plan.hold_s / 2
            wd = [v.working_distance_m for v in plan.viewpoints]
            hover_now = hover + t_offset_s <= until_s
            log_scalars(
                rec,
                "plots/working_distance/planned",
                hover[hover_now] + t_offset_s,
                np.asarray(wd)[hover_now],
                "planned (per viewpoint)",
                color=COLORS_RGB["planned"],
            )  # a line under the flights' points, not hidden by them
            seen.setdefault("working_distance", []).extend(wd)
        dev = point_to_polyline_distance(pos, plan.astar_path_enu_m)
        log_scalars(rec, f"plots/deviation/{label}", t[now] + t_offset_s, dev[now], f"{label} (planned)", color=color)
        log_scalars(rec, f"plots/speed/{label}", t[now] + t_offset_s, speed[now], f"{label} (planned)", color=color)
    seen["deviation"] = True
    extend_time(seen, t_offset_s, min(t_offset_s + plan.after.duration_s, until_s))
