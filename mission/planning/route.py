"""Route: visit order, A* on the 26-connected voxel grid between consecutive stops, line-of-sight pruning.

Two stops that see each other with the shortcut margin are joined by their straight segment without a search: A*
and the pruning would give the same (the pruning jumps from each kept point to the furthest point in sight, and
the far stop is in sight of the near one). On the default crane 82 of the 171 pairs of stops are in sight.

A* runs in C (libtcod's pathfinder, python-tcod). Edge costs are the step lengths 1, sqrt(2), sqrt(3) scaled to
integers (1000, 1414, 1732); the heuristic is libtcod's octile distance on two axes plus ``318 * |d|`` on the
third, which never exceeds the cost of any of the 26 steps, so it is admissible and consistent and the path is
optimal for those costs. The search runs in a window around the two end points and widens to the whole map if
the window has no path.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import tcod.path
from numpy.typing import NDArray

from mavshared.errors import MissionError
from mission.planning.scene import CraneScene, segment_clearance_lower_bound, solids_near
from mission.planning.voxel import VoxelMap

STEP_COST = (0, 1000, 1414, 1732)  # by the number of axes a step moves along
HEURISTIC = dict(cardinal=1000, diagonal=1414, z=318)  # admissible: 318 <= 1732 - 1414 and <= 1414 - 1000
_EDGE_MAP = np.array(
    [[[STEP_COST[abs(i - 1) + abs(j - 1) + abs(k - 1)] for k in range(3)] for j in range(3)] for i in range(3)]
)
_WINDOW_PAD_CELLS = 24
# tcod's heuristic is weakest along its first axis: put the map's north axis there (the crane's left-right
# crossing; most travel is along the boom and in height). Any order is admissible.
_AXIS_ORDER = (1, 0, 2)


@dataclass(frozen=True)
class Leg:
    """One stop-to-stop piece of the route, ENU metres."""

    start_name: str
    end_name: str
    grid_path_enu_m: NDArray[np.float64]  # (K, 3): stop, free cell centres found by A*, stop (stops in sight: 2)
    pruned_enu_m: NDArray[np.float64]  # (P, 3): the same after line-of-sight pruning


def astar_cells(
    free: NDArray[np.bool_], start: tuple[int, int, int], goal: tuple[int, int, int]
) -> NDArray[np.intp] | None:
    """Shortest 26-connected path of cell indices (K, 3) from start to goal over ``free`` cells, or None."""
    order = np.array(_AXIS_ORDER)
    # a view, not a copy: the bool cells read as int8 costs (1 free, 0 blocked), axes permuted by strides
    grid = np.asarray(free, dtype=bool).view(np.int8).transpose(order)
    graph = tcod.path.CustomGraph(grid.shape)
    graph.add_edges(edge_map=_EDGE_MAP, cost=grid)
    graph.set_heuristic(**HEURISTIC)
    finder = tcod.path.Pathfinder(graph)
    finder.add_root(tuple(int(start[i]) for i in order))
    path = finder.path_to(tuple(int(goal[i]) for i in order))
    # an unreachable goal comes back as the goal alone
    if len(path) == 0 or tuple(path[0]) != tuple(int(start[i]) for i in order):
        return None
    return path[:, np.argsort(order)].astype(np.intp)


def path_cost(cells: NDArray[np.intp]) -> int:
    """Integer cost of a cell path with the A* step costs (for optimality checks)."""
    steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)
    return int(np.sum(np.take(STEP_COST, steps)))


def _entry_cell(
    vmap: VoxelMap, scene: CraneScene, point: NDArray[np.float64], margin_m: float, name: str
) -> NDArray[np.intp]:
    """The nearest free cell that can be reached from ``point`` in a straight, safe line."""
    if not vmap.contains(point):
        raise MissionError(f"route: {name} at {np.round(point, 2).tolist()} is outside the voxel map")
    base = vmap.index(point)
    for radius in (1, 2, 3):
        rng = np.arange(-radius, radius + 1)
        offsets = np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), axis=-1).reshape(-1, 3)
        cells = np.clip(base + offsets, 0, np.array(vmap.shape) - 1)
        cells = cells[vmap.free[cells[:, 0], cells[:, 1], cells[:, 2]]]
        if len(cells) == 0:
            continue
        centres = vmap.center(cells)
        order = np.argsort(np.linalg.norm(centres - point, axis=1))
        clear = segment_clearance_lower_bound(scene, np.repeat(point[None], len(order), 0), centres[order], 0.1)
        ok = np.flatnonzero(clear >= margin_m)
        if len(ok):
            cell: NDArray[np.intp] = cells[order[ok[0]]]
            return cell
    raise MissionError(f"route: {name} has no free voxel nearby (too close to the structure or the ground)")


def plan_leg_cells(
    vmap: VoxelMap, start_cell: NDArray[np.intp], goal_cell: NDArray[np.intp]
) -> NDArray[np.intp] | None:
    """A* in a window around both ends, widened to the whole map if the window has no path."""
    lo = np.maximum(np.minimum(start_cell, goal_cell) - _WINDOW_PAD_CELLS, 0)
    hi = np.minimum(np.maximum(start_cell, goal_cell) + _WINDOW_PAD_CELLS + 1, np.array(vmap.shape))
    window = vmap.free[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    cells = astar_cells(window, tuple(start_cell - lo), tuple(goal_cell - lo))
    if cells is not None:
        shifted: NDArray[np.intp] = cells + lo
        return shifted
    if np.all(lo == 0) and np.all(hi == np.array(vmap.shape)):
        return None
    return astar_cells(vmap.free, tuple(start_cell), tuple(goal_cell))


#: the sample spacing of the pruning's line checks (``segment_clearance_lower_bound``'s step)
PRUNE_STEP_M = 0.25


def in_sight(
    scene: CraneScene, a_enu_m: NDArray[np.float64], b_enu_m: NDArray[np.float64], shortcut_margin_m: float
) -> NDArray[np.bool_]:
    """Whether each segment a -> b (K, 3 each) keeps ``shortcut_margin_m`` by the pruning's own certified check,
    against every solid (a bound over fewer solids is no lower, so the pruning would keep the segment too)."""
    return segment_clearance_lower_bound(scene, a_enu_m, b_enu_m, PRUNE_STEP_M) >= shortcut_margin_m


def straight_leg(names: tuple[str, str], a_enu_m: NDArray[np.float64], b_enu_m: NDArray[np.float64]) -> Leg:
    """The leg between two stops in sight of each other (``in_sight``): their segment, no search."""
    ends = np.vstack([a_enu_m, b_enu_m]).astype(float)
    return Leg(names[0], names[1], ends, ends.copy())


def prune_line_of_sight(
    scene: CraneScene,
    points_enu_m: NDArray[np.float64],
    margin_m: float,
    shortcut_margin_m: float,
    step_m: float = PRUNE_STEP_M,
) -> NDArray[np.float64]:
    """Greedy string pulling: from each kept point jump to the furthest point visible with ``shortcut_margin_m``.

    The next point is always reachable (consecutive points of an A* path keep ``margin_m`` by construction of
    the inflated map), so pruning never makes the path less safe than the grid path.
    """
    pts = np.asarray(points_enu_m, dtype=float)
    # the bound is compared with the margins only: a solid farther than the larger margin plus one sample step from
    # the path's box cannot decide a comparison (the bound of the others is clipped to that reach, still a bound)
    reach_m = max(shortcut_margin_m, margin_m) + step_m
    near = solids_near(scene, pts, reach_m)
    kept = [0]
    i = 0
    while i < len(pts) - 1:
        nxt = _furthest_visible(scene, pts, i, near, (shortcut_margin_m, margin_m), reach_m, step_m)
        kept.append(nxt)
        i = nxt
    return pts[kept]


def _furthest_visible(
    scene: CraneScene,
    pts: NDArray[np.float64],
    i: int,
    solids: NDArray[np.intp],
    needs_m: tuple[float, float],
    reach_m: float,
    step_m: float,
    chunk: int = 16,
) -> int:
    """The furthest point after ``i + 1`` whose segment from ``pts[i]`` keeps ``needs_m[0]``, else the furthest that
    keeps ``needs_m[1]``, else ``i + 1``. Candidates are priced from the far end, ``chunk`` at a time: the first
    chunk with a point keeping ``needs_m[0]`` holds the answer, and the nearer ones need no pricing."""
    clear = np.full(len(pts), -np.inf)
    for hi in range(len(pts), i + 2, -chunk):
        cand = np.arange(max(hi - chunk, i + 2), hi)
        ends = np.repeat(pts[i][None], len(cand), 0)
        bound = segment_clearance_lower_bound(scene, ends, pts[cand], step_m, solids=solids)
        clear[cand] = np.minimum(bound, reach_m)
        if np.any(clear[cand] >= needs_m[0]):
            return int(cand[clear[cand] >= needs_m[0]].max())
    ok = np.flatnonzero(clear >= needs_m[1])  # no shortcut leaves room for the corridor: any that keeps the margin
    return int(ok.max()) if len(ok) else i + 1


def optimise_order(start_enu_m: NDArray[np.float64], stops_enu_m: NDArray[np.float64]) -> NDArray[np.intp]:
    """A short closed tour start -> all stops -> start: nearest neighbour, then 2-opt (Euclidean lengths)."""
    pts = np.vstack([start_enu_m[None], stops_enu_m])
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    tour = [0]
    left = set(range(1, len(pts)))
    while left:
        nxt = min(left, key=lambda j: dist[tour[-1], j])
        tour.append(nxt)
        left.remove(nxt)
    tour.append(0)
    improved = True
    while improved:
        improved = False
        for a in range(1, len(tour) - 2):
            for b in range(a + 1, len(tour) - 1):
                delta = (dist[tour[a - 1], tour[b]] + dist[tour[a], tour[b + 1]]) - (
                    dist[tour[a - 1], tour[a]] + dist[tour[b], tour[b + 1]]
                )
                if delta < -1e-9:
                    tour[a : b + 1] = tour[a : b + 1][::-1]
                    improved = True
    return np.array(tour[1:-1], dtype=np.intp) - 1


def entry_cells(
    vmap: VoxelMap, scene: CraneScene, stops_enu_m: NDArray[np.float64], stop_names: list[str], margin_m: float
) -> NDArray[np.intp]:
    """The free cell (S, 3) each stop enters the grid at (``_entry_cell``)."""
    return np.array([_entry_cell(vmap, scene, p, margin_m, n) for p, n in zip(stops_enu_m, stop_names)])


def plan_leg(
    vmap: VoxelMap,
    scene: CraneScene,
    ends_enu_m: tuple[NDArray[np.float64], NDArray[np.float64]],
    ends_cells: tuple[NDArray[np.intp], NDArray[np.intp]],
    names: tuple[str, str],
    margin_m: float,
    shortcut_margin_m: float,
) -> Leg:
    """A* from one stop to the next, then line-of-sight pruning; the straight segment where they are in sight."""
    if in_sight(scene, ends_enu_m[0][None], ends_enu_m[1][None], shortcut_margin_m)[0]:
        return straight_leg(names, *ends_enu_m)
    path = plan_leg_cells(vmap, ends_cells[0], ends_cells[1])
    if path is None:
        raise MissionError(f"route: no collision-free path from {names[0]} to {names[1]}")
    grid = np.vstack([ends_enu_m[0][None], vmap.center(path), ends_enu_m[1][None]])
    return Leg(names[0], names[1], grid, prune_line_of_sight(scene, grid, margin_m, shortcut_margin_m))


def reversed_leg(leg: Leg, scene: CraneScene, margin_m: float, shortcut_margin_m: float) -> Leg:
    """The leg flown the other way: the grid's step costs are symmetric, so the reversed A* path is a shortest path
    back; pruned again from its own start (the greedy pruning depends on the direction)."""
    grid = leg.grid_path_enu_m[::-1].copy()
    return Leg(leg.end_name, leg.start_name, grid, prune_line_of_sight(scene, grid, margin_m, shortcut_margin_m))


def plan_route(
    vmap: VoxelMap,
    scene: CraneScene,
    stops_enu_m: NDArray[np.float64],
    stop_names: list[str],
    margin_m: float,
    shortcut_margin_m: float,
    known: Mapping[tuple[str, str], Leg] | None = None,
) -> list[Leg]:
    """A* between each consecutive pair of stops, then line-of-sight pruning; one ``Leg`` per pair. ``known``: legs
    already planned (by the tour's cost matrix), by (start name, end name), used as they are."""
    stops = np.asarray(stops_enu_m, dtype=float)
    known = known or {}
    pairs = list(zip(stop_names[:-1], stop_names[1:]))
    if all(pair in known for pair in pairs):
        return [known[pair] for pair in pairs]
    cells = entry_cells(vmap, scene, stops, stop_names, margin_m)
    return [
        known[pair]
        if pair in known
        else plan_leg(
            vmap, scene, (stops[k], stops[k + 1]), (cells[k], cells[k + 1]), pair, margin_m, shortcut_margin_m
        )
        for k, pair in enumerate(pairs)
    ]
