"""Exports read back by independent parsers and compared with the plan.

- ``.plan``: a JSON schema (below, written from QGC's "Plan File Format" doc) checked with ``jsonschema``; coordinates
  against the built mission items (1e-7 deg) and the plan's viewpoints (0.01 m);
- ``.waypoints``: pymavlink's ``mavwp.MAVWPLoader().load()``;
- KML: ``xml.etree`` (not simplekml, which wrote it);
- MAVSDK 4's ``MissionRaw.import_qgroundcontrol_mission`` / ``import_mission_planner_mission`` (the plugin needs a
  System, so a ground-station Mavsdk is connected to the built-in SITL first);
- round trip: export -> ``load_mission_file`` -> ``upload_verified`` to the built-in SITL (real UDP) -> read-back.
"""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from netutil import free_udp_port

from mavshared.errors import MissionError
from mavshared.frames import enu_to_ned, geodetic_to_enu
from mavshared.mission_item import (
    CMD_IMAGE_START_CAPTURE,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    GLOBAL_FRAMES,
    INT_FRAME_OF,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission.config import load_config
from mission.flight.items.build import build_mission, heading_deg
from mission.flight.items.px4_auto import (
    PX4_ACCEPTANCE_RADIUS_M,
    PX4_VIEWPOINT_ACCEPTANCE_M,
    VERTEX_HOLD_S_PX4,
    px4_anchor_amsl_m,
)
from mission.flight.session.link import mavlink
from mission.flight.stream.setpoints import sample_setpoints
from mission.flight.transfer.readback import compare
from mission.outputs.export import CSV_COLUMNS, home_enu_m, load_mission_file, parse_plan_document, write_exports
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "portal_crane.yaml"

NUM_OR_NULL = {"type": ["number", "null"]}
LATLON = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
#: QGC .plan as its file-format doc defines it, restricted to what our files must contain (SimpleItems only).
PLAN_SCHEMA = {
    "type": "object",
    "required": ["fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"],
    "properties": {
        "fileType": {"const": "Plan"},
        "version": {"const": 1},
        "groundStation": {"const": "QGroundControl"},
        "mission": {
            "type": "object",
            "required": [
                "version",
                "firmwareType",
                "vehicleType",
                "cruiseSpeed",
                "hoverSpeed",
                "plannedHomePosition",
                "items",
            ],
            "properties": {
                "version": {"const": 2},
                "firmwareType": {"enum": [12, 3]},
                "vehicleType": {"const": 2},
                "cruiseSpeed": {"type": "number", "exclusiveMinimum": 0},
                "hoverSpeed": {"type": "number", "exclusiveMinimum": 0},
                "globalPlanAltitudeMode": {"type": "integer"},
                "plannedHomePosition": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
                "items": {
                    "type": "array",
                    "minItems": 1,
                    "items": {
                        "type": "object",
                        "required": ["type", "command", "frame", "params", "autoContinue", "doJumpId"],
                        "additionalProperties": False,
                        "properties": {
                            "type": {"const": "SimpleItem"},
                            "command": {"type": "integer", "minimum": 0, "maximum": 65535},
                            "frame": {"enum": [0, 2, 3, 10]},  # QGC stores the non-INT frames
                            "params": {"type": "array", "items": NUM_OR_NULL, "minItems": 7, "maxItems": 7},
                            "autoContinue": {"type": "boolean"},
                            "doJumpId": {"type": "integer", "minimum": 1},
                            "AMSLAltAboveTerrain": NUM_OR_NULL,
                            "Altitude": {"type": "number"},
                            "AltitudeMode": {"enum": [0, 1, 2, 3, 4]},
                        },
                        "dependentRequired": {"Altitude": ["AltitudeMode", "AMSLAltAboveTerrain"]},
                    },
                },
            },
        },
        "geoFence": {
            "type": "object",
            "required": ["version", "polygons", "circles"],
            "properties": {
                "version": {"const": 2},
                "polygons": {
                    "type": "array",
                    "items": {
                        "type": "object",
                        "required": ["inclusion", "polygon", "version"],
                        "properties": {
                            "inclusion": {"type": "boolean"},
                            "version": {"const": 1},
                            "polygon": {"type": "array", "items": LATLON, "minItems": 3},
                        },
                    },
                },
                "circles": {"type": "array"},
            },
        },
        "rallyPoints": {
            "type": "object",
            "required": ["version", "points"],
            "properties": {
                "version": {"const": 2},
                "points": {
                    "type": "array",
                    "items": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
                },
            },
        },
    },
}


@pytest.fixture(scope="module", params=["portal_crane.yaml", "sts_crane.yaml"])
def planned(tmp_path_factory, request):
    """Both cranes of configs/ (a portal jib crane and a ship-to-shore gantry crane, issue #11)."""
    plan = plan_mission(load_config(CONFIG.parent / request.param))
    mission_set = build_mission(plan)
    out = tmp_path_factory.mktemp("exports")
    paths = write_exports(plan, mission_set, out)
    return plan, mission_set, {p.name: p for p in paths}


def site_enu(plan, lat, lon, alt_amsl):
    """Back to ENU with the mission's altitude convention (up = AMSL - ground)."""
    s = plan.config.site
    e, n, _ = geodetic_to_enu(
        np.array([lat, lon, s.ground_altitude_amsl_m]), s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m
    )
    return np.array([e, n, alt_amsl - s.ground_altitude_amsl_m])


def normalised(items: list[MissionItem]) -> list[MissionItem]:
    """What the file formats can and cannot carry: INT vs non-INT frame label (same datum), `current`."""
    return [replace(it, frame=INT_FRAME_OF.get(it.frame, it.frame), current=0) for it in items]


def test_write_exports_files(planned):
    _, _, files = planned
    assert sorted(files) == ["mission.kml", "mission.plan", "mission.waypoints", "setpoints.csv"]
    assert not [p for p in next(iter(files.values())).parent.iterdir() if p.name.startswith(".")]  # no temp files


def test_plan_file_schema_and_coordinates(planned):
    jsonschema = pytest.importorskip("jsonschema")
    plan, ms, files = planned
    doc = json.loads(files["mission.plan"].read_text())
    jsonschema.validate(doc, PLAN_SCHEMA)
    items = doc["mission"]["items"]
    assert len(items) == len(ms.mission)
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    home_alt = doc["mission"]["plannedHomePosition"][2]
    assert doc["mission"]["plannedHomePosition"] == pytest.approx(list(ms.home_lla), abs=1e-9)
    for it, src in zip(items, ms.mission):
        assert it["command"] == src.command
        p = it["params"]
        for a, b in zip(p[:4], src.params):
            assert (a is None and math.isnan(b)) or a == pytest.approx(b, abs=1e-9)
        if src.frame in GLOBAL_FRAMES:
            assert it["frame"] == 3 and it["AltitudeMode"] == 1 and it["Altitude"] == pytest.approx(src.z)
            assert abs(p[4] - src.x / 1e7) < 1e-7 and abs(p[5] - src.y / 1e7) < 1e-7
        else:
            assert it["frame"] == 2 and "Altitude" not in it
    # every viewpoint's waypoint where the plan put it, within 1 cm
    for vp in plan.viewpoints:
        p = items[ms.viewpoint_seqs[vp.name]]["params"]
        assert np.linalg.norm(site_enu(plan, p[4], p[5], home_alt + p[6]) - vp.position_enu_m) < 0.01
    fence = doc["geoFence"]["polygons"][0]
    assert fence["inclusion"] is True and len(fence["polygon"]) == len(ms.fence)
    for (lat, lon), it in zip(fence["polygon"], ms.fence):
        assert abs(lat - it.x / 1e7) < 1e-7 and abs(lon - it.y / 1e7) < 1e-7
    (rally,) = doc["rallyPoints"]["points"]
    assert np.linalg.norm(site_enu(plan, rally[0], rally[1], home_alt + rally[2]) - plan.start_enu_m) < 0.01


def test_plan_file_ardupilot_firmware(planned, tmp_path):
    from mission.outputs.export import plan_document

    _, ms, _ = planned
    assert plan_document(ms, "ardupilot")["mission"]["firmwareType"] == 3
    assert plan_document(ms, "px4")["mission"]["firmwareType"] == 12


def test_items_per_autopilot_and_their_exports(planned, tmp_path):
    """build_mission(flavour=...) sends each autopilot what it keeps and honours (docs/mission_protocol.md, "Items per
    autopilot"), and the exported files carry exactly that list: ArduCopter gets whole-second holds and 0 where it
    stores nothing (radius, yaw: its ROI sets the heading), PX4 the float hold, 0.25 m and the heading after an
    arrival waypoint at the same place (1 m, the vertex hold: mission/flight/items/px4_auto.py); both the
    rally point in frame 3 (PX4's RTL takes 0/3 only) and fence/rally autocontinue 0 (neither stores it)."""
    from mission.outputs.export import plan_document

    plan, px4, _ = planned
    ap = build_mission(plan, flavour="ardupilot")
    # PX4 arrives at each viewpoint on a waypoint of its own (1 m, the vertex hold) before the one it holds on
    arrivals = {seq - 1 for seq in px4.viewpoint_seqs.values()}
    px4_shared = [it for i, it in enumerate(px4.mission) if i not in arrivals]
    # the same items, but PX4's DO_CHANGE_SPEED before its take-off (test_the_start_is_a_waypoint_after_the_...)
    ap_in_px4_order = ap.mission[1::-1] + ap.mission[2:]
    assert [it.command for it in ap_in_px4_order] == [it.command for it in px4_shared]
    assert [(it.x, it.y, it.z) for it in ap_in_px4_order] == [(it.x, it.y, it.z) for it in px4_shared]
    hold = plan.config.planning.hold_s
    for name, seq in px4.viewpoint_seqs.items():
        vp = next(v for v in plan.viewpoints if v.name == name)
        assert px4.mission[seq].params == (hold, PX4_VIEWPOINT_ACCEPTANCE_M, 0.0, heading_deg(vp.yaw_enu_rad))
        arrival = px4.mission[seq - 1]
        assert arrival.command == mavlink.MAV_CMD_NAV_WAYPOINT and (arrival.x, arrival.y, arrival.z) == (
            px4.mission[seq].x,
            px4.mission[seq].y,
            px4.mission[seq].z,
        )
        assert arrival.params == (VERTEX_HOLD_S_PX4, PX4_ACCEPTANCE_RADIUS_M, 0.0, heading_deg(vp.yaw_enu_rad))
        ap_seq = ap.viewpoint_seqs[name]
        assert ap.mission[ap_seq].params == (float(math.ceil(hold)), 0.0, 0.0, 0.0)
        roi = next(it for it in reversed(ap.mission[:ap_seq]) if it.command == mavlink.MAV_CMD_DO_SET_ROI_LOCATION)
        assert np.linalg.norm(site_enu(plan, roi.lat_deg, roi.lon_deg, ap.home_lla[2] + roi.z) - vp.target_enu_m) < 0.02
    holds = build_mission(
        replace(
            plan,
            config=plan.config.model_copy(update={"planning": plan.config.planning.model_copy(update={"hold_s": 2.5})}),
        ),
        flavour="ardupilot",
    )
    assert {holds.mission[s].param1 for s in holds.viewpoint_seqs.values()} == {3.0}  # Copter truncates: round up
    for ms in (px4, ap):
        assert [(it.frame, it.autocontinue) for it in ms.rally] == [(FRAME_GLOBAL_RELATIVE_ALT, 0)]
        assert {it.autocontinue for it in ms.fence} == {0}
    doc = plan_document(ap, "ardupilot")
    items = doc["mission"]["items"]
    assert [it["params"][:4] for it in items] == [
        [None if math.isnan(p) else p for p in it.params] for it in ap.mission
    ]
    (tmp_path / "ap.plan").write_text(json.dumps(doc))
    back = load_mission_file(tmp_path / "ap.plan")
    assert compare(ap.mission, back.mission, "generic") == [] and compare(ap.rally, back.rally, "generic") == []
    assert back.rally[0].frame == FRAME_GLOBAL_RELATIVE_ALT  # kept for PX4's RTL, not turned into its INT twin


def test_the_start_is_a_waypoint_after_the_vertical_take_off(planned):
    """Both autopilots take off vertically where they armed; PX4 then flies to the take-off item's position at the
    cruise speed it has then (the real one flew 3.9 m/s there on a 3 m/s mission when the speed came after the
    take-off), ArduCopter goes straight on to the next navigation item (ModeAuto::takeoff_start). So PX4 gets its
    DO_CHANGE_SPEED before the take-off, and the plan's start is a waypoint of its own on both: without it the real
    ArduCopter flew from the top of its climb straight to the first viewpoint, 1.05 m into the portal crane
    (bench/real_autopilots.py, 2026-12-24) -- the line this test measures. The items do not depend on where home is
    horizontally (a mission uploaded before the vehicle knew its home is still the one flown)."""
    from mission.planning.scene import CraneScene, segment_clearance_lower_bound

    plan, _, _ = planned
    home = np.zeros(3)  # where both real SITLs arm: the site's origin, 16.8 m from the portal crane's start
    s = plan.config.site
    takeoff, speed, waypoint = (
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_DO_CHANGE_SPEED,
        mavlink.MAV_CMD_NAV_WAYPOINT,
    )
    for flavour, first in (("px4", [speed, takeoff, waypoint]), ("ardupilot", [takeoff, speed, waypoint])):
        ms = build_mission(plan, home_enu_m=home, flavour=flavour)
        assert [it.command for it in ms.mission[:3]] == first, flavour
        assert ms.mission[first.index(speed)].param2 == plan.config.vehicle.max_speed_m_s
        for it in (ms.mission[first.index(takeoff)], ms.mission[2]):
            at = site_enu(plan, it.lat_deg, it.lon_deg, s.ground_altitude_amsl_m + home[2] + it.z)
            assert np.linalg.norm(at - plan.start_enu_m) < 0.02, flavour
        elsewhere = build_mission(plan, home_enu_m=home + [3.0, -2.0, 0.0], flavour=flavour)
        assert [(it.command, it.x, it.y) for it in elsewhere.mission] == [(it.command, it.x, it.y) for it in ms.mission]
    top_of_climb = np.array([home[0], home[1], plan.start_enu_m[2]])
    first_after_start = plan.corrected_legs[0][1]
    skipped = segment_clearance_lower_bound(
        CraneScene.from_config(plan.config), top_of_climb[None], first_after_start[None], step_m=0.05
    )
    assert skipped[0] < 0.0  # the line the start waypoint keeps ArduCopter off goes through the crane


def test_px4_items_in_amsl_anchored_at_the_vehicles_home_altitude(planned):
    """With the vehicle's home altitude, PX4's positional mission items are AMSL (MAV_FRAME_GLOBAL_INT): that altitude
    + their height above home, because PX4 converts relative items with the home it republishes in flight (1.8-3.2
    m apart on the real SIH). Fence and rally, ArduCopter and exports stay relative; the anchor is read back off the
    items (``amsl_anchor_of``) for the check before an AUTO flight."""
    from mavshared.mission_item import FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT
    from mission.flight.items.build import amsl_anchor_of

    plan, rel, _ = planned
    home = np.zeros(3)
    rel = build_mission(plan, home_enu_m=home)
    amsl = build_mission(plan, home_enu_m=home, home_alt_amsl_m=12.345)
    assert amsl.altitude_anchor_amsl_m == 12.345 and rel.altitude_anchor_amsl_m is None
    positional = [i for i, it in enumerate(rel.mission) if it.frame == FRAME_GLOBAL_RELATIVE_ALT_INT]
    assert len(positional) > len(plan.viewpoints)
    for i, (r, a) in enumerate(zip(rel.mission, amsl.mission)):
        if i in positional:
            assert (a.frame, a.x, a.y) == (FRAME_GLOBAL_INT, r.x, r.y) and a.z == pytest.approx(r.z + 12.345, abs=1e-9)
        else:
            assert a == r
    assert amsl.fence == rel.fence and amsl.rally == rel.rally
    assert amsl_anchor_of(amsl.mission, rel.mission) == pytest.approx(12.345, abs=1e-6)
    assert amsl_anchor_of(rel.mission, rel.mission) is None
    ap = build_mission(plan, home_enu_m=home, flavour="ardupilot", home_alt_amsl_m=12.345)
    assert ap.altitude_anchor_amsl_m is None and {it.frame for it in ap.mission} == {it.frame for it in rel.mission}


def test_waypoints_load_with_pymavlink(planned):
    from pymavlink import mavwp

    plan, ms, files = planned
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(files["mission.waypoints"])) == len(ms.mission) + 1
    home = loader.wp(0)
    assert (home.seq, home.frame, home.command, home.current) == (0, 0, 16, 1)
    assert abs(home.x - ms.home_lla[0]) < 1e-6 and abs(home.y - ms.home_lla[1]) < 1e-6
    assert home.z == pytest.approx(ms.home_lla[2], abs=0.01)
    for src in ms.mission:
        w = loader.wp(src.seq + 1)
        assert (w.seq, w.command, w.autocontinue) == (src.seq + 1, src.command, src.autocontinue)
        assert INT_FRAME_OF.get(w.frame, w.frame) == src.frame
        for a, b in zip((w.param1, w.param2, w.param3, w.param4), src.params):
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-6)
        if src.frame in GLOBAL_FRAMES:
            assert abs(w.x - src.x / 1e7) < 1e-6 and abs(w.y - src.y / 1e7) < 1e-6
            assert w.z == pytest.approx(src.z, abs=0.01)
    for vp in plan.viewpoints:
        w = loader.wp(ms.viewpoint_seqs[vp.name] + 1)
        assert np.linalg.norm(site_enu(plan, w.x, w.y, home.z + w.z) - vp.position_enu_m) < 0.01


