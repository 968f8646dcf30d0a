"""DJI WPML as its specification states it, for the tests: a structural checker and a reader.

Written from the tables of the DJI Cloud API documentation, "API Reference > DJI WPML" (the dji-sdk/Cloud-API-Doc
repository, docs/en/60.api-reference/00.dji-wpml/): ``Overview`` (the KMZ and its file names), ``Template.kml``
(Mission information, Template common elements, Waypoint Flight Template Element, Waypoint Info, Coordinate
Parameter Info), ``Waylines.wpml`` (Mission Information, Waylines Information, Waypoint Info) and ``Common Elements``
(droneInfo, payloadInfo, waypointHeadingParam, waypointTurnParam, actionGroup, actionTrigger, action, and the
takePhoto / gimbalRotate / hover / rotateYaw parameters). Each error names the page and the element. Not from the
code under test: the reader parses the files as an executor following the spec would (placemarks by wpml:index,
heights by wpml:executeHeightMode, actions by their group's start index).
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field

KML = "{http://www.opengis.net/kml/2.2}"
WPML = "{http://www.dji.com/wpmz/1.0.2}"

DRONE_ENUMS = {89: (0,), 60: (0,), 67: (0, 1), 77: (0, 1, 2), 91: (0, 1, 2)}  # Common Elements: droneInfo
PAYLOAD_ENUMS = {42, 43, 52, 53, 61, 66, 67, 68, 80, 81, 65534, 82, 83}  # Common Elements: payloadInfo
TURN_MODES = {
    "coordinateTurn",
    "toPointAndStopWithDiscontinuityCurvature",
    "toPointAndStopWithContinuityCurvature",
    "toPointAndPassWithContinuityCurvature",
}
CURVED = {"toPointAndStopWithContinuityCurvature", "toPointAndPassWithContinuityCurvature"}
HEADING_MODES = {"followWayline", "manually", "fixed", "smoothTransition", "towardPOI"}
FUNCS = {
    "takePhoto",
    "startRecord",
    "stopRecord",
    "focus",
    "zoom",
    "customDirName",
    "gimbalRotate",
    "rotateYaw",
    "hover",
    "gimbalEvenlyRotate",
    "accurateShoot",
    "orientedShoot",
    "panoShot",
    "recordPointCloud",
}
LENSES = {"zoom", "wide", "ir", "narrow_band", "visible"}
#: the action parameters this checker knows (Common Elements, actionActuatorFuncParam), required ones
FUNC_PARAMS = {
    "takePhoto": ("payloadPositionIndex", "fileSuffix", "useGlobalPayloadLensIndex"),
    "gimbalRotate": (
        "payloadPositionIndex",
        "gimbalHeadingYawBase",
        "gimbalRotateMode",
        "gimbalPitchRotateEnable",
        "gimbalPitchRotateAngle",
        "gimbalRollRotateEnable",
        "gimbalRollRotateAngle",
        "gimbalYawRotateEnable",
        "gimbalYawRotateAngle",
        "gimbalRotateTimeEnable",
        "gimbalRotateTime",
    ),
    "hover": ("hoverTime",),
    "rotateYaw": ("aircraftHeading",),
}


class Checker:
    """Collects 'page: element: problem' lines."""

    def __init__(self, page: str):
        self.page = page
        self.errors: list[str] = []

    def fail(self, where: str, what: str) -> None:
        self.errors.append(f"{self.page}: {where}: {what}")

    def child(self, parent: ET.Element, tag: str, where: str) -> ET.Element | None:
        el = parent.find(WPML + tag)
        if el is None:
            self.fail(where, f"wpml:{tag} is required")
        return el

    def text(self, parent: ET.Element, tag: str, where: str, required: bool = True) -> str | None:
        el = parent.find(WPML + tag)
        if el is None or el.text is None or not el.text.strip():
            if required:
                self.fail(where, f"wpml:{tag} is required")
            return None
        return el.text.strip()

    def enum(self, parent, tag, allowed, where, required=True) -> str | None:
        v = self.text(parent, tag, where, required)
        if v is not None and v not in allowed:
            self.fail(where, f"wpml:{tag} {v!r} not one of {sorted(allowed)}")
        return v

    def number(self, parent, tag, where, lo=None, hi=None, lo_open=False, integer=False, required=True):
        v = self.text(parent, tag, where, required)
        if v is None:
            return None
        try:
            x = int(v) if integer else float(v)
        except ValueError:
            self.fail(where, f"wpml:{tag} {v!r} is not {'an int' if integer else 'a float'}")
            return None
        if lo is not None and (x <= lo if lo_open else x < lo) or hi is not None and x > hi:
            self.fail(where, f"wpml:{tag} {x} outside {'(' if lo_open else '['}{lo}, {hi}]")
        return x

    def flag(self, parent, tag, where, required=True) -> int | None:
        return self.number(parent, tag, where, 0, 1, integer=True, required=required)


def _mission_config(c: Checker, doc: ET.Element, waylines: bool) -> None:
    mc = c.child(doc, "missionConfig", "Document")
    if mc is None:
        return
    w = "missionConfig"
    c.enum(mc, "flyToWaylineMode", {"safely", "pointToPoint"}, w)
    c.enum(mc, "finishAction", {"goHome", "noAction", "autoLand", "gotoFirstWaypoint"}, w)
    lost = c.enum(mc, "exitOnRCLost", {"goContinue", "executeLostAction"}, w)
    c.enum(mc, "executeRCLostAction", {"goBack", "landing", "hover"}, w, required=lost == "executeLostAction")
    c.number(mc, "takeOffSecurityHeight", w, 1.2, 1500)
    if waylines:
        c.number(mc, "globalTransitionalSpeed", w, 0, 15)
        c.number(mc, "globalRTHHeight", w)
    else:
        c.number(mc, "globalTransitionalSpeed", w, 0, None, lo_open=True)
    ref = c.text(mc, "takeOffRefPoint", w, required=False)
    if ref is not None:
        lat, lon, _ = (float(v) for v in ref.split(","))
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            c.fail(w, f"wpml:takeOffRefPoint {ref} outside [-90,90],[-180,180]")
    di = c.child(mc, "droneInfo", w)
    if di is not None:
        drone = c.number(di, "droneEnumValue", "droneInfo", integer=True)
        if drone is not None and drone not in DRONE_ENUMS:
            c.fail("droneInfo", f"wpml:droneEnumValue {drone} is not a WPML drone")
        sub = c.number(di, "droneSubEnumValue", "droneInfo", integer=True, required=drone == 67)
        if drone in DRONE_ENUMS and sub is not None and sub not in DRONE_ENUMS[drone]:
            c.fail("droneInfo", f"wpml:droneSubEnumValue {sub} is not a sub type of {drone}")
    pi = c.child(mc, "payloadInfo", w)
    if pi is not None:
        payload = c.number(pi, "payloadEnumValue", "payloadInfo", integer=True)
        if payload is not None and payload not in PAYLOAD_ENUMS:
            c.fail("payloadInfo", f"wpml:payloadEnumValue {payload} is not a WPML payload")
        c.number(pi, "payloadPositionIndex", "payloadInfo", 0, 2, integer=True)


def _heading(c: Checker, hp: ET.Element | None, where: str) -> None:
    if hp is None:
        return c.fail(where, "wpml:waypointHeadingParam is required")
    mode = c.enum(hp, "waypointHeadingMode", HEADING_MODES, where)
    c.number(hp, "waypointHeadingAngle", where, -180, 180, required=mode == "smoothTransition")
    c.text(hp, "waypointPoiPoint", where, required=mode == "towardPOI")
    c.enum(hp, "waypointHeadingPathMode", {"clockwise", "counterClockwise", "followBadArc"}, where)


def _turn(c: Checker, tp: ET.Element | None, straight: int | None, where: str) -> None:
    if tp is None:
        return c.fail(where, "wpml:waypointTurnParam is required")
    mode = c.enum(tp, "waypointTurnMode", TURN_MODES, where)
    damping = mode == "coordinateTurn" or (mode == "toPointAndPassWithContinuityCurvature" and straight == 1)
    c.number(tp, "waypointTurnDampingDist", where, 0, None, lo_open=damping, required=damping)


def _actions(c: Checker, pm: ET.Element, index: int, group_ids: set, where: str) -> None:
    for g in pm.findall(WPML + "actionGroup"):
        gw = f"{where} actionGroup"
        gid = c.number(g, "actionGroupId", gw, 0, 65535, integer=True)
        if gid in group_ids:
            c.fail(gw, f"wpml:actionGroupId {gid} is not unique in the file")
        group_ids.add(gid)
        start = c.number(g, "actionGroupStartIndex", gw, 0, 65535, integer=True)
        end = c.number(g, "actionGroupEndIndex", gw, 0, 65535, integer=True)
        if start is not None and end is not None and end < start:
            c.fail(gw, "wpml:actionGroupEndIndex < actionGroupStartIndex")
        c.enum(g, "actionGroupMode", {"sequence"}, gw)
        trig = g.find(WPML + "actionTrigger")
        types = {"reachPoint", "betweenAdjacentPoints", "multipleTiming", "multipleDistance"}
        if trig is None:
            c.fail(gw, "wpml:actionTrigger is required")
        else:
            t = c.enum(trig, "actionTriggerType", types, gw)
            c.number(
                trig, "actionTriggerParam", gw, 0, None, True, required=t in ("multipleTiming", "multipleDistance")
            )
        ids = set()
        for a in g.findall(WPML + "action"):
            aid = c.number(a, "actionId", gw, 0, 65535, integer=True)
            if aid in ids:
                c.fail(gw, f"wpml:actionId {aid} is not unique in its group")
            ids.add(aid)
            func = c.enum(a, "actionActuatorFunc", FUNCS, gw)
            p = a.find(WPML + "actionActuatorFuncParam")
            if func in FUNC_PARAMS and p is None:
                c.fail(gw, f"{func}: wpml:actionActuatorFuncParam is required")
                continue
            aw = f"{gw} {func}"
            for tag in FUNC_PARAMS.get(func, ()):
                c.text(p, tag, aw)
            if func == "takePhoto":
                lenses = c.text(p, "payloadLensIndex", aw, required=False)
                if lenses is not None and not set(lenses.split(",")) <= LENSES:
                    c.fail(aw, f"wpml:payloadLensIndex {lenses!r} not of {sorted(LENSES)}")
                c.flag(p, "useGlobalPayloadLensIndex", aw)
            elif func == "gimbalRotate":
                c.enum(p, "gimbalHeadingYawBase", {"north"}, aw)
                c.enum(p, "gimbalRotateMode", {"absoluteAngle"}, aw)
                for axis in ("Pitch", "Roll", "Yaw"):
                    c.flag(p, f"gimbal{axis}RotateEnable", aw)
                    c.number(p, f"gimbal{axis}RotateAngle", aw)
                c.flag(p, "gimbalRotateTimeEnable", aw)
            elif func == "hover":
                c.number(p, "hoverTime", aw, 0, None, lo_open=True)
            elif func == "rotateYaw":
                c.number(p, "aircraftHeading", aw, -180, 180)


def _placemarks(c: Checker, folder: ET.Element, waylines: bool, max_speed: float, pitch_mode: str | None) -> None:
    group_ids: set = set()
    for k, pm in enumerate(folder.findall(KML + "Placemark")):
        where = f"Placemark {k}"
        coords = pm.findtext(f"{KML}Point/{KML}coordinates")
        try:
            lon, lat = (float(v) for v in coords.strip().split(",")[:2])
            if not (-180 <= lon <= 180 and -90 <= lat <= 90):
                c.fail(where, f"Point {coords} outside [-180,180],[-90,90]")
        except (AttributeError, ValueError):
            c.fail(where, "Point/coordinates 'longitude,latitude' is required")
        index = c.number(pm, "index", where, 0, 65535, integer=True)
        if index is not None and index != k:
            c.fail(where, f"wpml:index {index}: must increase from 0 by 1")
        if waylines:
            c.number(pm, "executeHeight", where)
            c.number(pm, "waypointSpeed", where, 0, max_speed, lo_open=True)
            _heading(c, pm.find(WPML + "waypointHeadingParam"), where)
            straight = c.flag(pm, "useStraightLine", where, required=False)
            _turn(c, pm.find(WPML + "waypointTurnParam"), straight, where)
        else:
            own_height = c.flag(pm, "useGlobalHeight", where) == 0
            c.number(pm, "ellipsoidHeight", where, required=own_height)
            c.number(pm, "height", where, required=own_height)
            if c.flag(pm, "useGlobalSpeed", where) == 0:
                c.number(pm, "waypointSpeed", where, 0, max_speed, lo_open=True)
            if c.flag(pm, "useGlobalHeadingParam", where) == 0:
                _heading(c, pm.find(WPML + "waypointHeadingParam"), where)
            if c.flag(pm, "useGlobalTurnParam", where) == 0:
                straight = c.flag(pm, "useStraightLine", where, required=False)
                _turn(c, pm.find(WPML + "waypointTurnParam"), straight, where)
            c.number(pm, "gimbalPitchAngle", where, required=pitch_mode == "usePointSetting")
        _actions(c, pm, k, group_ids, where)


def check_document(xml: bytes, waylines: bool, max_speed_m_s: float) -> list[str]:
    """Spec errors of one template.kml (``waylines`` False) or waylines.wpml; [] when it is as the spec says."""
    c = Checker("Waylines.wpml" if waylines else "Template.kml")
    root = ET.fromstring(xml)
    if root.tag != KML + "kml" or root.find(KML + "Document") is None:
        return [f"{c.page}: root: <kml xmlns=opengis kml 2.2><Document> is required"]
    doc = root.find(KML + "Document")
    if not waylines:
        for tag in ("createTime", "updateTime"):
            c.number(doc, tag, "Document", 0, None, integer=True, required=False)
    _mission_config(c, doc, waylines)
    folders = doc.findall(KML + "Folder")
    if not folders:
        c.fail("Document", "Folder is required")
    for folder in folders:
        c.number(folder, "templateId", "Folder", 0, 65535, integer=True)
        c.number(folder, "autoFlightSpeed", "Folder", 0, max_speed_m_s, lo_open=True)
        pitch_mode = None
        if waylines:
            c.number(folder, "waylineId", "Folder", 0, 65535, integer=True)
            c.enum(folder, "executeHeightMode", {"WGS84", "relativeToStartPoint", "realTimeFollowSurface"}, "Folder")
        else:
            c.enum(folder, "templateType", {"waypoint", "mapping2d", "mapping3d", "mappingStrip"}, "Folder")
            cs = c.child(folder, "waylineCoordinateSysParam", "Folder")
            if cs is not None:
                c.enum(cs, "coordinateMode", {"WGS84"}, "waylineCoordinateSysParam")
                modes = {"EGM96", "relativeToStartPoint", "aboveGroundLevel", "realTimeFollowSurface"}
                c.enum(cs, "heightMode", modes, "waylineCoordinateSysParam")
            turn = c.enum(folder, "globalWaypointTurnMode", TURN_MODES, "Folder")
            c.flag(folder, "globalUseStraightLine", "Folder", required=turn in CURVED)
            pitch_mode = c.enum(folder, "gimbalPitchMode", {"manual", "usePointSetting"}, "Folder")
            c.number(folder, "globalHeight", "Folder")
        _placemarks(c, folder, waylines, max_speed_m_s, pitch_mode)
    return c.errors


def check_kmz(data: bytes, max_speed_m_s: float) -> list[str]:
    """Overview: a ZIP with wpmz/template.kml and wpmz/waylines.wpml; then each document's tables."""
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        names = set(z.namelist())
        missing = {"wpmz/template.kml", "wpmz/waylines.wpml"} - names
        if missing:
            return [f"Overview: {sorted(missing)} missing from the KMZ"]
        return check_document(z.read("wpmz/template.kml"), False, max_speed_m_s) + check_document(
            z.read("wpmz/waylines.wpml"), True, max_speed_m_s
        )


