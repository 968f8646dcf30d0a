"""The figures bench/results.py puts on docs/results.md: one extractor per bench, from the JSON that bench prints.

A bench without an extractor gets every numeric leaf of its JSON (``flatten``); an extractor that meets another
layout than it expects falls back to that too, so a bench's change of output shows on the page instead of failing it.
"""

from __future__ import annotations

from collections.abc import Callable

Rows = list[tuple[str, str]]


def flatten(d: object, prefix: str = "") -> Rows:
    """Every number and boolean of a JSON value, as dotted paths (lists by index)."""
    if isinstance(d, dict):
        return [row for k, v in d.items() for row in flatten(v, f"{prefix}.{k}" if prefix else str(k))]
    if isinstance(d, list):
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in d) and d:
            return [(prefix, ", ".join(_num(v) for v in d))]
        return [row for i, v in enumerate(d) for row in flatten(v, f"{prefix}[{i}]")]
    if isinstance(d, bool | int | float):
        return [(prefix, _num(d))]
    return []


def _num(v: object) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _side(name: str, s: dict) -> Rows:
    rows = [
        (
            f"{name}: avg / max deviation from the pruned A* path",
            f"{s['avg_deviation_m']:.3f} / {s['max_deviation_m']:.3f} m",
        ),
        (f"{name}: length", f"{s['length_m']:.2f} m"),
        (f"{name}: min clearance (continuous)", f"{s['min_clearance_m']:.3f} m"),
        (f"{name}: collision free, margin respected", f"{_num(s['collision_free'])}, {_num(s['margin_respected'])}"),
    ]
    if "corridor_contained" in s:
        rows.append((f"{name}: inside its corridor", _num(s["corridor_contained"])))
    return rows


def plan(r: dict) -> Rows:
    rows = _side("before", r["before"]) + _side("after", r["after"])
    if "tour" in r:
        t = r["tour"]
        rows.append(
            (
                "tour on A* flight times (legs) / nearest neighbour + 2-opt on straight lines",
                f"{t['cost_s']:.2f} / {t['nearest_neighbour_cost_s']:.2f} s ({t['legs_planned']} legs planned)",
            )
        )
    return rows + _energy(r) + [("warnings", str(len(r.get("warnings", []))))]


def _energy(r: dict) -> Rows:
    """The energy against the battery, and each sortie of a split plan (mission plan --json: energy, split, sorties)."""
    e, split = r.get("energy"), r.get("split")
    if not e:
        return []
    rows = [("energy needed (trajectory + take-off and landing)", f"{e['needed_j'] / 3600:.2f} Wh")]
    if e.get("battery_j") is not None:
        rows.append(("battery / reserve", f"{e['battery_j'] / 3600:.2f} / {e['reserve_j'] / 3600:.2f} Wh"))
    if split:
        rows.append(
            (
                "sorties / lower bound (single tour's energy over one sortie's)",
                f"{len(r['sorties'])} / {split['lower_bound']} ({split['needed_j'] / 3600:.2f} / "
                f"{split['available_j'] / 3600:.2f} Wh)",
            )
        )
        for s in r["sorties"]:
            rows.append(
                (
                    f"sortie {s['sortie']}: viewpoints, duration, energy, left",
                    f"{len(s['viewpoints'])}, {s['duration_s']:.1f} s, {s['energy_wh']:.2f} Wh, {s['left_wh']:.2f} Wh",
                )
            )
    return rows


def experiments(r: dict) -> Rows:
    rows = _side(f"mean of {len(r['experiments'])}, before", r["mean"]["before"])
    rows += _side(f"mean of {len(r['experiments'])}, after", r["mean"]["after"])
    clear = [(e["before"]["min_clearance_m"], e["after"]["min_clearance_m"]) for e in r["experiments"]]
    rows.append(("min clearance per experiment, before", ", ".join(f"{b:.3f}" for b, _ in clear) + " m"))
    rows.append(("min clearance per experiment, after", ", ".join(f"{a:.3f}" for _, a in clear) + " m"))
    return rows


