"""QGroundControl ``.plan`` (JSON), written as QGC writes it and read back.

https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/file_formats/plan.html; QGC's MissionController::save and
_loadJsonMissionFileV2: file version 1, mission version 2, geoFence version 2, rallyPoints version 2 (MAVSDK's
importer rejects anything else), SimpleItems in the non-INT frames QGC stores (3 = relative altitude, 0 = AMSL,
2 = no position) with ``params`` = [param1..4, lat, lon, alt] and ``null`` for NaN. ``cruiseSpeed``/``hoverSpeed``
are JSON integers: Mission Planner reads them into ``int`` (ExtLibs/Utilities/MissionFile.cs ``Mission``) and
Newtonsoft's integer reader throws on ``3.0``; QGC writes whole doubles that way too (QJsonDocument).
"""

from __future__ import annotations

import json
import math
from typing import Any

from mavshared.errors import MissionError
from mavshared.mission_item import (
    CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    CMD_NAV_FENCE_CIRCLE_INCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_RALLY_POINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission.flight.items.build import MissionSet
from mission.flight.session.link import mavlink
from mission.outputs.files.items_io import file_frame, item_from_file, num, speed_of, xy_values

#: MAV_AUTOPILOT of the .plan ``firmwareType``; MAV_TYPE_QUADROTOR for ``vehicleType``.
FIRMWARE_TYPE = {"px4": mavlink.MAV_AUTOPILOT_PX4, "ardupilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}  # 12, 3
VEHICLE_TYPE_QUADROTOR = mavlink.MAV_TYPE_QUADROTOR  # 2
#: QGC's AltitudeMode (its AltMode enum) per stored frame: 1 Relative (to home), 2 Absolute (AMSL),
#: 4 TerrainFrame (MAV_FRAME_GLOBAL_TERRAIN_ALT); 3 CalcAboveTerrain is an AMSL altitude QGC derives itself.
ALTITUDE_MODE = {FRAME_GLOBAL_RELATIVE_ALT: 1, FRAME_GLOBAL: 2, FRAME_GLOBAL_TERRAIN_ALT: 4}


def json_or_null(v: float) -> float | None:
    """QGC writes NaN params as null."""
    return None if isinstance(v, float) and math.isnan(v) else float(v)


def qgc_simple_item(item: MissionItem) -> dict[str, Any]:
    """One MissionItem as a QGC SimpleItem (doJumpId is 1-based: QGC numbers items from 1)."""
    frame = file_frame(item)
    lat, lon = xy_values(item)
    out: dict[str, Any] = {}
    if frame in ALTITUDE_MODE:  # QGC writes the altitude block for items that carry a coordinate
        out.update({"AMSLAltAboveTerrain": None, "Altitude": float(item.z), "AltitudeMode": ALTITUDE_MODE[frame]})
    out.update(
        {
            "autoContinue": bool(item.autocontinue),
            "command": int(item.command),
            "doJumpId": item.seq + 1,
            "frame": frame,
            "params": [json_or_null(p) for p in item.params] + [lat, lon, json_or_null(float(item.z))],
            "type": "SimpleItem",
        }
    )
    return out


def _fence_document(fence: list[MissionItem]) -> dict[str, Any]:
    """geoFence v2: consecutive polygon vertices grouped by their vertex count (param1), circles as QGC has them."""
    polygons, circles, k = [], [], 0
    while k < len(fence):
        it = fence[k]
        if it.command in (CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            n = int(round(it.param1))
            group = fence[k : k + n]
            if n < 3 or len(group) != n or any(g.command != it.command for g in group):
                raise MissionError(f"fence item seq {it.seq}: polygon of {n} vertices is incomplete")
            polygons.append(
                {
                    "inclusion": it.command == CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    "polygon": [[g.x / 1e7, g.y / 1e7] for g in group],
                    "version": 1,
                }
            )
            k += n
        elif it.command in (CMD_NAV_FENCE_CIRCLE_INCLUSION, CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            circles.append(
                {
                    "circle": {"center": [it.x / 1e7, it.y / 1e7], "radius": float(it.param1)},
                    "inclusion": it.command == CMD_NAV_FENCE_CIRCLE_INCLUSION,
                    "version": 1,
                }
            )
            k += 1
        else:
            raise MissionError(f"fence item seq {it.seq}: command {it.command} is not a fence vertex or circle")
    return {"circles": circles, "polygons": polygons, "version": 2}


def whole_speed_m_s(speed_m_s: float) -> int:
    """``cruiseSpeed``/``hoverSpeed`` as the JSON integer Mission Planner's ``int`` fields take (its Newtonsoft reader
    throws on ``3.0``): the nearest whole m/s, at least 1. QGC uses them for its time estimate and as the default
    speed; the mission's DO_CHANGE_SPEED item carries the exact planned speed."""
    if not math.isfinite(speed_m_s) or speed_m_s <= 0:
        raise MissionError(f"mission cruise speed: {speed_m_s} m/s is not a positive number")
    return max(1, int(math.floor(speed_m_s + 0.5)))


def plan_document(mission_set: MissionSet, autopilot: str = "px4") -> dict[str, Any]:
    """The .plan JSON object of a MissionSet. ``autopilot`` sets ``firmwareType`` (QGC picks its command set by it)."""
    if autopilot not in FIRMWARE_TYPE:
        raise MissionError(f"--autopilot: {autopilot!r} is not px4 or ardupilot")
    if not mission_set.mission:
        raise MissionError("mission: no items (QGC requires at least one mission item)")
    speed = whole_speed_m_s(mission_set.cruise_speed_m_s)
    lat, lon, alt = mission_set.home_lla
    for it in mission_set.rally:
        if it.frame not in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            raise MissionError(
                f"rally item seq {it.seq}: frame {it.frame} is not relative altitude, "
                f"which is what .plan rally points mean"
            )
    return {
        "fileType": "Plan",
        "geoFence": _fence_document(mission_set.fence),
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": FIRMWARE_TYPE[autopilot],
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": speed,
            "items": [qgc_simple_item(it) for it in mission_set.mission],
            "plannedHomePosition": [float(lat), float(lon), float(alt)],
            "vehicleType": VEHICLE_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [[it.x / 1e7, it.y / 1e7, float(it.z)] for it in mission_set.rally], "version": 2},
        "version": 1,
    }


def plan_text(mission_set: MissionSet, autopilot: str = "px4") -> str:
    return json.dumps(plan_document(mission_set, autopilot), indent=4, allow_nan=False) + "\n"


def parse_plan_document(data: object, source: str = "plan") -> MissionSet:
    """A QGC .plan object -> MissionSet (mission, fence, rally); raises MissionError naming the bad field."""
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise MissionError(f'{source}: fileType is not "Plan"')
    if data.get("version") != 1:
        raise MissionError(f"{source}: version {data.get('version')!r} (expected 1)")
    mission = data.get("mission")
    if not isinstance(mission, dict):
        raise MissionError(f"{source}: mission: missing")
    if mission.get("version") != 2:
        raise MissionError(f"{source}: mission.version {mission.get('version')!r} (expected 2)")
    items = mission.get("items")
    if not isinstance(items, list):
        raise MissionError(f"{source}: mission.items: expected a list")
    out: list[MissionItem] = []
    for k, it in enumerate(items):
        where = f"{source}: mission.items[{k}]"
        if not isinstance(it, dict):
            raise MissionError(f"{where}: expected an object")
        if it.get("type") != "SimpleItem":
            raise MissionError(f"{where}: type {it.get('type')!r} not supported (only SimpleItem)")
        for key in ("command", "frame", "params", "autoContinue"):
            if key not in it:
                raise MissionError(f"{where}.{key}: missing")
        params = it["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise MissionError(f"{where}.params: expected 7 values")
        p = [num(v, f"{where}.params[{i}]") for i, v in enumerate(params)]
        if not isinstance(it["command"], int) or not isinstance(it["frame"], int):
            raise MissionError(f"{where}: command and frame must be integers")
        out.append(
            item_from_file(
                len(out),
                it["frame"],
                it["command"],
                int(not out),
                int(bool(it["autoContinue"])),
                p[:4],
                p[4],
                p[5],
                p[6],
                MISSION_TYPE_MISSION,
                where,
            )
        )
    fence: list[MissionItem] = []
    geofence = data.get("geoFence", {"version": 2, "polygons": [], "circles": []})
    if not isinstance(geofence, dict) or geofence.get("version") != 2:
        raise MissionError(
            f"{source}: geoFence.version {geofence.get('version') if isinstance(geofence, dict) else geofence!r} (expected 2)"
        )
    for k, poly in enumerate(geofence.get("polygons", [])):
        where = f"{source}: geoFence.polygons[{k}]"
        pts = poly.get("polygon") if isinstance(poly, dict) else None
        if not isinstance(pts, list) or len(pts) < 3:
            raise MissionError(f"{where}.polygon: expected at least 3 [lat, lon] vertices")
        cmd = (
            CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            if poly.get("inclusion", True)
            else CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        for j, pt in enumerate(pts):
            if not isinstance(pt, list) or len(pt) < 2:
                raise MissionError(f"{where}.polygon[{j}]: expected [lat, lon]")
            lat, lon = num(pt[0], f"{where}.polygon[{j}]", False), num(pt[1], f"{where}.polygon[{j}]", False)
            fence.append(
                item_from_file(
                    len(fence),
                    FRAME_GLOBAL,
                    cmd,
                    0,
                    0,
                    [float(len(pts)), 0.0, 0.0, 0.0],
                    lat,
                    lon,
                    0.0,
                    MISSION_TYPE_FENCE,
                    f"{where}.polygon[{j}]",
                )
            )
    for k, circ in enumerate(geofence.get("circles", [])):
        where = f"{source}: geoFence.circles[{k}]"
        try:
            center, radius = circ["circle"]["center"], num(circ["circle"]["radius"], where + ".circle.radius", False)
            lat, lon = num(center[0], where, False), num(center[1], where, False)
        except (KeyError, TypeError, IndexError):
            raise MissionError(f"{where}.circle: expected {{center: [lat, lon], radius}}") from None
        cmd = CMD_NAV_FENCE_CIRCLE_INCLUSION if circ.get("inclusion", True) else CMD_NAV_FENCE_CIRCLE_EXCLUSION
        fence.append(
            item_from_file(
                len(fence), FRAME_GLOBAL, cmd, 0, 0, [radius, 0.0, 0.0, 0.0], lat, lon, 0.0, MISSION_TYPE_FENCE, where
            )
        )
    rally: list[MissionItem] = []
    rp = data.get("rallyPoints", {"version": 2, "points": []})
    if not isinstance(rp, dict) or rp.get("version") != 2:
        raise MissionError(
            f"{source}: rallyPoints.version {rp.get('version') if isinstance(rp, dict) else rp!r} (expected 2)"
        )
    for k, pt in enumerate(rp.get("points", [])):
        where = f"{source}: rallyPoints.points[{k}]"
        if not isinstance(pt, list) or len(pt) != 3:
            raise MissionError(f"{where}: expected [lat, lon, alt]")
        lat, lon, alt = (num(v, where, False) for v in pt)
        rally.append(
            item_from_file(
                len(rally),
                FRAME_GLOBAL_RELATIVE_ALT,
                CMD_NAV_RALLY_POINT,
                0,
                0,
                [0.0, 0.0, 0.0, 0.0],
                lat,
                lon,
                alt,
                MISSION_TYPE_RALLY,
                where,
                keep_frame=True,
            )
        )
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3):
        raise MissionError(f"{source}: mission.plannedHomePosition: expected [lat, lon, alt]")
    where_home = f"{source}: mission.plannedHomePosition"
    home_lla = (num(home[0], where_home, False), num(home[1], where_home, False), num(home[2], where_home, False))
    speed = speed_of(out, float(mission.get("hoverSpeed") or math.nan))
    return MissionSet(
        mission=out,
        fence=fence,
        rally=rally,
        home_lla=home_lla,
        viewpoint_seqs={},
        capture_seqs={},
        cruise_speed_m_s=speed,
    )
