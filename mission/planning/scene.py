"""The crane as solids in the planning frame (ENU) and its exact signed distance field.

The signed distance (positive outside, negative inside) is exact outside each box and cylinder and 1-Lipschitz,
which is what makes the clearance checks in ``route``, ``correction``, ``corridor`` and ``metrics`` rigorous:
if every sample of a curve, spaced at most ``h`` apart, is at distance >= m + h/2, the whole curve is at >= m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from mission.config import BoxSolid, CraneConfig, CylinderSolid, MeshSolid, PointCloudSolid
from mission.crane_frame import crane_to_enu_rotation
from mission.planning.surfaces import surface_parts, surface_union

if TYPE_CHECKING:
    from mission.planning.surfaces import SurfacePart

#: points per block of ``signed_distance``: its (block, 3, solids) temporaries stay in the CPU's cache (65,536 ran
#: 1.5-3 times slower on a plan's 20,000 trajectory samples)
_CHUNK = 4096


def _box_axes(yaw_deg: float, pitch_deg: float) -> NDArray[np.float64]:
    """Columns are the box's own x, y, z axes in the crane frame: x elevated by pitch after yaw about z."""
    y, p = np.radians(yaw_deg), np.radians(pitch_deg)
    x_axis = np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), np.sin(p)])
    y_axis = np.array([-np.sin(y), np.cos(y), 0.0])
    return np.column_stack([x_axis, y_axis, np.cross(x_axis, y_axis)])


