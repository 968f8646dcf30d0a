"""The crane rasterised into an occupancy grid (ENU), inflated by the safety margin.

A cell is blocked when its centre is closer to the structure than ``margin + voxel*sqrt(3)/2``: then every point
of a straight step between two free neighbouring centres (each point within voxel*sqrt(3)/2 of one of them) keeps
the full safety margin, so an A* path on the free cells is collision-free as a polyline, not just at its nodes.
Cells below the minimum altitude are blocked too (the ground).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mavshared.errors import ConfigError
from mission.planning.scene import CraneScene


@dataclass(frozen=True)
class VoxelMap:
    origin_enu_m: NDArray[np.float64]  # centre of cell (0, 0, 0)
    voxel_m: float
    free: NDArray[np.bool_]  # (nx, ny, nz) bool, True where the UAV centre may be
    inflation_m: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.free.shape

    def center(self, index: ArrayLike) -> NDArray[np.float64]:
        """ENU centre (..., 3) of cell indices (..., 3)."""
        centre: NDArray[np.float64] = self.origin_enu_m + np.asarray(index) * self.voxel_m
        return centre

    def index(self, point_enu_m: ArrayLike) -> NDArray[np.intp]:
        """Nearest cell index (..., 3) of ENU points, clipped to the grid."""
        idx = np.rint((np.asarray(point_enu_m) - self.origin_enu_m) / self.voxel_m).astype(np.intp)
        clipped: NDArray[np.intp] = np.clip(idx, 0, np.array(self.shape) - 1)
        return clipped

    def contains(self, point_enu_m: ArrayLike) -> bool:
        idx = np.rint((np.asarray(point_enu_m) - self.origin_enu_m) / self.voxel_m)
        return bool(np.all(idx >= 0) and np.all(idx < np.array(self.shape)))


#: the largest map built (cells; one byte each plus the distance evaluations near the solids): the default crane
#: at 0.5 m is ~0.5 M cells, a 120 m ship-to-shore crane at 0.25 m ~40 M
MAX_VOXELS = 1e8


#: the coarse lattice of ``_closer_than``: every this many cells along each axis (2: a third of the default
#: crane's and the STS crane's distance evaluations, the same map)
COARSE_CELLS = 2


def _lattice(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Along an axis of ``n`` points: the lattice (every ``COARSE_CELLS``-th point and the last) and each point's
    nearest lattice point, as an index into the lattice."""
    lattice = np.unique(np.append(np.arange(0, n, COARSE_CELLS), n - 1))
    i = np.arange(n)
    below = np.minimum(i // COARSE_CELLS, len(lattice) - 1)
    above = np.minimum(below + 1, len(lattice) - 1)
    rank: NDArray[np.intp] = np.where(i - lattice[below] <= lattice[above] - i, below, above)
    return lattice, rank


def _closer_than(
    scene: CraneScene, solid: int, axes_m: list[NDArray[np.float64]], distance_m: float
) -> NDArray[np.bool_]:
    """(nx, ny, nz): where solid ``solid``'s signed distance at the grid points ``axes_m`` is below ``distance_m``.

    The distance is evaluated on a lattice of every ``COARSE_CELLS``-th point (and the last) along each axis; the
    field is 1-Lipschitz, so a point whose nearest lattice point's distance is more than their separation from
    ``distance_m`` is decided by it, and only the others (a shell about the level set) are evaluated."""
    lattices, ranks = zip(*(_lattice(len(a)) for a in axes_m))
    gap = [np.abs(a - a[lattice[rank]]) for a, lattice, rank in zip(axes_m, lattices, ranks)]
    lattice_pts = np.stack(np.meshgrid(*[a[lattice] for a, lattice in zip(axes_m, lattices)], indexing="ij"), axis=-1)
    d_lattice = scene.per_solid_distance(lattice_pts.reshape(-1, 3), np.array([solid]))[:, 0]
    d_near = d_lattice.reshape(lattice_pts.shape[:3])[np.ix_(*ranks)]
    sep = np.sqrt(gap[0][:, None, None] ** 2 + gap[1][None, :, None] ** 2 + gap[2][None, None, :] ** 2)
    slack = 1e-9  # rounding of the distances and separations, far below any margin
    closer: NDArray[np.bool_] = d_near + sep < distance_m - slack
    unsure = ~closer & (d_near - sep < distance_m + slack)
    if np.any(unsure):
        i, j, k = np.nonzero(unsure)
        pts = np.column_stack([axes_m[0][i], axes_m[1][j], axes_m[2][k]])
        closer[i, j, k] = scene.per_solid_distance(pts, np.array([solid]))[:, 0] < distance_m
    return closer


def build_voxel_map(
    scene: CraneScene,
    voxel_m: float,
    safety_margin_m: float,
    min_altitude_m: float,
    include_points_enu_m: NDArray[np.float64],
    padding_m: float,
) -> VoxelMap:
    """Rasterise the scene over its bounds and the given points, padded; the ground (z=0) bounds the grid."""
    lo, hi = scene.bounds_enu_m()
    pts = np.asarray(include_points_enu_m).reshape(-1, 3)
    lo = np.minimum(lo, pts.min(axis=0)) - padding_m
    hi = np.maximum(hi, pts.max(axis=0)) + padding_m
    lo[2] = 0.0
    shape = np.ceil((hi - lo) / voxel_m).astype(int) + 1
    cells = float(np.prod(shape.astype(float)))
    if cells > MAX_VOXELS:
        raise ConfigError(
            f"planning.voxel_m: the voxel map would have {cells:.3g} cells ({shape[0]} x {shape[1]} x "
            f"{shape[2]} at {voxel_m:g} m, limit {MAX_VOXELS:.0e}): use a larger planning.voxel_m, "
            "a smaller planning.map_padding_m, or check the solids' coordinates"
        )
    axes = [lo[i] + voxel_m * np.arange(shape[i]) for i in range(3)]
    inflation = safety_margin_m + voxel_m * np.sqrt(3) / 2
    # distance only matters near each solid: evaluate each one in its own inflated bounding box
    free = np.ones(tuple(shape), dtype=bool)
    s_lo, s_hi = scene.solid_bounds_enu_m()
    for k in range(len(s_lo)):
        sel = [
            np.flatnonzero((a >= s_lo[k, i] - inflation) & (a <= s_hi[k, i] + inflation)) for i, a in enumerate(axes)
        ]
        if not all(len(s) for s in sel):
            continue
        if k >= scene.num_primitives:  # a mesh part or a scan: queried near its surface only
            from mission.planning.surfaces import MeshPart  # with the mesh libraries: only a crane with surfaces

            part = scene.surfaces[k - scene.num_primitives]
            # a part with cheap bounds (a planar proxy, surface samples): they decide where they can (``blocked_cells``)
            fine = isinstance(part, MeshPart) and part.mesh.has_cheap_bounds()
            bounds = part.mesh.distance_bounds_m if isinstance(part, MeshPart) and fine else None
            sub_origin = np.array([axes[i][sel[i][0]] for i in range(3)])
            shape = tuple(len(s) for s in sel)
            blocked = blocked_cells(part.distance_m, sub_origin, voxel_m, shape, inflation, bounds_m=bounds)
        else:
            blocked = _closer_than(scene, k, [axes[i][sel[i]] for i in range(3)], inflation)
        free[np.ix_(sel[0], sel[1], sel[2])] &= ~blocked
    free[:, :, axes[2] < min_altitude_m] = False
    return VoxelMap(origin_enu_m=lo, voxel_m=voxel_m, free=free, inflation_m=inflation)


def blocked_cells(
    distance_m: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    origin_enu_m: NDArray[np.float64],
    voxel_m: float,
    shape: tuple[int, ...],
    inflation_m: float,
    block_cells: int = 16,
    bounds_m: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
) -> NDArray[np.bool_]:
    """Cells (shape) whose centre is closer than ``inflation_m`` to a surface, from a 1-Lipschitz distance
    evaluated coarse to fine: a block of cells whose centre is at distance d, with every cell centre within r of it,
    is all free when d - r >= inflation and all blocked when d + r < inflation; other blocks split in eight down to
    single cells. ``bounds_m`` (lower, upper: the upper one valid everywhere, the lower one a bound of the distance
    outside and of its magnitude everywhere) decides where it can, the exact distance only where it cannot: the
    upper bound a block all blocked anywhere, the lower one a block all free once it is known to lie outside. A
    block is known to lie on one side when no surface comes within a ball about its centre that holds its cells and
    a point whose side is known (an ancestor's centre evaluated exactly), then a block inside is all blocked. The
    result is the cell-by-cell one. For mesh parts and scans, whose queries cost with the triangles or points near
    them: queried near the surface only. Boxes and cylinders take ``_closer_than``'s
    one lattice level, whose vectorised evaluation costs less than this bookkeeping (STS crane: 0.09 s against
    0.20 s, the same map)."""
    blocked = np.zeros(shape, dtype=bool)
    dims = np.array(shape)
    lo = np.stack(np.meshgrid(*[np.arange(0, n, block_cells) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    size = np.minimum(block_cells, dims - lo)
    outside = np.zeros(len(lo), dtype=bool)
    # a point whose side of the surface is known (its exact distance's sign: 1 outside, -1 inside, 0 none yet)
    anchor, anchor_side = np.zeros((len(lo), 3)), np.zeros(len(lo))
    while len(lo):
        centre = origin_enu_m + (lo + (size - 1) / 2) * voxel_m
        radius = np.linalg.norm(size - 1, axis=1) * voxel_m / 2
        lower, upper = np.full(len(lo), -np.inf), np.full(len(lo), np.inf)
        if bounds_m is not None:
            cheap_lower, upper = bounds_m(centre)
            # no surface within a ball about the centre that holds every cell and the anchor: all on the anchor's side
            reach = np.maximum(radius, np.linalg.norm(centre - anchor, axis=1))
            same_side = (anchor_side != 0) & (cheap_lower > reach)
            outside |= same_side & (anchor_side > 0)
            inside = same_side & (anchor_side < 0)
            upper[inside] = np.minimum(upper[inside], -cheap_lower[inside])
            lower[outside] = cheap_lower[outside]
        # exact where the bounds cannot decide: the block neither all blocked nor all free by them
        undecided = ~((upper + radius < inflation_m) | (lower - radius >= inflation_m))
        unsure = undecided & (~outside | (size.max(axis=1) == 1) | (bounds_m is None))
        if unsure.any():
            lower[unsure] = upper[unsure] = distance_m(centre[unsure])
            anchor[unsure], anchor_side[unsure] = centre[unsure], np.sign(lower[unsure])
        full = upper + radius < inflation_m
        for a, n in zip(lo[full], size[full]):
            blocked[a[0] : a[0] + n[0], a[1] : a[1] + n[1], a[2] : a[2] + n[2]] = True
        split = (lower - radius < inflation_m) & ~full & (size.max(axis=1) > 1)
        # no surface within a block whose centre is farther than its radius from it: all of it outside
        child_outside = (outside | (lower > radius))[split]
        lo, size, anchor, anchor_side = lo[split], size[split], anchor[split], anchor_side[split]
        # halve every dimension longer than one cell: up to eight children per block
        first = (size + 1) // 2
        children: list[list[NDArray[np.float64]]] = [[], [], [], [], []]
        for corner in np.ndindex(2, 2, 2):
            c = np.array(corner)
            child_size = np.where(c == 0, np.where(size > 1, first, size), size - first)
            keep = (child_size > 0).all(axis=1)
            for kept, value in zip(children, (lo + c * first, child_size, child_outside, anchor, anchor_side)):
                kept.append(value[keep])
        lo, size = np.concatenate(children[0]), np.concatenate(children[1])
        outside = np.concatenate(children[2])
        anchor, anchor_side = np.concatenate(children[3]), np.concatenate(children[4])
    return blocked
