"""Battery sorties: a plan whose trajectory does not fit its battery (``vehicle.battery``, the reserve kept) is
split into sorties, each taking off from and landing at the take-off point, the fewest that fit and then the
shortest in total.

The split is a capacitated vehicle routing problem on the tour's own leg matrix (tour.py: A* flight times, filled
lazily from straight-line lower bounds): one vehicle per sortie from the depot (the take-off point) and back, an
energy dimension whose capacity is what a sortie may spend after its take-off and landing, a fixed cost per vehicle
larger than any tour, so that the count comes first and the flight time second, solved by OR-Tools' routing solver
with K = the lower bound vehicles (or one per viewpoint, if the solver finds no split with K). A leg's energy on the
matrix is its time at hover power, its climb (m g dz / eta) and the hover at the viewpoint it ends at, scaled so
that the single tour's matrix energy equals its trajectory's (the minimum-snap legs are slower than the matrix's
rest-to-rest times).

Each sortie is then planned as a plan of its own (its viewpoints in the solver's order, pipeline.plan_mission) and
its energy measured on its own minimum-snap trajectory; if one takes more than the battery gives, the capacity is
shrunk by that excess and the split solved again.

The lower bound: the sorties together fly at least the single tour's energy (their joined tours are a tour
through every viewpoint, and the single tour is the best the solver found), so no fewer than ceil(single tour's
energy / one sortie's energy) of them carry it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavshared.errors import MissionError
from mission.config import TAKEOFF_NAME, CraneConfig
from mission.planning.energy import G_M_S2, SortieSplit, takeoff_landing_energy_j
from mission.planning.minsnap import vertical_limits
from mission.planning.pipeline import Plan, plan_mission
from mission.planning.scene import CraneScene
from mission.planning.tour import LegCosts, leg_time_s, lower_bounds_s
from mission.planning.voxel import build_voxel_map

#: the routing solver's stop per solve (solutions found; deterministic: 0.5-1.2 s a solve on the 60-point crane on a
#: loaded machine) and its wall-time cap, which binds only where no split with K sorties exists
SOLUTION_LIMIT = 200
TIME_LIMIT_S = 10.0
#: rounds of the lazy matrix loop per split, and splits after a sortie's trajectory took more than the matrix said
MAX_ROUNDS = 200
MAX_ATTEMPTS = 5


def solve_sorties(
    cost_s: NDArray[np.float64],
    energy_j: NDArray[np.float64],
    capacity_j: float,
    vehicles: int,
    initial: list[list[int]] | None = None,
) -> list[list[int]] | None:
    """Routes (stop indices, stop 0 the depot left out) of at most ``vehicles`` sorties from stop 0 back to it
    visiting every other stop once, each route's ``energy_j`` (i -> j: the leg and what is spent at j) within
    ``capacity_j``: the fewest routes, then the least ``cost_s`` in total. None when the solver finds none."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(cost_s)
    manager = pywrapcp.RoutingIndexManager(n, vehicles, 0)
    routing = pywrapcp.RoutingModel(manager)
    cost_ms = np.rint(np.asarray(cost_s) * 1000.0).astype(np.int64)
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(cost_ms.tolist()))
    # a sortie costs more than any set of routes can save: the count first, the flight time second
    routing.SetFixedCostOfAllVehicles(int(cost_ms.max() + 1) * (n + vehicles + 1))
    energy = np.ceil(np.asarray(energy_j)).astype(np.int64)
    routing.AddDimension(routing.RegisterTransitMatrix(energy.tolist()), 0, int(capacity_j), True, "energy")
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.solution_limit = SOLUTION_LIMIT
    params.time_limit.FromMilliseconds(int(TIME_LIMIT_S * 1000))
    solution = None
    if initial is not None and len(initial) <= vehicles:
        routing.CloseModelWithParameters(params)
        start = routing.ReadAssignmentFromRoutes(initial + [[]] * (vehicles - len(initial)), True)
        if start is not None:
            solution = routing.SolveFromAssignmentWithParameters(start, params)
    if solution is None:
        solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    routes = []
    for v in range(vehicles):
        route, index = [], solution.Value(routing.NextVar(routing.Start(v)))
        while not routing.IsEnd(index):
            route.append(manager.IndexToNode(index))
            index = solution.Value(routing.NextVar(index))
        if route:
            routes.append(route)
    return routes


