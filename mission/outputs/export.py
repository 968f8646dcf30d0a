"""Exports for the tools field crews already use, and the way back in.

- QGroundControl ``.plan`` (JSON, https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/file_formats/plan.html):
  written as QGC writes it: file version 1, mission version 2, geoFence version 2, rallyPoints version 2 (MAVSDK's
  importer rejects anything else), SimpleItems in the non-INT frames QGC stores (3 = relative altitude, 0 = AMSL,
  2 = no position) with ``params`` = [param1..4, lat, lon, alt] and ``null`` for NaN.
- ``QGC WPL 110`` ``.waypoints`` (Mission Planner / MAVProxy, https://mavlink.io/en/file_formats/): tab-separated,
  line 0 the planned home (frame 0, AMSL) as Mission Planner writes it, then the mission items from seq 1.
- KML for Google Earth (simplekml): trajectory as a 3D LineString at absolute (AMSL) altitudes, one placemark per
  viewpoint, the crane footprint and the geofence.
- CSV of ``sample_setpoints`` in ENU about the crane site and in the vehicle's local NED about home.

Every file is written to a temporary file in the target directory and renamed into place, so a failure leaves
nothing half-written. ``load_mission_file`` parses ``.plan`` / ``.waypoints`` back into ``MissionItem`` lists so a
crew can re-upload what it exported (and what QGC or Mission Planner saved).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from mavshared.errors import MissionError
from mavshared.frames import enu_to_geodetic, geodetic_to_enu
from mavshared.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    CMD_NAV_FENCE_CIRCLE_INCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_RALLY_POINT,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_MISSION,
    GLOBAL_FRAMES,
    INT_FRAME_OF,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission.flight.items.build import MissionSet, fence_polygon_enu_m, heading_deg
from mission.flight.session.link import mavlink
from mission.flight.stream.setpoints import takeoff_ground_enu_m
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene

FORMATS = ("plan", "waypoints", "kml", "csv")
SUFFIX_FORMAT = {".plan": "plan", ".waypoints": "waypoints", ".txt": "waypoints", ".kml": "kml", ".csv": "csv"}
EXPORT_FILES = {"plan": "mission.plan", "waypoints": "mission.waypoints", "kml": "mission.kml", "csv": "setpoints.csv"}
#: MAV_AUTOPILOT of the .plan ``firmwareType``; MAV_TYPE_QUADROTOR for ``vehicleType``.
FIRMWARE_TYPE = {"px4": mavlink.MAV_AUTOPILOT_PX4, "ardupilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}  # 12, 3
VEHICLE_TYPE_QUADROTOR = mavlink.MAV_TYPE_QUADROTOR  # 2
#: QGC's AltitudeMode (its AltMode enum) per stored frame: 1 Relative (to home), 2 Absolute (AMSL),
#: 4 TerrainFrame (MAV_FRAME_GLOBAL_TERRAIN_ALT); 3 CalcAboveTerrain is an AMSL altitude QGC derives itself.
ALTITUDE_MODE = {FRAME_GLOBAL_RELATIVE_ALT: 1, FRAME_GLOBAL: 2, FRAME_GLOBAL_TERRAIN_ALT: 4}
#: INT frame -> the non-INT twin QGC and Mission Planner store in files (same datum).
FILE_FRAME_OF = {v: k for k, v in INT_FRAME_OF.items()}
CSV_RATE_HZ = 20.0


# ---------------------------------------------------------------------------------------------------------
# Atomic writes
# ---------------------------------------------------------------------------------------------------------


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same directory and ``os.replace``."""
    path = Path(path)
    if path.is_dir():
        raise MissionError(f"{path}: is a directory, expected a file name for --out")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise MissionError(f"{path}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; exports are for the crew's tools
        os.replace(tmp, path)
    except OSError as exc:
        raise MissionError(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


# ---------------------------------------------------------------------------------------------------------
# QGroundControl .plan
# ---------------------------------------------------------------------------------------------------------


def _json_num(v: float) -> float | None:
    """QGC writes NaN params as null."""
    return None if isinstance(v, float) and math.isnan(v) else float(v)


def _file_frame(item: MissionItem) -> int:
    return FILE_FRAME_OF.get(item.frame, item.frame)


def _xy_values(item: MissionItem) -> tuple[float, float]:
    """params[4:6] as files store them: degrees in global frames, the raw integers otherwise."""
    if item.frame in GLOBAL_FRAMES:
        return item.x / 1e7, item.y / 1e7
    return float(item.x), float(item.y)


def qgc_simple_item(item: MissionItem) -> dict:
    """One MissionItem as a QGC SimpleItem (doJumpId is 1-based: QGC numbers items from 1)."""
    frame = _file_frame(item)
    lat, lon = _xy_values(item)
    out: dict = {}
    if frame in ALTITUDE_MODE:  # QGC writes the altitude block for items that carry a coordinate
        out.update({"AMSLAltAboveTerrain": None, "Altitude": float(item.z), "AltitudeMode": ALTITUDE_MODE[frame]})
    out.update(
        {
            "autoContinue": bool(item.autocontinue),
            "command": int(item.command),
            "doJumpId": item.seq + 1,
            "frame": frame,
            "params": [_json_num(p) for p in item.params] + [lat, lon, _json_num(float(item.z))],
            "type": "SimpleItem",
        }
    )
    return out


def _fence_document(fence: list[MissionItem]) -> dict:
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


def plan_document(mission_set: MissionSet, autopilot: str = "px4") -> dict:
    """The .plan JSON object of a MissionSet. ``autopilot`` sets ``firmwareType`` (QGC picks its command set by it)."""
    if autopilot not in FIRMWARE_TYPE:
        raise MissionError(f"--autopilot: {autopilot!r} is not px4 or ardupilot")
    if not mission_set.mission:
        raise MissionError("mission: no items (QGC requires at least one mission item)")
    speed = float(mission_set.cruise_speed_m_s)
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


# ---------------------------------------------------------------------------------------------------------
# QGC WPL 110 .waypoints
# ---------------------------------------------------------------------------------------------------------


def _wpl_num(v: float, fmt: str) -> str:
    return "nan" if math.isnan(v) else fmt % v  # MAVProxy writes NaN as "nan"; pymavlink and MAVSDK parse it


def waypoints_text(mission_set: MissionSet) -> str:
    """``QGC WPL 110`` text: the header, home at seq 0 (frame 0, AMSL), the items from seq 1, '\\n' line ends
    (MAVSDK's parser rejects a trailing '\\r' on the last field)."""
    lat, lon, alt = mission_set.home_lla
    rows = [(0, 1, FRAME_GLOBAL, CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), lat, lon, alt, 1)]
    for it in mission_set.mission:
        x, y = _xy_values(it)
        rows.append((it.seq + 1, 0, _file_frame(it), it.command, it.params, x, y, it.z, it.autocontinue))
    lines = ["QGC WPL 110"]
    for seq, current, frame, command, params, x, y, z, auto in rows:
        fields = [str(seq), str(current), str(frame), str(command)]
        fields += [_wpl_num(float(p), "%.8f") for p in params]
        fields += [_wpl_num(float(x), "%.8f"), _wpl_num(float(y), "%.8f"), _wpl_num(float(z), "%.6f"), str(int(auto))]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------------
# Reading .plan / .waypoints back
# ---------------------------------------------------------------------------------------------------------


def _num(value, where: str, allow_null: bool = True) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionError(f"{where}: expected a number, got {value!r}")
    return float(value)


def _item_from_file(
    seq: int,
    frame: int,
    command: int,
    current: int,
    autocontinue: int,
    params,
    x: float,
    y: float,
    z: float,
    mission_type: int,
    where: str,
    keep_frame: bool = False,
) -> MissionItem:
    """File values (non-INT frames, degrees) -> a MISSION_ITEM_INT item (INT frames, deg * 1e7; ``keep_frame``:
    the file's frame as it is, for rally points, which PX4's RTL takes only in frames 0 and 3)."""
    int_frame = frame if keep_frame else INT_FRAME_OF.get(frame, frame)
    if int_frame in GLOBAL_FRAMES:
        if math.isnan(x) or math.isnan(y):
            raise MissionError(f"{where}: latitude/longitude missing")
        if not (-90 <= x <= 90 and -180 <= y <= 180):
            raise MissionError(f"{where}: latitude {x} / longitude {y} out of range")
        xi, yi = round(x * 1e7), round(y * 1e7)
    else:
        xi, yi = (0 if math.isnan(x) else round(x)), (0 if math.isnan(y) else round(y))
    return MissionItem(
        seq=seq,
        frame=int_frame,
        command=command,
        current=current,
        autocontinue=autocontinue,
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
        x=xi,
        y=yi,
        z=0.0 if math.isnan(z) and int_frame == FRAME_MISSION else z,
        mission_type=mission_type,
    ).require_finite()


def _speed_of(mission: list[MissionItem], default: float) -> float:
    for it in mission:
        if it.command == CMD_DO_CHANGE_SPEED and it.param2 > 0:
            return float(it.param2)
    return default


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
        p = [_num(v, f"{where}.params[{i}]") for i, v in enumerate(params)]
        if not isinstance(it["command"], int) or not isinstance(it["frame"], int):
            raise MissionError(f"{where}: command and frame must be integers")
        out.append(
            _item_from_file(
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
            lat, lon = _num(pt[0], f"{where}.polygon[{j}]", False), _num(pt[1], f"{where}.polygon[{j}]", False)
            fence.append(
                _item_from_file(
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
            center, radius = circ["circle"]["center"], _num(circ["circle"]["radius"], where + ".circle.radius", False)
            lat, lon = _num(center[0], where, False), _num(center[1], where, False)
        except (KeyError, TypeError, IndexError):
            raise MissionError(f"{where}.circle: expected {{center: [lat, lon], radius}}") from None
        cmd = CMD_NAV_FENCE_CIRCLE_INCLUSION if circ.get("inclusion", True) else CMD_NAV_FENCE_CIRCLE_EXCLUSION
        fence.append(
            _item_from_file(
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
        lat, lon, alt = (_num(v, where, False) for v in pt)
        rally.append(
            _item_from_file(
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
    home_lla = tuple(_num(v, f"{source}: mission.plannedHomePosition", False) for v in home)
    speed = _speed_of(out, float(mission.get("hoverSpeed") or math.nan))
    return MissionSet(
        mission=out,
        fence=fence,
        rally=rally,
        home_lla=home_lla,
        viewpoint_seqs={},
        capture_seqs={},
        cruise_speed_m_s=speed,
    )


def parse_waypoints_text(text: str, source: str = "waypoints") -> MissionSet:
    """``QGC WPL 110`` text -> MissionSet; line 0 is home (dropped from the items, kept as ``home_lla``)."""
    lines = [ln.strip() for ln in text.splitlines()]
    if not lines or lines[0] != "QGC WPL 110":
        raise MissionError(f"{source}: line 1: expected the header 'QGC WPL 110'")
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        if not ln or ln.startswith("#"):
            continue
        f = ln.split()
        if len(f) != 12:
            raise MissionError(f"{source}: line {n}: expected 12 tab-separated fields, got {len(f)}")
        try:
            ints = [int(f[i]) for i in (0, 1, 2, 3, 11)]
            nums = [float(v) for v in f[4:11]]
        except ValueError as exc:
            raise MissionError(f"{source}: line {n}: {exc}") from None
        rows.append((n, ints, nums))
    if not rows:
        raise MissionError(f"{source}: no home line (seq 0)")
    n0, ints0, nums0 = rows[0]
    if ints0[0] != 0:
        raise MissionError(f"{source}: line {n0}: the first item must be home at seq 0")
    home_lla = (nums0[4], nums0[5], nums0[6])
    mission = []
    for n, (seq, _current, frame, command, auto), nums in rows[1:]:
        if seq != len(mission) + 1:
            raise MissionError(f"{source}: line {n}: seq {seq} out of order (expected {len(mission) + 1})")
        mission.append(
            _item_from_file(
                seq - 1,
                frame,
                command,
                int(not mission),
                auto,
                nums[:4],
                nums[4],
                nums[5],
                nums[6],
                MISSION_TYPE_MISSION,
                f"{source}: line {n}",
            )
        )
    return MissionSet(
        mission=mission,
        fence=[],
        rally=[],
        home_lla=home_lla,
        viewpoint_seqs={},
        capture_seqs={},
        cruise_speed_m_s=_speed_of(mission, math.nan),
    )


def load_mission_file(path: str | Path) -> MissionSet:
    """Read a ``.plan`` (mission, fence, rally) or ``.waypoints``/``.txt`` (mission only) file as MissionItem lists,
    in the INT frames ``mission upload`` sends."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise MissionError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if path.suffix == ".plan" or text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise MissionError(f"{path}: not valid JSON (line {exc.lineno})") from None
        return parse_plan_document(data, str(path))
    return parse_waypoints_text(text, str(path))


# ---------------------------------------------------------------------------------------------------------
# Geometry shared by KML and the report
# ---------------------------------------------------------------------------------------------------------


def solid_point_sets_enu_m(scene: CraneScene, ring: int = 16) -> list[np.ndarray]:
    """Per solid (boxes first), (K, 3) points whose convex hull is the solid: box corners, points on each
    cylinder's end circles."""
    sets = []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    for c, axes, half in zip(scene.box_center_enu_m, scene.box_axes_enu, scene.box_half_m):
        sets.append(c + (signs * half) @ axes.T)
    ang = np.linspace(0, 2 * np.pi, ring, endpoint=False)
    for p0, a, length, r in zip(scene.cyl_start_enu_m, scene.cyl_axis_enu, scene.cyl_length_m, scene.cyl_radius_m):
        u = np.cross(a, [0.0, 0.0, 1.0] if abs(a[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(a, u)
        circle = r * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)
        sets.append(np.vstack([p0 + circle, p0 + a * length + circle]))
    return sets


def solid_outline_points_enu_m(scene: CraneScene, ring: int = 16) -> np.ndarray:
    """(K, 3) points on every solid's hull (all solids together)."""
    return np.vstack(solid_point_sets_enu_m(scene, ring))


def crane_footprint_enu_m(scene: CraneScene) -> np.ndarray:
    """Counter-clockwise (K, 2) east/north outline of the crane seen from above (convex hull of its solids)."""
    pts = solid_outline_points_enu_m(scene)[:, :2]
    return pts[ConvexHull(pts).vertices]


def home_enu_m(plan: Plan, mission_set: MissionSet | None) -> np.ndarray:
    """Where the vehicle's local NED origin is: the mission's home, else build_mission's default (on the ground
    below the take-off point)."""
    site = plan.config.site
    if mission_set is None:
        return takeoff_ground_enu_m(plan)
    lat, lon, alt = mission_set.home_lla
    e, n, _ = geodetic_to_enu(
        np.array([lat, lon, site.ground_altitude_amsl_m]),
        site.latitude_deg,
        site.longitude_deg,
        site.ground_altitude_amsl_m,
    )
    return np.array([e, n, alt - site.ground_altitude_amsl_m])  # altitudes as the mission items count them


# ---------------------------------------------------------------------------------------------------------
# KML
# ---------------------------------------------------------------------------------------------------------


def plan_lla(plan: Plan, p_enu: np.ndarray) -> np.ndarray:
    """(..., 3) ENU -> latitude, longitude (pymap3d) and altitude AMSL = ground + up, the convention of the mission
    items (relative altitude = up - home up), so the KML shows the heights the autopilot will fly (the difference
    from pymap3d's ellipsoidal height is Earth curvature, below 1 mm within 100 m of the site)."""
    s = plan.config.site
    p = np.asarray(p_enu, dtype=float)
    lla = enu_to_geodetic(p, s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m)
    lla[..., 2] = s.ground_altitude_amsl_m + p[..., 2]
    return lla


def _kml_coords(lla: np.ndarray) -> list[tuple[float, float, float]]:
    """KML is lon, lat, alt."""
    return [(float(lon), float(lat), float(alt)) for lat, lon, alt in np.atleast_2d(lla)]


def kml_text(
    plan: Plan, mission_set: MissionSet | None = None, samples_per_s: float = 2.0, fence_margin_m: float = 10.0
) -> str:
    """KML document: trajectory (absolute altitudes), viewpoints L1..R9 and their lines of sight, the take-off
    point, the crane footprint and the geofence."""
    import simplekml

    kml = simplekml.Kml(name=f"{plan.config.name}: crane inspection")
    ground = plan.config.site.ground_altitude_amsl_m
    t = np.linspace(0.0, plan.after.duration_s, max(2, int(plan.after.duration_s * samples_per_s) + 1))
    line = kml.newlinestring(
        name="trajectory (corridor-constrained minimum snap)",
        coords=_kml_coords(plan_lla(plan, plan.after.evaluate(t))),
    )
    line.altitudemode = simplekml.AltitudeMode.absolute
    line.extrude = 0
    line.style.linestyle.color = simplekml.Color.cyan
    line.style.linestyle.width = 3
    line.description = (
        f"{plan.after.duration_s:.1f} s, {plan.after_metrics.length_m:.1f} m; altitudes AMSL (ground {ground:g} m)"
    )
    folder = kml.newfolder(name="viewpoints")
    for k, vp in enumerate(plan.viewpoints):
        pm = folder.newpoint(name=vp.name, coords=_kml_coords(plan_lla(plan, vp.position_enu_m)))
        pm.altitudemode = simplekml.AltitudeMode.absolute
        tgt = plan_lla(plan, vp.target_enu_m)
        pm.description = (
            f"stop {k + 1}: {vp.part}. Vulnerable point at lat {tgt[0]:.8f}, lon {tgt[1]:.8f}, "
            f"alt {tgt[2]:.2f} m AMSL; working distance {vp.working_distance_m:.2f} m; "
            f"heading {heading_deg(vp.yaw_enu_rad):.1f} deg"
        )
    sight = kml.newfolder(name="lines of sight (viewpoint to vulnerable point)")
    for vp in plan.viewpoints:
        ends = plan_lla(plan, np.vstack([vp.position_enu_m, vp.target_enu_m]))
        ls = sight.newlinestring(name=f"{vp.name} line of sight", coords=_kml_coords(ends))
        ls.altitudemode = simplekml.AltitudeMode.absolute
        ls.style.linestyle.color = simplekml.Color.yellow
    home_enu = home_enu_m(plan, mission_set)
    home = plan_lla(plan, home_enu)
    takeoff = kml.newpoint(name="take-off (home)", coords=_kml_coords(home))
    takeoff.altitudemode = simplekml.AltitudeMode.absolute
    takeoff.description = (
        f"home at {home[2]:.2f} m AMSL; the trajectory starts and ends "
        f"{plan.start_enu_m[2] - home_enu[2]:.1f} m above it"
    )
    scene = CraneScene.from_config(plan.config)
    lo, hi = scene.bounds_enu_m()
    fp = crane_footprint_enu_m(scene)
    ring = np.column_stack([fp, np.zeros(len(fp))])
    crane = kml.newpolygon(
        name="crane footprint", outerboundaryis=_kml_coords(plan_lla(plan, np.vstack([ring, ring[:1]])))
    )
    crane.altitudemode = simplekml.AltitudeMode.clamptoground
    crane.description = f"convex hull of the crane's solids seen from above; top at {ground + hi[2]:.1f} m AMSL"
    crane.style.polystyle.color = simplekml.Color.changealphaint(120, simplekml.Color.orange)
    if mission_set is not None and mission_set.fence:
        fence_ll = [
            (it.y / 1e7, it.x / 1e7, 0.0)
            for it in mission_set.fence
            if it.command == CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        ]
    else:
        poly = fence_polygon_enu_m(plan, fence_margin_m)
        fence_ll = _kml_coords(plan_lla(plan, np.column_stack([poly, np.zeros(len(poly))])))
    fence = kml.newpolygon(name="geofence (inclusion)", outerboundaryis=fence_ll + fence_ll[:1])
    fence.altitudemode = simplekml.AltitudeMode.clamptoground
    fence.style.polystyle.fill = 0
    fence.style.linestyle.color = simplekml.Color.red
    fence.style.linestyle.width = 2
    return kml.kml()


# ---------------------------------------------------------------------------------------------------------
# CSV of setpoints
# ---------------------------------------------------------------------------------------------------------

CSV_COLUMNS = (
    "t_s",
    "e_m",
    "n_m",
    "u_m",
    "ve_m_s",
    "vn_m_s",
    "vu_m_s",
    "ae_m_s2",
    "an_m_s2",
    "au_m_s2",
    "yaw_enu_rad",
    "yaw_rate_enu_rad_s",
    "north_m",
    "east_m",
    "down_m",
    "v_north_m_s",
    "v_east_m_s",
    "v_down_m_s",
    "a_north_m_s2",
    "a_east_m_s2",
    "a_down_m_s2",
    "yaw_ned_rad",
    "yaw_rate_ned_rad_s",
)


def setpoints_csv(plan: Plan, mission_set: MissionSet | None = None, rate_hz: float = CSV_RATE_HZ) -> str:
    """``sample_setpoints`` as CSV: ENU about the crane site, NED about the vehicle's home (its local origin)."""
    from mission.flight.stream.setpoints import sample_setpoints

    if not rate_hz > 0:
        raise MissionError(f"--rate-hz: {rate_hz} must be > 0")
    sp = sample_setpoints(plan, rate_hz)
    ned = sp.local_ned(home_enu_m(plan, mission_set))
    table = np.column_stack(
        [
            sp.t_s,
            sp.pos_enu_m,
            sp.vel_enu_m_s,
            sp.acc_enu_m_s2,
            sp.yaw_enu_rad,
            sp.yaw_rate_enu_rad_s,
            ned["pos_ned_m"],
            ned["vel_ned_m_s"],
            ned["acc_ned_m_s2"],
            ned["yaw_ned_rad"],
            ned["yaw_rate_ned_rad_s"],
        ]
    )
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for row in table:
        w.writerow([f"{row[0]:.4f}"] + [f"{v:.6f}" for v in row[1:]])
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------------------------------------


def format_of(out: str | Path, fmt: str | None) -> str:
    """The export format: ``fmt`` if given, else from the file suffix."""
    if fmt is not None:
        if fmt not in FORMATS:
            raise MissionError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
        return fmt
    suffix = Path(out).suffix.lower()
    if suffix not in SUFFIX_FORMAT:
        raise MissionError(f"--out {out}: cannot tell the format from '{suffix}'; give --format ({'|'.join(FORMATS)})")
    return SUFFIX_FORMAT[suffix]


def export_text(
    plan: Plan, mission_set: MissionSet, fmt: str, autopilot: str = "px4", rate_hz: float = CSV_RATE_HZ
) -> str:
    """The file content of one export format (pure: no I/O)."""
    if fmt == "plan":
        return plan_text(mission_set, autopilot)
    if fmt == "waypoints":
        return waypoints_text(mission_set)
    if fmt == "kml":
        return kml_text(plan, mission_set)
    if fmt == "csv":
        return setpoints_csv(plan, mission_set, rate_hz)
    raise MissionError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")


def export(
    plan: Plan, mission_set: MissionSet, fmt: str, out: str | Path, autopilot: str = "px4", rate_hz: float = CSV_RATE_HZ
) -> Path:
    """Write one export atomically; returns its path."""
    return write_text_atomic(out, export_text(plan, mission_set, fmt, autopilot, rate_hz))


def write_exports(plan: Plan, mission_set: MissionSet, out_dir: str | Path, autopilot: str = "px4") -> list[Path]:
    """All four exports into ``out_dir``: mission.plan, mission.waypoints, mission.kml, setpoints.csv.
    Every content is built before the first file is written, so bad input writes nothing."""
    texts = {fmt: export_text(plan, mission_set, fmt, autopilot) for fmt in FORMATS}
    return [write_text_atomic(Path(out_dir) / EXPORT_FILES[fmt], texts[fmt]) for fmt in FORMATS]


__all__ = [
    "CSV_COLUMNS",
    "EXPORT_FILES",
    "FORMATS",
    "crane_footprint_enu_m",
    "export",
    "export_text",
    "format_of",
    "home_enu_m",
    "kml_text",
    "plan_lla",
    "load_mission_file",
    "parse_plan_document",
    "parse_waypoints_text",
    "plan_document",
    "plan_text",
    "setpoints_csv",
    "waypoints_text",
    "write_exports",
    "write_text_atomic",
]
