"""QGroundControl's readers of our files (mavlink/qgroundcontrol, src/MissionManager/).

- ``.plan``: PlanMasterController::loadFromFile -> JsonHelper::validateExternalQGCJsonFile (fileType "Plan",
  version 1, groundStation) and the mission / geoFence / rallyPoints objects; MissionController::load ->
  ``_loadJsonMissionFileV2``: ``plannedHomePosition`` (array) and ``items`` (array) and ``firmwareType`` (number)
  required, ``vehicleType`` / ``cruiseSpeed`` / ``hoverSpeed`` / ``globalPlanAltitudeMode`` numbers when present;
  SimpleItems: ``params`` of 7 (null = NaN), ``command``, ``frame``, ``autoContinue``, ``doJumpId``.
  GeoFenceController and RallyPointController take version 2.
- ``.waypoints``: ``_loadTextMissionFile``: the first line split on ' ' must be exactly ["QGC", "WPL", "110"|"120"];
  each further line goes through MissionItem::load(QTextStream): split on '\\t', exactly 12 fields or the whole
  file is refused ("The mission file is corrupted."), numbers by QString::toDouble/toInt (nan and inf in any case);
  in a 110 file the first line is the planned home, not an item. A NAV_TAKEOFF keeps its line, but the line after
  it is not kept as an item (QGC issue 13167, open: "Takeoff command doesn't appear in mission command list" / one
  waypoint less); that observed behaviour is what is emulated, not located in the source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CMD_NAV_TAKEOFF = 22


class QgcLoadError(ValueError):
    """QGC's errorString: the file is not opened."""


@dataclass(frozen=True)
class QgcItem:
    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]
    autocontinue: bool


def _number(obj: dict, key: str, required: bool, where: str) -> None:
    if key not in obj:
        if required:
            raise QgcLoadError(f"{where}: The required key '{key}' is missing")
        return
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise QgcLoadError(f"{where}: Incorrect type key:type:expected {key} {type(v).__name__} Double")


def load_plan(doc: dict) -> tuple[tuple[float, float, float], list[QgcItem]]:
    """(planned home lat, lon, alt; the mission items) as QGC opens them, or QgcLoadError."""
    if doc.get("fileType") != "Plan":
        raise QgcLoadError("File type mismatch")
    if not isinstance(doc.get("version"), int) or not 1 <= doc["version"] <= 1:
        raise QgcLoadError(f"File version {doc.get('version')} is not supported")
    for key in ("groundStation", "mission", "geoFence", "rallyPoints"):
        if key not in doc:
            raise QgcLoadError(f"The required key '{key}' is missing")
    mission = doc["mission"]
    for key in ("plannedHomePosition", "items"):
        if not isinstance(mission.get(key), list):
            raise QgcLoadError(f"mission: The required key '{key}' is missing or not an array")
    _number(mission, "firmwareType", True, "mission")
    for key in ("vehicleType", "cruiseSpeed", "hoverSpeed", "globalPlanAltitudeMode"):
        _number(mission, key, False, "mission")
    for key in ("geoFence", "rallyPoints"):
        if doc[key].get("version") != 2:
            raise QgcLoadError(f"{key}: version {doc[key].get('version')} is not supported")
    items = []
    for k, it in enumerate(mission["items"]):
        if it.get("type") != "SimpleItem":
            raise QgcLoadError(f"items[{k}]: Unknown item type: {it.get('type')}")
        for key in ("command", "frame", "params", "autoContinue", "doJumpId"):
            if key not in it:
                raise QgcLoadError(f"items[{k}]: The required key '{key}' is missing")
        if len(it["params"]) != 7:
            raise QgcLoadError(f"items[{k}]: params must have 7 values")
        params = tuple(math.nan if v is None else float(v) for v in it["params"])
        items.append(QgcItem(int(it["command"]), int(it["frame"]), params, bool(it["autoContinue"])))
    home = mission["plannedHomePosition"]
    return (float(home[0]), float(home[1]), float(home[2])), items


def _to_double(s: str) -> float:
    """QString::toDouble: C locale, 'nan'/'inf' in any case; 0 on failure (ok flag unread by MissionItem::load)."""
    try:
        return float(s)
    except ValueError:
        return 0.0


