"""The crew files fly: `mission export` writes the `.plan` and the `.waypoints` of a crane, a ground station reads
the file and uploads it with plain pymavlink, and the real PX4 SIH / ArduCopter flies it in AUTO with a MAVLink
camera (`mission fly --mode auto` only follows the flight: with --connect it uploads nothing).

- `.waypoints` is read with pymavlink's own `mavwp.MAVWPLoader` (what MAVProxy loads), each item turned into a
  MISSION_ITEM_INT as MAVProxy's wp module does it (`wp_to_mission_item_int`: frame as in the file, x/y =
  int(deg * 1e7)). Line 0 is the home: ArduCopter gets it at seq 0 (its home slot, as Mission Planner and MAVProxy
  send it); PX4 has no home slot and gets the items from line 1 (as QGroundControl reads a WPL file for it).
- `.plan` is read as QGroundControl's loader reads it (MissionController::_loadJsonMissionFileV2 and
  SimpleMissionItem::load: `mission.items[]` of SimpleItem, command, frame, params[7] with null = NaN, autoContinue;
  GeoFenceController: `geoFence.polygons[]`; RallyPointController: `rallyPoints.points[]`) and sent as QGC's
  PlanManager::_handleMissionRequest sends it (frame as stored, x/y = param5/6 * 1e7 truncated; for ArduPilot the
  planned home first, MAV_FRAME_GLOBAL, as MissionSettingsItem adds it); the fence as GeoFenceManager sends it
  (MAV_FRAME_GLOBAL vertices, param1 = vertex count, autocontinue 0), the rally point in
  MAV_FRAME_GLOBAL_RELATIVE_ALT. QGC's folding of the first DO_CHANGE_SPEED into its Mission Settings is not
  modelled here: the items are flown as the file holds them.

Two real flights (the CI budget: the suite's real vehicles share 2 cores): PX4 the default crane's `.plan`,
ArduCopter its `.waypoints`; after each flight the mission on the vehicle is read back and both files' items are
compared with it (the same items). The STS crane is flown by adding ("px4", "sts_crane", "waypoints") or
("ardupilot", "sts_crane", "plan") to FLIGHTS and selecting it with ``-k "px4 and sts_crane"`` (``sts`` alone also
matches ``tests``); PX4 from its `.waypoints`: closest 1.74-1.79 m by its estimate, 20/20 viewpoints, exit 0
(docs/field_guide.md). PX4's files are in AMSL at the plan's take-off point
(mission/flight/items/px4_auto.py): the vehicle boots there, at the plan's ground altitude, as a crew sets it down.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from pymavlink import mavwp
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from realutil import (
    CAMERA_PARAMS,
    REAL_SPEED,
    REPO,
    gcs_connect,
    gcs_upload,
    gcs_wait_standby,
    json_out,
    mission_cli,
    require,
    start_camera,
)

from harness.fidelity_auto import off_checked_lines
from harness.real_sitl import RealAutopilot, wait_heartbeat
from mavshared.mission_item import MISSION_TYPE_FENCE, MISSION_TYPE_MISSION, MISSION_TYPE_RALLY, MissionItem
from mission.flight.session.connect import connect
from mission.flight.stream.setpoints import takeoff_ground_lla
from mission.flight.transfer.download import download
from mission.flight.transfer.readback import compare
from mission.flight.transfer.verified_upload import without_home_slot
from mission.planning.plan_io import load_plan

#: (autopilot, crane config, the file flown): each firmware flies the default crane, each file is flown once
FLIGHTS = [
    ("px4", "portal_crane", "plan"),
    ("ardupilot", "portal_crane", "waypoints"),
]


# ---------------------------------------------------------------------------------------------- the files as read
def waypoints_messages(path, flavour: str) -> list:
    """The `.waypoints` as MAVProxy loads (mavwp) and sends it: MISSION_ITEM_INT messages from seq 0."""
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    wps = [loader.wp(i) for i in range(loader.count())]
    if flavour == "px4":
        wps = wps[1:]  # line 0 is the home
    return [
        mavlink.MAVLink_mission_item_int_message(
            0,
            0,
            k,
            w.frame,
            w.command,
            int(k == 0),
            w.autocontinue,
            w.param1,
            w.param2,
            w.param3,
            w.param4,
            int(w.x * 1.0e7),
            int(w.y * 1.0e7),
            w.z,
            MISSION_TYPE_MISSION,
        )
        for k, w in enumerate(wps)
    ]


def _qgc_param(v) -> float:
    return math.nan if v is None else float(v)


def plan_messages(path, flavour: str) -> dict[int, list]:
    """The `.plan` as QGroundControl loads and sends it: per mission type, MISSION_ITEM_INT messages from seq 0."""
    doc = json.loads(path.read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and doc["mission"]["version"] == 2
    rows = []  # (command, frame, params[7], autocontinue)
    if flavour == "ardupilot":
        lat, lon, alt = doc["mission"]["plannedHomePosition"]
        rows.append((mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, [0, 0, 0, 0, lat, lon, alt], True))
    for it in doc["mission"]["items"]:
        assert it["type"] == "SimpleItem", it
        rows.append((it["command"], it["frame"], [_qgc_param(p) for p in it["params"]], it["autoContinue"]))
    mission = [
        mavlink.MAVLink_mission_item_int_message(
            0,
            0,
            k,
            frame,
            command,
            int(k == 0),
            int(auto),
            *p[:4],
            int(p[4] * 1e7),
            int(p[5] * 1e7),
            p[6],
            MISSION_TYPE_MISSION,
        )
        for k, (command, frame, p, auto) in enumerate(rows)
    ]
    assert doc["geoFence"]["version"] == 2 and doc["rallyPoints"]["version"] == 2
    fence = []
    for poly in doc["geoFence"]["polygons"]:
        cmd = (
            mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            if poly["inclusion"]
            else mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        for lat, lon in poly["polygon"]:
            fence.append((cmd, mavlink.MAV_FRAME_GLOBAL, [len(poly["polygon"]), 0, 0, 0, lat, lon, 0], False))
    rally = [
        (mavlink.MAV_CMD_NAV_RALLY_POINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, [0, 0, 0, 0, lat, lon, alt], False)
        for lat, lon, alt in doc["rallyPoints"]["points"]
    ]
    out = {MISSION_TYPE_MISSION: mission}
    for mtype, rows_ in ((MISSION_TYPE_FENCE, fence), (MISSION_TYPE_RALLY, rally)):
        out[mtype] = [
            mavlink.MAVLink_mission_item_int_message(
                0,
                0,
                k,
                frame,
                command,
                0,
                int(auto),
                *map(float, p[:4]),
                int(p[4] * 1e7),
                int(p[5] * 1e7),
                float(p[6]),
                mtype,
            )
            for k, (command, frame, p, auto) in enumerate(rows_)
        ]
    return out


def addressed(msgs: list, conn) -> list:
    """The messages with the vehicle as their target."""
    for m in msgs:
        m.target_system, m.target_component = conn.target_system, conn.target_component
    return msgs


def as_items(msgs: list, flavour: str) -> list[MissionItem]:
    """The plan's items of a mission as sent (ArduPilot's home slot left out), for comparing with a read-back."""
    return without_home_slot([MissionItem.from_msg(m) for m in msgs], flavour, MISSION_TYPE_MISSION)


def off_checked_lines_m(log_path, plan) -> float:
    """The airborne track's farthest distance (m) from the straight lines build_mission checks, in the frame the
    mission's items are flown in (harness/fidelity_auto.py ``off_checked_lines``): what the firmware made of the
    lines between our waypoints (measured, not asserted: PX4 v1.16 leaves them, issue #23)."""
    return off_checked_lines(log_path, plan)[0]


def export(plan_dir, out, fmt: str, flavour: str) -> None:
    """`mission export PLAN --out FILE --format FMT --autopilot F`, the field guide's command."""
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "export",
            str(plan_dir),
            "--out",
            str(out),
            "--format",
            fmt,
            "--autopilot",
            flavour,
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def crane_plans(tmp_path_factory):
    """`mission plan` of a crane config, made on first use, once for the module."""
    plans: dict = {}

    def plan_of(crane: str):
        if crane not in plans:
            out = tmp_path_factory.mktemp(crane) / "plan"
            config = REPO / "configs" / f"{crane}.yaml"
            r = subprocess.run(
                [sys.executable, "-m", "mission", "plan", str(config), "--out", str(out)],
                capture_output=True,
                text=True,
                cwd=REPO,
            )
            assert r.returncode == 0, r.stderr
            plans[crane] = out
        return plans[crane]

    return plan_of


# ---------------------------------------------------------------------------------------------- the flights
@pytest.mark.timeout(1500)
@pytest.mark.parametrize(("flavour", "crane", "flown"), FLIGHTS)
def test_exported_file_flies_on_the_real_autopilot(flavour, crane, flown, crane_plans, tmp_path, record_property):
    """Every viewpoint reached, one confirmed image each, the closest approach to the crane within the tracking
    allowance of the safety margin (the corridor's half-width: tracking.violations), exit 0; and the mission on
    the vehicle afterwards is the items of both files."""
    require(flavour)
    plan_dir = crane_plans(crane)
    plan = load_plan(plan_dir)
    files = {fmt: tmp_path / f"crane.{fmt}" for fmt in ("plan", "waypoints")}
    for fmt, path in files.items():
        export(plan_dir, path, fmt, flavour)
    sent = {
        "plan": plan_messages(files["plan"], flavour),
        "waypoints": {MISSION_TYPE_MISSION: waypoints_messages(files["waypoints"], flavour)},
    }
    home = takeoff_ground_lla(plan)  # the crew sets the vehicle down at the take-off point
    params = CAMERA_PARAMS.get(flavour, {})
    with RealAutopilot(flavour, speed=REAL_SPEED, params=params, home=home) as ap:
        wait_heartbeat(ap)  # ArduCopter boots (and opens its serial ports) once a client is on 5760
        with start_camera(ap):
            gcs = gcs_connect(ap)
            try:
                gcs_wait_standby(gcs)
                for mtype, msgs in sent[flown].items():
                    gcs_upload(gcs, addressed(msgs, gcs), mtype)
            finally:
                gcs.close()
            log = tmp_path / "auto.jsonl"
            r = mission_cli(ap, "fly", str(plan_dir), "--mode", "auto", "--json", "--log", str(log), timeout_s=1400)
            rep = json_out(r)
        with ap.ns.entered():
            link = connect(ap.url, flavour=flavour, timeout_s=30.0)
        try:
            back = without_home_slot(download(link, MISSION_TYPE_MISSION), flavour, MISSION_TYPE_MISSION)
        finally:
            link.close()
    cfg = plan.config.planning
    summary = {
        "viewpoints_reached": sum(v["reached"] for v in rep["viewpoints"]),
        "viewpoints": len(rep["viewpoints"]),
        "images": rep["images_captured"],
        "closest_to_crane_m": rep["closest_to_crane_m"],
        "margin_m": cfg.safety_margin_m,
        "allowance_m": cfg.corridor_half_width_m,
        "off_checked_lines_m": round(off_checked_lines_m(log, plan), 2),
        "inspection_duration_s": rep["inspection_duration_s"],
        "wall_s": rep["wall_s"],
        "violations": rep["violations"],
    }
    record_property("flight", summary)
    print(f"{flavour} {crane} ({flown}):", json.dumps(summary))
    for fmt in ("plan", "waypoints"):
        assert compare(as_items(sent[fmt][MISSION_TYPE_MISSION], flavour), back, flavour) == [], fmt
    assert r.returncode == 0 and rep["violations"] == [], rep["violations"]
    assert len(rep["viewpoints"]) == len(plan.viewpoints)
    for v in rep["viewpoints"]:
        assert v["reached"] and v["capture_source"] in ("image", "feedback"), v
    # a viewpoint's second image (the real PX4 under load: two 0.4 s apart at one viewpoint) is counted, not given
    # to another viewpoint: each viewpoint's own is checked above
    assert rep["images_captured"] >= len(plan.viewpoints)
    assert rep["closest_to_crane_m"] >= cfg.safety_margin_m - cfg.corridor_half_width_m
