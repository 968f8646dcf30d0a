"""Solids given as files: triangle meshes (``mesh_io``, ``mesh_distance``) and scans (``point_cloud``), each part with
its bounds and its 1-Lipschitz distance in ENU metres, as the scene's boxes and cylinders have theirs.

The geometry libraries (trimesh, libigl, about 0.5 s to import) load with the first mesh or scan: a crane of boxes and
cylinders plans without them. ``MeshPart``, ``ScanPart`` and ``TriangleMesh`` are imported from here on first use."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mission.config import MeshSolid, PointCloudSolid
from mission.crane_frame import crane_to_enu

if TYPE_CHECKING:
    from mission.planning.surfaces.mesh_distance import MeshPart, TriangleMesh
    from mission.planning.surfaces.point_cloud import ScanPart

    SurfacePart = MeshPart | ScanPart

_LAZY = {
    "MeshPart": "mission.planning.surfaces.mesh_distance",
    "TriangleMesh": "mission.planning.surfaces.mesh_distance",
    "ScanPart": "mission.planning.surfaces.point_cloud",
}


def __getattr__(name: str) -> Any:
    """PEP 562: the part classes on first use, with their libraries."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "MeshPart",
    "ScanPart",
    "SurfacePart",
    "TriangleMesh",
    "clear_caches",
    "repair_notes",
    "surface_parts",
    "surface_union",
]


@lru_cache(maxsize=32)
def _placed(solid: MeshSolid | PointCloudSolid, heading_deg: float, version: int) -> tuple[SurfacePart, ...]:
    from mission.planning.surfaces.mesh_distance import MeshPart
    from mission.planning.surfaces.mesh_io import mesh_parts
    from mission.planning.surfaces.point_cloud import ScanPart, scan_points

    if isinstance(solid, MeshSolid):
        return tuple(
            MeshPart.build(p.name, crane_to_enu(p.vertices_m, heading_deg), p.faces, p.closed)
            for p in mesh_parts(solid)
        )
    return (ScanPart(solid.name, crane_to_enu(scan_points(solid), heading_deg), solid.allowance_m),)


def surface_parts(solid: MeshSolid | PointCloudSolid, heading_deg: float) -> tuple[SurfacePart, ...]:
    """The solid's parts in ENU (their search trees built once per file version and heading)."""
    from mission.planning.surfaces.mesh_io import file_version_ns

    what = "mesh" if isinstance(solid, MeshSolid) else "scan"
    return _placed(solid, heading_deg, file_version_ns(Path(solid.file), what))


@lru_cache(maxsize=8)
def surface_union(parts: tuple[SurfacePart, ...]) -> tuple[TriangleMesh | ScanPart, ...]:
    """What the scene's distance queries: the mesh parts as one union (one closest-point query per point), and each
    scan."""
    if not parts:
        return ()
    from mission.planning.surfaces.mesh_distance import MeshPart, TriangleMesh
    from mission.planning.surfaces.point_cloud import ScanPart

    meshes = [p.mesh for p in parts if isinstance(p, MeshPart)]
    union: list[TriangleMesh | ScanPart] = [TriangleMesh.union(meshes)] if meshes else []
    return (*union, *(p for p in parts if isinstance(p, ScanPart)))


def clear_caches() -> None:
    """Forget every file read and tree built (a benchmark's cold start)."""
    from mission.planning.surfaces import mesh_io, point_cloud

    for cached in (_placed, surface_union, mesh_io.load_mesh, point_cloud.load_scan):
        cached.cache_clear()


def repair_notes(solid: MeshSolid | PointCloudSolid) -> list[str]:
    """What the mesh loader repaired or accepted as open, one line per part (nothing for a scan)."""
    if not isinstance(solid, MeshSolid):
        return []
    from mission.planning.surfaces.mesh_io import mesh_parts

    return [f"{p.name}: {', '.join(p.repairs)}" for p in mesh_parts(solid) if p.repairs]