def load_waypoints(text: str) -> tuple[tuple[float, float, float], list[QgcItem], list[str]]:
    """(planned home; the items kept; the lines not kept) as ``_loadTextMissionFile`` opens a QGC WPL file."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines = lines[:-1]
    version = lines[0].split(" ") if lines else []
    if len(version) != 3 or version[:2] != ["QGC", "WPL"] or version[2] not in ("110", "120"):
        raise QgcLoadError("The mission file is not compatible with this version of QGroundControl.")
    home_in_file = version[2] == "110"
    home = (0.0, 0.0, 0.0)
    items: list[QgcItem] = []
    dropped: list[str] = []
    after_takeoff = False
    for n, line in enumerate(lines[1:]):
        f = line.split("\t")
        if len(f) != 12:
            raise QgcLoadError("The mission file is corrupted.")
        p = tuple(_to_double(v) for v in f[4:11])
        item = QgcItem(int(f[3]), int(f[2]), p, f[11].strip() == "1")
        if n == 0 and home_in_file:
            home = (p[4], p[5], p[6])
        elif after_takeoff:
            dropped.append(line)
            after_takeoff = False
        else:
            items.append(item)
            after_takeoff = item.command == CMD_NAV_TAKEOFF
    return home, items, dropped


CMD_NAV_WAYPOINT, CMD_DO_CHANGE_SPEED, CMD_IMAGE_START_CAPTURE = 16, 178, 2000
FRAME_MISSION = 2
NAN = math.nan


def _is_speed_setting(it: QgcItem) -> bool:
    """SpeedSection::scanForSection on a multi-rotor: DO_CHANGE_SPEED, param1 1 (ground speed), param3 -1, param4 0,
    params 5-7 0."""
    p = it.params
    return it.command == CMD_DO_CHANGE_SPEED and p[0] == 1 and p[2] == -1 and p[3] == 0 and p[4:] == (0, 0, 0)


def _is_take_photo(it: QgcItem) -> bool:
    """CameraSection::_scanTakePhoto: IMAGE_START_CAPTURE with param1 0, param2 0, param3 1 (param4 not looked at)."""
    return it.command == CMD_IMAGE_START_CAPTURE and it.params[:3] == (0, 0, 1)


def _has_sections(it: QgcItem, firmware: str) -> bool:
    """SimpleMissionItem's camera and speed sections exist for items that specify a coordinate: waypoints, and the
    take-off on PX4 (QGC's ArduPilot take-off has no coordinate, MavCmdInfoMR.json)."""
    return it.command == CMD_NAV_WAYPOINT or (it.command == CMD_NAV_TAKEOFF and firmware == "px4")


def resave(items: list[QgcItem], firmware: str) -> list[QgcItem]:
    """What *File* -> *Save* writes after opening ``items``: MissionController::_scanForAdditionalSettings folds the
    first DO_CHANGE_SPEED (MissionSettingsItem's SpeedSection, scanned at the first item) and, after each item with
    sections, a take-photo IMAGE_START_CAPTURE (CameraSection) then a speed setting (SpeedSection); save then writes
    each item followed by its sections' items as CameraSection/SpeedSection::appendSectionItems make them:
    IMAGE_START_CAPTURE (0, 0, 1, 0 "no sequence number", NaN x3) and DO_CHANGE_SPEED (1, speed, -1, 0, 0 x3), in
    frame 2."""
    rest = list(items)
    out: list[QgcItem] = []
    if rest and _is_speed_setting(rest[0]):
        speed = rest.pop(0).params[1]
        out.append(QgcItem(CMD_DO_CHANGE_SPEED, FRAME_MISSION, (1.0, speed, -1.0, 0.0, 0.0, 0.0, 0.0), True))
    while rest:
        it = rest.pop(0)
        out.append(it)
        if not _has_sections(it, firmware):
            continue
        if rest and _is_take_photo(rest[0]):
            rest.pop(0)
            out.append(QgcItem(CMD_IMAGE_START_CAPTURE, FRAME_MISSION, (0.0, 0.0, 1.0, 0.0, NAN, NAN, NAN), True))
        if rest and _is_speed_setting(rest[0]):
            speed = rest.pop(0).params[1]
            out.append(QgcItem(CMD_DO_CHANGE_SPEED, FRAME_MISSION, (1.0, speed, -1.0, 0.0, 0.0, 0.0, 0.0), True))
    return out
