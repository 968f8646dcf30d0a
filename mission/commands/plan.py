"""``mission plan CONFIG``: plan a crane, print the before/after table (the paper's Table 3), N experiments."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from mavshared.errors import MissionError

TABLE_ROWS = (
    ("avg_deviation_m", "Average deviation distance/m", "{:.3f}"),
    ("max_deviation_m", "Maximum deviation distance/m", "{:.3f}"),
    ("length_m", "Track length/m", "{:.2f}"),
    ("min_clearance_m", "Minimum clearance/m", "{:.3f}"),
    ("collision_free", "Collision-free", "{}"),
    ("margin_respected", "Safety margin respected", "{}"),
)
JSON_KEYS = ("avg_deviation_m", "max_deviation_m", "length_m", "min_clearance_m", "collision_free", "margin_respected")
BOOL_KEYS = ("collision_free", "margin_respected")


def comparison(plan) -> dict:
    """Before/after figures of one plan, as the paper's Table 3 (plus clearance), for JSON output."""
    out = {}
    for label, m in (("before", plan.before_metrics), ("after", plan.after_metrics)):
        d = m.as_dict()
        out[label] = {k: (round(d[k], 4) if isinstance(d[k], float) else d[k]) for k in JSON_KEYS}
    out["after"]["corridor_contained"] = plan.corridor_contained
    return out


def tour_summary(plan) -> dict | None:
    """The tour's flight time beside the straight-line nearest neighbour + 2-opt order's, on the same A* matrix."""
    tour = plan.tour
    if tour is None:
        return None
    return {
        "cost_s": round(tour.cost_s, 2),
        "nearest_neighbour_cost_s": round(tour.baseline_cost_s, 2),
        "order": [v.name for v in plan.viewpoints],
        "legs_planned": tour.legs_planned,
        "legs_in_sight": tour.legs_in_sight,
        "rounds": tour.rounds,
    }


def format_tour(summary: dict) -> str:
    return (
        f"tour on A* flight times: {summary['cost_s']:.1f} s of legs (nearest neighbour + 2-opt on straight lines: "
        f"{summary['nearest_neighbour_cost_s']:.1f} s; {summary['legs_planned']} legs planned with A*, "
        f"{summary['legs_in_sight']} straight in sight, {summary['rounds']} rounds)"
    )


def capture_summary(plan) -> dict:
    """How the images are taken: hover or flown through, the trajectory's length in time, the pass speeds against
    the camera's blur bound (mission/planning/camera.py) and each exposure's time."""
    import numpy as np

    from mission.planning.camera import capture_bounds

    b = capture_bounds(plan.config.camera)
    speeds = np.linalg.norm(plan.after.evaluate(plan.exposure_times_s, 1), axis=1) if len(plan.viewpoints) else [0.0]
    return {
        "mode": plan.config.planning.capture,
        "inspection_s": round(plan.after.duration_s, 3),
        "exposure_times_s": [round(float(t), 3) for t in plan.exposure_times_s],
        "pass_speed_min_m_s": round(float(np.min(speeds)), 4),
        "pass_speed_max_m_s": round(float(np.max(speeds)), 4),
        "speed_bound_m_s": round(b.speed_m_s, 4),
        "yaw_rate_bound_rad_s": round(b.yaw_rate_rad_s, 5),
        "gsd_m": b.gsd_m,
        "exposure_s": b.exposure_s,
        "max_blur_px": b.max_blur_px,
    }


def energy_summary(plan) -> dict:
    """The plan's energy against its battery, why it was split, and one row per sortie (sorties.sortie_rows)."""
    from mission.planning.sorties import sortie_rows

    out: dict = {"energy": None if plan.energy is None else plan.energy.as_dict()}
    out["split"] = None if plan.split is None else plan.split.as_dict()
    out["sorties"] = sortie_rows(plan)
    return out


def _wh(j: float) -> str:
    return f"{j / 3600.0:.1f} Wh"


