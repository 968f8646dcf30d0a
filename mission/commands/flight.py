"""``mission fly``: the trajectory in offboard with our streamer, or the uploaded mission in AUTO, and the flight
report (``mission demo`` is mission/commands/demo.py). Bad input is one line naming the field or cause and a non-zero exit (MissionError).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mavshared.errors import MissionError
from mission.commands.builtin_sitl import DEFAULT_SITL_SPEEDUP, SITL_QUIET_STREAMS, sitl_process
from mission.commands.options import (
    add_signing_args,
    add_sortie_arg,
    crane_pose_line,
    flavour_arg,
    load_plan_arg,
    signing_key_arg,
    sortie_arg,
    status_line,
)
from mission.commands.upload import read_home_for_upload
from mission.flight.session.flight_options import (
    DEFAULT_GAINS,
    MAX_OFFSET_GAIN,
    MAX_SEND_AHEAD_S,
    SEND_AHEAD_S,
)
from mission.flight.session.flight_options import MAX_GAIN_PER_S as MAX_POSITION_FEEDBACK_PER_S

#: ``mission fly`` flew the whole flight but outside the plan's promises (``violations`` in the report and JSON)
EXIT_VIOLATIONS = 3


def new_log_path(folder: Path, stem: str) -> Path:
    """``folder/STEM-YYYYmmddTHHMMSSZ.jsonl`` (UTC), never an existing file: each flight keeps its own log."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    path, k = folder / f"{stem}-{stamp}.jsonl", 1
    while path.exists():
        k += 1
        path = folder / f"{stem}-{stamp}-{k}.jsonl"
    return path


def fly_offboard(
    plan,
    url: str,
    flavour: str | None,
    log_path: Path,
    opts,
    progress_enabled: bool,
    wind_note: str = "",
    signing_key: bytes | None = None,
):
    from mission.commands.flight_progress import FlightProgress
    from mission.flight.report.flight_report import offboard_report
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.connect import connect
    from mission.flight.session.offboard import fly_offboard

    log = FlightLog.create(log_path)  # before connecting: a log that cannot be written stops us on the ground
    try:
        link = connect(url, flavour=flavour, timeout_s=15.0, signing_key=signing_key)
    except BaseException:
        log.close()
        raise
    bar = FlightProgress(plan, progress_enabled)
    try:
        result = fly_offboard(link, plan, log, opts, status=status_line, progress=bar)
    finally:
        bar.close()
        log.close()
        link.close()
    # the plan as flown: re-timed to the vehicle's limits (mission/flight/stream/limits.py), its hover windows moved
    return result, offboard_report(FlightLog.load(log_path), result.flown_plan or plan)


def _vehicle_mission_of(link, plan, flavour: str):
    """The MissionSet of ``plan`` that is on the vehicle now: its mission downloaded and compared (the upload's
    read-back rules) with the plan's, built with the vehicle's home and either last item (RTL or LAND). Raises if
    it is not this plan's mission: AUTO must not fly a mission we cannot report on."""
    from mavshared.mission_item import MISSION_TYPE_MISSION
    from mission.flight.items.build import AMSL_ANCHOR_DRIFT_MAX_M, amsl_anchor_of, build_mission
    from mission.flight.stream.setpoints import home_enu_of
    from mission.flight.transfer.download import download
    from mission.flight.transfer.readback import compare
    from mission.flight.transfer.verified_upload import without_home_slot

    back = without_home_slot(download(link, MISSION_TYPE_MISSION), flavour, MISSION_TYPE_MISSION)
    if not back:
        raise MissionError(
            f"{link.connection_string}: the vehicle has no mission: upload it first (mission upload PLAN --connect URL)"
        )
    home = read_home_for_upload(link)
    home_enu = None if home is None else home_enu_of(home, plan)
    diffs = []
    for end in ("rtl", "land"):
        mission_set = build_mission(plan, home_enu_m=home_enu, end=end, flavour=flavour)  # #9
        # a PX4 mission in AMSL was anchored at the vehicle's home altitude when it was uploaded (build_mission)
        anchor = amsl_anchor_of(back, mission_set.mission)
        if anchor is not None:
            mission_set = build_mission(plan, home_enu_m=home_enu, end=end, flavour=flavour, home_alt_amsl_m=anchor)
        diffs = compare(mission_set.mission, back, flavour)
        if not diffs:
            if anchor is not None and home is not None and abs(anchor - home["alt_m"]) > AMSL_ANCHOR_DRIFT_MAX_M:
                raise MissionError(
                    f"{link.connection_string}: the mission on the vehicle was uploaded against a "
                    f"home altitude {anchor - home['alt_m']:+.1f} m from its home now: upload it "
                    "again (mission upload PLAN --connect URL)"
                )
            return mission_set
    raise MissionError(
        f"{link.connection_string}: the mission on the vehicle is not this plan's ({len(diffs)} "
        f"difference(s), first: {diffs[0]}): upload it first (mission upload PLAN --connect URL)"
    )


