"""A ``Wayline`` as WPML's two documents, ``wpmz/template.kml`` and ``wpmz/waylines.wpml`` (xml.etree).

Element names, nesting and values follow the DJI Cloud API's "DJI WPML" pages: Template.kml (creation information,
``wpml:missionConfig``, the waypoint template's ``Folder`` and its ``Placemark``s), Waylines.wpml (the executable
``Folder`` with ``wpml:executeHeightMode`` and each placemark's ``wpml:executeHeight``) and Common Elements
(droneInfo, payloadInfo, waypointHeadingParam, waypointTurnParam, actionGroup, the gimbalRotate, hover and takePhoto
action parameters). Namespace ``http://www.dji.com/wpmz/1.0.2`` as in the spec's sample files.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from mission.outputs.dji_wpml.products import PAYLOAD_POSITION_INDEX
from mission.outputs.dji_wpml.wayline import Shot, Wayline, WaylinePoint

KML_NS = "http://www.opengis.net/kml/2.2"
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
TURN_MODE = "toPointAndStopWithDiscontinuityCurvature"  # straight to the point, stop there
HEADING_MODE = "smoothTransition"  # the waypoint's own heading, reached on arrival
TEMPLATE_HEIGHT_MODE = {"relative": "relativeToStartPoint", "wgs84": "EGM96"}
EXECUTE_HEIGHT_MODE = {"relative": "relativeToStartPoint", "wgs84": "WGS84"}
#: an action's parameters: element name -> its text (a number written by _num)
ActionParams = dict[str, str | float]


def _num(v: float, digits: int = 3) -> str:
    """A decimal without exponent or trailing zeros ('-0' as '0')."""
    s = f"{float(v):.{digits}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _sub(parent: ET.Element, tag: str, text: str | float | None = None) -> ET.Element:
    el = ET.SubElement(parent, f"{{{WPML_NS}}}{tag}")
    if text is not None:
        el.text = text if isinstance(text, str) else _num(text) if isinstance(text, float) else str(text)
    return el


def _mission_config(doc: ET.Element, w: Wayline, template: bool) -> None:
    mc = _sub(doc, "missionConfig")
    _sub(mc, "flyToWaylineMode", "safely")
    _sub(mc, "finishAction", w.finish_action)
    _sub(mc, "exitOnRCLost", "goContinue")  # the checked lines to their end, then the finish action
    _sub(mc, "executeRCLostAction", "hover")  # should it leave the wayline all the same
    _sub(mc, "takeOffSecurityHeight", w.takeoff_security_height_m)
    if template and w.drone.takeoff_ref_point:
        ref = f"{w.takeoff_lat_deg:.10f},{w.takeoff_lon_deg:.10f},{_num(w.takeoff_ellipsoid_height_m)}"
        _sub(mc, "takeOffRefPoint", ref)
        _sub(mc, "takeOffRefPointAGLHeight", 0.0)  # the take-off point stands on the ground
    _sub(mc, "globalTransitionalSpeed", w.transitional_speed_m_s)
    if not template:
        _sub(mc, "globalRTHHeight", w.rth_height_m)
    di = _sub(mc, "droneInfo")
    _sub(di, "droneEnumValue", w.drone.enum_value)
    _sub(di, "droneSubEnumValue", w.drone.sub_enum_value)
    pi = _sub(mc, "payloadInfo")
    _sub(pi, "payloadEnumValue", w.payload.enum_value)
    _sub(pi, "payloadPositionIndex", PAYLOAD_POSITION_INDEX)


def _heading(parent: ET.Element, tag: str, angle_deg: float) -> None:
    hp = _sub(parent, tag)
    _sub(hp, "waypointHeadingMode", HEADING_MODE)
    _sub(hp, "waypointHeadingAngle", angle_deg)
    _sub(hp, "waypointPoiPoint", "0.000000,0.000000,0.000000")
    _sub(hp, "waypointHeadingPathMode", "followBadArc")  # the shorter way round


def _turn(parent: ET.Element) -> None:
    tp = _sub(parent, "waypointTurnParam")
    _sub(tp, "waypointTurnMode", TURN_MODE)
    _sub(tp, "waypointTurnDampingDist", 0.0)


def _action(group: ET.Element, action_id: int, func: str, params: ActionParams) -> None:
    a = _sub(group, "action")
    _sub(a, "actionId", action_id)
    _sub(a, "actionActuatorFunc", func)
    p = _sub(a, "actionActuatorFuncParam")
    for k, v in params.items():
        _sub(p, k, v)


def _action_group(pm: ET.Element, group_id: int, index: int, shot: Shot, lenses: str) -> None:
    g = _sub(pm, "actionGroup")
    _sub(g, "actionGroupId", group_id)
    _sub(g, "actionGroupStartIndex", index)
    _sub(g, "actionGroupEndIndex", index)
    _sub(g, "actionGroupMode", "sequence")
    trig = _sub(g, "actionTrigger")
    _sub(trig, "actionTriggerType", "reachPoint")
    gimbal: ActionParams = {
        "gimbalHeadingYawBase": "north",
        "gimbalRotateMode": "absoluteAngle",
        "gimbalPitchRotateEnable": 1,
        "gimbalPitchRotateAngle": float(round(shot.gimbal_pitch_deg, 3)),
        "gimbalRollRotateEnable": 0,
        "gimbalRollRotateAngle": 0.0,
        "gimbalYawRotateEnable": 0,  # the gimbal's yaw follows the aircraft, which faces the point
        "gimbalYawRotateAngle": 0.0,
        "gimbalRotateTimeEnable": 0,
        "gimbalRotateTime": 0.0,
        "payloadPositionIndex": PAYLOAD_POSITION_INDEX,
    }
    actions: list[tuple[str, ActionParams]] = [("gimbalRotate", gimbal)]
    if shot.hold_s > 0:
        actions.append(("hover", {"hoverTime": float(shot.hold_s)}))
    photo: ActionParams = {
        "fileSuffix": shot.name,
        "payloadPositionIndex": PAYLOAD_POSITION_INDEX,
        "payloadLensIndex": lenses,
        "useGlobalPayloadLensIndex": 1,
    }
    actions.append(("takePhoto", photo))
    for k, (func, params) in enumerate(actions):
        _action(g, k, func, params)


def _placemark(folder: ET.Element, w: Wayline, index: int, p: WaylinePoint, template: bool, group_id: int) -> None:
    pm = ET.SubElement(folder, f"{{{KML_NS}}}Placemark")
    point = ET.SubElement(pm, f"{{{KML_NS}}}Point")
    ET.SubElement(point, f"{{{KML_NS}}}coordinates").text = f"{p.lon_deg:.10f},{p.lat_deg:.10f}"
    _sub(pm, "index", index)
    if template:
        _sub(pm, "ellipsoidHeight", p.ellipsoid_height_m)
        _sub(pm, "height", w.template_height_m(p))
        _sub(pm, "useGlobalHeight", 0)
        _sub(pm, "useGlobalSpeed", 0)
        _sub(pm, "waypointSpeed", p.speed_m_s)
        _sub(pm, "useGlobalHeadingParam", 0)
        _heading(pm, "waypointHeadingParam", p.heading_deg)
        _sub(pm, "useGlobalTurnParam", 0)
        _turn(pm)
        _sub(pm, "gimbalPitchAngle", p.shot.gimbal_pitch_deg if p.shot else 0.0)
    else:
        _sub(pm, "executeHeight", w.execute_height_m(p))
        _sub(pm, "waypointSpeed", p.speed_m_s)
        _heading(pm, "waypointHeadingParam", p.heading_deg)
        _turn(pm)
    if p.shot is not None:
        _action_group(pm, group_id, index, p.shot, ",".join(w.payload.lenses))


def _folder(doc: ET.Element, w: Wayline, template: bool) -> None:
    folder = ET.SubElement(doc, f"{{{KML_NS}}}Folder")
    if template:
        _sub(folder, "templateType", "waypoint")
    _sub(folder, "templateId", 0)
    if template:
        cs = _sub(folder, "waylineCoordinateSysParam")
        _sub(cs, "coordinateMode", "WGS84")
        _sub(cs, "heightMode", TEMPLATE_HEIGHT_MODE[w.height_mode])
        _sub(cs, "positioningType", "GPS")
        _sub(folder, "autoFlightSpeed", w.points[0].speed_m_s)
        _sub(folder, "globalHeight", w.template_height_m(w.points[0]))
        _sub(folder, "gimbalPitchMode", "manual")  # the gimbalRotate actions set it
        _heading(folder, "globalWaypointHeadingParam", w.points[0].heading_deg)
        _sub(folder, "globalWaypointTurnMode", TURN_MODE)
        pp = _sub(folder, "payloadParam")
        _sub(pp, "payloadPositionIndex", PAYLOAD_POSITION_INDEX)
        _sub(pp, "imageFormat", ",".join(w.payload.lenses))
    else:
        _sub(folder, "executeHeightMode", EXECUTE_HEIGHT_MODE[w.height_mode])
        _sub(folder, "waylineId", 0)
        _sub(folder, "autoFlightSpeed", w.points[0].speed_m_s)
    group = 0
    for i, p in enumerate(w.points):
        _placemark(folder, w, i, p, template, group)
        group += p.shot is not None


def _document(w: Wayline, template: bool, created_ms: int) -> bytes:
    ET.register_namespace("", KML_NS)
    ET.register_namespace("wpml", WPML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = ET.SubElement(root, f"{{{KML_NS}}}Document")
    if template:
        _sub(doc, "author", "crane-mission")
        _sub(doc, "createTime", created_ms)
        _sub(doc, "updateTime", created_ms)
    _mission_config(doc, w, template)
    _folder(doc, w, template)
    ET.indent(root, space="  ")
    # the declaration as the spec's sample files write it
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n").encode()


def template_kml(w: Wayline, created_ms: int) -> bytes:
    """wpmz/template.kml: the waypoint template (what DJI Pilot 2 / FlightHub 2 open for editing)."""
    return _document(w, True, created_ms)


def waylines_wpml(w: Wayline) -> bytes:
    """wpmz/waylines.wpml: the executable wayline (what the aircraft flies)."""
    return _document(w, False, 0)
