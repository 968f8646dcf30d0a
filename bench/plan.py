"""Planner speed: `mission plan configs/portal_crane.yaml` end to end (wall time of the command, imports included),
the in-process stage timings of `plan_mission`, and `mission --help` against a bare interpreter's start in the same
run (its ratio is what the CLI adds on this machine, whatever its load). Prints one JSON object.

    python bench/plan.py [--repeats 5] [--against ../main]

``--against CHECKOUT`` also times that checkout's `mission plan` (another worktree, say main), interleaved with this
one's run by run so that both see the same load, and gives the ratios of the medians and of the bests (wall time, and
CPU time, which the other engineers' load moves less).

Targets (issue 26): the command, A* cost matrix included, in < 1 s of wall time on a 2-core machine; `mission --help`
in < 0.3 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's `mission`, whichever one is installed
CONFIG = ROOT / "configs" / "portal_crane.yaml"


def _wall_s(argv: list[str], repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
    return times


def help_wall_s(repeats: int) -> dict[str, float]:
    """`mission --help` and `python -c pass`, interleaved so both see the same load; best of ``repeats``."""
    help_s, bare_s = [], []
    for _ in range(repeats):
        help_s += _wall_s([sys.executable, "-m", "mission", "--help"], 1)
        bare_s += _wall_s([sys.executable, "-c", "pass"], 1)
    return {
        "best": round(min(help_s), 3),
        "median": round(sorted(help_s)[len(help_s) // 2], 3),
        "bare_interpreter_best": round(min(bare_s), 3),
        "ratio_to_bare": round(min(help_s) / min(bare_s), 2),
        "target": 0.3,
    }


def _plan_argv(root: Path, out: str) -> list[str]:
    config = root / "configs" / "portal_crane.yaml"
    return [sys.executable, "-m", "mission", "plan", str(config), "--out", out, "--json"]


def command_wall_s(repeats: int, roots: tuple[Path, ...] = (ROOT,)) -> tuple[list[list[float]], list[list[float]]]:
    """Wall and CPU (user + system) times of `mission plan` of each checkout in ``roots``, run after run in turn (cwd:
    the checkout, so that its own `mission` is imported, whichever one is installed), each checkout byte-compiled
    first. The CPU time is the work the command did; on a shared machine its wall time is that plus the wait for a
    core."""
    wall: list[list[float]] = [[] for _ in roots]
    cpu: list[list[float]] = [[] for _ in roots]
    for root in roots:  # as `pip install` leaves a package: its modules byte-compiled (under PYTHONDONTWRITEBYTECODE a
        # checkout compiles every module it imports on every start, 0.06-0.09 s of the plan's here)
        subprocess.run([sys.executable, "-m", "compileall", "-q", "mission", "mavshared"], check=True, cwd=root)
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for k, root in enumerate(roots):
                before, t0 = os.times(), time.perf_counter()
                subprocess.run(_plan_argv(root, str(Path(tmp) / str(k))), check=True, capture_output=True, cwd=root)
                after = os.times()
                wall[k].append(time.perf_counter() - t0)
                cpu[k].append(
                    after.children_user - before.children_user + after.children_system - before.children_system
                )
    return wall, cpu


def _summary(times: list[float]) -> dict[str, float]:
    return {"best": round(min(times), 3), "median": round(sorted(times)[len(times) // 2], 3)}


def stage_ms(repeats: int) -> dict[str, float]:
    from mission.config import load_config
    from mission.planning.pipeline import plan_mission

    config = load_config(CONFIG)
    best: dict[str, float] = {}
    for _ in range(repeats):
        plan = plan_mission(config)
        for k, v in plan.timings_ms.items():
            best[k] = min(best.get(k, float("inf")), v)
    best["total"] = round(sum(best.values()), 2)
    return best


def tour_costs(restarts: int = 1000) -> dict[str, object]:
    """The default crane's tour on the A* flight-time matrix: the lazy matrix (what `mission plan` does) against the
    full matrix (every leg planned), and its cost against the configured order, the straight-line nearest neighbour
    + 2-opt order and the best of ``restarts`` random-restart 2-opt runs, all on the full matrix."""
    import numpy as np

    from mission.config import load_config
    from mission.crane_frame import crane_to_enu
    from mission.planning.camera import place_viewpoints
    from mission.planning.minsnap import vertical_limits
    from mission.planning.scene import CraneScene
    from mission.planning.tour import (
        LegCosts,
        best_of_random_two_opt,
        solve_order,
        tour_cost_s,
        tour_on_flight_times,
    )
    from mission.planning.voxel import build_voxel_map

    config = load_config(CONFIG)
    p, veh = config.planning, config.vehicle
    scene = CraneScene.from_config(config)
    vps = place_viewpoints(config, scene, p.safety_margin_m + p.voxel_m * np.sqrt(3) / 2)
    start = crane_to_enu(
        np.array(config.route.start_m) + [0.0, 0.0, config.route.takeoff_altitude_m], config.site.heading_deg
    )
    stops = np.vstack([start] + [v.position_enu_m for v in vps])
    names = ["start"] + [v.name for v in vps]
    vmap = build_voxel_map(scene, p.voxel_m, p.safety_margin_m, p.min_altitude_m, stops, p.map_padding_m)
    margins = (p.safety_margin_m, p.safety_margin_m + np.sqrt(2) * p.corridor_half_width_m)
    limits = (
        veh.max_speed_m_s,
        veh.max_acceleration_m_s2,
        vertical_limits(veh.climb_m_s, veh.descent_m_s, veh.vertical_acceleration_m_s2),
    )
    t0 = time.perf_counter()
    tour = tour_on_flight_times(LegCosts(vmap, scene, stops, names, margins, *limits))
    lazy_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cost_s = LegCosts(vmap, scene, stops, names, margins, *limits)
    n = len(stops)
    full = np.array([[cost_s(i, j) if i != j else 0.0 for j in range(n)] for i in range(n)])
    full_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    best, _ = best_of_random_two_opt(full, restarts, seed=0)
    two_opt_s = time.perf_counter() - t0
    lazy_cost = tour_cost_s(full, tour.order + 1)
    return {
        "lazy_matrix": {
            "wall_s": round(lazy_s, 3),
            "legs_planned": tour.legs_planned,
            "legs_in_sight": tour.legs_in_sight,
            "of": n * (n - 1),
            "rounds": tour.rounds,
        },
        "full_matrix_wall_s": round(full_s, 3),
        "cost_s": {
            "configured_order": round(tour_cost_s(full, np.arange(1, n)), 2),
            "nearest_neighbour_2opt": round(tour_cost_s(full, tour.baseline_order + 1), 2),
            "ortools_lazy": round(lazy_cost, 2),
            "ortools_full_matrix": round(tour_cost_s(full, solve_order(full)), 2),
            f"best_of_{restarts}_random_2opt": round(best, 2),
        },
        "ratio_ortools_lazy_to_best_2opt": round(lazy_cost / best, 4),
        "target_ratio": 1.01,
        "random_2opt_wall_s": round(two_opt_s, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--against", type=Path, help="another checkout to time `mission plan` of, interleaved")
    args = parser.parse_args()
    roots = (ROOT,) if args.against is None else (ROOT, args.against.resolve())
    wall, cpu = command_wall_s(args.repeats, roots)
    result: dict[str, object] = {
        "command_wall_s": {**_summary(wall[0]), "target": 1.0},
        "command_cpu_s": _summary(cpu[0]),
    }
    if args.against is not None:
        mine, other = _summary(wall[0]), _summary(wall[1])
        mine_cpu, other_cpu = _summary(cpu[0]), _summary(cpu[1])
        result["against"] = {
            "checkout": str(roots[1]),
            "command_wall_s": other,
            "command_cpu_s": other_cpu,
            "ratio_median": round(mine["median"] / other["median"], 3),
            "ratio_best": round(mine["best"] / other["best"], 3),
            "cpu_ratio_median": round(mine_cpu["median"] / other_cpu["median"], 3),
            "cpu_ratio_best": round(mine_cpu["best"] / other_cpu["best"], 3),
        }
    result["help_wall_s"] = help_wall_s(args.repeats)
    result["tour"] = tour_costs()
    result["stages_best_ms"] = stage_ms(args.repeats)
    result["load_average"] = os.getloadavg()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