def _fly_auto(
    plan, url: str, flavour: str | None, log_path: Path, opts, upload_first: bool, signing_key: bytes | None = None
):
    """The plan's mission flown in AUTO: uploaded first (``upload_first``, the built-in SITL) or found on the vehicle."""
    from mission.flight.items.build import build_mission
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.report.mission_report import mission_report
    from mission.flight.session.auto_mission import fly_mission
    from mission.flight.session.connect import connect
    from mission.flight.transfer.upload_set import upload_mission_set

    log = FlightLog.create(log_path)
    try:
        link = connect(url, flavour=flavour, timeout_s=15.0, signing_key=signing_key)
    except BaseException:
        log.close()
        raise
    try:
        if upload_first:
            home = read_home_for_upload(link)
            mission_set = build_mission(
                plan,
                end=opts.end,
                flavour=link.flavour,  # #9
                home_alt_amsl_m=None if home is None else home["alt_m"],
            )
            upload_mission_set(link, mission_set, link.flavour)
        else:
            mission_set = _vehicle_mission_of(link, plan, link.flavour)
        status_line(
            f"flying the uploaded mission in AUTO: {len(mission_set.mission)} items, "
            f"{len(mission_set.viewpoint_seqs)} viewpoints"
        )
        result = fly_mission(link, mission_set, log, opts, status=status_line)
    finally:
        log.close()
        link.close()
    return result, mission_report(FlightLog.load(log_path), plan)