def format_energy(plan) -> str:
    """What the plan's flight takes from the battery and leaves, or how and why it is split into sorties."""
    from mission.planning.sorties import sortie_rows

    e, split = plan.energy, plan.split
    if e is None:
        return ""
    needed = f"energy: {_wh(e.needed_j)} (flight {_wh(e.flight_j)}, take-off and landing {_wh(e.takeoff_landing_j)})"
    if e.battery_j is None or e.reserve_j is None:
        return needed + "; no vehicle.battery: not checked against one"
    if split is None:
        return (
            f"{needed} of the battery's {_wh(e.battery_j)}: {_wh(e.battery_j - e.needed_j)} left at landing, "
            f"reserve {_wh(e.reserve_j)}: one sortie"
        )
    rows = sortie_rows(plan)
    met = "met" if len(rows) == split.lower_bound else f"not met: {len(rows) - split.lower_bound} more"
    lines = [
        f"{needed} in one tour, more than a sortie's {_wh(split.available_j)} (the battery's {_wh(e.battery_j)} "
        f"less its {_wh(e.reserve_j)} reserve): {len(rows)} sorties; lower bound ceil({_wh(split.needed_j)} / "
        f"{_wh(split.available_j)}) = {split.lower_bound}: {met}",
        f"{'sortie':>8}{'viewpoints':>12}{'duration/s':>12}{'energy/Wh':>11}{'left/Wh':>9}  order",
    ]
    for r in rows:
        lines.append(
            f"{r['sortie']:>8}{len(r['viewpoints']):>12}{r['duration_s']:>12.1f}{r['energy_wh']:>11.1f}"
            f"{r['left_wh']:>9.1f}  " + " ".join(r["viewpoints"])
        )
    return "\n".join(lines)


def format_table(comparison: dict, title: str = "") -> str:
    lines = [title] if title else []
    lines.append(f"{'':32}{'Before':>12}{'After':>12}")
    for key, label, fmt in TABLE_ROWS:
        lines.append(f"{label:32}{fmt.format(comparison['before'][key]):>12}{fmt.format(comparison['after'][key]):>12}")
    return "\n".join(lines)


def mesh_repair_notes(config) -> list[str]:
    """What the mesh loader repaired in each mesh solid, or accepted as an open surface (one line per part)."""
    from mission.config import MeshSolid
    from mission.planning.surfaces import repair_notes

    return [
        f"{Path(s.file).name}: {note}" for s in config.solids if isinstance(s, MeshSolid) for note in repair_notes(s)
    ]


def _experiment_routes(config, n: int) -> list[tuple[str, list[str], tuple[float, float, float], bool]]:
    """N routes (the paper's groups of experiments): experiment 1 takes off from ``route.start_m``, the others from
    points on a ring about the crane's footprint through that start (at least the footprint's half-diagonal plus the
    safety margin and 5 m out), evenly spaced from it; config, reversed and optimised orders in turn."""
    import numpy as np

    from mission.crane_frame import crane_to_enu_rotation
    from mission.planning.scene import CraneScene

    names = [p.name for p in config.ordered_points()]
    lo, hi = CraneScene.from_config(config).bounds_enu_m()
    rot = crane_to_enu_rotation(config.site.heading_deg)
    centre = rot.T @ np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])  # crane frame
    start = np.array(config.route.start_m, dtype=float)
    rel = start[:2] - centre[:2]
    radius = max(
        float(np.hypot(*rel)), float(np.hypot(hi[0] - lo[0], hi[1] - lo[1])) / 2 + config.planning.safety_margin_m + 5.0
    )
    ang0 = float(np.arctan2(rel[1], rel[0])) if np.hypot(*rel) > 1e-9 else 0.0
    routes: list[tuple[str, list[str], tuple[float, float, float], bool]] = []
    for k in range(n):
        if k == 0:
            xy = start[:2]
        else:
            ang = ang0 + 2 * np.pi * k / n
            xy = centre[:2] + radius * np.array([np.cos(ang), np.sin(ang)])
        point = (round(float(xy[0]), 2), round(float(xy[1]), 2), float(start[2]))
        kind = ("config order", "reversed order", "optimised order")[k % 3]
        order = names[::-1] if k % 3 == 1 else names
        routes.append((f"Experiment {k + 1} ({kind}, start {point[0]:g}, {point[1]:g})", order, point, k % 3 == 2))
    return routes


