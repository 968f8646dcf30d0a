"""`mission demo`: the default crane planned, uploaded and verified, flown offboard and in AUTO on the built-in SITL, and
every output written (plan, logs, exports, recording, report.json)."""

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
    from mission.commands.flight_progress import format_tracking
    from mission.commands.plan import comparison, energy_summary, format_energy, format_table
    from mission.config import load_config
    from mission.flight.items.build import build_mission
    from mission.flight.report.flight_report import mission_report, report_json
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.auto_mission import fly_mission
    from mission.flight.session.connect import connect
    from mission.flight.session.flight_options import FlightOptions
    from mission.flight.transfer.upload_set import upload_mission_set
    from mission.planning.plan_io import save_plan
    from mission.planning.sorties import plan_sorties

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
    truth_path = out / "sitl_truth.npz"
    srv = sitl_process(plan, flavour, speedup, truth_log=truth_path, seed=args.seed).start()
    status_line(f"built-in SITL: {flavour} flavour, autopilot-true, speed-up {speedup:g}, seed {args.seed}")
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
        print(
            f"uploaded and verified on the built-in {flavour} SITL (autopilot-true, x{speedup:g}): "
            + ", ".join(f"{k} {v['items']} items" for k, v in summary.items())
            + f" in {timings['upload_sim_s']:.2f} s of simulated link time"
        )
        opts = FlightOptions(rate_hz=50.0, end="land", speedup_hint=speedup, quiet_streams=SITL_QUIET_STREAMS)
        t = time.perf_counter()
        _result, off_report = fly_offboard(plan, url, flavour, out / "flight_offboard.jsonl", opts, True)
        timings["offboard_wall_s"] = round(time.perf_counter() - t, 2)
        print(f"\noffboard flight ({timings['offboard_wall_s']:.0f} s wall):")
        print(format_tracking(off_report))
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
        print(f"\nmission in AUTO ({timings['mission_wall_s']:.0f} s wall):")
        print(format_tracking(auto_report))
    finally:
        srv.stop()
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
    }
    write_text_atomic(out / "report.json", json.dumps(report, indent=1))
    written.append(out / "report.json")
    print(f"\ndemo finished in {timings['total_wall_s']:.0f} s wall; wrote " + ", ".join(str(p) for p in written))
    print(f"note: mission.waypoints: {QGC_TAKEOFF_NOTE}")
    return 0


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
    d.add_argument("--config", default="configs/portal_crane.yaml", help=argparse.SUPPRESS)
    d.set_defaults(func=cmd_demo)