def cmd_fly(args) -> int:
    from mission.commands.flight_progress import format_tracking
    from mission.flight.report.flight_report import report_json
    from mission.flight.session.flight_options import FlightOptions

    flavour = flavour_arg(args.autopilot)
    if (args.connect is None) == (not args.sitl):
        raise MissionError("fly: give exactly one of --connect URL or --sitl", exit_code=2)
    if not (1.0 <= args.rate <= 200.0):
        raise MissionError(f"--rate: {args.rate:g} Hz is outside 1..200 Hz", exit_code=2)
    if args.wind and not args.sitl:
        raise MissionError("--wind: only with --sitl (the built-in SITL's wind model)", exit_code=2)
    for name, gain in (("--position-feedback", args.position_feedback), ("--yaw-feedback", args.yaw_feedback)):
        if gain is not None and not (0.0 <= gain <= MAX_POSITION_FEEDBACK_PER_S):
            raise MissionError(f"{name}: {gain:g} 1/s is outside 0..{MAX_POSITION_FEEDBACK_PER_S:g} 1/s", exit_code=2)
    if args.send_ahead is not None and not (0.0 <= args.send_ahead <= MAX_SEND_AHEAD_S):
        raise MissionError(f"--send-ahead: {args.send_ahead:g} s is outside 0..{MAX_SEND_AHEAD_S:g} s", exit_code=2)
    if args.position_offset is not None and not (0.0 <= args.position_offset <= MAX_OFFSET_GAIN):
        raise MissionError(
            f"--position-offset: {args.position_offset:g} is outside 0..{MAX_OFFSET_GAIN:g} (the loop "
            "is stable below 1)",
            exit_code=2,
        )
    key = signing_key_arg(args)
    plan = sortie_arg(load_plan_arg(args.plan), args.sortie)
    crane_pose_line(plan)
    plan_dir = Path(args.plan) if Path(args.plan).is_dir() else Path(args.plan).parent
    auto = args.mode == "auto"
    log_name = ("flight_mission" if auto else "flight_offboard") + (f"_sortie{args.sortie}" if args.sortie else "")
    log_path = Path(args.log) if args.log else new_log_path(plan_dir, log_name)
    srv = None
    speedup = args.speedup if args.speedup is not None else (DEFAULT_SITL_SPEEDUP if args.sitl else 1.0)
    opts = FlightOptions(
        rate_hz=args.rate,
        end=args.end,
        speedup_hint=speedup,
        capture=True,
        require_camera=not args.no_camera,
        max_home_offset_m=args.max_home_offset,
        quiet_streams=SITL_QUIET_STREAMS if args.sitl else (),
        position_feedback_gain_per_s=args.position_feedback,
        position_offset_gain=args.position_offset,
        send_ahead_s=args.send_ahead,
        yaw_feedback_gain_per_s=args.yaw_feedback,
    )
    t0 = time.perf_counter()
    try:
        if args.sitl:
            srv = sitl_process(
                plan,
                flavour or "px4",
                speedup,
                wind=args.wind,
                fidelity=args.sitl_fidelity,
                signing_key=key,
                seed=args.seed,
            ).start()
            url = srv.url
        else:
            url = args.connect
        if auto:
            result, report = _fly_auto(plan, url, flavour, log_path, opts, upload_first=args.sitl, signing_key=key)
        else:
            result, report = fly_offboard(plan, url, flavour, log_path, opts, not args.json, signing_key=key)
    finally:
        if srv is not None:
            srv.stop()
    wall = time.perf_counter() - t0
    if args.json:
        out = report_json(report)
        out.update(
            {
                "mode": args.mode,
                # offboard: the trajectory's; AUTO: the inspection proper (end of the take-off item to the start of
                # the last item, as offboard's), and MISSION_START to landed and disarmed beside it
                "inspection_duration_s": round(
                    report.inspection_s if auto and report.inspection_s is not None else result.duration_s, 1
                ),
                "autopilot": result.flavour,
                "wind": bool(args.wind),
                "speedup": speedup,
                "rate_hz": args.rate,
                "late_setpoints_skipped": result.late_skipped,
                "wall_s": round(wall, 2),
                "log": str(log_path),
            }
        )
        if auto:
            out["mission_duration_s"] = round(result.duration_s, 1)
        if args.sitl:  # which built-in: an ideal-mode figure is not a prediction of a real autopilot's
            out["sitl_fidelity"] = args.sitl_fidelity
            out["sitl_seed"] = args.seed
        if result.limits is not None:  # the vehicle's limits and the re-timing (mission/flight/stream/limits.py)
            out["limits"] = result.limits
        print(json.dumps(out, indent=1))
    else:
        print(
            f"flew {len(plan.viewpoints)} viewpoints {'in AUTO' if auto else 'offboard'} on {result.flavour} ({f'SITL x{speedup:g}, {args.sitl_fidelity}' if args.sitl else url}"
            f"{', wind 5 m/s + gusts' if args.wind else ''}) in {wall:.1f} s wall; log {log_path}"
        )
        print(format_tracking(report))
    if args.json:  # (the text table lists them already)
        for v in report.violations:
            print(f"mission fly: violation: {v}", file=sys.stderr)
    return EXIT_VIOLATIONS if report.violations else 0


