"""Exact distance to a triangle mesh part: libigl's AABB tree for the closest point, the sign by the angle-weighted
pseudonormal of the closest feature (Baerentzen & Aanaes 2005, as libigl's ``pseudonormal_test``), vectorised.

A closed part (every edge shared by two consistently wound faces) gets the signed distance, negative inside; an open
part (a plate, a shell with holes) gets the unsigned distance to its surface, as steel of no thickness. Both are
1-Lipschitz, which is what the planner's certified clearance checks need (``mission/planning/scene.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import igl
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from mission.planning.surfaces.kdtree import query_workers
from mission.planning.surfaces.planar_proxy import MAX_PROXY_SHARE, PlanarProxy, planar_proxy

#: a barycentric coordinate below this (relative) puts the closest point on an edge or a vertex
_FEATURE_EPS = 1e-9
#: the surface points that bound the distance cheaply (``TriangleMesh.distance_bounds_m``): their least spacing, the
#: triangles a mesh needs for them to pay, and how many times its triangles may multiply to reach the spacing
SAMPLE_SPACING_M = 0.25
MIN_SAMPLED_FACES = 20_000
MAX_SAMPLE_SPLIT = 16
#: the least triangles for which a planar proxy (``planar_proxy``) is tried
MIN_PROXY_FACES = 500


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """Triangles in ENU metres wound outward, with an AABB tree and the normals of every face, edge and vertex;
    ``face_closed`` marks the faces of parts that enclose a volume (their side decides the sign)."""

    vertices_enu_m: NDArray[np.float64]  # (V, 3)
    faces: NDArray[np.int64]  # (F, 3)
    face_closed: NDArray[np.bool_]  # (F,)
    face_normals: NDArray[np.float64]  # (F, 3)
    vertex_normals: NDArray[np.float64]  # (V, 3), angle-weighted
    edge_normals: NDArray[np.float64]  # (E, 3)
    edge_of_corner: NDArray[np.int64]  # (F, 3): the edge opposite each corner
    _tree: igl.AABB = field(init=False, repr=False)

    def __post_init__(self) -> None:
        tree = igl.AABB()
        tree.init(self.vertices_enu_m, self.faces)
        object.__setattr__(self, "_tree", tree)

    @property
    def lower_enu_m(self) -> NDArray[np.float64]:
        if "_lower" not in self.__dict__:
            object.__setattr__(self, "_lower", self.vertices_enu_m.min(axis=0))
        lo: NDArray[np.float64] = self.__dict__["_lower"]
        return lo

    @property
    def upper_enu_m(self) -> NDArray[np.float64]:
        if "_upper" not in self.__dict__:
            object.__setattr__(self, "_upper", self.vertices_enu_m.max(axis=0))
        hi: NDArray[np.float64] = self.__dict__["_upper"]
        return hi

    @classmethod
    def of_part(cls, vertices_enu_m: NDArray[np.float64], faces: NDArray[np.int64], closed: bool) -> TriangleMesh:
        v = np.ascontiguousarray(vertices_enu_m, dtype=np.float64)
        f = np.ascontiguousarray(faces, dtype=np.int64)
        fn = igl.per_face_normals(v, f, np.zeros(3))
        vn = igl.per_vertex_normals(v, f, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE, fn)
        en, _, emap = igl.per_edge_normals(v, f, igl.PER_EDGE_NORMALS_WEIGHTING_TYPE_UNIFORM)
        # libigl's EMAP: the edge opposite corner c of face f is EMAP[f + c * F]
        corner_edges = np.asarray(emap, dtype=np.int64).reshape(3, len(f)).T
        return cls(v, f, np.full(len(f), closed), fn, vn, np.asarray(en), np.ascontiguousarray(corner_edges))

    @classmethod
    def union(cls, meshes: list[TriangleMesh]) -> TriangleMesh:
        """All parts in one tree: one closest-point query per point, whatever the number of parts."""
        v_off = np.cumsum([0] + [len(m.vertices_enu_m) for m in meshes])
        e_off = np.cumsum([0] + [len(m.edge_normals) for m in meshes])
        union = cls(
            np.vstack([m.vertices_enu_m for m in meshes]),
            np.vstack([m.faces + o for m, o in zip(meshes, v_off)]),
            np.concatenate([m.face_closed for m in meshes]),
            np.vstack([m.face_normals for m in meshes]),
            np.vstack([m.vertex_normals for m in meshes]),
            np.vstack([m.edge_normals for m in meshes]),
            np.vstack([m.edge_of_corner + o for m, o in zip(meshes, e_off)]),
        )
        object.__setattr__(union, "_parts", tuple(meshes))
        return union

    def distance_bounds_m(self, points_enu_m: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lower, upper) bounds (M,) of ``distance_m``; the upper one holds everywhere, the lower one outside the part
        (inside, the distance is negative) and for the distance's magnitude everywhere. A mesh whose flat regions are
        many triangles (``proxy``): the unsigned distance to the proxy, plus or less its slack. Else a mesh of many
        small triangles (``sample_spacing_m``): from the nearest of points spread over the surface, none of it farther
        than the spacing from one (a k-d tree query, a fraction of the exact one, whose tree search grows with the
        triangles near the point). Another mesh: the exact distance, which costs it less than the samples would."""
        q = np.asarray(points_enu_m, dtype=np.float64).reshape(-1, 3)
        proxy = self.proxy()
        if proxy is not None:
            to_proxy = proxy.unsigned_distance_m(q)
            return to_proxy - proxy.slack_m, to_proxy + proxy.slack_m
        spacing = self.sample_spacing_m()
        if spacing is None:
            d = self.distance_m(q)
            return d, d
        near, _ = self._samples().query(q, workers=query_workers(len(q)))
        upper = np.asarray(near, dtype=np.float64)
        return upper - spacing, upper

    def has_cheap_bounds(self) -> bool:
        """Whether ``distance_bounds_m`` costs less than ``distance_m`` (a proxy or surface samples)."""
        return self.proxy() is not None or self.sample_spacing_m() is not None

    def proxy(self) -> PlanarProxy | None:
        """The planar proxy (``planar_proxy``) of a mesh of at least ``MIN_PROXY_FACES`` triangles where it pays; a
        union's from its parts' (a part without one in it as its own triangles)."""
        if "_proxy" not in self.__dict__:
            proxy: PlanarProxy | None = None
            if len(self.faces) >= MIN_PROXY_FACES:
                if "_parts" in self.__dict__:
                    proxy = _joined_proxy(self.__dict__["_parts"], len(self.faces))
                else:
                    proxy = planar_proxy(self.vertices_enu_m, self.faces, self.face_normals)
            object.__setattr__(self, "_proxy", proxy)
        result: PlanarProxy | None = self.__dict__["_proxy"]
        return result

    def sample_spacing_m(self) -> float | None:
        """The spacing of the surface samples, or None where the exact query is cheaper: under ``MIN_SAMPLED_FACES``
        triangles, or triangles so long and thin (a tessellated cylinder) that splitting them to half the median
        longest edge would multiply them more than ``MAX_SAMPLE_SPLIT`` times."""
        if "_spacing" not in self.__dict__:
            spacing: float | None
            if len(self.faces) < MIN_SAMPLED_FACES:
                spacing = None
            else:
                edges = self.vertices_enu_m[self.faces] - self.vertices_enu_m[np.roll(self.faces, 1, axis=1)]
                longest = np.linalg.norm(edges, axis=2).max(axis=1)
                spacing = max(SAMPLE_SPACING_M, float(np.median(longest)) / 2)
                splits = np.ceil(np.log2(np.maximum(longest / spacing, 1.0)))
                if np.sum(4.0**splits) > MAX_SAMPLE_SPLIT * len(self.faces):
                    spacing = None
            object.__setattr__(self, "_spacing", spacing)
        result: float | None = self.__dict__["_spacing"]
        return result

    def sample_points_enu_m(self) -> NDArray[np.float64]:
        """Points on the surface that cover it to ``sample_spacing_m``: every point of a triangle is within its
        longest edge of each of its corners, so the corners of triangles split to edges of at most the spacing."""
        if "_sample_points" not in self.__dict__:
            import trimesh

            spacing = self.sample_spacing_m()
            assert spacing is not None
            v, _ = trimesh.remesh.subdivide_to_size(  # type: ignore[no-untyped-call]
                self.vertices_enu_m, self.faces, max_edge=spacing, max_iter=64
            )
            object.__setattr__(self, "_sample_points", np.asarray(v, dtype=np.float64))
        points: NDArray[np.float64] = self.__dict__["_sample_points"]
        return points

    def _samples(self) -> cKDTree:
        if "_sample_tree" not in self.__dict__:
            object.__setattr__(self, "_sample_tree", cKDTree(self.sample_points_enu_m()))
        tree: cKDTree = self.__dict__["_sample_tree"]
        return tree

    def distance_m(self, points_enu_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance (M,) from each point to the nearest triangle, negative when that triangle's part is closed and
        the point lies on its inner side. For one part: its exact signed (closed) or unsigned (open) distance. For a
        union of parts: exact outside every part; inside, the distance to the nearest surface, negative unless that
        surface is another part's buried in this one (the voxel map takes each part alone, ``voxel.blocked_cells``)."""
        p = np.ascontiguousarray(np.asarray(points_enu_m, dtype=np.float64).reshape(-1, 3))
        if len(p) == 0:
            return np.zeros(0)
        d2, face, closest = self._tree.squared_distance(self.vertices_enu_m, self.faces, p)
        d: NDArray[np.float64] = np.sqrt(np.maximum(d2, 0.0))
        face = np.asarray(face, dtype=np.int64)
        signed = self.face_closed[face]
        if not signed.any():
            return d
        normal = self._pseudonormal(face[signed], closest[signed])
        inside = np.zeros(len(p), dtype=bool)
        inside[signed] = np.einsum("ij,ij->i", p[signed] - closest[signed], normal) < 0.0
        return np.where(inside, -d, d)

    def _pseudonormal(self, face: NDArray[np.int64], closest: NDArray[np.float64]) -> NDArray[np.float64]:
        """The normal of the feature the closest point lies on: the face's, an edge's (mean of its faces'), or a
        vertex's (angle-weighted): with it the sign of (p - c) . n is exact for a closed, consistently wound mesh."""
        tri = self.vertices_enu_m[self.faces[face]]  # (M, 3, 3)
        e0, e1 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        w = closest - tri[:, 0]
        d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
        d20, d21 = (w * e0).sum(1), (w * e1).sum(1)
        denom = np.maximum(d00 * d11 - d01 * d01, np.finfo(float).tiny)
        b1 = (d11 * d20 - d01 * d21) / denom
        b2 = (d00 * d21 - d01 * d20) / denom
        bary = np.stack([1.0 - b1 - b2, b1, b2], axis=1)
        on_zero = bary <= _FEATURE_EPS
        zeros = on_zero.sum(axis=1)
        normal = self.face_normals[face].copy()
        edge = zeros == 1  # on the edge opposite the corner whose coordinate is zero
        if edge.any():
            corner = np.argmax(on_zero[edge], axis=1)
            normal[edge] = self.edge_normals[self.edge_of_corner[face[edge], corner]]
        vertex = zeros >= 2  # at the corner whose coordinate is the largest
        if vertex.any():
            corner = np.argmax(bary[vertex], axis=1)
            normal[vertex] = self.vertex_normals[self.faces[face[vertex], corner]]
        return normal


def _joined_proxy(parts: tuple[TriangleMesh, ...], faces: int) -> PlanarProxy | None:
    """The parts' proxies (or their own triangles) as one, where it pays."""
    pieces = [m.proxy() or PlanarProxy(m.vertices_enu_m, m.faces, 0.0) for m in parts]
    if sum(len(p.faces) for p in pieces) > MAX_PROXY_SHARE * faces:
        return None
    offsets = np.cumsum([0] + [len(p.vertices_enu_m) for p in pieces])
    return PlanarProxy(
        np.ascontiguousarray(np.vstack([p.vertices_enu_m for p in pieces])),
        np.ascontiguousarray(np.vstack([p.faces + o for p, o in zip(pieces, offsets)])),
        max(p.slack_m for p in pieces),
    )


@dataclass(frozen=True, eq=False)
class MeshPart:
    """One named part of a mesh solid: its triangles and whether it encloses a volume."""

    name: str
    mesh: TriangleMesh
    closed: bool

    @classmethod
    def build(cls, name: str, vertices_enu_m: NDArray[np.float64], faces: NDArray[np.int64], closed: bool) -> MeshPart:
        return cls(name, TriangleMesh.of_part(vertices_enu_m, faces, closed), closed)

    @property
    def vertices_enu_m(self) -> NDArray[np.float64]:
        return self.mesh.vertices_enu_m

    @property
    def faces(self) -> NDArray[np.int64]:
        return self.mesh.faces

    @property
    def lower_enu_m(self) -> NDArray[np.float64]:
        return self.mesh.lower_enu_m

    @property
    def upper_enu_m(self) -> NDArray[np.float64]:
        return self.mesh.upper_enu_m

    def distance_m(self, points_enu_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Signed (closed part) or unsigned (open part) distance (M,) from each point to the part's surface."""
        return self.mesh.distance_m(points_enu_m)

    def distance_bounds_m(self, points_enu_m: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.mesh.distance_bounds_m(points_enu_m)