@dataclass(frozen=True)
class CraneScene:
    """Boxes and cylinders of the crane in ENU metres, as arrays for vectorised distance queries, then the parts of
    meshes and scans (``mission/planning/surfaces``); solid indices run over boxes, cylinders, surfaces."""

    names: tuple[str, ...]
    box_center_enu_m: NDArray[np.float64]  # (B, 3)
    box_axes_enu: NDArray[np.float64]  # (B, 3, 3), columns are the box axes
    box_half_m: NDArray[np.float64]  # (B, 3)
    cyl_start_enu_m: NDArray[np.float64]  # (C, 3)
    cyl_axis_enu: NDArray[np.float64]  # (C, 3) unit
    cyl_length_m: NDArray[np.float64]  # (C,)
    cyl_radius_m: NDArray[np.float64]  # (C,)
    surfaces: tuple[SurfacePart, ...] = ()

    @classmethod
    def from_config(cls, config: CraneConfig) -> CraneScene:
        rot = crane_to_enu_rotation(config.site.heading_deg)
        boxes = [s for s in config.solids if isinstance(s, BoxSolid)]
        cyls = [s for s in config.solids if isinstance(s, CylinderSolid)]
        b_center = np.array([rot @ np.array(b.center_m) for b in boxes]).reshape(-1, 3)
        b_axes = np.array([rot @ _box_axes(b.yaw_deg, b.pitch_deg) for b in boxes]).reshape(-1, 3, 3)
        b_half = np.array([np.array(b.size_m) / 2 for b in boxes]).reshape(-1, 3)
        c0 = np.array([rot @ np.array(c.start_m) for c in cyls]).reshape(-1, 3)
        c1 = np.array([rot @ np.array(c.end_m) for c in cyls]).reshape(-1, 3)
        length = np.linalg.norm(c1 - c0, axis=1)
        surfaces = tuple(
            part
            for s in config.solids
            if isinstance(s, MeshSolid | PointCloudSolid)
            for part in surface_parts(s, config.site.heading_deg)
        )
        return cls(
            names=tuple(s.name for s in boxes) + tuple(s.name for s in cyls) + tuple(p.name for p in surfaces),
            box_center_enu_m=b_center,
            box_axes_enu=b_axes,
            box_half_m=b_half,
            cyl_start_enu_m=c0,
            cyl_axis_enu=(c1 - c0) / length[:, None] if len(cyls) else c0,
            cyl_length_m=length,
            cyl_radius_m=np.array([c.radius_m for c in cyls]),
            surfaces=surfaces,
        )

    def bounds_enu_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis-aligned bounding box (lower, upper) of all solids."""
        lo, hi = self.solid_bounds_enu_m()
        return lo.min(axis=0), hi.max(axis=0)

    @property
    def num_boxes(self) -> int:
        return len(self.box_half_m)

    @property
    def num_primitives(self) -> int:
        """Boxes and cylinders: the solids before the surfaces in every per-solid array."""
        return len(self.box_half_m) + len(self.cyl_radius_m)

    def solid_bounds_enu_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis-aligned bounds (lower (S, 3), upper (S, 3)) of each solid: boxes, cylinders, surfaces."""
        box_extent = np.einsum("bij,bj->bi", np.abs(self.box_axes_enu), self.box_half_m)
        ends = np.stack([self.cyl_start_enu_m, self.cyl_start_enu_m + self.cyl_axis_enu * self.cyl_length_m[:, None]])
        # a disc of radius r perpendicular to unit axis a extends r*sqrt(1 - a_i^2) along axis i
        cyl_extent = self.cyl_radius_m[:, None] * np.sqrt(np.clip(1 - self.cyl_axis_enu**2, 0, 1))
        surf_lo = np.array([p.lower_enu_m for p in self.surfaces]).reshape(-1, 3)
        surf_hi = np.array([p.upper_enu_m for p in self.surfaces]).reshape(-1, 3)
        lo = np.concatenate([self.box_center_enu_m - box_extent, ends.min(axis=0) - cyl_extent, surf_lo])
        hi = np.concatenate([self.box_center_enu_m + box_extent, ends.max(axis=0) + cyl_extent, surf_hi])
        return lo, hi

    def per_solid_distance(
        self, points_enu_m: NDArray[np.float64], solids: slice | NDArray[np.intp] = slice(None)
    ) -> NDArray[np.float64]:
        """Signed distance (M, S) from each point to each selected solid (indices over boxes, cylinders, surfaces;
        the columns in that order)."""
        p = np.asarray(points_enu_m, dtype=float).reshape(-1, 3)
        sel = np.arange(self.num_primitives + len(self.surfaces))[solids]
        b = sel[sel < self.num_boxes]
        c = sel[(sel >= self.num_boxes) & (sel < self.num_primitives)] - self.num_boxes
        surf = [self.surfaces[i - self.num_primitives].distance_m(p) for i in np.sort(sel[sel >= self.num_primitives])]
        # boxes: local coordinates of every box from one matrix product, laid out (M, 3, B) so that each operation
        # below runs over contiguous (M, B) planes
        axes = self.box_axes_enu[b]  # (B, 3, 3), columns are the box axes
        rot = axes.transpose(1, 2, 0).reshape(3, -1)  # (3, 3B), column k * B + b: axis k of box b
        shift = np.einsum("bj,bjk->kb", self.box_center_enu_m[b], axes).reshape(-1)
        q = np.abs((p @ rot - shift).reshape(len(p), 3, len(b))) - self.box_half_m[b].T[None]
        outside = np.maximum(q, 0.0)
        box = np.sqrt((outside * outside).sum(axis=1)) + np.minimum(q.max(axis=1, initial=-np.inf), 0.0)
        # finite cylinders with flat caps: axial coordinate t, radial vector by each axis's orthogonal projector
        axis = self.cyl_axis_enu[c]
        start = self.cyl_start_enu_m[c]
        t = p @ axis.T - np.einsum("cj,cj->c", start, axis)
        proj = np.eye(3)[None] - axis[:, :, None] * axis[:, None, :]  # (C, 3, 3), symmetric
        radial_vec = p @ proj.transpose(1, 2, 0).reshape(3, -1) - np.einsum("cj,cjk->kc", start, proj).reshape(-1)
        radial_vec = radial_vec.reshape(len(p), 3, len(c))
        radial = np.sqrt((radial_vec * radial_vec).sum(axis=1))
        half = self.cyl_length_m[c] / 2
        d_rad, d_cap = radial - self.cyl_radius_m[c], np.abs(t - half) - half
        cyl = np.hypot(np.maximum(d_rad, 0.0), np.maximum(d_cap, 0.0)) + np.minimum(np.maximum(d_rad, d_cap), 0.0)
        return np.concatenate([box, cyl, np.array(surf).reshape(len(surf), len(p)).T], axis=1)

    def signed_distance(self, points_enu_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Signed distance (M,) from each point to the crane (min over solids), positive outside."""
        return self.min_distance(points_enu_m)

    def min_distance(
        self, points_enu_m: NDArray[np.float64], solids: NDArray[np.intp] | None = None
    ) -> NDArray[np.float64]:
        """Signed distance (M,) from each point to the nearest of the selected solids (default all). All mesh parts
        together are queried as one union (``TriangleMesh.union``, exact outside the crane); a selection of parts
        queries each part only at the points its bounding box may bring nearer than the solids before it."""
        p = np.asarray(points_enu_m, dtype=float).reshape(-1, 3)
        sel = np.arange(self.num_primitives + len(self.surfaces)) if solids is None else np.asarray(solids)
        primitives = sel[sel < self.num_primitives]
        out = np.full(len(p), np.inf)
        if len(primitives):
            for i in range(0, len(p), _CHUNK):
                out[i : i + _CHUNK] = self.per_solid_distance(p[i : i + _CHUNK], primitives).min(axis=1)
        if solids is None or self.selects_all_surfaces(sel):
            for surface in surface_union(self.surfaces):
                out = np.minimum(out, surface.distance_m(p))
            return out
        return self.parts_distance(p, sel[sel >= self.num_primitives], out)

    def parts_distance(
        self, points_enu_m: NDArray[np.float64], solids: NDArray[np.intp], nearer_than_m: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Min of ``nearer_than_m`` and the signed distance to the given surface solids, each part alone (its own
        inside negative, overlaps included), queried only at the points its bounding box may bring nearer."""
        p = np.asarray(points_enu_m, dtype=float).reshape(-1, 3)
        out = np.array(nearer_than_m, dtype=float)
        for k in np.sort(solids):
            part = self.surfaces[k - self.num_primitives]
            near = np.flatnonzero(
                box_gap_m(part.lower_enu_m, part.upper_enu_m, p) < out
            )  # the box is a lower bound outside it
            if len(near):
                out[near] = np.minimum(out[near], part.distance_m(p[near]))
        return out

    def selects_all_surfaces(self, solids: NDArray[np.intp]) -> bool:
        """Whether the selection holds every mesh part and scan (then queried as one union)."""
        return bool(len(self.surfaces)) and bool(
            np.isin(np.arange(len(self.surfaces)) + self.num_primitives, solids).all()
        )

    def allowance_m(self, name: str) -> float:
        """How far inside a solid's distance field its true surface may lie: a scan's allowance, else 0."""
        k = self.names.index(name) - self.num_primitives
        return float(getattr(self.surfaces[k], "allowance_m", 0.0)) if k >= 0 else 0.0

    def nearest_solid(self, point_enu_m: NDArray[np.float64]) -> tuple[str, float]:
        """Name of the solid nearest to one point, and its signed distance."""
        d = self.per_solid_distance(np.asarray(point_enu_m)[None])[0]
        i = int(np.argmin(d))
        return self.names[i], float(d[i])


def box_gap_m(
    lower_enu_m: NDArray[np.float64], upper_enu_m: NDArray[np.float64], points_enu_m: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance (M,) from each point to the axis-aligned box, 0 inside: outside it, a lower bound of the distance to
    anything the box holds."""
    gap = np.maximum(np.maximum(lower_enu_m - points_enu_m, points_enu_m - upper_enu_m), 0.0)
    result: NDArray[np.float64] = np.linalg.norm(gap, axis=1)
    return result


def solids_near(scene: CraneScene, points_enu_m: NDArray[np.float64], distance_m: float) -> NDArray[np.intp]:
    """Indices of the solids whose bounding box comes within ``distance_m`` of the points' bounding box: every other
    solid is farther than ``distance_m`` from every point in that box (a solid lies inside its bounding box)."""
    pts = np.asarray(points_enu_m, dtype=float).reshape(-1, 3)
    lo, hi = scene.solid_bounds_enu_m()
    gap = np.maximum(np.maximum(lo - pts.max(axis=0), pts.min(axis=0) - hi), 0.0)
    near = np.linalg.norm(gap, axis=1) <= distance_m
    if near[scene.num_primitives :].any():  # all surface parts, queried as one union (``CraneScene.min_distance``)
        near[scene.num_primitives :] = True
    return np.flatnonzero(near)


def segment_clearance_lower_bound(
    scene: CraneScene,
    a_enu_m: NDArray[np.float64],
    b_enu_m: NDArray[np.float64],
    step_m: float = 0.1,
    solids: NDArray[np.intp] | None = None,
) -> NDArray[np.float64]:
    """Certified lower bound of the clearance of straight segments a->b (K, 3 each): min SDF over samples minus h/2.

    Uses the 1-Lipschitz property of the distance field; ``step_m`` bounds the sample spacing h. ``solids``: only
    these solids (indices as ``per_solid_distance``; default all).
    """
    a = np.atleast_2d(np.asarray(a_enu_m, dtype=float))
    b = np.atleast_2d(np.asarray(b_enu_m, dtype=float))
    length = np.linalg.norm(b - a, axis=1)
    n = np.maximum(1, np.ceil(length / step_m).astype(int))
    counts = n + 1
    seg = np.repeat(np.arange(len(a)), counts)
    # each segment's sample fractions 0, 1/n, ..., 1 without a loop: the position within its run over n
    first = np.cumsum(counts) - counts
    s = (np.arange(int(counts.sum())) - np.repeat(first, counts)) / np.repeat(n, counts)
    pts = a[seg] + s[:, None] * (b - a)[seg]
    mins = segment_minima(scene, pts, seg, len(a), None if solids is None else np.asarray(solids, dtype=np.intp))
    bound: NDArray[np.float64] = mins - (length / n) / 2
    return bound


def segment_minima(
    scene: CraneScene,
    points_enu_m: NDArray[np.float64],
    segment: NDArray[np.intp],
    count: int,
    solids: NDArray[np.intp] | None = None,
) -> NDArray[np.float64]:
    """Per segment (``count``), the least distance (``CraneScene.min_distance``) over its points (``segment`` gives
    each point's). Without surfaces, every point evaluated. With mesh parts, each point's cheap bounds first
    (``TriangleMesh.distance_bounds_m``): only the points whose lower bound is below the segment's least upper bound
    are evaluated exactly. The result is the exact minimum when the segment is outside the crane; a segment that
    enters a part has a point next to the crossing among those evaluated, so its minimum is at most that point's
    distance, within half a step of zero, as the certified bound needs."""
    p = np.asarray(points_enu_m, dtype=float).reshape(-1, 3)
    mins = np.full(count, np.inf)
    if not scene.surfaces:
        np.minimum.at(mins, segment, scene.min_distance(p, solids))
        return mins
    sel = np.arange(scene.num_primitives + len(scene.surfaces)) if solids is None else np.asarray(solids)
    primitives = sel[sel < scene.num_primitives]
    exact_primitives = (
        scene.per_solid_distance(p, primitives).min(axis=1) if len(primitives) else np.full(len(p), np.inf)
    )
    lower, upper = exact_primitives.copy(), exact_primitives.copy()
    everything = scene.selects_all_surfaces(sel) or solids is None
    for part in (
        surface_union(scene.surfaces)
        if everything
        else [scene.surfaces[k - scene.num_primitives] for k in sel[sel >= scene.num_primitives]]
    ):
        gap = box_gap_m(part.lower_enu_m, part.upper_enu_m, p)
        # outside the part's box, the distance to the box bounds the part's from below (inside it, nothing does)
        box_lower = np.where(gap > 0.0, gap, -np.inf)
        near = gap < upper
        lower[~near] = np.minimum(lower[~near], box_lower[~near])
        if near.any():
            lo, hi = part.distance_bounds_m(p[near])
            lower[near] = np.minimum(lower[near], np.maximum(lo, box_lower[near]))
            upper[near] = np.minimum(upper[near], hi)
    least_upper = np.full(count, np.inf)
    np.minimum.at(least_upper, segment, upper)
    candidates = np.flatnonzero(lower <= least_upper[segment])
    np.minimum.at(mins, segment[candidates], scene.min_distance(p[candidates], solids))
    return mins
