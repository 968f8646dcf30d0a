"""Crane meshes from the maker's CAD or a survey (STL, OBJ, PLY, glTF/GLB) read with trimesh, placed in the crane
frame, repaired where that is safe, refused in one line where it is not.

Each part of a file (a glTF node, an OBJ object or group; a single-body file is one part) is one solid of the scene,
named '<solid name>/<part>' so that vulnerable points, clearances and the report can name it. Per part:

- repaired: duplicate vertices merged, degenerate and duplicated faces dropped, unused vertices dropped, the winding
  made consistent and outward (``trimesh.repair.fix_normals``), small holes closed where trimesh can fill them
  (``trimesh.repair.fill_holes``: a ring of boundary edges capped with a fan; the caps at most ``MAX_CAP_FRACTION``
  of the part's area);
- accepted: parts that overlap one another (the scene's distance is the minimum over parts, exact outside them); a
  part that stays open after the repair (a plate, a shell with a hole that cannot be capped, non-manifold edges) is
  steel of no thickness: its distance is unsigned, to its surface;
- refused: a file that cannot be read, that holds no triangles (a point cloud: ``kind: point_cloud``), with
  coordinates that are not finite, or whose placed extent exceeds ``MAX_EXTENT_M`` (a unit error: ``scale``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray

from mavshared.errors import ConfigError
from mission.config import MAX_EXTENT_M, MeshSolid, Placement

#: holes are capped when the caps add at most this fraction of the part's area
MAX_CAP_FRACTION = 0.05


@dataclass(frozen=True)
class LoadedPart:
    """A part in the crane frame (metres) after repair, and what the repair did to it."""

    name: str
    vertices_m: NDArray[np.float64]
    faces: NDArray[np.int64]
    closed: bool
    repairs: tuple[str, ...]


def placement_matrix(scale: float, placement: Placement) -> NDArray[np.float64]:
    """4x4 matrix from the file's coordinates to the crane frame: scaled, then rotated (yaw about z, pitch about the
    new y, roll about the new x), then translated; or the given matrix after the scale."""
    s = np.diag([scale, scale, scale, 1.0])
    if placement.matrix is not None:
        result: NDArray[np.float64] = np.asarray(placement.matrix, dtype=float) @ s
        return result
    y, p, r = (math.radians(a) for a in (placement.yaw_deg, placement.pitch_deg, placement.roll_deg))
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx
    m[:3, 3] = placement.translation_m
    return m @ s


def apply_matrix(matrix: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.float64]:
    placed: NDArray[np.float64] = np.asarray(points, dtype=float) @ matrix[:3, :3].T + matrix[:3, 3]
    return placed


def check_extent(what: str, points_m: NDArray[np.float64]) -> None:
    """Refuse coordinates that are not finite or lie beyond ``MAX_EXTENT_M`` once placed (a unit error)."""
    if not np.isfinite(points_m).all():
        raise ConfigError(f"{what}: coordinates that are not finite (NaN or inf)")
    extent = float(np.abs(points_m).max(initial=0.0))
    if extent > MAX_EXTENT_M:
        raise ConfigError(
            f"{what}: a point {extent:.4g} m from the crane origin (limit {MAX_EXTENT_M:g} m): "
            "is the file in millimetres? set scale: 0.001"
        )


def _read_parts(path: Path) -> list[tuple[str, trimesh.Trimesh]]:
    """(part name, triangles) for every mesh node of the file, node transforms applied (point clouds left out)."""
    try:
        if path.suffix.lower() == ".obj":  # OBJ objects and groups as parts, not merged by material
            loaded = trimesh.load_scene(
                path, process=False, split_objects=True, split_groups=True, group_material=False
            )
        else:
            loaded = trimesh.load_scene(path, process=False)
    except Exception as exc:  # noqa: BLE001 (trimesh raises many kinds for a bad file; each is one line here)
        raise ConfigError(f"{path}: cannot read the mesh ({type(exc).__name__}: {exc})") from None
    parts = []
    for node in sorted(loaded.graph.nodes_geometry):  # by name: the file's node order is not kept by every reader
        transform, geometry_name = loaded.graph[node]
        geometry = loaded.geometry[geometry_name]
        if isinstance(geometry, trimesh.Trimesh) and len(geometry.faces):
            mesh = geometry.copy()
            mesh.apply_transform(transform)
            parts.append((str(node), mesh))
    return parts


def _repair(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, bool, list[str]]:
    """The part repaired as the module says, whether it encloses a volume, and what was done (for the plan's
    notes)."""
    repairs = []
    faces_before, vertices_before = len(mesh.faces), len(mesh.vertices)
    mesh.merge_vertices()
    if len(mesh.vertices) < vertices_before:
        repairs.append(f"{vertices_before - len(mesh.vertices)} duplicate vertices merged")
    keep = mesh.nondegenerate_faces() & mesh.unique_faces()
    if not keep.all():
        mesh.update_faces(keep)
        repairs.append(f"{faces_before - len(mesh.faces)} degenerate or duplicate faces dropped")
    mesh.remove_unreferenced_vertices()
    if not mesh.is_watertight:
        capped = mesh.copy()
        # a cap is a guess at the missing steel: taken only for small holes, never to close a plate into a volume
        if trimesh.repair.fill_holes(capped) and capped.area - mesh.area <= MAX_CAP_FRACTION * mesh.area:
            mesh = capped
            repairs.append("holes capped")
    closed = bool(mesh.is_watertight)
    if closed:
        was = mesh.faces.copy()
        trimesh.repair.fix_normals(mesh)  # type: ignore[no-untyped-call]
        if not np.array_equal(was, mesh.faces):
            repairs.append("winding made consistent and outward")
        closed = bool(mesh.is_winding_consistent and mesh.volume > 0)
    if not closed:
        repairs.append("open: distance to its surface, unsigned")
    return mesh, closed, repairs


@lru_cache(maxsize=16)
def load_mesh(solid: MeshSolid, mtime_ns: int) -> tuple[LoadedPart, ...]:
    """The solid's parts in the crane frame (``mtime_ns`` keys the cache to the file's version)."""
    path = Path(solid.file)
    matrix = placement_matrix(solid.scale, solid.transform)
    parts = []
    for part_name, geometry in _read_parts(path):
        what = f"{path.name} part '{part_name}'"
        vertices = apply_matrix(matrix, np.asarray(geometry.vertices, dtype=float))
        check_extent(what, vertices)
        mesh, closed, repairs = _repair(trimesh.Trimesh(vertices, np.asarray(geometry.faces), process=False))
        if len(mesh.faces) == 0:
            raise ConfigError(f"{what}: every triangle is degenerate")
        parts.append(
            LoadedPart(part_name, np.asarray(mesh.vertices), np.asarray(mesh.faces, np.int64), closed, tuple(repairs))
        )
    if not parts:
        raise ConfigError(f"{path}: no triangles in the file (a scan? use kind: point_cloud)")
    if len(parts) == 1:
        only = parts[0]
        return (LoadedPart(solid.name, only.vertices_m, only.faces, only.closed, only.repairs),)
    return tuple(LoadedPart(f"{solid.name}/{p.name}", p.vertices_m, p.faces, p.closed, p.repairs) for p in parts)


def file_version_ns(path: Path, what: str) -> int:
    """The file's modification time, which keys the caches of what is read from it; a file that cannot be read is
    ``ConfigError`` ("cannot read the <what>")."""
    try:
        return path.stat().st_mtime_ns
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None


def mesh_parts(solid: MeshSolid) -> tuple[LoadedPart, ...]:
    """The solid's parts, read once per file version."""
    return load_mesh(solid, file_version_ns(Path(solid.file), "mesh"))
