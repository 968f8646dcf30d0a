"""A mesh's flat regions as few triangles: the proxy whose unsigned distance bounds the mesh's within ``slack_m``.

A fine export splits each flat face of the steel (a plate, a box side, one side strip of a tessellated tube) into many
triangles, and a closest-point query near such a surface visits a number of them that grows with the query's
distance over the triangles' size. The proxy keeps each *planar facet* (edge-connected triangles whose normals agree
within ``JOIN_ANGLE_RAD``, at least ``MIN_FACET_FACES`` of them) that is a flat disc with a convex outline as the
fan of that outline's corners, and every other triangle as it is. The facet's vertices lie within ``off_plane`` of
its plane and its outline within ``off_edge`` of the edges between the corners kept, so the facet and its fan are
within their sum (the facet's slack) of each other, and so the mesh and the proxy within ``slack_m``, the largest:

    |d_mesh(p)| >= |d_proxy(p)| - slack_m   and   |d_mesh(p)| <= |d_proxy(p)| + slack_m

for every point p (the distance to a point set moves by at most the sets' Hausdorff distance). The lower bound is
one of the signed distance outside the part, the upper one everywhere: ``TriangleMesh.distance_bounds_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import igl
import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

#: the least triangles a facet needs to be replaced (a quad is two: nothing to gain)
MIN_FACET_FACES = 3
#: faces whose normals differ by less than this are tried as one facet (a tube of up to 300 sides keeps its sides
#: apart; a sliver's normal from vertices rounded to 32-bit floats is off by some 1e-3 rad)
JOIN_ANGLE_RAD = 0.02
#: how far a facet's vertices may lie off its plane, and its outline off the edges kept (metres; the slack)
PLANE_TOLERANCE_M = 1e-4
#: the sine of the turn below which an outline vertex lies on a straight run
STRAIGHT_TURN = 1e-3
#: the proxy pays when it has at most this share of the mesh's triangles
MAX_PROXY_SHARE = 0.25


@dataclass(frozen=True, eq=False)
class PlanarProxy:
    """The proxy's triangles in ENU metres with an AABB tree, and the bound's slack."""

    vertices_enu_m: NDArray[np.float64]
    faces: NDArray[np.int64]
    slack_m: float
    _tree: igl.AABB = field(init=False, repr=False)

    def __post_init__(self) -> None:
        tree = igl.AABB()
        tree.init(self.vertices_enu_m, self.faces)
        object.__setattr__(self, "_tree", tree)

    def unsigned_distance_m(self, points_enu_m: NDArray[np.float64]) -> NDArray[np.float64]:
        p = np.ascontiguousarray(points_enu_m, dtype=np.float64).reshape(-1, 3)
        if len(p) == 0:
            return np.zeros(0)
        d2, _, _ = self._tree.squared_distance(self.vertices_enu_m, self.faces, p)
        d: NDArray[np.float64] = np.sqrt(np.maximum(d2, 0.0))
        return d


def _cross2(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The z component of the cross products of 2-D vectors (..., 2)."""
    z: NDArray[np.float64] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return z


def _edge_keys(faces: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.intp], NDArray[np.intp]]:
    """(half-edges (3F, 2) in winding order, each one's undirected edge (3F,), each edge's count of faces)."""
    half = faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    key = half.min(axis=1) * (int(faces.max()) + 1) + half.max(axis=1)
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    return half, inverse.reshape(-1), counts


def planar_facets(
    vertices: NDArray[np.float64], faces: NDArray[np.int64], normals: NDArray[np.float64]
) -> tuple[int, NDArray[np.intp]]:
    """(count, label (F,)): the faces grouped by edge adjacency across edges of two faces whose normals are within
    ``JOIN_ANGLE_RAD`` (loose enough for the rounding of a sliver's normal; whether a group is flat is measured
    after, ``_convex_outline``); an edge of more than two faces joins none."""
    face_of = np.repeat(np.arange(len(faces)), 3)
    _, inverse, counts = _edge_keys(faces)
    order = np.argsort(inverse, kind="stable")
    shared = counts[inverse[order]] == 2
    pairs = order[shared].reshape(-1, 2)
    a, b = face_of[pairs[:, 0]], face_of[pairs[:, 1]]
    same = np.einsum("ij,ij->i", normals[a], normals[b]) > np.cos(JOIN_ANGLE_RAD)
    graph = coo_matrix((np.ones(int(same.sum())), (a[same], b[same])), shape=(len(faces), len(faces)))
    count, label = connected_components(graph, directed=False)
    return int(count), np.asarray(label, dtype=np.intp)