def add_fly(sub: argparse._SubParsersAction) -> None:
    f = sub.add_parser(
        "fly",
        help="fly a plan's trajectory in offboard (PX4) / guided (ArduPilot) with our streamer",
        epilog="exit status: 0 flown within the plan's promises, 1 failed, 2 bad input, 3 flown with "
        "violations (closer to the crane than the margin less the corridor's half-width, out of "
        "the corridor, over the speed "
        "limit, a viewpoint missed or without its image; listed in the report and JSON)",
    )
    f.add_argument("plan", help="plan directory (or plan.json)")
    add_sortie_arg(f, "fly")
    f.add_argument("--connect", metavar="URL", help="MAVLink connection of the vehicle (see 'mission upload')")
    f.add_argument(
        "--sitl", action="store_true", help="start the built-in SITL in this process, home at the take-off point"
    )
    f.add_argument("--autopilot", help="px4 or ardupilot (default: from the heartbeat; px4 with --sitl)")
    f.add_argument(
        "--speedup",
        type=float,
        help=f"SITL speed-up (default {DEFAULT_SITL_SPEEDUP:g}); with --connect only a hint for the clock estimate",
    )
    f.add_argument("--rate", type=float, default=50.0, metavar="HZ", help="setpoint rate (default 50 Hz)")
    f.add_argument("--wind", action="store_true", help="with --sitl: configs/wind_5ms.yaml (5 m/s + gusts)")
    f.add_argument(
        "--sitl-fidelity",
        default="autopilot",
        choices=("autopilot", "ideal"),
        help="with --sitl: autopilot = the flavour's own controller and vehicle as measured on the real "
        "autopilot; ideal = the paper's geometric controller (experiments; figures labelled ideal)",
    )
    f.add_argument(
        "--seed",
        type=int,
        default=0,
        help="with --sitl: its random processes (the PX4 flavour's estimate error, the gusts; default 0)",
    )
    f.add_argument(
        "--end",
        default="land",
        choices=("land", "rtl"),
        help="after the trajectory, which ends above the take-off point: land there (default) or RTL",
    )
    f.add_argument(
        "--max-home-offset",
        type=float,
        default=20.0,
        metavar="M",
        help="refuse to fly if home is farther than this from the take-off point (default 20 m)",
    )
    f.add_argument(
        "--mode",
        default="offboard",
        choices=("offboard", "auto"),
        help="offboard (default): stream the trajectory in OFFBOARD/GUIDED; auto: fly in AUTO the mission already "
        "on the vehicle, uploaded by 'mission upload' or by a ground station from an exported .plan/.waypoints "
        "(read back and checked against this plan first; nothing is uploaded, except with --sitl)",
    )
    f.add_argument(
        "--position-feedback",
        type=float,
        default=None,
        metavar="K",
        help="offboard on PX4: add K (setpoint - estimate) to the velocity sent, K in 1/s, 0..5, 0 = off "
        "(default 3 on PX4; refused on ArduPilot, which takes --position-offset; "
        "docs/flight.md, 'Position and heading feedback')",
    )
    f.add_argument(
        "--position-offset",
        type=float,
        default=None,
        metavar="G",
        help=f"offboard: add G (setpoint - estimate) to the position sent, G dimensionless, "
        f"0..{MAX_OFFSET_GAIN:g}, 0 = off (default {DEFAULT_GAINS['ardupilot'][1]:g} on ArduPilot, "
        f"{DEFAULT_GAINS['px4'][1]:g} on PX4)",
    )
    f.add_argument(
        "--send-ahead",
        type=float,
        default=None,
        metavar="S",
        help=f"offboard: send each setpoint S seconds before the moment it is for, 0..{MAX_SEND_AHEAD_S:g} "
        f"(default {SEND_AHEAD_S['px4']:g} on PX4, {SEND_AHEAD_S['ardupilot']:g} on ArduPilot; 0 = on time; "
        "docs/flight.md 'Sent ahead of their moment')",
    )
    f.add_argument(
        "--yaw-feedback",
        type=float,
        default=None,
        metavar="K",
        help="offboard: add K (yaw setpoint - yaw estimate) to the yaw rate sent, K in 1/s, 0..5, 0 = off "
        "(default 2; docs/flight.md, 'Position and heading feedback')",
    )
    f.add_argument(
        "--no-camera",
        action="store_true",
        help="fly without images: no capture asked for, none judged (default: before arming, check that the "
        "vehicle will take them and refuse in one line if not; docs/field_guide.md, 'Camera')",
    )
    f.add_argument("--json", action="store_true", help="print the flight report as JSON")
    f.add_argument(
        "--log",
        metavar="FILE",
        help="flight log (JSONL; default a new PLAN/flight_offboard-<UTC time>.jsonl, "
        "flight_mission-<UTC time>.jsonl with --mode auto)",
    )
    add_signing_args(f)
    f.set_defaults(func=cmd_fly)