def cmd_plan(args) -> int:
    import numpy as np

    from mission.config import load_config
    from mission.planning.pipeline import plan_mission
    from mission.planning.plan_io import save_plan
    from mission.planning.sorties import plan_sorties

    config = load_config(args.config)
    if config.crane is not None:  # the pose planned for, before anything else: the crane must be in it on site
        print(f"crane: {config.crane.summary()}", file=sys.stderr if args.json else sys.stdout)
    if args.experiments:
        if args.experiments < 1:
            raise MissionError("--experiments must be at least 1", exit_code=2)
        results, plans = [], []
        out = Path(args.out)
        for k, (title, order, start, optimise) in enumerate(_experiment_routes(config, args.experiments)):
            cfg = config.model_copy(update={"route": config.route.model_copy(update={"optimise_order": optimise})})
            try:
                plans.append(plan_mission(cfg, order=order, start_m=start))
            except MissionError as exc:
                raise MissionError(f"{title}: {exc}", exit_code=exc.exit_code) from None
            comp = comparison(plans[-1])
            if plans[-1].tour is not None:
                comp["tour"] = tour_summary(plans[-1])
            comp["plan"] = str(out / f"experiment_{k + 1}" / "plan.json")
            results.append((title, comp))
        for k, plan in enumerate(plans):  # all planned before any is written: a failing one leaves nothing behind
            save_plan(plan, out / f"experiment_{k + 1}")
        mean = {
            side: {k: float(np.mean([c[side][k] for _, c in results])) for k in JSON_KEYS if k not in BOOL_KEYS}
            for side in ("before", "after")
        }
        for side in mean:
            for key in BOOL_KEYS:
                mean[side][key] = all(c[side][key] for _, c in results)
        if args.json:
            print(json.dumps({"experiments": [dict(title=t, **c) for t, c in results], "mean": mean}, indent=1))
        else:
            for title, comp in results:
                print(format_table(comp, title) + ("\n" + format_tour(comp["tour"]) if "tour" in comp else "") + "\n")
            print(format_table(mean, f"Mean of {len(results)} experiments"))
        return 0

    plan = plan_sorties(config)
    out = Path(args.out)
    save_plan(plan, out)
    if args.record:
        from mission.outputs.recording.record import record_plan

        record_plan(plan, args.record, voxels=args.voxels, spawn=args.spawn)
    comp = comparison(plan)
    if plan.tour is not None:
        comp["tour"] = tour_summary(plan)
    comp.update(energy_summary(plan))
    comp["capture"] = capture_summary(plan)
    comp["warnings"] = list(plan.warnings)
    if config.crane is not None:
        comp["crane"] = config.crane.summary()
    for w in plan.warnings:
        print(f"mission plan: warning: {w}", file=sys.stderr)
    comp["mesh_repairs"] = mesh_repair_notes(config)
    for note in comp["mesh_repairs"]:
        print(f"mission plan: mesh: {note}", file=sys.stderr)
    if args.json:
        print(json.dumps(comp, indent=1))
    else:
        print(format_table(comp, f"{config.name}: {len(plan.viewpoints)} viewpoints, d_work {plan.d_work_m:.2f} m"))
        if "tour" in comp:
            print(format_tour(comp["tour"]))
        if plan.energy is not None:
            print(format_energy(plan))
        c = comp["capture"]
        if c["mode"] == "fly_through":
            print(
                f"capture: fly_through, {c['inspection_s']:.1f} s of trajectory; passes at "
                f"{c['pass_speed_min_m_s']:.2f}-{c['pass_speed_max_m_s']:.2f} m/s (blur bound "
                f"{c['speed_bound_m_s']:.3f} m/s: {c['max_blur_px']:g} px in {1000 * c['exposure_s']:g} ms at GSD {1000 * c['gsd_m']:.3f} mm)"
            )
        print(
            f"corridor containment: {'holds' if plan.corridor_contained else 'VIOLATED'}; "
            f"planned in {sum(plan.timings_ms.values()):.0f} ms; plan written to {out}/plan.json"
        )
    return 0


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan the inspection of a crane config")
    p.add_argument("config", help="crane config (YAML), e.g. configs/portal_crane.yaml")
    p.add_argument("--out", default="out/plan", help="plan directory to write (default: out/plan)")
    p.add_argument("--json", action="store_true", help="print the before/after figures as JSON")
    p.add_argument("--experiments", type=int, metavar="N", help="run N routes (starts and orders) and their mean")
    p.add_argument("--record", metavar="FILE.rrd", help="also write a Rerun recording of the plan")
    p.add_argument("--voxels", action="store_true", help="include the occupied voxels in the recording")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the recording")
    p.set_defaults(func=cmd_plan)