def _convex_outline(
    vertices: NDArray[np.float64], faces: NDArray[np.int64]
) -> tuple[NDArray[np.float64], float] | None:
    """The facet (its faces) as the corners of its outline in fan order and the slack it adds (its vertices' largest
    distance off its plane plus the outline's from the corners kept), or None when it is not a flat disc whose
    outline, its straight runs taken as one edge, is convex."""
    used, local = np.unique(faces, return_inverse=True)
    local = local.reshape(-1, 3)
    half, inverse, counts = _edge_keys(local)
    if len(used) - len(counts) + len(faces) != 1 or counts.max() > 2:  # Euler characteristic of a disc
        return None
    boundary = half[counts[inverse] == 1]
    successor = np.full(len(used), -1)
    successor[boundary[:, 0]] = boundary[:, 1]
    loop = [int(boundary[0, 0])]
    for _ in range(len(boundary) - 1):
        loop.append(int(successor[loop[-1]]))
    if successor[loop[-1]] != loop[0] or len(set(loop)) != len(boundary):  # one boundary loop
        return None
    pts = vertices[used]
    tri = pts[local]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal = cross.sum(axis=0)
    normal /= np.linalg.norm(normal)
    centre = pts.mean(axis=0)
    off_plane = float(np.abs((pts - centre) @ normal).max())
    if off_plane > PLANE_TOLERANCE_M or (cross @ normal <= 0).any():  # not flat, or folded over itself
        return None
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    ring = (pts[loop] - centre) @ np.column_stack([u, w])  # (L, 2), counter-clockwise about the normal
    ahead, behind = np.roll(ring, -1, axis=0) - ring, ring - np.roll(ring, 1, axis=0)
    turn = _cross2(behind, ahead) / (np.linalg.norm(behind, axis=1) * np.linalg.norm(ahead, axis=1))
    corner = np.flatnonzero(np.abs(turn) > STRAIGHT_TURN)
    if len(corner) < 3 or (turn[corner] <= 0).any():  # not convex
        return None
    # every outline vertex's distance to the edge between the corners it lies between
    seg = np.searchsorted(corner, np.arange(len(ring)), side="right") - 1
    start, end = ring[corner[seg]], ring[corner[(seg + 1) % len(corner)]]
    edge = end - start
    off_edge = np.abs(_cross2(edge, ring - start)) / np.linalg.norm(edge, axis=1)
    slack = off_plane + float(off_edge.max())
    if slack > PLANE_TOLERANCE_M:
        return None
    kept = ring[corner]
    area = 0.5 * float(_cross2(kept, np.roll(kept, -1, axis=0)).sum())
    perimeter = float(np.linalg.norm(np.roll(kept, -1, axis=0) - kept, axis=1).sum())
    if abs(area - 0.5 * float((cross @ normal).sum())) > perimeter * slack + 1e-9 * area:  # the faces overlap
        return None
    lifted: NDArray[np.float64] = centre + kept[:, :1] * u + kept[:, 1:] * w
    return lifted, slack


def planar_proxy(
    vertices: NDArray[np.float64], faces: NDArray[np.int64], normals: NDArray[np.float64]
) -> PlanarProxy | None:
    """The mesh's proxy (its planar facets as their hulls' fans), or None when it would keep more than
    ``MAX_PROXY_SHARE`` of the triangles."""
    count, label = planar_facets(vertices, faces, normals)
    sizes = np.bincount(label, minlength=count)
    order = np.argsort(label, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)])
    kept: list[NDArray[np.int64]] = []
    new_vertices: list[NDArray[np.float64]] = [vertices]
    new_faces: list[NDArray[np.int64]] = []
    next_vertex, slack = len(vertices), 0.0
    for k in np.flatnonzero(sizes >= MIN_FACET_FACES):
        members = order[starts[k] : starts[k + 1]]
        fan = _convex_outline(vertices, faces[members])
        if fan is None:
            kept.append(members)
            continue
        corners, facet_slack = fan
        n = len(corners)
        new_vertices.append(corners)
        new_faces.append(next_vertex + np.column_stack([np.zeros(n - 2, int), np.arange(1, n - 1), np.arange(2, n)]))
        next_vertex += n
        slack = max(slack, facet_slack)
    kept.append(np.flatnonzero(sizes[label] < MIN_FACET_FACES))
    all_faces = np.vstack([faces[np.concatenate(kept)], *new_faces]).astype(np.int64)
    if len(all_faces) > MAX_PROXY_SHARE * len(faces):
        return None
    used, compact = np.unique(all_faces, return_inverse=True)
    return PlanarProxy(
        np.ascontiguousarray(np.vstack(new_vertices)[used]),
        np.ascontiguousarray(compact.reshape(-1, 3), dtype=np.int64),
        slack,
    )