def route_energy_j(energy_j: NDArray[np.float64], route: list[int]) -> float:
    stops = [0, *route, 0]
    return float(sum(energy_j[i, j] for i, j in zip(stops[:-1], stops[1:])))


def lazy_sorties(
    lower_s: NDArray[np.float64],
    leg_s: Callable[[int, int], float],
    energy_of: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    capacity_j: float,
    min_vehicles: int,
    exact: NDArray[np.bool_] | None = None,
) -> tuple[list[list[int]], int]:
    """The split on a leg matrix known as lower bounds ``lower_s`` and computed on demand by ``leg_s(i, j)``, as
    tour.lazy_tour fills it: solved, the legs its routes use planned, again until they use planned legs only (so
    each route's energy is that of its planned legs). ``energy_of``: the energy matrix of a time matrix. K =
    ``min_vehicles`` vehicles, or where the solver finds no split with K, one per viewpoint (the fixed cost per
    sortie then brings the count down). ``exact``: the entries of ``lower_s`` that are the leg times already
    (``LegCosts.in_sight``). Returns the routes and the legs planned."""
    cost = np.array(lower_s, dtype=float)
    given = np.eye(len(cost), dtype=bool) | (False if exact is None else np.asarray(exact, dtype=bool))
    known = given.copy()
    n_stops = len(cost) - 1
    vehicles, routes = max(1, min_vehicles), None
    for _ in range(MAX_ROUNDS):
        found = solve_sorties(cost, energy_of(cost), capacity_j, vehicles, routes)
        if found is None:  # none with that many: as many as viewpoints, the fixed cost bringing the count down
            if vehicles >= n_stops:
                break
            vehicles = n_stops
            continue
        routes = found
        todo = {(i, j) for r in routes for i, j in zip([0, *r], [*r, 0]) if not known[i, j]}
        for i, j in sorted(todo):
            cost[i, j], known[i, j] = leg_s(i, j), True
        if not todo:
            return routes, int((known & ~given).sum())
    raise MissionError(f"sorties: the routing solver found no split of the {n_stops} viewpoints into sorties")


def plan_sorties(config: CraneConfig) -> Plan:
    """``plan_mission(config)``, and when its trajectory does not fit ``vehicle.battery`` (the reserve kept), its
    sorties (module docstring) on ``Plan.sorties``, each a plan of its own that fits, and why on ``Plan.split``."""
    plan = plan_mission(config)
    battery = config.vehicle.battery
    if battery is None or plan.energy is None or plan.energy.fits:
        return plan
    available = battery.sortie_energy_j
    power = battery.power
    veh, p = config.vehicle, config.planning
    overhead = takeoff_landing_energy_j(config.route.takeoff_altitude_m, veh.climb_m_s, veh.descent_m_s, power)
    stops = np.vstack([plan.start_enu_m] + [v.position_enu_m for v in plan.viewpoints])
    names = [TAKEOFF_NAME] + [v.name for v in plan.viewpoints]
    v_max, a_max = veh.max_speed_m_s, veh.max_acceleration_m_s2
    vertical = vertical_limits(veh.climb_m_s, veh.descent_m_s, veh.vertical_acceleration_m_s2)

    climb = np.maximum(stops[None, :, 2] - stops[:, None, 2], 0.0) * power.mass_kg * G_M_S2 / power.climb_efficiency
    hold = np.full(len(stops), plan.hold_s * power.hover_power_w)  # none when flown through
    hold[0] = 0.0

    def raw_energy(time_s: NDArray[np.float64]) -> NDArray[np.float64]:
        e: NDArray[np.float64] = np.asarray(time_s) * power.hover_power_w + climb + hold[None, :]
        return e

    # the single tour on the same estimate, against its trajectory's energy: the matrix's scale
    tour_s = np.array([leg_time_s(leg.pruned_enu_m, v_max, a_max, vertical) for leg in plan.legs])
    visits = list(range(len(stops)))
    tour_raw = float(np.sum(tour_s) * power.hover_power_w) + sum(
        climb[i, j] + hold[j] for i, j in zip(visits, visits[1:] + [0])
    )
    scale = plan.energy.flight_j / tour_raw
    lower_bound = math.ceil(plan.energy.needed_j / available)
    scene = CraneScene.from_config(plan.config)
    vmap = build_voxel_map(scene, p.voxel_m, p.safety_margin_m, p.min_altitude_m, stops, p.map_padding_m)
    margins = (p.safety_margin_m, p.safety_margin_m + np.sqrt(2) * p.corridor_half_width_m)
    leg_s = LegCosts(vmap, scene, stops, names, margins, v_max, a_max, vertical)
    lower = lower_bounds_s(stops, v_max, a_max, vertical)

    capacity = available - overhead
    out_and_back = scale * (raw_energy(lower)[0, :] + raw_energy(lower)[:, 0])
    legs_planned, sorties = 0, list[Plan]()
    for attempt in range(1, MAX_ATTEMPTS + 1):
        k = int(np.argmax(out_and_back))
        if out_and_back[k] > capacity:  # at least that, as measured against the matrix so far
            alone_j = overhead + out_and_back[k] * (available - overhead) / capacity
            raise MissionError(
                f"vehicle.battery: viewpoint {names[k]} alone takes about {alone_j / 3600:.1f} Wh there and back, "
                f"more than a sortie's {available / 3600:.1f} Wh (the reserve kept): a bigger battery, or a "
                "take-off point nearer to it",
                exit_code=2,
            )
        routes, legs_planned = lazy_sorties(
            lower, leg_s, lambda t: scale * raw_energy(t), capacity, max(lower_bound, len(sorties)), leg_s.in_sight
        )
        sorties = [_sortie_plan(plan.config, [names[i] for i in route]) for route in routes]
        needed = max(s.energy.needed_j for s in sorties if s.energy is not None)
        if needed <= available:
            plan.sorties = sorties
            plan.split = SortieSplit(plan.energy.needed_j, available, lower_bound, attempt, legs_planned)
            return plan
        capacity *= (available - overhead) / (needed - overhead) * 0.995  # the excess, off the next split's capacity
    raise MissionError(
        f"sorties: after {MAX_ATTEMPTS} splits a sortie still takes more than the battery's "
        f"{available / 3600:.1f} Wh (the reserve kept)"
    )


