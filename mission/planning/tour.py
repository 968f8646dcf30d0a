"""The visit order on flight times: an asymmetric travelling salesman tour from the take-off point through every
viewpoint and back, on the matrix of the planner's own leg times, solved by OR-Tools' routing solver.

A leg's cost is the time to fly its path, the route's own A* on the voxel grid after line-of-sight pruning
(route.py), at the vehicle's limits: each straight piece at the speed limit, or slower where the climb or the
descent limit binds (so the same leg costs more down than up at 2.5 / 1.5 m/s), with one acceleration from rest
and one braking to rest per leg (``leg_time_s``). The minimum-snap time allocation is not the cost: its uniform
time scaling lets one tight corner stretch a whole leg (on the default crane R4 -> take-off point 197 s, the same
path the other way 38 s), which would rank orders by the shape of their corners, not by their distances. The hover at each viewpoint (``planning.hold_s``) is the same for every order and
is left out; the planner has no turn cost (the heading turns during the legs).

Planning all N (N - 1) legs is most of the cost of a plan, so the matrix is filled lazily, as Lazy PRM (Bohlin and
Kavraki 2000) checks only the edges of its current best path: every entry starts at a lower bound (the
rest-to-rest time of the straight line at the limits, which no trajectory between the two points keeping the
limits beats), the tour is solved, the legs it uses are planned and their bounds replaced by their times, until
the tour uses planned legs only. Its cost is then exact, and every other tour costs at least its bound sum, so the
tour is as good on the full matrix as the solver's answer on the bounds. Where two stops are in sight of each other
(``route.in_sight``) the bound is the leg's time from the start: their leg is the straight line.

On the default crane 164 of the 342 legs are in sight; the lazy matrix plans 18 more (13 A* searches, the rest
their reversals) and finds the tour of the full matrix (103.32 s, the best of 1,000 random-restart 2-opt runs) in about a third of the full
matrix's time (``bench/plan.py``, ``tour``). The other ways to the matrix cost more here: one Dijkstra per stop over
the window that holds every stop (1.3 M cells) takes about three times as long as the 18 windowed A* searches from
that stop; a coarser grid's cells are inflated by half their larger diagonal, so it can close gaps the route's grid
passes through, and it would rank the orders on legs that are not the ones flown.

The solver (guided local search, Voudouris and Tsang 1999) stops after a fixed number of solutions, so the order
does not depend on the machine's speed; its time limit only caps a pathological case.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavshared.errors import MissionError
from mission.planning.minsnap import KinematicLimits
from mission.planning.route import Leg, entry_cells, in_sight, optimise_order, plan_leg, reversed_leg, straight_leg
from mission.planning.scene import CraneScene
from mission.planning.voxel import VoxelMap

#: the solver's stop: solutions found by its local search (deterministic; 100 found the best of 1,000 random-restart
#: 2-opt runs on both cranes' full matrices in 22-32 ms), and a wall-time cap
SOLUTION_LIMIT = 100
TIME_LIMIT_S = 2.0
#: the rounds of the lazy loop: all but the solver's plan at least one new leg, so a few times N (N - 1) rounds fill
#: the whole matrix
MAX_ROUNDS = 1000


@dataclass(frozen=True)
class Tour:
    """A visit order and what it costs on the leg-time matrix, beside the straight-line baseline's."""

    order: NDArray[np.intp]  # viewpoint indices (0-based) in visit order
    cost_s: float  # flight time of its legs, take-off point to take-off point, hovers left out
    baseline_order: NDArray[np.intp]  # nearest neighbour + 2-opt on straight-line lengths (route.optimise_order)
    baseline_cost_s: float  # the same order's flight time on the same matrix
    legs_planned: int  # legs planned with A* for the matrix, of the N (N - 1) between the N stops
    legs_in_sight: int  # legs straight from the start, their ends in sight of each other (``route.in_sight``)
    rounds: int  # solves of the lazy loop: 2-opt rounds and the routing solver's


def rest_to_rest_s(distance_m: NDArray[np.float64], speed_m_s: float, accel_m_s2: float) -> NDArray[np.float64]:
    """Shortest time over ``distance_m`` from rest to rest at most ``speed_m_s`` and ``accel_m_s2``:
    bang-coast-bang, d/v + v/a, or 2 sqrt(d/a) when the speed limit is not reached (d < v^2/a)."""
    d = np.asarray(distance_m, dtype=float)
    t: NDArray[np.float64] = np.where(
        d >= speed_m_s**2 / accel_m_s2, d / speed_m_s + speed_m_s / accel_m_s2, 2.0 * np.sqrt(d / accel_m_s2)
    )
    return t