def plan_mesh(r: dict) -> Rows:
    rows = []
    for case, what in (
        ("primitives", "from its boxes and cylinders"),
        ("mesh", "from its glTF"),
        ("mesh_refined", "refined"),
    ):
        c = r[case]
        label = f"STS crane {what}" + (f" ({c['triangles']:,} triangles)" if c["triangles"] else "")
        rows.append(
            (
                f"{label}: plan wall time, ratio to the primitives'",
                f"{c['wall_s']:.2f} s, {c['ratio_to_primitives']:.2f}x (viewpoints within {c['viewpoint_offset_max_m']:.3f} m, "
                f"min clearance {c['min_clearance_m']:.3f} m)",
            )
        )
    refined = r["mesh_refined"]
    if refined.get("proxy_triangles"):
        rows.append(
            (
                "refined mesh's planar proxy: triangles, slack",
                f"{refined['proxy_triangles']:,}, {refined['proxy_slack_m'] * 1e6:.1f} micrometres",
            )
        )
    if "against" in r:
        a = r["against"]
        rows.append(
            (
                f"refined mesh against {a['checkout']}, interleaved: best wall, CPU ratio",
                f"{a['this_wall_s']:.2f} s / {a['wall_s']:.2f} s = {a['ratio_best_wall']:.3f}, CPU {a['ratio_best_cpu']:.3f}"
                f" (viewpoints within {a['viewpoint_offset_max_m']:.3f} m)",
            )
        )
    rows.append(("target (issue 24)", f"a 200,000-triangle mesh in under {r['target_s']:g} s"))
    return rows


def plan_speed(r: dict) -> Rows:
    w = r["command_wall_s"]
    rows = [
        ("`mission plan` wall time, best / median", f"{w['best']:.2f} / {w['median']:.2f} s (target {w['target']} s)")
    ]
    if "command_cpu_s" in r:  # the work done, which the machine's other load moves less than the wall time
        c = r["command_cpu_s"]
        rows.append(
            ("`mission plan` CPU time (user + system), best / median", f"{c['best']:.2f} / {c['median']:.2f} s")
        )
    rows += [(f"stage {k}, best", f"{v:.1f} ms") for k, v in r["stages_best_ms"].items()]
    if "help_wall_s" in r:
        h = r["help_wall_s"]
        rows.append(
            (
                "`mission --help` wall time, best / a bare interpreter's",
                f"{h['best']:.3f} / {h['bare_interpreter_best']:.3f} s (target {h['target']} s)",
            )
        )
    if "tour" in r:
        t, c = r["tour"], r["tour"]["cost_s"]
        best = next(v for k, v in c.items() if k.startswith("best_of_"))
        rows += [
            (
                "tour cost: configured order / nearest neighbour + 2-opt / OR-Tools (lazy matrix) / best random 2-opt",
                f"{c['configured_order']:.2f} / {c['nearest_neighbour_2opt']:.2f} / {c['ortools_lazy']:.2f} / "
                f"{best:.2f} s (ratio {t['ratio_ortools_lazy_to_best_2opt']:.4f}, target {t['target_ratio']})",
            ),
            (
                "A* cost matrix: lazy / full",
                f"{t['lazy_matrix']['legs_planned']} of {t['lazy_matrix']['of']} legs planned with A* "
                f"({t['lazy_matrix'].get('legs_in_sight', 0)} straight in sight) in "
                f"{t['lazy_matrix']['wall_s']:.2f} s / all in {t['full_matrix_wall_s']:.2f} s",
            ),
        ]
    return rows


def minsnap(r: dict) -> Rows:
    rows = [(f"ours, {n} segments", f"{ms:.3g} ms") for n, ms in r["ours_ms"].items()]
    for peer in ("rotorpy_ms", "minsnap_trajectories_ms"):
        rows += [
            (f"{peer[:-3]}, {n} segments", "not run" if ms is None else f"{ms:.3g} ms") for n, ms in r[peer].items()
        ]
    corridor = r["corridor_qp_ms"]
    if isinstance(corridor, dict):
        rows += [(f"corridor QP, {n} segments", f"{ms:.3g} ms") for n, ms in corridor.items()]
    else:
        rows.append(("corridor QP", str(corridor)))
    if not r["rotorpy_ms"]:
        rows.append(("peers", 'not run (pip install -e ".[bench]")'))
    return rows


