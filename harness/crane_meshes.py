"""A crane config's boxes and cylinders as a triangle mesh of named parts, in the crane frame (the file a maker's CAD
export would be): cylinders as circumscribed prisms, so that the mesh holds the cylinder."""

from __future__ import annotations

import numpy as np
import trimesh

from mission.config import BoxSolid, CraneConfig, CylinderSolid
from mission.planning.scene import _box_axes


def primitive_meshes(config: CraneConfig, sections: int = 63) -> dict[str, trimesh.Trimesh]:
    parts = {}
    for solid in config.solids:
        if isinstance(solid, BoxSolid):
            transform = np.eye(4)
            transform[:3, :3] = _box_axes(solid.yaw_deg, solid.pitch_deg)
            transform[:3, 3] = solid.center_m
            parts[solid.name] = trimesh.creation.box(extents=solid.size_m, transform=transform)
        elif isinstance(solid, CylinderSolid):
            radius = solid.radius_m / np.cos(np.pi / sections)
            segment = np.array([solid.start_m, solid.end_m])
            parts[solid.name] = trimesh.creation.cylinder(radius=radius, segment=segment, sections=sections)
    return parts


def primitive_scene(config: CraneConfig, sections: int = 63) -> trimesh.Scene:
    scene = trimesh.Scene()
    for name, mesh in primitive_meshes(config, sections).items():
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    return scene


def refined_scene(config: CraneConfig, faces: int) -> trimesh.Scene:
    """The same parts with their triangles split until about ``faces`` in all (trimesh's subdivide_to_size: edges
    no longer than one length): a maker's fine CAD export or a meshed survey."""
    parts = primitive_meshes(config)
    area = sum(m.area for m in parts.values())
    scene = trimesh.Scene()
    # the edge of an equilateral triangle of the mean area, times what subdivide_to_size's halving leaves (measured
    # on the STS crane: the result is within 10 % of ``faces``)
    max_edge = float(np.sqrt(area / faces * 4.0 / np.sqrt(3.0))) * 7.5
    for name, mesh in parts.items():
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge, max_iter=30)
        scene.add_geometry(trimesh.Trimesh(v, f), node_name=name, geom_name=name)
    return scene