def test_load_mission_file_gives_the_built_items(planned):
    _, ms, files = planned
    back = load_mission_file(files["mission.plan"])
    assert back.mission == ms.mission or compare(ms.mission, back.mission, "generic") == []
    assert [it.frame for it in back.mission] == [it.frame for it in ms.mission]  # INT frames again
    assert compare(ms.fence, back.fence, "generic") == [] and compare(ms.rally, back.rally, "generic") == []
    assert back.home_lla == pytest.approx(ms.home_lla, abs=1e-12)
    wp = load_mission_file(files["mission.waypoints"])
    assert compare(ms.mission, wp.mission, "generic") == [] and wp.fence == [] and wp.rally == []
    assert [it.x for it in wp.mission] == [it.x for it in ms.mission]  # 8 decimals keep 1e-7 deg exactly


def test_kml_parses_and_matches_the_plan(planned):
    plan, ms, files = planned
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(files["mission.kml"]).getroot()
    marks = root.findall(".//k:Placemark", ns)
    by_name = {m.findtext("k:name", namespaces=ns): m for m in marks}
    line = by_name["trajectory (corridor-constrained minimum snap)"]
    assert line.findtext(".//k:LineString/k:altitudeMode", namespaces=ns) == "absolute"
    coords = np.array(
        [
            [float(v) for v in c.split(",")]
            for c in line.findtext(".//k:LineString/k:coordinates", namespaces=ns).split()
        ]
    )
    t = np.linspace(0.0, plan.after.duration_s, len(coords))
    back = np.array([site_enu(plan, lat, lon, alt) for lon, lat, alt in coords])
    assert np.abs(back - plan.after.evaluate(t)).max() < 0.01
    for vp in plan.viewpoints:
        m = by_name[vp.name]
        assert m.findtext(".//k:Point/k:altitudeMode", namespaces=ns) == "absolute"
        lon, lat, alt = (float(v) for v in m.findtext(".//k:Point/k:coordinates", namespaces=ns).split(","))
        assert np.linalg.norm(site_enu(plan, lat, lon, alt) - vp.position_enu_m) < 0.01
        desc = m.findtext("k:description", namespaces=ns)
        assert f"working distance {vp.working_distance_m:.2f} m" in desc and vp.part in desc
    assert {v.name for v in plan.viewpoints} <= set(by_name)
    fence = by_name["geofence (inclusion)"].findtext(".//k:outerBoundaryIs//k:coordinates", namespaces=ns).split()
    assert len(fence) == len(ms.fence) + 1  # closed ring
    lon, lat, _ = (float(v) for v in fence[0].split(","))
    assert abs(lat - ms.fence[0].x / 1e7) < 1e-7 and abs(lon - ms.fence[0].y / 1e7) < 1e-7
    lon, lat, alt = (
        float(v) for v in by_name["take-off (home)"].findtext(".//k:coordinates", namespaces=ns).split(",")
    )
    assert abs(lat - ms.home_lla[0]) < 1e-6 and abs(lon - ms.home_lla[1]) < 1e-6 and abs(alt - ms.home_lla[2]) < 0.01
    crane = by_name["crane footprint"].findtext(".//k:outerBoundaryIs//k:coordinates", namespaces=ns).split()
    assert len(crane) >= 4


