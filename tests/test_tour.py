"""The visit order on flight times (mission/planning/tour.py): the cost model and its lower bounds, the asymmetric
2-opt used as the comparison, the routing solver and the lazy filling of the matrix, and the default crane's tour."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from mavshared.errors import ConfigError
from mission.config import load_config, parse_config
from mission.planning.minsnap import vertical_limits
from mission.planning.pipeline import plan_mission
from mission.planning.tour import (
    best_of_random_two_opt,
    lazy_tour,
    leg_time_s,
    lower_bounds_s,
    solve_order,
    tour_cost_s,
    two_opt,
)

ROOT = Path(__file__).resolve().parents[1]
LIMITS = vertical_limits(2.5, 1.5, 2.0)


def _matrix(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Points and the leg times of a detour up over the midpoint of each pair, the same path both ways: asymmetric
    (climb and descent limits) and never under the straight-line bound."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform([-30, -30, 3], [30, 30, 40], size=(n, 3))
    bump_m = rng.uniform(0, 6, size=(n, n))
    bump_m += bump_m.T
    cost = np.zeros((n, n))
    for i, j in itertools.permutations(range(n), 2):
        mid = (pts[i] + pts[j]) / 2 + [0.0, 0.0, bump_m[i, j]]
        cost[i, j] = leg_time_s(np.array([pts[i], mid, pts[j]]), 3.0, 2.0, LIMITS)
    return pts, cost


def test_leg_time_is_asymmetric_and_above_its_bound():
    rng = np.random.default_rng(1)
    for _ in range(200):
        path = np.cumsum(rng.normal(0, 5, size=(rng.integers(2, 6), 3)), axis=0)
        t = leg_time_s(path, 3.0, 2.0, LIMITS)
        bound = lower_bounds_s(path[[0, -1]], 3.0, 2.0, LIMITS)[0, 1]
        assert t >= bound - 1e-12
    up = np.array([[0.0, 0, 0], [0, 0, 30]])
    # 30 m up at 2.5 m/s, down at 1.5 m/s: the cruise is 12 s / 20 s, plus v/a = 1.5 s of acceleration and braking
    assert leg_time_s(up, 3.0, 2.0, LIMITS) == pytest.approx(13.5)
    assert leg_time_s(up[::-1], 3.0, 2.0, LIMITS) == pytest.approx(21.5)
    assert lower_bounds_s(up, 3.0, 2.0, LIMITS)[0, 1] == pytest.approx(13.5)


def test_two_opt_ends_at_a_local_optimum_of_the_asymmetric_cost():
    _, cost = _matrix(9, seed=2)
    order = two_opt(cost, np.random.default_rng(0).permutation(np.arange(1, 9)))
    assert sorted(order.tolist()) == list(range(1, 9))
    best = tour_cost_s(cost, order)
    tour = [0, *order.tolist(), 0]
    for a in range(1, 9):  # no reversal of any stretch is cheaper (priced by brute force)
        for b in range(a + 1, 9):
            moved = tour[:a] + tour[a : b + 1][::-1] + tour[b + 1 :]
            assert tour_cost_s(cost, np.array(moved[1:-1])) >= best - 1e-9


def test_solver_is_deterministic_and_within_one_percent_of_best_random_two_opt():
    _, cost = _matrix(19, seed=3)
    first, second = solve_order(cost), solve_order(cost)
    assert first.tolist() == second.tolist()
    best, _ = best_of_random_two_opt(cost, 300, seed=0)
    assert tour_cost_s(cost, first) <= 1.01 * best


def test_lazy_matrix_gives_the_full_matrix_tour_with_fewer_legs():
    pts, cost = _matrix(14, seed=4)
    asked: set[tuple[int, int]] = set()

    def leg(i: int, j: int) -> float:
        asked.add((i, j))
        return float(cost[i, j])

    bound = lower_bounds_s(pts, 3.0, 2.0, LIMITS)
    assert np.all(bound <= cost + 1e-12)
    tour = lazy_tour(bound, leg, np.arange(1, 14))
    stops = [0, *(tour.order + 1).tolist(), 0]
    assert set(zip(stops[:-1], stops[1:])) <= asked  # its cost is exact
    assert tour.cost_s == pytest.approx(tour_cost_s(cost, tour.order + 1))
    assert tour.cost_s <= 1.01 * tour_cost_s(cost, solve_order(cost))
    assert tour.legs_planned == len(asked) < 14 * 13
    assert tour.baseline_cost_s == pytest.approx(tour_cost_s(cost, np.arange(1, 14)))


def test_default_crane_flies_its_tour_within_the_margin():
    config = load_config(ROOT / "configs" / "portal_crane.yaml")
    plan = plan_mission(config)
    tour = plan.tour
    assert tour is not None
    assert tour.cost_s <= tour.baseline_cost_s
    assert sorted(v.name for v in plan.viewpoints) == sorted(p.name for p in config.vulnerable_points)
    assert [v.name for v in plan.viewpoints] == [config.ordered_points()[i].name for i in tour.order]
    m = plan.after_metrics
    assert m.collision_free and m.margin_respected and plan.corridor_contained
    # the legs flown are the legs costed: the tour's cost from the plan's own pruned paths
    flown = sum(leg_time_s(leg.pruned_enu_m, 3.0, 2.0, LIMITS) for leg in plan.legs)
    assert flown == pytest.approx(tour.cost_s)
    assert tour.legs_planned < 18 * 19


def test_stops_in_sight_get_the_leg_that_a_star_and_pruning_give():
    """``LegCosts`` joins stops in sight of each other by their segment without a search: for every such pair of the
    default crane, A* on the voxel map and the pruning give that segment too, and its time is the lower bound; the
    pairs not in sight are at least as slow as their bound and get an A* leg of more than two points."""
    from mission.planning.route import plan_leg_cells, prune_line_of_sight
    from mission.planning.scene import CraneScene
    from mission.planning.tour import LegCosts
    from mission.planning.voxel import build_voxel_map

    config = load_config(ROOT / "configs" / "portal_crane.yaml")
    plan = plan_mission(config)
    p, veh = config.planning, config.vehicle
    scene = CraneScene.from_config(config)
    stops = np.vstack([plan.start_enu_m] + [v.position_enu_m for v in plan.viewpoints])
    names = ["start"] + [v.name for v in plan.viewpoints]
    vmap = build_voxel_map(scene, p.voxel_m, p.safety_margin_m, p.min_altitude_m, stops, p.map_padding_m)
    margins = (p.safety_margin_m, p.safety_margin_m + np.sqrt(2) * p.corridor_half_width_m)
    vertical = vertical_limits(veh.climb_m_s, veh.descent_m_s, veh.vertical_acceleration_m_s2)
    costs = LegCosts(vmap, scene, stops, names, margins, veh.max_speed_m_s, veh.max_acceleration_m_s2, vertical)
    lower = lower_bounds_s(stops, veh.max_speed_m_s, veh.max_acceleration_m_s2, vertical)
    sight = costs.in_sight
    assert 0 < sight.sum() < len(stops) * (len(stops) - 1)
    cells = costs._entry_cells(range(len(stops)))
    for i, j in zip(*np.nonzero(np.triu(sight))):
        grid = np.vstack([stops[i], vmap.center(plan_leg_cells(vmap, cells[i], cells[j])), stops[j]])
        np.testing.assert_array_equal(prune_line_of_sight(scene, grid, *margins), stops[[i, j]])
        assert costs(int(i), int(j)) == pytest.approx(lower[i, j], rel=1e-12)
    for i, j in list(zip(*np.nonzero(~sight & ~np.eye(len(stops), dtype=bool))))[:6]:
        assert len(costs.leg(int(i), int(j)).pruned_enu_m) > 2
        assert costs(int(i), int(j)) >= lower[i, j]


def test_legs_planned_in_threads_are_the_legs_planned_one_by_one(monkeypatch):
    """The lazy tour's rounds plan their legs in ``LEG_THREADS`` threads: the same legs, tour and trajectory as
    planned in one thread (each A* and its pruning depend on the map and the ends only)."""
    from mission.planning import tour as tour_module

    config = load_config(ROOT / "configs" / "portal_crane.yaml")
    monkeypatch.setattr(tour_module, "LEG_THREADS", 2)
    threaded = plan_mission(config)
    monkeypatch.setattr(tour_module, "LEG_THREADS", 1)
    alone = plan_mission(config)
    assert threaded.tour is not None and alone.tour is not None
    assert threaded.tour.order.tolist() == alone.tour.order.tolist()
    assert threaded.tour.cost_s == alone.tour.cost_s and threaded.tour.legs_planned == alone.tour.legs_planned
    for a, b in zip(threaded.legs, alone.legs, strict=True):
        np.testing.assert_array_equal(a.grid_path_enu_m, b.grid_path_enu_m)
        np.testing.assert_array_equal(a.pruned_enu_m, b.pruned_enu_m)
    t = np.linspace(0.0, alone.after.duration_s, 500)
    np.testing.assert_array_equal(threaded.after.evaluate(t), alone.after.evaluate(t))


def test_a_point_named_like_the_take_off_point_is_refused():
    """The route knows its legs by the names of their ends: 'start' is the take-off point's."""
    data = yaml.safe_load((ROOT / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"][0]["name"] = "start"
    data["route"].pop("order")
    with pytest.raises(ConfigError, match="vulnerable_points: 'start' names the take-off point"):
        parse_config(data, "renamed")