def cruise_time_s(
    delta_m: NDArray[np.float64], speed_m_s: float, climb_m_s: float, descent_m_s: float
) -> NDArray[np.float64]:
    """Time (...) of straight pieces ``delta_m`` (..., 3) at the limits: the slowest of the 3D distance at the speed
    limit and the height change at the climb (up) or the descent (down) limit. Positively homogeneous and convex in
    the displacement, so the time of a path is at least the time of the straight line between its ends."""
    d = np.asarray(delta_m, dtype=float)
    dz = d[..., 2]
    vertical = np.maximum(dz / climb_m_s, -dz / descent_m_s)
    t: NDArray[np.float64] = np.maximum(np.linalg.norm(d, axis=-1) / speed_m_s, vertical)
    return t


def leg_time_s(path_enu_m: NDArray[np.float64], speed_m_s: float, accel_m_s2: float, limits: KinematicLimits) -> float:
    """Flight time of a polyline at the limits: its cruise time, flown as the rest-to-rest profile of the distance
    that takes as long at the speed limit (the one acceleration from rest and braking to rest)."""
    cruise = cruise_time_s(np.diff(path_enu_m, axis=0), speed_m_s, *_vertical_speeds(speed_m_s, limits)).sum()
    return float(rest_to_rest_s(np.array(cruise * speed_m_s), speed_m_s, accel_m_s2))


def lower_bounds_s(
    points_enu_m: NDArray[np.float64], speed_m_s: float, accel_m_s2: float, limits: KinematicLimits
) -> NDArray[np.float64]:
    """(N, N) lower bound of ``leg_time_s`` between every pair of points: the straight line's (module docstring)."""
    p = np.asarray(points_enu_m, dtype=float)
    cruise = cruise_time_s(p[None, :, :] - p[:, None, :], speed_m_s, *_vertical_speeds(speed_m_s, limits))
    return rest_to_rest_s(cruise * speed_m_s, speed_m_s, accel_m_s2)


def _vertical_speeds(speed_m_s: float, limits: KinematicLimits) -> tuple[float, float]:
    return (limits.climb_m_s or speed_m_s, limits.descent_m_s or speed_m_s)


def tour_cost_s(cost_s: NDArray[np.float64], order: NDArray[np.intp]) -> float:
    """Cost of stop 0 -> ``order`` (stop indices) -> stop 0 on the matrix."""
    stops = np.concatenate([[0], np.asarray(order, dtype=np.intp), [0]])
    return float(cost_s[stops[:-1], stops[1:]].sum())


