"""The ``mission`` subcommands that write outputs (export, review, report), registered on the top-level parser.

Each handler loads its input, calls one library function and prints one line per file written; failures are
``MissionError``s, which the CLI prints as one line with a non-zero exit.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_export(args) -> int:
    from mission.flight.items.build import build_mission
    from mission.outputs.export import export, format_of
    from mission.planning.plan_io import load_plan

    fmt = format_of(args.out, args.format)  # before the (slower) plan load: a bad option fails at once
    plan = load_plan(args.plan)
    mission_set = build_mission(plan, end=args.end, flavour=args.autopilot)  # #9: items per autopilot
    path = export(plan, mission_set, fmt, args.out, autopilot=args.autopilot, rate_hz=args.rate_hz)
    if fmt == "plan":
        print(
            f"{fmt}: {path} ({len(mission_set.mission)} mission items, {len(mission_set.fence)} fence vertices, "
            f"{len(mission_set.rally)} rally point(s))"
        )
    elif fmt == "waypoints":  # QGC WPL 110 holds a mission only: say what it leaves out
        print(
            f"{fmt}: {path} ({len(mission_set.mission)} mission items; the format holds no fence or rally point: "
            f"export --format plan for those, or use mission upload)"
        )
    else:
        print(f"{fmt}: {path}")
    return 0


def cmd_review(args) -> int:
    from mission.outputs.recording.viewer import open_viewer

    open_viewer(args.recording, web=args.web, bind=args.bind, web_port=args.web_port, grpc_port=args.grpc_port)
    return 0


def cmd_report(args) -> int:
    from mission.outputs.report import write_report

    path = write_report(args.input, args.out, flight_log=args.flight_log, plan_path=args.plan, truth=args.truth)
    print(f"report: {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this stage's subcommands to ``mission``'s parser."""
    p = sub.add_parser("export", help="export a plan for QGroundControl, Mission Planner, Google Earth or as CSV")
    p.add_argument("plan", help="plan directory or plan.json (from 'mission plan')")
    p.add_argument(
        "--format",
        choices=("plan", "waypoints", "kml", "csv"),
        help="plan = QGC .plan, waypoints = QGC WPL 110 (Mission Planner), kml = Google Earth, "
        "csv = sampled setpoints (default: from the --out suffix)",
    )
    p.add_argument("--out", required=True, help="file to write (written atomically)")
    p.add_argument(
        "--autopilot",
        choices=("px4", "ardupilot"),
        default="px4",
        help="firmware the .plan is for (QGC firmwareType; default px4)",
    )
    p.add_argument("--end", choices=("rtl", "land"), default="rtl", help="last mission item (default rtl)")
    p.add_argument("--rate-hz", type=float, default=20.0, help="CSV sample rate (default 20 Hz)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("review", help="open the Rerun viewer on a recording (.rrd)")
    p.add_argument("recording", type=Path, help="a .rrd written by 'mission plan --record' or the demo")
    p.add_argument("--web", action="store_true", help="serve the web viewer instead of the native one (prints its URL)")
    p.add_argument(
        "--bind",
        default="127.0.0.1",
        help="address the web viewer listens on (default 127.0.0.1, this machine only; 0.0.0.0 for all)",
    )
    p.add_argument("--web-port", type=int, default=9090, help="web viewer HTTP port (default 9090)")
    p.add_argument("--grpc-port", type=int, default=9876, help="port the recording is served on (default 9876)")
    p.set_defaults(func=cmd_review)

    p = sub.add_parser("report", help="static HTML report (plan/side views, deviation, tracking error, tables)")
    p.add_argument("input", help="plan directory or plan.json, or a flight log (.jsonl) together with --plan")
    p.add_argument("--out", required=True, help="HTML file to write (written atomically)")
    p.add_argument(
        "--flight-log", help="flight log (JSONL from 'mission fly'/'mission demo') to add to a plan's report"
    )
    p.add_argument("--plan", help="the plan a flight log given as INPUT flew")
    p.add_argument(
        "--truth", help="motor thrusts for Fig. 10: the SITL's truth log (.npz) or the demo's recording (.rrd)"
    )
    p.set_defaults(func=cmd_report)