def _tracking(name: str, f: dict) -> Rows:
    rows = []
    t = f.get("tracking")
    if t:
        rows.append((f"{name}: tracking max / RMS", f"{t['max_error_m']:.3f} / {t['rms_error_m']:.3f} m"))
        rows.append((f"{name}: yaw error max", f"{t['max_yaw_error_rad']:.4f} rad"))
    vps = f["viewpoints"]
    rows.append(
        (f"{name}: viewpoints reached, images", f"{sum(v['reached'] for v in vps)}/{len(vps)}, {f['images_captured']}")
    )
    wd = [v["working_distance_m"] for v in vps if v["working_distance_m"] is not None]
    if wd:
        rows.append((f"{name}: working distance", f"{min(wd):.2f}-{max(wd):.2f} m (d_work {vps[0]['d_work_m']:.3f} m)"))
    if f.get("closest_to_crane_m") is not None:
        rows.append((f"{name}: closest to the crane", f"{f['closest_to_crane_m']:.2f} m"))
    rows.append((f"{name}: violations", "; ".join(f["violations"]) or "none"))
    if "inspection_duration_s" in f:
        rows.append((f"{name}: inspection", f"{f['inspection_duration_s']:.1f} s"))
    return rows


def demo(r: dict) -> Rows:
    rows = _tracking("offboard", r["offboard"]) + _tracking("AUTO", r["mission"])
    rows += [(f"upload: {k}", f"{v['items']} items") for k, v in r["upload"].items()]
    rows += [(f"time: {k}", f"{v} s") for k, v in r["timings"].items()]
    return rows


def fly(r: dict) -> Rows:
    return _tracking(r.get("autopilot", "flight"), r) + [("wall", f"{r['wall_s']} s")]


def signing(r: dict) -> Rows:
    rtf = r["rtf"]
    rows = [("SITL real-time factor, unsigned", ", ".join(map(str, rtf["unsigned"]))),
            ("SITL real-time factor, signed", ", ".join(map(str, rtf["signed"])))]  # fmt: skip
    return rows + flatten({k: v for k, v in r.items() if k not in ("rtf", "load_avg", "autopilot")})


def sitl(r: dict) -> Rows:
    keys = ("physics_rtf", "physics_us_per_step", "physics_rtf_controller_250hz", "sitl_rtf", "fig8_max_pos_err_m")
    rows = [(k, _num(r[k])) for k in keys if k in r]
    return rows + [row for row in flatten(r) if row[0] not in keys and row[0] != "cpu_count"]


def stream(r: dict) -> Rows:
    return flatten({k: v for k, v in r.items() if not k.startswith("load")})


def tests(r: dict) -> Rows:
    rows = [("result", r["summary"]), ("wall (pytest's own)", f"{r['seconds']} s")]
    return rows + [(f"slowest {i + 1}", line) for i, line in enumerate(r.get("slowest", []))]


def fidelity_auto(r: dict) -> Rows:
    """bench/sitl_fidelity.py --mode auto: per (crane, firmware) the built-in and real AUTO figures, their ratios and
    whether the ratios are within the issue's targets."""
    rows: Rows = []
    for run in r["runs"]:
        name = f"{run['config']}, {run['autopilot']}"
        b, re_ = (run.get(side, {}).get("figures") or {} for side in ("builtin", "real"))
        for key, label, unit in (
            ("inspection_duration_s", "inspection", "s"),
            ("line_deviation_max_m", "off the mission's lines max", "m"),
            ("line_deviation_rms_m", "off the mission's lines RMS", "m"),
            ("off_checked_lines_max_m", "off the checked lines max", "m"),
            ("closest_to_crane_m", "closest approach", "m"),
        ):
            ratio = (run.get("ratio") or {}).get(key)
            inside = (run.get("within") or {}).get(key)
            verdict = "" if inside is None else (" (within target)" if inside else " (OUTSIDE target)")
            rows.append(
                (
                    f"{name}: {label}, built-in / real",
                    f"{_num(b.get(key, '-'))} / {_num(re_.get(key, '-'))} {unit}, ratio {_num(ratio)}{verdict}",
                )
            )
        kept = {side: run.get(side, {}).get("flights") or [] for side in ("builtin", "real")}
        rows.append(
            (
                f"{name}: images / viewpoints reached, each flight (built-in; real)",
                "; ".join(
                    ", ".join(f"{_num(f.get('images'))}/{_num(f.get('viewpoints_reached'))}" for f in kept[side]) or "-"
                    for side in ("builtin", "real")
                ),
            )
        )
        aside = run.get("real", {}).get("unsteady", [])
        rows.append(
            (
                f"{name}: real flights set aside for an unsteady clock (inspection s, worst clock rate)",
                ", ".join(
                    f"{_num(u.get('inspection_duration_s'))} s at {_num(u.get('worst_clock_rate'))}" for u in aside
                )
                or "none",
            )
        )
    return rows