def test_csv_matches_sample_setpoints(planned):
    plan, ms, files = planned
    with files["setpoints.csv"].open() as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == CSV_COLUMNS
    data = np.array(rows[1:], dtype=float)
    sp = sample_setpoints(plan, 20.0)
    assert len(data) == len(sp.t_s)
    col = {name: k for k, name in enumerate(CSV_COLUMNS)}
    enu = data[:, [col["e_m"], col["n_m"], col["u_m"]]]
    ned = data[:, [col["north_m"], col["east_m"], col["down_m"]]]
    assert np.abs(data[:, 0] - sp.t_s).max() < 1e-4
    assert np.abs(enu - sp.pos_enu_m).max() < 1e-5
    assert np.abs(ned - enu_to_ned(sp.pos_enu_m - home_enu_m(plan, ms))).max() < 1e-5
    assert np.abs(ned[0] - [0.0, 0.0, -plan.config.route.takeoff_altitude_m]).max() < 1e-5  # above home
    assert np.abs(data[:, col["v_down_m_s"]] + data[:, col["vu_m_s"]]).max() < 1e-5


def test_bad_input_one_line_and_nothing_written(tmp_path, planned):
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps({"format": "crane-mission-plan", "version": 1}))
    out = tmp_path / "out.plan"
    out.write_text("previous")
    r = subprocess.run(
        [sys.executable, "-m", "mission", "export", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "malformed plan" in r.stderr
    assert out.read_text() == "previous" and sorted(p.name for p in tmp_path.iterdir()) == ["out.plan", "plan.json"]
    r = subprocess.run(
        [sys.executable, "-m", "mission", "export", str(bad), "--out", str(tmp_path / "x.xyz")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode != 0 and "--format" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_plan_parse_errors_name_the_field(planned):
    from mission.outputs.export import plan_document

    _, ms, _ = planned
    doc = plan_document(ms)
    for mutate, expect in (
        (lambda d: d["rallyPoints"].__setitem__("version", 3), "rallyPoints.version 3"),
        (lambda d: d["mission"]["items"][2]["params"].pop(), "mission.items[2].params: expected 7 values"),
        (lambda d: d["mission"]["items"][1].pop("command"), "mission.items[1].command: missing"),
        (lambda d: d["mission"]["items"][3]["params"].__setitem__(4, "north"), "mission.items[3].params[4]"),
        (lambda d: d.__setitem__("version", 2), "version 2 (expected 1)"),
    ):
        d = json.loads(json.dumps(doc))
        mutate(d)
        with pytest.raises(MissionError, match=re.escape(expect)):
            parse_plan_document(d, "x.plan")


# ------------------------------------------------------------------------------------- MAVSDK and the SITL


@pytest.fixture(params=["px4", "ardupilot"])
def sitl_port(request):
    from sitl.server import SitlServer

    port = free_udp_port()
    srv = SitlServer(autopilot=request.param, speedup=5.0, out=f"udp:127.0.0.1:{port}")
    srv.start()
    srv.wait_ready()
    yield request.param, port
    srv.stop()


def from_mavsdk(it) -> MissionItem:
    return MissionItem(
        seq=it.seq,
        frame=it.frame,
        command=it.command,
        current=it.current,
        autocontinue=it.autocontinue,
        param1=it.param1,
        param2=it.param2,
        param3=it.param3,
        param4=it.param4,
        x=it.x,
        y=it.y,
        z=it.z,
        mission_type=it.mission_type,
    )


@pytest.mark.timeout(60)
def test_mavsdk_importers_parse_our_files(planned, sitl_port, tmp_path):
    """MAVSDK 4.1's importers need a MissionRaw plugin, i.e. a discovered System: a ground-station Mavsdk is
    connected to the built-in SITL first (PX4 and ArduPilot flavours: MAVSDK imports differently for each).
    What MAVSDK does differently from us, by design: it keeps the file's non-INT frame (3, 0), sets `current` on
    the first item of each list, leaves fence and rally autocontinue 0 (as we now build them: neither autopilot
    stores it there), and its Mission Planner importer keeps line 0
    (home) as a mission item. For ArduPilot it prepends a home item at seq 0: from plannedHomePosition (.plan), or
    a copy of the first line (.waypoints, whose first line already is home: home twice). The files are the ones
    exported for that firmware (``--autopilot``), and the path through the items MAVSDK kept clears the crane by the
    margin. MAVSDK's importers: cpp/src/mavsdk/plugins/mission_raw/mission_import.cpp (MAVSDK repository)."""
    mavsdk = pytest.importorskip("mavsdk")
    from loaders.check import Kept, kept_path_clearance_m
    from mavsdk.plugins.mission_raw import MissionRaw

    plan, _, _ = planned
    flavour, port = sitl_port
    ardupilot = flavour == "ardupilot"
    ms = build_mission(plan, flavour=flavour)  # the files for the firmware MAVSDK talks to
    files = {p.name: p for p in write_exports(plan, ms, tmp_path, autopilot=flavour)}
    mav = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        assert mav.add_any_connection(f"udpin://0.0.0.0:{port}").name == "SUCCESS"
        system = mav.first_autopilot(10.0)
        assert system is not None
        raw = MissionRaw(system)
        qgc = raw.import_qgroundcontrol_mission(str(files["mission.plan"]))
        got = [from_mavsdk(i) for i in qgc.mission_items]
        if ardupilot:
            home, got = got[0], [replace(i, seq=i.seq - 1) for i in got[1:]]
            assert (home.frame, home.command, home.x, home.y) == (
                FRAME_GLOBAL_INT,
                16,
                round(ms.home_lla[0] * 1e7),
                round(ms.home_lla[1] * 1e7),
            )
            assert home.z == pytest.approx(ms.home_lla[2], abs=1e-3)  # AMSL
        assert compare(normalised(ms.mission), normalised(got), "generic") == []
        clearance = kept_path_clearance_m(plan, Kept(normalised(got), ms.home_lla, 0))
        assert clearance >= plan.config.planning.safety_margin_m  # the straight path through what MAVSDK kept
        fence = [from_mavsdk(i) for i in qgc.geofence_items]
        assert compare(normalised(ms.fence), normalised(fence), "generic") == []
        assert all(i.frame == 0 for i in qgc.geofence_items)  # MAV_FRAME_GLOBAL, the twin of our GLOBAL_INT
        rally = [from_mavsdk(i) for i in qgc.rally_items]
        assert compare(normalised(ms.rally), normalised(rally), "generic") == []
        mp = raw.import_mission_planner_mission(str(files["mission.waypoints"]))
        got = [from_mavsdk(i) for i in mp.mission_items]
        if ardupilot:
            assert (got[0].x, got[0].y, got[0].z) == (got[1].x, got[1].y, got[1].z)  # home twice
            got = [replace(i, seq=i.seq - 1) for i in got[1:]]
        home, rest = got[0], [replace(i, seq=i.seq - 1) for i in got[1:]]
        assert (home.frame, home.command, home.x, home.y) == (
            0,
            16,
            round(ms.home_lla[0] * 1e7),
            round(ms.home_lla[1] * 1e7),
        )
        assert compare(normalised(ms.mission), normalised(rest), "generic") == []
        assert [i.x for i in rest] == [i.x for i in ms.mission]
        assert sum(i.command == CMD_IMAGE_START_CAPTURE for i in rest) == len(ms.capture_seqs)
    finally:
        mav.destroy()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_round_trip_export_load_upload_download(planned, flavour):
    """What `mission upload FILE` does: load the exported file, upload_verified to the SITL, read back."""
    from mission.flight.session.connect import connect
    from mission.flight.transfer.download import download
    from sitl.server import SitlServer

    _, ms, files = planned
    port = free_udp_port()
    with SitlServer(autopilot=flavour, speedup=5.0, out=f"udpin:127.0.0.1:{port}"):
        link = connect(f"udpout:127.0.0.1:{port}", timeout_s=5.0)
        try:
            for name in ("mission.plan", "mission.waypoints"):
                loaded = load_mission_file(files[name])
                lists = [(loaded.mission, ms.mission, MISSION_TYPE_MISSION)]
                if name == "mission.plan":
                    lists += [
                        (loaded.fence, ms.fence, MISSION_TYPE_FENCE),
                        (loaded.rally, ms.rally, MISSION_TYPE_RALLY),
                    ]
                for items, built, mission_type in lists:
                    back = upload_verified_items(link, items, mission_type)
                    assert compare(built, back, flavour) == [], (name, mission_type)
                    assert len(download(link, mission_type)) == len(built) + (
                        flavour == "ardupilot" and mission_type == MISSION_TYPE_MISSION
                    )
        finally:
            link.close()


def upload_verified_items(link, items, mission_type):
    from mission.flight.transfer.verified_upload import upload_verified

    return upload_verified(link, items, mission_type)


def test_saved_plan_exports_via_cli(tmp_path, planned, capsys):
    """`mission export` in-process (the subprocess path is covered by the bad-input test)."""
    from mission.cli import main

    plan, ms, _ = planned
    save_plan(plan, tmp_path / "plan")
    for fmt, name in (("plan", "m.plan"), ("waypoints", "m.waypoints"), ("kml", "m.kml"), ("csv", "s.csv")):
        assert main(["export", str(tmp_path / "plan"), "--format", fmt, "--out", str(tmp_path / name)]) == 0
    assert main(["export", str(tmp_path / "plan"), "--out", str(tmp_path / "a.plan"), "--autopilot", "ardupilot"]) == 0
    assert json.loads((tmp_path / "a.plan").read_text())["mission"]["firmwareType"] == 3
    out = capsys.readouterr().out.splitlines()
    # one line per file, and after the .waypoints the one line on QGC's take-off line (issue 13167)
    assert len(out) == 6 and out[0].startswith("plan: ") and "69 mission items" not in out[2]
    assert out[1].startswith("waypoints: ") and out[2].startswith("note: ") and "13167" in out[2]
    # PX4's files are anchored in AMSL at the plan's take-off point (mission/flight/items/px4_auto.py)
    anchored = build_mission(plan, home_alt_amsl_m=px4_anchor_amsl_m(plan))
    assert {it.frame for it in anchored.mission} - {it.frame for it in ms.mission} == {FRAME_GLOBAL_INT}
    assert compare(anchored.mission, load_mission_file(tmp_path / "m.plan").mission, "generic") == []
    assert compare(anchored.mission, load_mission_file(tmp_path / "m.waypoints").mission, "generic") == []
