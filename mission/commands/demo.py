"""`mission demo`: the default crane planned, uploaded and verified, flown offboard and in AUTO on the built-in SITL, and
every output written (plan, logs, exports, recording, report.json); ``--seeds N``: both flights once per built-in seed
and the spread of their figures (seeds.json)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mavshared.errors import MissionError
from mission.commands.builtin_sitl import SITL_QUIET_STREAMS, config_path, sitl_process
from mission.commands.flight import fly_offboard
from mission.commands.options import crane_pose_line, flavour_arg, status_line
from mission.commands.upload import read_home_for_upload, vehicle_time_s

DEMO_SPEEDUP = 6.0


def cmd_demo(args) -> int:
    from mission.commands.plan import comparison, energy_summary, format_energy, format_table
    from mission.config import load_config
    from mission.flight.report.flight_report import report_json
    from mission.planning.plan_io import save_plan
    from mission.planning.sorties import plan_sorties

    if args.seeds < 1:
        raise MissionError(f"--seeds: {args.seeds} is not a number of flights (1 or more)", exit_code=2)
    flavour = flavour_arg(args.autopilot) or "px4"
    speedup = args.speedup
    out = Path(args.out)
    t0 = time.perf_counter()
    config = load_config(config_path(args.config))
    whole = plan_sorties(config)
    save_plan(whole, out / "plan")
    crane_pose_line(whole)
    print(
        format_table(
            comparison(whole),
            f"{config.name}: {len(whole.viewpoints)} viewpoints, d_work "
            f"{whole.d_work_m:.2f} m, trajectory {whole.after.duration_s:.0f} s",
        )
    )
    print(format_energy(whole))
    plan = whole.sorties[0] if whole.sorties else whole  # a split plan: its first sortie is flown
    if whole.sorties:
        status_line(f"flying sortie 1 of {len(whole.sorties)}")
    if args.seeds > 1:
        return _demo_seeds(plan, flavour, speedup, args.seed, args.seeds, out, t0)
    truth_path = out / "sitl_truth.npz"
    flown = _fly_demo(plan, flavour, speedup, args.seed, out, t0, truth_path)
    off_report, auto_report, summary, mission_set, timings = (
        flown["offboard"],
        flown["mission"],
        flown["upload"],
        flown["mission_set"],
        flown["timings"],
    )
    truth = truth_path if truth_path.exists() else None
    from mission.outputs.export import QGC_TAKEOFF_NOTE, write_exports, write_text_atomic
    from mission.outputs.recording.record import record_demo

    written = [out / "plan" / "plan.json", out / "flight_offboard.jsonl", out / "flight_mission.jsonl"]
    written += write_exports(plan, mission_set, out, flavour)
    try:
        written.append(
            record_demo(
                plan,
                out / "demo.rrd",
                {"offboard": out / "flight_offboard.jsonl", "mission": out / "flight_mission.jsonl"},
                truth,
            )
        )
    except MissionError as exc:
        status_line(f"recording skipped: {exc}")
    timings["total_wall_s"] = round(time.perf_counter() - t0, 2)
    report = {
        "offboard": report_json(off_report),
        "mission": report_json(auto_report),
        "upload": summary,
        "sorties": energy_summary(whole)["sorties"],
        "timings": timings,
        "autopilot": flavour,
        "speedup": speedup,
        "sitl_fidelity": "autopilot",
        "seed": args.seed,
    }
    write_text_atomic(out / "report.json", json.dumps(report, indent=1))
    written.append(out / "report.json")
    print(f"\ndemo finished in {timings['total_wall_s']:.0f} s wall; wrote " + ", ".join(str(p) for p in written))
    print(f"note: mission.waypoints: {QGC_TAKEOFF_NOTE}")
    return 0


def _fly_demo(
    plan, flavour: str, speedup: float, seed: int, out: Path, t0: float, truth_path: Path | None, verbose: bool = True
) -> dict:
    """The demo's two flights of ``plan`` on a fresh built-in SITL of ``seed``: uploaded and verified, offboard,
    then the mission in AUTO; their reports, the upload summary, the mission set and the timings."""
    from mission.commands.flight_progress import format_tracking
    from mission.flight.items.build import build_mission
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.report.mission_report import mission_report
    from mission.flight.session.auto_mission import fly_mission
    from mission.flight.session.connect import connect
    from mission.flight.session.flight_options import FlightOptions
    from mission.flight.transfer.upload_set import upload_mission_set

    def say(text: str) -> None:
        if verbose:
            print(text)

    srv = sitl_process(plan, flavour, speedup, truth_log=truth_path, seed=seed).start()
    status_line(f"built-in SITL: {flavour} flavour, autopilot-true, speed-up {speedup:g}, seed {seed}")
    url = srv.url
    timings = {"plan_s": round(time.perf_counter() - t0, 2)}
    try:
        # NAV_LAND at the take-off point (where the trajectory ends) rather than RTL: the same place, without the
        # SITL's climb to RTL_RETURN_ALT (30 m) and back down (up at 3 m/s, down at 1.5 then 0.7 m/s: ~40 s simulated)
        link = connect(url, flavour=flavour, timeout_s=15.0)
        try:
            home = read_home_for_upload(link)
            mission_set = build_mission(
                plan,
                end="land",
                flavour=flavour,  # items per autopilot
                home_alt_amsl_m=None if home is None else home["alt_m"],
            )
            t = time.perf_counter()
            sim_t = vehicle_time_s(link)
            summary = upload_mission_set(link, mission_set, flavour)
            timings["upload_wall_s"] = round(time.perf_counter() - t, 2)
            timings["upload_sim_s"] = round(vehicle_time_s(link) - sim_t, 2)
        finally:
            link.close()
        say(
            f"uploaded and verified on the built-in {flavour} SITL (autopilot-true, x{speedup:g}): "
            + ", ".join(f"{k} {v['items']} items" for k, v in summary.items())
            + f" in {timings['upload_sim_s']:.2f} s of simulated link time"
        )
        opts = FlightOptions(rate_hz=50.0, end="land", speedup_hint=speedup, quiet_streams=SITL_QUIET_STREAMS)
        t = time.perf_counter()
        off_result, off_report = fly_offboard(plan, url, flavour, out / "flight_offboard.jsonl", opts, verbose)
        timings["offboard_wall_s"] = round(time.perf_counter() - t, 2)
        say(f"\noffboard flight ({timings['offboard_wall_s']:.0f} s wall):")
        say(format_tracking(off_report))
        link = connect(url, flavour=flavour, timeout_s=15.0)
        log = FlightLog.create(out / "flight_mission.jsonl")
        t = time.perf_counter()
        try:
            fly_mission(link, mission_set, log, opts, status=status_line)
        finally:
            log.close()
            link.close()
        timings["mission_wall_s"] = round(time.perf_counter() - t, 2)
        auto_report = mission_report(FlightLog.load(out / "flight_mission.jsonl"), plan)
        say(f"\nmission in AUTO ({timings['mission_wall_s']:.0f} s wall):")
        say(format_tracking(auto_report))
    finally:
        srv.stop()
    return {
        "offboard": off_report,
        "offboard_duration_s": off_result.duration_s,
        "mission": auto_report,
        "upload": summary,
        "mission_set": mission_set,
        "timings": timings,
    }


#: the figures ``--seeds`` spreads, (name, unit, from the flown dict)
SEED_FIGURES = (
    ("offboard inspection", "s", lambda f: f["offboard_duration_s"]),
    ("offboard tracking max", "m", lambda f: f["offboard"].tracking.max_error_m),
    ("offboard tracking RMS", "m", lambda f: f["offboard"].tracking.rms_error_m),
    ("offboard closest approach", "m", lambda f: f["offboard"].closest_to_crane_m),
    ("offboard images", "", lambda f: f["offboard"].images_captured),
    ("AUTO inspection", "s", lambda f: f["mission"].inspection_s),
    ("AUTO off the lines max", "m", lambda f: f["mission"].line_deviation_max_m),
    ("AUTO off the lines RMS", "m", lambda f: f["mission"].line_deviation_rms_m),
    ("AUTO closest approach", "m", lambda f: f["mission"].closest_to_crane_m),
    ("AUTO images", "", lambda f: f["mission"].images_captured),
    ("violations", "", lambda f: len(f["offboard"].violations) + len(f["mission"].violations)),
)


def _demo_seeds(plan, flavour: str, speedup: float, seed0: int, n: int, out: Path, t0: float) -> int:
    """``--seeds N``: the demo's flights once per seed (seed0 .. seed0 + N - 1, each in out/seed-<s>/), and the spread
    (min / median / max) of their figures, printed and written to out/seeds.json."""
    import statistics

    from mission.outputs.export import write_text_atomic

    per_seed: dict[int, dict] = {}
    for seed in range(seed0, seed0 + n):
        d = out / f"seed-{seed}"
        d.mkdir(parents=True, exist_ok=True)
        flown = _fly_demo(plan, flavour, speedup, seed, d, time.perf_counter(), None, verbose=False)
        per_seed[seed] = {name: getter(flown) for name, _unit, getter in SEED_FIGURES}
        for k in ("offboard", "mission"):
            per_seed[seed][f"{k} violations"] = flown[k].violations
        status_line(
            f"seed {seed}: " + ", ".join(f"{k} {_fmt(v)}" for k, v in per_seed[seed].items() if not isinstance(v, list))
        )
    spread = {}
    lines = [f"{'figure':32}{'min':>10}{'median':>10}{'max':>10}  over seeds {seed0}..{seed0 + n - 1}"]
    for name, unit, _ in SEED_FIGURES:
        vals = [v[name] for v in per_seed.values() if v[name] is not None]
        if not vals:
            continue
        lo, med, hi = min(vals), statistics.median(vals), max(vals)
        spread[name] = {"unit": unit, "min": lo, "median": med, "max": hi}
        lines.append(f"{name + (f' ({unit})' if unit else ''):32}{_fmt(lo):>10}{_fmt(med):>10}{_fmt(hi):>10}")
    print("\n".join(lines))
    report = {
        "autopilot": flavour,
        "speedup": speedup,
        "seeds": list(per_seed),
        "spread": spread,
        "per_seed": per_seed,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    write_text_atomic(out / "seeds.json", json.dumps(report, indent=1))
    print(f"\ndemo over {n} seeds finished in {report['wall_s']:.0f} s wall; wrote {out / 'seeds.json'}")
    return 0


def _fmt(v) -> str:
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def add_demo(sub: argparse._SubParsersAction) -> None:
    d = sub.add_parser("demo", help="plan the default crane, upload, fly offboard and in AUTO on the built-in SITL")
    d.add_argument("--out", default="out", help="output directory (default out/)")
    d.add_argument("--speedup", type=float, default=DEMO_SPEEDUP, help=f"SITL speed-up (default {DEMO_SPEEDUP:g})")
    d.add_argument("--autopilot", default="px4", help="px4 (default) or ardupilot")
    d.add_argument(
        "--seed",
        type=int,
        default=0,
        help="the built-in SITL's random processes (the PX4 flavour's estimate error; default 0): the same seed "
        "flies the same flight",
    )
    d.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="fly the demo's two flights once per seed, --seed to --seed + N - 1, and print the spread (min, "
        "median, max) of their figures (out/seeds.json; no exports or recording)",
    )
    d.add_argument("--config", default="configs/portal_crane.yaml", help=argparse.SUPPRESS)
    d.set_defaults(func=cmd_demo)
