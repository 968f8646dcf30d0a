"""``mission upload`` (mission, fence and rally, each uploaded and read back) and ``mission signing-setup``.

Bad input is one line naming the field or cause and a non-zero exit (MissionError), nothing half-written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from mavshared.errors import MissionError
from mission.commands.options import (
    add_signing_args,
    add_sortie_arg,
    crane_pose_line,
    flavour_arg,
    load_plan_arg,
    signing_key_arg,
    sortie_arg,
)


def _mission_source(path: Path, flavour: str, sortie: int | None = None):
    """(MissionSet, plan or None) from a plan directory / plan.json (its sortie ``sortie``), or an exported .plan /
    .waypoints file."""
    if path.is_file() and path.suffix in (".plan", ".waypoints"):
        from mission.outputs.export import load_mission_file

        if sortie is not None:
            raise MissionError(f"--sortie: {path} holds one mission; --sortie is for a plan directory", exit_code=2)
        return load_mission_file(path), None
    plan = sortie_arg(load_plan_arg(path), sortie)
    return None, plan


def vehicle_time_s(link, timeout_s: float = 5.0) -> float:
    """The vehicle's clock (time_boot_ms of a SYSTEM_TIME asked for, or of its next ATTITUDE), s; NaN if none comes.
    (ArduPilot streams nothing until asked: the request is what makes it answer.)"""
    from mission.flight.session.link import mavlink

    link.drain()  # what is queued is older than now
    link.send(
        link.mav.command_long_encode(
            link.target_system, link.target_component, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 2, 0, 0, 0, 0, 0, 0
        )
    )  # SYSTEM_TIME
    msg = link.recv_match(("SYSTEM_TIME", "ATTITUDE"), timeout_s)
    return msg.time_boot_ms / 1000.0 if msg is not None else math.nan


class TransferProgress:
    """One updating stderr line for a crew while items go up and come back ("MISSION upload 57/200", restarts
    named), only on a terminal: nothing in a pipe, a log or --json stdout. Call with (label, done, total)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.shown = False

    def __call__(self, label: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        text = f"{label}: {done}/{total}" if total else label
        self.stream.write(f"\r{text[:100]:<100}")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\r" + " " * 100 + "\r")
            self.stream.flush()
            self.shown = False


def read_home_for_upload(link, timeout_s: float = 3.0) -> dict | None:
    """HOME_POSITION if the vehicle has one (ArduPilot before its position estimate has none): None otherwise."""
    from mission.flight.session.link import mavlink

    link.send(
        link.mav.command_long_encode(
            link.target_system, link.target_component, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0
        )
    )
    msg = link.recv_match("HOME_POSITION", timeout_s)
    if msg is None:
        return None
    return {"lat_deg": msg.latitude / 1e7, "lon_deg": msg.longitude / 1e7, "alt_m": msg.altitude / 1000.0}


def cmd_upload(args) -> int:
    from mission.flight.items.build import build_mission
    from mission.flight.session.connect import connect
    from mission.flight.session.offboard import check_home
    from mission.flight.stream.setpoints import home_enu_of
    from mission.flight.transfer.upload_set import upload_mission_set

    flavour = flavour_arg(args.autopilot)
    path = Path(args.plan)
    if not path.exists():
        raise MissionError(f"plan: {path}: no such file or directory", exit_code=2)
    key = signing_key_arg(args)
    mission_set, plan = _mission_source(path, flavour or "px4", args.sortie)
    crane_pose_line(plan)
    link = connect(args.connect, flavour=flavour, timeout_s=args.timeout, signing_key=key)
    try:
        note = ""
        if plan is not None:
            home = read_home_for_upload(link)
            if home is not None:
                home_enu = home_enu_of(home, plan)
                off = check_home(plan, home_enu, args.max_home_offset)
                note = f"relative to the vehicle's home ({off:.1f} m from the take-off point)"
            else:
                home_enu = None
                note = "relative to the plan's take-off point (the vehicle reported no home yet)"
            mission_set = build_mission(
                plan,
                home_enu_m=home_enu,
                end=args.end,
                flavour=link.flavour,  # #9
                home_alt_amsl_m=None if home is None else home["alt_m"],
            )
        t = time.perf_counter()
        bar = TransferProgress()
        try:
            summary = upload_mission_set(link, mission_set, link.flavour, progress=bar)
        finally:
            bar.close()
        wall = time.perf_counter() - t
    finally:
        link.close()
    if args.json:
        print(
            json.dumps(
                {"autopilot": link.flavour, "connection": args.connect, **summary, "wall_s": round(wall, 3)}, indent=1
            )
        )
    else:
        from mission.flight.items.passes import passes_line

        parts = ", ".join(f"{k} {v['items']} items" for k, v in summary.items())
        line = passes_line(getattr(mission_set, "passes", {}), link.flavour)
        if line:
            print(f"mission upload: {line}")
        print(
            f"uploaded to {link.flavour} system {link.target_system} on {args.connect}: {parts}; "
            f"each read back and identical (per-field rules) in {wall:.2f} s" + (f"; altitudes {note}" if note else "")
        )
    return 0


def cmd_signing_setup(args) -> int:
    """``mission signing-setup --connect URL --signing-key-file F``: give the vehicle its MAVLink 2 signing key with
    SETUP_SIGNING, as MAVProxy's ``signing setup`` does (ArduPilot GCS_Signing.cpp handle_setup_signing: stored,
    active at once on every link), then check that its heartbeats come signed with it."""
    from mavshared.signing import setup_signing_message
    from mission.flight.session.connect import connect
    from mission.flight.session.link import SigningRequired, mavlink

    key = signing_key_arg(args)
    if key is None:
        raise MissionError(
            "signing-setup: give the key (--signing-key-file FILE, --signing-key HEX or MISSION_SIGNING_KEY)",
            exit_code=2,
        )
    try:
        link = connect(args.connect, timeout_s=args.timeout)
    except SigningRequired:  # it signs already and takes only signed frames here: with this key, or refused
        link = connect(args.connect, timeout_s=args.timeout, signing_key=key)
    try:
        msg = setup_signing_message(link.mav, link.target_system, link.target_component, key)
        link.send(msg)
        link.enable_signing(key)
        deadline = time.monotonic() + args.timeout
        signed = None
        while signed is None and time.monotonic() < deadline:
            signed = link.recv_match("HEARTBEAT", 1.0, lambda m: m.get_signed() and m.type != mavlink.MAV_TYPE_GCS)
            if signed is None:  # lost on the way, or not taken: once more (SETUP_SIGNING has no answer)
                link.send(msg)
    finally:
        link.close()
    if signed is None:
        why = (
            "this PX4 build has no MAVLink signing (no MAV_SIGN_CFG, SETUP_SIGNING ignored)"
            if link.flavour == "px4"
            else "it did not take the key (ArduPilot refuses while armed)"
        )
        raise MissionError(f"{args.connect}: the vehicle's heartbeats are still unsigned: {why}")
    print(
        f"signing key set on {link.flavour} system {link.target_system} via {args.connect}: its heartbeats now "
        "come signed with it; connect with the same key from now on"
    )
    return 0


def add_upload(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("upload", help="upload a plan's mission, geofence and rally point and verify them by read-back")
    p.add_argument(
        "plan", metavar="PLAN_OR_FILE", help="plan directory (or plan.json), or an exported .plan/.waypoints"
    )
    add_sortie_arg(p, "upload")
    p.add_argument(
        "--connect",
        required=True,
        metavar="URL",
        help="MAVLink connection: udp:HOST:PORT (listen, PX4 SITL 14540), tcp:HOST:PORT (ArduPilot SITL 5760), "
        "udpout:HOST:PORT, serial /dev/ttyACM0:57600",
    )
    p.add_argument("--autopilot", choices=None, help="px4 or ardupilot (default: from the heartbeat)")
    p.add_argument("--end", default="rtl", choices=("rtl", "land"), help="last mission item (default rtl)")
    p.add_argument(
        "--max-home-offset",
        type=float,
        default=20.0,
        metavar="M",
        help="refuse if the vehicle's home is farther than this from the take-off point (default 20 m)",
    )
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the autopilot's heartbeat")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_signing_args(p)
    p.set_defaults(func=cmd_upload)


def add_signing_setup(sub: argparse._SubParsersAction) -> None:
    g = sub.add_parser(
        "signing-setup",
        help="give a vehicle its MAVLink 2 signing key (SETUP_SIGNING) over a "
        "trusted link, and check that it signs with it",
    )
    g.add_argument(
        "--connect",
        required=True,
        metavar="URL",
        help="MAVLink connection (USB, or ArduPilot's SERIAL0: the key goes in clear)",
    )
    g.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the heartbeats")
    add_signing_args(g)
    g.set_defaults(func=cmd_signing_setup)
