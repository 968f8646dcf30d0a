"""Mission Planner's readers of our files (ArduPilot/MissionPlanner, ExtLibs/Utilities/MissionFile.cs).

- ``.waypoints``: ``WaypointFile.ReadWaypointFile``: the header must contain "QGC WPL"; lines starting with '#' are
  skipped; a line is split on tab, space and comma (empty fields removed) and skipped with 9 fields or fewer; a first
  line whose seq is not "0" gets a blank home put before it; frame ``(byte)int.Parse``, command ``Enum.Parse`` of
  MAV_CMD, p1 ``float.Parse``, p2-p4 and alt ``(float)double.Parse``, lat/lng ``double.Parse`` (InvariantCulture,
  .NET Framework rules: dotnet.py); any exception shows "Line invalid" and the line is dropped. It reads neither
  ``current`` nor ``autocontinue``. FlightPlanner.cs ``readQGC110wpfile`` then shows item 0 as home.
- ``.plan``: ``MissionFile.ReadFile`` (Newtonsoft ``JsonConvert.DeserializeObject<RootObject>``) then
  ``ConvertToLocationwps``: the typed classes of that file, whose ``int`` fields (``Mission.cruiseSpeed``,
  ``hoverSpeed``, ``firmwareType``, ``vehicleType``, ``version``, ``Item.command``/``doJumpId``/``frame``, the
  versions) take only a JSON integer (Newtonsoft's JsonTextReader.ReadAsInt32: "Input string '3.0' is not a valid
  integer"), unknown members ignored; home from ``plannedHomePosition``, then each SimpleItem through
  locationwp.cs ``implicit operator Locationwp(MissionFile.Item)``: a null param becomes 0, p1-p4 and alt floats.
  Fence and rally are not read.
"""

from __future__ import annotations

from dataclasses import dataclass

from loaders.dotnet import FormatError, parse_double, parse_int, parse_single, to_single

#: MAV_CMD values Enum.Parse accepts as numbers: any integer string (an undefined value still parses)


@dataclass(frozen=True)
class Locationwp:
    """locationwp.cs: what Mission Planner holds per row."""

    id: int
    frame: int
    p1: float
    p2: float
    p3: float
    p4: float
    lat: float
    lng: float
    alt: float


class PlanReadError(ValueError):
    """Newtonsoft's JsonSerializationException / JsonReaderException: the whole .plan is refused."""


def read_waypoint_file(text: str) -> tuple[list[Locationwp], list[str]]:
    """``WaypointFile.ReadWaypointFile``: (the rows kept, item 0 = home; the lines dropped with "Line invalid")."""
    lines = text.split("\n")
    header = lines[0].rstrip("\r") if lines else None
    if header is None or "QGC WPL" not in header:
        raise PlanReadError("Invalid Waypoint file")
    cmds: list[Locationwp] = []
    invalid: list[str] = []
    wp_count = 0
    rest = lines[1:]
    if rest and rest[-1] == "":
        rest = rest[:-1]  # StreamReader.EndOfStream after the last line end
    for raw in rest:
        line = raw.rstrip("\r")
        if line.startswith("#"):
            continue
        items = [f for f in line.replace(" ", "\t").replace(",", "\t").split("\t") if f]
        if len(items) <= 9:
            continue
        try:
            if wp_count == 0 and items[0] != "0":
                cmds.append(Locationwp(0, 3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            frame = parse_int(items[2]) & 0xFF
            command = parse_int(items[3]) & 0xFFFF
            p1 = parse_single(items[4])
            command = 0 if command == 99 else command
            alt = to_single(parse_double(items[10]))
            lat, lng = parse_double(items[8]), parse_double(items[9])
            p2, p3, p4 = (to_single(parse_double(items[k])) for k in (5, 6, 7))
            cmds.append(Locationwp(command, frame, p1, p2, p3, p4, lat, lng, alt))
            wp_count += 1
        except (FormatError, IndexError):
            invalid.append(line)
    return cmds, invalid


def _int(v, path: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise PlanReadError(f"Input string '{v}' is not a valid integer. Path '{path}'")
    if not -(2**31) <= v < 2**31:
        raise PlanReadError(f"JSON integer {v} is too large or small for an Int32. Path '{path}'")
    return v


def _ints(obj: dict, keys: tuple[str, ...], path: str) -> None:
    for k in keys:
        if k in obj and obj[k] is not None:
            _int(obj[k], f"{path}.{k}" if path else k)
        elif k in obj:
            raise PlanReadError(f"Error converting value {{null}} to type 'System.Int32'. Path '{path}.{k}'")


def read_plan_file(doc: dict) -> list[Locationwp]:
    """``MissionFile.ReadFile`` + ``ConvertToLocationwps`` on a parsed .plan: item 0 = home, then the SimpleItems.
    Raises PlanReadError where Newtonsoft throws (the whole file is refused)."""
    _ints(doc, ("version",), "")
    mission = doc.get("mission") or {}
    _ints(mission, ("cruiseSpeed", "firmwareType", "hoverSpeed", "vehicleType", "version"), "mission")
    fence = doc.get("geoFence") or {}
    _ints(fence, ("version",), "geoFence")
    for k, poly in enumerate(fence.get("polygons") or []):
        _ints(poly, ("version",), f"geoFence.polygons[{k}]")
    for k, circ in enumerate(fence.get("circles") or []):
        _ints(circ, ("version",), f"geoFence.circles[{k}]")
    _ints(doc.get("rallyPoints") or {}, ("version",), "rallyPoints")
    home = mission["plannedHomePosition"]
    out = [Locationwp(0, 3, 0.0, 0.0, 0.0, 0.0, float(home[0]), float(home[1]), to_single(float(home[2])))]
    for k, item in enumerate(mission.get("items") or []):
        _ints(item, ("command", "doJumpId", "frame"), f"mission.items[{k}]")
        if item.get("type") != "SimpleItem":
            continue
        p = [0.0 if v is None else float(v) for v in item["params"]]
        out.append(
            Locationwp(
                item["command"], item["frame"] & 0xFF, *(to_single(v) for v in p[:4]), p[4], p[5], to_single(p[6])
            )
        )
    return out