@dataclass
class ReadPoint:
    index: int
    lon_deg: float
    lat_deg: float
    height_m: float
    speed_m_s: float
    heading_mode: str
    heading_deg: float | None
    turn_mode: str
    actions: list[tuple[str, dict]] = field(default_factory=list)  # (func, params) in execution order


@dataclass
class ReadWayline:
    height_mode: str  # executeHeightMode
    finish_action: str
    drone: tuple[int, int]
    payload: int
    points: list[ReadPoint]


def read_waylines(data: bytes) -> ReadWayline:
    """waylines.wpml of a KMZ as the executor reads it: placemarks by index, actions by their group's start index."""
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        doc = ET.fromstring(z.read("wpmz/waylines.wpml")).find(KML + "Document")
    mc = doc.find(WPML + "missionConfig")
    folder = doc.find(KML + "Folder")
    points = {}
    groups = []
    for pm in folder.findall(KML + "Placemark"):
        lon, lat = (float(v) for v in pm.findtext(f"{KML}Point/{KML}coordinates").strip().split(",")[:2])
        hp = pm.find(WPML + "waypointHeadingParam")
        angle = hp.findtext(WPML + "waypointHeadingAngle")
        idx = int(pm.findtext(WPML + "index"))
        points[idx] = ReadPoint(
            index=idx,
            lon_deg=lon,
            lat_deg=lat,
            height_m=float(pm.findtext(WPML + "executeHeight")),
            speed_m_s=float(pm.findtext(WPML + "waypointSpeed")),
            heading_mode=hp.findtext(WPML + "waypointHeadingMode"),
            heading_deg=None if angle is None else float(angle),
            turn_mode=pm.findtext(f"{WPML}waypointTurnParam/{WPML}waypointTurnMode"),
        )
        groups += pm.findall(WPML + "actionGroup")
    for g in groups:
        start, end = int(g.findtext(WPML + "actionGroupStartIndex")), int(g.findtext(WPML + "actionGroupEndIndex"))
        trigger = g.findtext(f"{WPML}actionTrigger/{WPML}actionTriggerType")
        acts = sorted(g.findall(WPML + "action"), key=lambda a: int(a.findtext(WPML + "actionId")))
        for i in range(start, end + 1):
            for a in acts:
                params = {el.tag.removeprefix(WPML): el.text for el in a.find(WPML + "actionActuatorFuncParam")}
                params["trigger"] = trigger
                points[i].actions.append((a.findtext(WPML + "actionActuatorFunc"), params))
    return ReadWayline(
        height_mode=folder.findtext(WPML + "executeHeightMode"),
        finish_action=mc.findtext(WPML + "finishAction"),
        drone=(
            int(mc.findtext(f"{WPML}droneInfo/{WPML}droneEnumValue")),
            int(mc.findtext(f"{WPML}droneInfo/{WPML}droneSubEnumValue") or 0),
        ),
        payload=int(mc.findtext(f"{WPML}payloadInfo/{WPML}payloadEnumValue")),
        points=[points[i] for i in sorted(points)],
    )