def _sortie_plan(config: CraneConfig, order: list[str]) -> Plan:
    """One sortie: the plan of ``order``'s viewpoints in that order, from the take-off point and back."""
    route = config.route.model_copy(update={"order": order, "optimise_order": False})
    return plan_mission(config.model_copy(update={"route": route}))


def select_sortie(plan: Plan, k: int | None, allow_all: bool = False) -> Plan:
    """The plan of ``--sortie K`` (1-based): sortie K of a split plan, or a plan of one sortie itself for K = 1;
    without K the plan itself, which a split plan is only where ``allow_all`` (its sorties each get their files).
    Anything else is a one-line error naming the sorties there are."""
    n = len(plan.sorties)
    if k is None:
        if n and not allow_all:
            raise MissionError(f"plan has {n} sorties: give --sortie 1..{n}", exit_code=2)
        return plan
    if not 1 <= k <= max(n, 1):
        there = f"{n} sorties: give --sortie 1..{n}" if n else "one sortie: --sortie 1, or none"
        raise MissionError(f"--sortie {k}: the plan has {there}", exit_code=2)
    return plan.sorties[k - 1] if n else plan


def flown_sorties(plan: Plan) -> list[Plan]:
    """The plans a crew flies: a split plan's sorties, or the plan itself."""
    return list(plan.sorties) or [plan]


def sortie_rows(plan: Plan) -> list[dict[str, Any]]:
    """One row per sortie flown (``flown_sorties``): its viewpoints in order, its duration and its energy against
    the battery, in Wh (what a crew reads on its chargers); the energy keys are None where the plan has no budget."""
    rows: list[dict[str, Any]] = []
    for k, s in enumerate(flown_sorties(plan)):
        e = s.energy
        left = None if e is None or e.left_j is None else round(e.left_j / 3600.0, 2)
        rows.append(
            {
                "sortie": k + 1,
                "viewpoints": [v.name for v in s.viewpoints],
                "duration_s": round(s.after.duration_s, 1),
                "energy_wh": None if e is None else round(e.needed_j / 3600.0, 2),
                "left_wh": left,
                "reserve_wh": None if e is None or e.reserve_j is None else round(e.reserve_j / 3600.0, 2),
                "fits": None if e is None else e.fits,
            }
        )
    return rows
