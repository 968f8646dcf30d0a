"""What each autopilot's mission store sends back for an item it keeps, field by field: PX4's
``format_mavlink_mission_item()`` (src/modules/mavlink/mavlink_mission.cpp) and ArduPilot's
``AP_Mission::mission_cmd_to_mavlink_int()``; what each accepts is sitl/mission/items.py."""

from __future__ import annotations

import math
from dataclasses import asdict
from types import SimpleNamespace
from typing import Any

from mavshared.mission_item import (
    CMD_DO_SET_ROI,
    CMD_DO_SET_ROI_LOCATION,
    CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    CMD_NAV_FENCE_CIRCLE_INCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_TO_ALT,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_ROI,
    CMD_NAV_TAKEOFF,
    CMD_NAV_VTOL_LAND,
    CMD_NAV_VTOL_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    FRAME_MISSION,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    RELATIVE_ALT_FRAMES,
    MissionItem,
)
from sitl.mission.items import AP_LOCATION_COMMANDS, AP_XYZ_CONTENT, px4_wrap_yaw_deg


# --- read-back formatting (pure functions) -----------------------------------------------------------------------
def _draft(item: MissionItem, **changes: Any) -> SimpleNamespace:
    """A field-by-field copy of ``item`` to fill in, as the autopilots' C fills the reply's struct."""
    return SimpleNamespace(**{**asdict(item), **changes})