def solve_order(
    cost_s: NDArray[np.float64], solution_limit: int = SOLUTION_LIMIT, initial: NDArray[np.intp] | None = None
) -> NDArray[np.intp]:
    """The order of stops 1..N-1 of a tour from stop 0 back to stop 0 on an asymmetric matrix: OR-Tools' routing
    solver, guided local search from ``initial`` (an order of stops 1..N-1) or else from the cheapest-arc tour, on
    costs in whole milliseconds."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(cost_s)
    if n <= 2:
        return np.arange(1, n, dtype=np.intp)
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    cost_ms = np.rint(np.asarray(cost_s) * 1000.0).astype(np.int64).tolist()
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(cost_ms))
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.solution_limit = solution_limit
    params.time_limit.FromMilliseconds(int(TIME_LIMIT_S * 1000))
    if initial is None:
        solution = routing.SolveWithParameters(params)
    else:
        routing.CloseModelWithParameters(params)
        start = routing.ReadAssignmentFromRoutes([[int(i) for i in initial]], True)
        solution = routing.SolveFromAssignmentWithParameters(start, params)
    if solution is None:
        raise MissionError(f"tour: the routing solver found no tour of the {n - 1} viewpoints")
    order, index = [], solution.Value(routing.NextVar(routing.Start(0)))
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return np.array(order, dtype=np.intp)


def lazy_tour(
    lower_s: NDArray[np.float64],
    leg_time_s: Callable[[int, int], float],
    baseline: NDArray[np.intp],
    solve: Callable[[NDArray[np.float64], int, NDArray[np.intp] | None], NDArray[np.intp]] = solve_order,
    prefetch: Callable[[list[tuple[int, int]]], None] | None = None,
    exact: NDArray[np.bool_] | None = None,
) -> Tour:
    """The tour on a matrix whose entries are known as lower bounds ``lower_s`` and computed on demand by
    ``leg_time_s(i, j)`` (stop 0 is the take-off point; stops 1..N-1 the viewpoints), filled lazily (module
    docstring): 2-opt from ``baseline`` until its tour's legs are planned, then the routing solver from there, again
    until the solver's tour uses planned legs only. ``baseline``: also the stop order whose cost is reported;
    ``prefetch(pairs)``: told each round's legs before they are asked for one by one (``LegCosts.prefetch``);
    ``exact``: the entries of ``lower_s`` that are already the leg times (``LegCosts.in_sight``), never asked for."""
    cost = np.array(lower_s, dtype=float)
    given = np.eye(len(cost), dtype=bool) | (False if exact is None else np.asarray(exact, dtype=bool))
    known = given.copy()

    def fill(order: NDArray[np.intp]) -> int:
        stops = np.concatenate([[0], order, [0]])
        todo = [(int(i), int(j)) for i, j in zip(stops[:-1], stops[1:]) if not known[i, j]]
        if prefetch is not None and todo:
            prefetch(todo)
        for i, j in todo:
            cost[i, j], known[i, j] = leg_time_s(i, j), True
        return len(todo)

    order, rounds = np.asarray(baseline, dtype=np.intp), 0
    fill(order)
    while rounds < MAX_ROUNDS:
        order, rounds = two_opt(cost, order), rounds + 1
        if fill(order):  # 2-opt's tour used legs not yet planned: again on the matrix with them
            continue
        order, rounds = solve(cost, SOLUTION_LIMIT, order), rounds + 1
        if not fill(order):  # the solver's tour is exact too: done
            break
    return Tour(
        order=order - 1,
        cost_s=tour_cost_s(cost, order),
        baseline_order=np.asarray(baseline, dtype=np.intp) - 1,
        baseline_cost_s=tour_cost_s(cost, baseline),
        legs_planned=int((known & ~given).sum()),
        legs_in_sight=int(given.sum() - len(cost)),
        rounds=rounds,
    )


def two_opt(cost_s: NDArray[np.float64], order: NDArray[np.intp]) -> NDArray[np.intp]:
    """Best-improvement 2-opt of stop 0 -> ``order`` -> stop 0 on an asymmetric matrix, to a local optimum.

    Reversing positions a..b of the closed tour changes its two end arcs and flips the direction of the arcs
    inside; with prefix sums of the forward and backward arc costs every (a, b) move is priced at once."""
    tour = np.concatenate([[0], np.asarray(order, dtype=np.intp), [0]])
    n = len(tour)
    a, b = np.triu_indices(n - 1, 1)  # reverse tour[a..b], 1 <= a < b <= n - 2
    keep = (a >= 1) & (b <= n - 2)
    a, b = a[keep], b[keep]
    while len(a):
        fwd = np.concatenate([[0.0], np.cumsum(cost_s[tour[:-1], tour[1:]])])  # fwd[k]: arcs before position k
        back = np.concatenate([[0.0], np.cumsum(cost_s[tour[1:], tour[:-1]])])
        inside = (back[b] - back[a]) - (fwd[b] - fwd[a])
        delta = (
            cost_s[tour[a - 1], tour[b]]
            + cost_s[tour[a], tour[b + 1]]
            - cost_s[tour[a - 1], tour[a]]
            - cost_s[tour[b], tour[b + 1]]
            + inside
        )
        k = int(np.argmin(delta))
        if delta[k] >= -1e-9:
            break
        tour[a[k] : b[k] + 1] = tour[a[k] : b[k] + 1][::-1]
    return tour[1:-1]


def best_of_random_two_opt(cost_s: NDArray[np.float64], restarts: int, seed: int = 0) -> tuple[float, NDArray[np.intp]]:
    """The cheapest of ``restarts`` 2-opt local optima from random orders (the comparison of issue 26's target)."""
    rng = np.random.default_rng(seed)
    best_cost, best = np.inf, np.arange(1, len(cost_s), dtype=np.intp)
    for _ in range(restarts):
        order = two_opt(cost_s, rng.permutation(np.arange(1, len(cost_s), dtype=np.intp)))
        c = tour_cost_s(cost_s, order)
        if c < best_cost:
            best_cost, best = c, order
    return best_cost, best


#: threads that plan one round's legs at once: A* (tcod's path_compute) and the line-of-sight pruning's numpy
#: release the GIL, so two cores plan a round's legs in about half the time
LEG_THREADS = min(2, len(os.sched_getaffinity(0)))


class LegCosts:
    """``cost_s(i, j)``: the leg time from stop i to stop j, its leg planned on first use into ``legs`` (by (start
    name, end name)). A* runs from the lower stop index to the higher; the other way round is that path reversed
    (``reversed_leg``), so an entry does not depend on which direction is asked for first. ``prefetch(pairs)``
    plans the legs of ``pairs`` not planned yet in ``LEG_THREADS`` threads; each leg is the same as planned alone."""

    def __init__(
        self,
        vmap: VoxelMap,
        scene: CraneScene,
        stops_enu_m: NDArray[np.float64],
        names: list[str],
        margins_m: tuple[float, float],
        speed_m_s: float,
        accel_m_s2: float,
        vertical: KinematicLimits,
    ) -> None:
        self.vmap, self.scene, self.names, self.margins_m = vmap, scene, names, margins_m
        self.stops = np.asarray(stops_enu_m, dtype=float)
        self.speed_m_s, self.accel_m_s2, self.vertical = speed_m_s, accel_m_s2, vertical
        self._cells: dict[int, NDArray[np.intp]] = {}  # each stop's entry cell, found for its first A* leg
        self.legs: dict[tuple[str, str], Leg] = {}
        # (N, N): the stops in sight of each other, their legs straight (``route.in_sight``), their times the bounds'
        i, j = np.triu_indices(len(self.stops), 1)
        self.in_sight = np.zeros((len(self.stops),) * 2, dtype=bool)
        self.in_sight[i, j] = in_sight(scene, self.stops[i], self.stops[j], margins_m[1])
        self.in_sight |= self.in_sight.T

    def _entry_cells(self, stops: Iterable[int]) -> list[NDArray[np.intp]]:
        new = sorted(set(stops) - set(self._cells))
        if new:
            found = entry_cells(self.vmap, self.scene, self.stops[new], [self.names[k] for k in new], self.margins_m[0])
            self._cells.update(zip(new, found))
        return [self._cells[k] for k in stops]

    def _forward(self, i: int, j: int) -> Leg:
        """The leg from stop i to stop j > i, planned with A*."""
        key = (self.names[i], self.names[j])
        ends = (self.stops[i], self.stops[j])
        cells = self._entry_cells((i, j))
        return plan_leg(self.vmap, self.scene, ends, (cells[0], cells[1]), key, *self.margins_m)

    def leg(self, i: int, j: int) -> Leg:
        key = (self.names[i], self.names[j])
        if key not in self.legs:
            if self.in_sight[i, j]:
                self.legs[key] = straight_leg(key, self.stops[i], self.stops[j])
            elif i < j:
                self.legs[key] = self._forward(i, j)
            else:
                self.legs[key] = reversed_leg(self.leg(j, i), self.scene, *self.margins_m)
        return self.legs[key]

    def prefetch(self, pairs: Iterable[tuple[int, int]]) -> None:
        forward = sorted({(min(i, j), max(i, j)) for i, j in pairs if not self.in_sight[i, j]})
        todo = [(i, j) for i, j in forward if (self.names[i], self.names[j]) not in self.legs]
        if len(todo) < 2 or LEG_THREADS < 2:
            return
        self._entry_cells([k for pair in todo for k in pair])  # before the threads: each cell found once
        with ThreadPoolExecutor(LEG_THREADS) as pool:
            planned = list(pool.map(lambda p: self._forward(*p), todo))
        for (i, j), leg in zip(todo, planned):
            self.legs[(self.names[i], self.names[j])] = leg

    def __call__(self, i: int, j: int) -> float:
        return leg_time_s(self.leg(i, j).pruned_enu_m, self.speed_m_s, self.accel_m_s2, self.vertical)


def tour_on_flight_times(costs: LegCosts) -> Tour:
    """The tour of ``costs``'s stops (0: the take-off point, then the viewpoints) on the planner's leg times; the legs
    planned for it stay in ``costs.legs`` (by (start name, end name)) for the route to reuse."""
    stops = costs.stops
    baseline = optimise_order(stops[0], stops[1:]) + 1
    lower = lower_bounds_s(stops, costs.speed_m_s, costs.accel_m_s2, costs.vertical)
    tour = lazy_tour(lower, costs, baseline, prefetch=costs.prefetch, exact=costs.in_sight)
    visits = [0, *(tour.order + 1).tolist(), 0]
    for i, j in zip(visits[:-1], visits[1:]):  # its straight legs too, never asked for by the lazy loop
        costs.leg(i, j)
    return tour
