"""The ``mission`` subcommands that write outputs (export, review, report), registered on the top-level parser.

Each handler loads its input, calls one library function and prints one line per file written; failures are
``MissionError``s, which the CLI prints as one line with a non-zero exit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mavshared.errors import MissionError
from mission.commands.options import add_sortie_arg


def cmd_export(args) -> int:
    from mission.commands.options import sortie_arg
    from mission.outputs.export import format_of
    from mission.planning.plan_io import load_plan

    kmz = args.format == "kmz" or (args.format is None and Path(args.out).suffix.lower() == ".kmz")
    if kmz:
        from mission.outputs.dji_wpml.products import drone_and_payload

        if args.drone is None:
            raise MissionError("--drone: required with --format kmz (m30, m30t, m300 or m350)", exit_code=2)
        drone_and_payload(args.drone, args.payload)  # before the (slower) plan load: a bad option fails at once
    fmt = None if kmz else format_of(args.out, args.format)
    plan = sortie_arg(load_plan(args.plan), args.sortie, allow_all=True)
    out = Path(args.out)
    # a split plan without --sortie: one file per sortie, its number in the name (mission_sortie2.plan)
    targets = (
        [(plan, out)]
        if not plan.sorties
        else [(s, out.with_name(f"{out.stem}_sortie{k + 1}{out.suffix}")) for k, s in enumerate(plan.sorties)]
    )
    if fmt is None:
        for p, path in targets:
            _export_kmz(p, path, args)
        return 0
    missions = [_mission_set(p, args) for p, _ in targets]  # all built (and checked) before any file is written
    for (p, path), mission_set in zip(targets, missions):
        _export_one(p, mission_set, path, fmt, args)
    return 0


def _mission_set(plan, args):
    from mission.flight.items.build import build_mission
    from mission.flight.items.px4_auto import px4_anchor_amsl_m

    # PX4 moves relative items with its home in flight: its files are in AMSL (mission/flight/items/px4_auto.py)
    anchor = px4_anchor_amsl_m(plan) if args.autopilot == "px4" else None
    return build_mission(plan, end=args.end or "rtl", flavour=args.autopilot, home_alt_amsl_m=anchor)


def _export_one(plan, mission_set, out: Path, fmt: str, args) -> None:
    from mission.outputs.export import QGC_TAKEOFF_NOTE, export

    path = export(plan, mission_set, fmt, out, autopilot=args.autopilot, rate_hz=args.rate_hz)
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
        print(f"note: {QGC_TAKEOFF_NOTE}")
    else:
        print(f"{fmt}: {path}")


def _export_kmz(plan, out: Path, args) -> None:
    from mission.outputs.dji_wpml.kmz import write_kmz
    from mission.outputs.dji_wpml.products import drone_and_payload

    drone, payload = drone_and_payload(args.drone, args.payload)
    path, w = write_kmz(plan, out, drone.name, payload.name, args.height_mode, args.end or "land")
    shots = sum(p.shot is not None for p in w.points)
    print(
        f"kmz: {path} ({drone.label}, {payload.label}; {len(w.points)} waypoints, {shots} photos; heights "
        f"{'relative to the take-off point' if w.height_mode == 'relative' else 'WGS84 ellipsoidal'}; "
        f"finish {w.finish_action}; straight lines {w.clearance_m:.2f} m from the crane)"
    )


def cmd_review(args) -> int:
    from mission.outputs.recording.viewer import open_viewer

    open_viewer(args.recording, web=args.web, bind=args.bind, web_port=args.web_port, grpc_port=args.grpc_port)
    return 0


def cmd_report(args) -> int:
    from mission.outputs.report import write_report

    path = write_report(
        args.input, args.out, flight_log=args.flight_log, plan_path=args.plan, truth=args.truth, sortie=args.sortie
    )
    print(f"report: {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this stage's subcommands to ``mission``'s parser."""
    from mission.outputs.formats import FORMAT_INFO as FORMATS

    p = sub.add_parser(
        "export",
        help="export a plan for QGroundControl, Mission Planner, DJI Pilot 2 / FlightHub 2, Google Earth or as CSV",
    )
    p.add_argument("plan", help="plan directory or plan.json (from 'mission plan')")
    add_sortie_arg(p, "export", "; without it each sortie gets its own file, _sortieK before the suffix")
    p.add_argument(
        "--format",
        choices=(*FORMATS, "kmz"),
        help=", ".join(f"{f.name} = {f.tool} ({'/'.join(f.suffixes)})" for f in FORMATS.values())
        + ", kmz = DJI Pilot 2 / FlightHub 2 (.kmz) (default: from the --out suffix)",
    )
    p.add_argument("--out", required=True, help="file to write (written atomically)")
    p.add_argument(
        "--autopilot",
        choices=("px4", "ardupilot"),
        default="px4",
        help="firmware the mission is built for, in every format (default px4): the items' order (PX4: speed, then "
        "take-off; ArduPilot: take-off, then speed), the viewpoint hold (ArduPilot: whole seconds, rounded up), the "
        "acceptance radius and headings (ArduPilot: 0, where it stores nothing), the .plan's firmwareType "
        "(12 / 3); the KML and the CSV do not depend on it",
    )
    p.add_argument(
        "--end",
        choices=("rtl", "land"),
        help="last mission item (default rtl); kmz: the finish action, land = autoLand below the last waypoint "
        "(the default), rtl = goHome",
    )
    p.add_argument("--drone", help="kmz: the DJI aircraft, m30, m30t, m300 or m350 (required)")
    p.add_argument(
        "--payload",
        help="kmz: the camera, one the drone carries (m30/m30t: their own; m300: h20t (default), h20, h20n, h30t, "
        "h30; m350: h30t (default), h30, h20t, h20, h20n)",
    )
    p.add_argument(
        "--height-mode",
        default="relative",
        help="kmz: heights relative to the take-off point (default) or WGS84 ellipsoidal (AMSL through EGM96)",
    )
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
    add_sortie_arg(p, "report on", "; a flight log of one needs it")
    p.add_argument(
        "--truth", help="motor thrusts for Fig. 10: the SITL's truth log (.npz) or the demo's recording (.rrd)"
    )
    p.set_defaults(func=cmd_report)