def px4_readback(item: MissionItem, int_mode: bool) -> MissionItem:
    """What PX4 format_mavlink_mission_item() sends back for a stored item.

    Position items: frame is re-derived from the relative-altitude flag (6/5 in int mode, 3/0 in float mode), params
    are zeroed and only the ones PX4 stores are restored (WAYPOINT p1 hold, p2 acceptance radius, p4 yaw wrapped to
    [0, 360); TAKEOFF/LAND/VTOL p4 yaw; fence vertex count / circle radius p1; ...); rally points get the same
    frame relabelling (0/3/5/6 -> 5/6/5/6 in int mode) and keep autocontinue; fence items come back with
    autocontinue 0 (``mission_fence_point_s`` has none: the reply starts from a zeroed ``mission_item_s``).
    MAV_FRAME_MISSION items are returned as stored."""
    if item.frame == FRAME_MISSION:
        return item
    out = _draft(item, param1=0.0, param2=0.0, param3=0.0, param4=0.0)
    if item.mission_type == MISSION_TYPE_FENCE:
        out.autocontinue = 0
    rel = item.alt_is_relative
    out.frame = (
        (FRAME_GLOBAL_RELATIVE_ALT_INT if rel else FRAME_GLOBAL_INT)
        if int_mode
        else (FRAME_GLOBAL_RELATIVE_ALT if rel else FRAME_GLOBAL)
    )
    c = item.command
    if c == CMD_NAV_WAYPOINT:
        out.param1, out.param2, out.param4 = item.param1, item.param2, px4_wrap_yaw_deg(item.param4)
    elif c == CMD_NAV_LOITER_UNLIM:
        out.param3, out.param4 = item.param3, px4_wrap_yaw_deg(item.param4)
    elif c == CMD_NAV_LOITER_TIME:
        out.param1, out.param2, out.param3 = item.param1, float(item.param2 > 0), item.param3
        out.param4 = float(item.param4 > 0)
    elif c in (CMD_NAV_LAND,):
        out.param2, out.param4 = item.param2, px4_wrap_yaw_deg(item.param4)
    elif c in (CMD_NAV_TAKEOFF, CMD_NAV_VTOL_TAKEOFF, CMD_NAV_VTOL_LAND):
        out.param4 = px4_wrap_yaw_deg(item.param4)
    elif c == CMD_NAV_LOITER_TO_ALT:
        out.param1, out.param2, out.param4 = float(item.param1 > 0), item.param2, float(item.param4 > 0)
    elif c in (CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
        out.param1 = float(int(item.param1 + 0.5))
    elif c in (CMD_NAV_FENCE_CIRCLE_INCLUSION, CMD_NAV_FENCE_CIRCLE_EXCLUSION):
        out.param1 = item.param1
    elif c in (CMD_NAV_ROI, CMD_DO_SET_ROI):
        out.param1 = item.param1  # PX4 keeps params[0] = MAV_ROI_LOCATION / NONE
    return MissionItem(**vars(out))


def _ap_whole_seconds(v: float) -> float:
    """Copter's ``cmd.p1 = packet.param1``: a uint16, so the hold is truncated to whole seconds (NaN -> 0)."""
    if not math.isfinite(v):
        return 0.0
    return float(min(max(int(v), 0), 65535))


def ardupilot_readback(item: MissionItem) -> MissionItem:
    """What ArduCopter sends back for a stored item (AP_Mission::mission_cmd_to_mavlink_int, AC_PolyFence_loader,
    AP_Rally), as measured on the real 90700977c5 binary (docs/mission_protocol.md "ArduCopter"):

    - location items in frame 3 (relative alt) or 0 (absolute) -- even inside MISSION_ITEM_INT; fence vertices and
      circles always frame 0 (the loader keeps lat/lon only); items without a location (MAV_FRAME_MISSION or not)
      come back in frame 0 with x = y = z = 0 (no frame storage for them);
    - NAV_WAYPOINT: param1 (hold) in whole seconds, truncated; param2/3/4 -> 0 (the 15-byte Mission_Command has no
      room: Copter uses WPNAV_RADIUS and its auto-yaw);
    - NAV_LOITER_TIME: param1 whole seconds, param2 -> 0, param3 the loiter direction +1/-1, param4 xtrack 0/1;
    - NAV_TAKEOFF param4 (yaw) -> 0; NAV_LAND param4 the loiter direction +1/-1;
    - DO_SET_ROI_LOCATION: only param1 (gimbal id) kept;
    - fence and rally items: autocontinue 0 (neither store it)."""
    out = _draft(item, current=0)
    c = item.command
    if c in AP_LOCATION_COMMANDS and item.frame != FRAME_MISSION:
        if item.frame in RELATIVE_ALT_FRAMES:
            out.frame = FRAME_GLOBAL_RELATIVE_ALT
        elif item.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT):
            out.frame = FRAME_GLOBAL
        elif item.frame in (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT):
            out.frame = FRAME_GLOBAL_TERRAIN_ALT
    elif c not in AP_LOCATION_COMMANDS:
        keep_x, keep_y, keep_z = AP_XYZ_CONTENT.get(c, (False, False, False))
        out.frame = FRAME_GLOBAL
        out.x, out.y, out.z = (item.x if keep_x else 0), (item.y if keep_y else 0), (item.z if keep_z else 0.0)
    if c == CMD_NAV_WAYPOINT:
        out.param1, out.param2, out.param3, out.param4 = _ap_whole_seconds(item.param1), 0.0, 0.0, 0.0
    elif c == CMD_NAV_LOITER_TIME:
        out.param1, out.param2 = _ap_whole_seconds(item.param1), 0.0
        out.param3 = -1.0 if (math.isfinite(item.param3) and item.param3 < 0) else 1.0
        out.param4 = 1.0 if (math.isfinite(item.param4) and item.param4 > 0) else 0.0
    elif c == CMD_NAV_TAKEOFF:
        out.param4 = 0.0
    elif c == CMD_NAV_LAND:
        out.param4 = -1.0 if (math.isfinite(item.param4) and item.param4 < 0) else 1.0
    elif c == CMD_DO_SET_ROI_LOCATION:
        out.param2 = out.param3 = out.param4 = 0.0
    if item.mission_type == MISSION_TYPE_FENCE:
        out.frame, out.z, out.autocontinue = FRAME_GLOBAL, 0.0, 0
    elif item.mission_type == MISSION_TYPE_RALLY:
        out.autocontinue = 0
    return MissionItem(**vars(out))