def demo_seeds(r: dict) -> Rows:
    """`mission demo --seeds N`: min / median / max of each figure over the seeds."""
    rows: Rows = [("seeds", ", ".join(str(s) for s in r["seeds"]))]
    for name, f in r["spread"].items():
        unit = f" {f['unit']}" if f["unit"] else ""
        rows.append((f"{name}: min / median / max", f"{_num(f['min'])} / {_num(f['median'])} / {_num(f['max'])}{unit}"))
    return rows


def real_autopilots(r: dict) -> Rows:
    """bench/real_autopilots.py: per (autopilot, mode) the inspection, images, tracking and closest approach; AUTO
    over offboard inspection per autopilot (the issue's target <= 1.1)."""
    rows: Rows = []
    for run in r["runs"]:
        name = f"{run['autopilot']} {run['mode']}"
        if run.get("error") and run.get("exit") not in (0, 3):
            rows.append((name, f"exit {run.get('exit')}: {run['error'][:200]}"))
            continue
        tr = run.get("tracking")
        track = f", tracking max {tr['max_error_m']:.3f} m, RMS {tr['rms_error_m']:.3f} m" if tr else ""
        rows.append(
            (
                name,
                f"inspection {_num(run.get('inspection_duration_s'))} s, {_num(run.get('images_captured'))} images, "
                f"{_num(run.get('viewpoints_reached'))}/{_num(run.get('viewpoints'))} viewpoints{track}, closest "
                f"{_num(run.get('closest_to_crane_m'))} m, exit {run.get('exit')}",
            )
        )
        if run.get("exit") == 3 and run.get("error"):
            rows.append((f"{name}: violation", run["error"][:300]))
    for flavour, ratio in (r.get("auto_over_offboard_inspection") or {}).items():
        rows.append((f"{flavour}: AUTO / offboard inspection", _num(ratio)))
    return rows


def flythrough(r: dict) -> Rows:
    """bench/flythrough.py: per capture mode the inspection, images and the worst exposure; fly-through over hover."""
    rows: Rows = [("vehicle", f"{r['vehicle']} {r['autopilot']}, speed-up {_num(r['speed'])}")]
    for mode in ("hover", "fly_through"):
        f = r.get(mode)
        if not f:
            continue
        worst = f.get("exposures") or {}
        rows.append(
            (
                mode,
                f"inspection {_num(f['inspection_s'])} s (planned {_num(f['planned_s'])} s), {_num(f['images'])} "
                f"images, tracking max {_num(f['tracking_max_m'])} m, exit {f['exit']}",
            )
        )
        rows += [(f"{mode}: {k}", str(v) if isinstance(v, bool) else _num(v)) for k, v in worst.items()]
        if f.get("true"):
            rows.append((f"{mode}: worst blur by the true speed (px)", _num(f["true"]["max_true_blur_px"])))
        if f.get("violations"):
            rows.append((f"{mode}: violations", "; ".join(f["violations"])[:300]))
    if "fly_through_over_hover" in r:
        rows.append(("fly-through / hover inspection (target <= 0.75)", _num(r["fly_through_over_hover"])))
    return rows


EXTRACTORS: dict[str, Callable[[dict], Rows]] = {
    "flythrough": flythrough,
    "flythrough-ardupilot": flythrough,
    "real-autopilots": real_autopilots,
    "real-autopilots-sts": real_autopilots,
    "demo-seeds": demo_seeds,
    "sitl-fidelity-auto": fidelity_auto,
    "plan-portal": plan,
    "plan-sts": plan,
    "plan-portal-jib-parametric": plan,
    "plan-sts-parametric": plan,
    "plan-rtg-parametric": plan,
    "plan-sts60": plan,
    "plan-experiments": experiments,
    "plan-speed": plan_speed,
    "plan-mesh": plan_mesh,
    "minsnap": minsnap,
    "demo": demo,
    "fly-ardupilot": fly,
    "fly-wind": fly,
    "fly-ideal": fly,
    "signing": signing,
    "sitl": sitl,
    "stream": stream,
    "tests-fast": tests,
}
