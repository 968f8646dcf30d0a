"""What each autopilot's mission store accepts of a mission item (what it sends back: sitl/mission/readback.py).

PX4: ``MavlinkMissionManager::parse_mavlink_mission_item()`` / ``format_mavlink_mission_item()``
(src/modules/mavlink/mavlink_mission.cpp); ArduPilot: ``AP_Mission::mavlink_int_to_mission_cmd()`` /
``mission_cmd_to_mavlink_int()``. Pure functions on MissionItem; the transfer itself is sitl/mission/server.py.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from mavshared.mavlink import common as mavlink  # MAV_MISSION_RESULT values
from mavshared.mission_item import (
    CMD_CONDITION_DELAY,
    CMD_CONDITION_DISTANCE,
    CMD_CONDITION_GATE,
    CMD_CONDITION_YAW,
    CMD_DO_CHANGE_SPEED,
    CMD_DO_CONTROL_VIDEO,
    CMD_DO_DIGICAM_CONFIGURE,
    CMD_DO_DIGICAM_CONTROL,
    CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    CMD_DO_GRIPPER,
    CMD_DO_JUMP,
    CMD_DO_LAND_START,
    CMD_DO_MOUNT_CONFIGURE,
    CMD_DO_MOUNT_CONTROL,
    CMD_DO_SET_ACTUATOR,
    CMD_DO_SET_CAM_TRIGG_DIST,
    CMD_DO_SET_CAM_TRIGG_INTERVAL,
    CMD_DO_SET_HOME,
    CMD_DO_SET_MODE,
    CMD_DO_SET_RELAY,
    CMD_DO_SET_ROI,
    CMD_DO_SET_ROI_LOCATION,
    CMD_DO_SET_ROI_NONE,
    CMD_DO_SET_ROI_WPNEXT_OFFSET,
    CMD_DO_SET_SERVO,
    CMD_DO_TRIGGER_CONTROL,
    CMD_DO_VTOL_TRANSITION,
    CMD_DO_WINCH,
    CMD_IMAGE_START_CAPTURE,
    CMD_IMAGE_STOP_CAPTURE,
    CMD_NAV_DELAY,
    CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    CMD_NAV_FENCE_CIRCLE_INCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_TO_ALT,
    CMD_NAV_LOITER_TURNS,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_ROI,
    CMD_NAV_SPLINE_WAYPOINT,
    CMD_NAV_TAKEOFF,
    CMD_NAV_VTOL_LAND,
    CMD_NAV_VTOL_TAKEOFF,
    CMD_NAV_WAYPOINT,
    CMD_OBLIQUE_SURVEY,
    CMD_SET_CAMERA_FOCUS,
    CMD_SET_CAMERA_MODE,
    CMD_SET_CAMERA_SOURCE,
    CMD_SET_CAMERA_ZOOM,
    CMD_VIDEO_START_CAPTURE,
    CMD_VIDEO_STOP_CAPTURE,
    FENCE_COMMANDS,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    FRAME_MISSION,
    GLOBAL_FRAMES,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    RALLY_COMMANDS,
    MissionItem,
)

GLOBAL_FRAMES_FLOAT = (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT)
GLOBAL_FRAMES_INT = (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT)

# PX4 parse_mavlink_mission_item(): commands accepted with a global frame ...
PX4_GLOBAL_FRAME_COMMANDS = (
    frozenset(
        {
            CMD_NAV_WAYPOINT,
            CMD_NAV_LOITER_UNLIM,
            CMD_NAV_LOITER_TIME,
            CMD_NAV_LAND,
            CMD_NAV_TAKEOFF,
            CMD_NAV_LOITER_TO_ALT,
            CMD_NAV_ROI,
            CMD_DO_SET_ROI,
            CMD_DO_SET_ROI_LOCATION,
            CMD_NAV_VTOL_TAKEOFF,
            CMD_NAV_VTOL_LAND,
            CMD_CONDITION_GATE,
        }
    )
    | FENCE_COMMANDS
    | RALLY_COMMANDS
)
# ... and with MAV_FRAME_MISSION (no position).
PX4_MISSION_FRAME_COMMANDS = frozenset(
    {
        CMD_DO_JUMP,
        CMD_NAV_ROI,
        CMD_DO_SET_ROI,
        CMD_DO_WINCH,
        CMD_DO_GRIPPER,
        CMD_DO_CHANGE_SPEED,
        CMD_DO_SET_HOME,
        CMD_DO_LAND_START,
        CMD_DO_TRIGGER_CONTROL,
        CMD_DO_DIGICAM_CONTROL,
        CMD_DO_MOUNT_CONFIGURE,
        CMD_DO_MOUNT_CONTROL,
        CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        CMD_SET_CAMERA_FOCUS,
        CMD_DO_GIMBAL_MANAGER_CONFIGURE,
        CMD_IMAGE_START_CAPTURE,
        CMD_IMAGE_STOP_CAPTURE,
        CMD_VIDEO_START_CAPTURE,
        CMD_VIDEO_STOP_CAPTURE,
        CMD_DO_CONTROL_VIDEO,
        CMD_DO_SET_CAM_TRIGG_DIST,
        CMD_OBLIQUE_SURVEY,
        CMD_DO_SET_CAM_TRIGG_INTERVAL,
        CMD_SET_CAMERA_MODE,
        CMD_SET_CAMERA_SOURCE,
        CMD_DO_VTOL_TRANSITION,
        CMD_NAV_DELAY,
        CMD_NAV_RETURN_TO_LAUNCH,
        CMD_DO_SET_ROI_WPNEXT_OFFSET,
        CMD_DO_SET_ROI_NONE,
        CMD_CONDITION_DELAY,
        CMD_CONDITION_DISTANCE,
        CMD_DO_SET_ACTUATOR,
    }
)

# ArduPilot AP_Mission::stored_in_location(): commands whose x/y/z are a location (frame checked, range checked).
AP_LOCATION_COMMANDS = (
    frozenset(
        {
            CMD_NAV_WAYPOINT,
            CMD_NAV_LOITER_UNLIM,
            CMD_NAV_LOITER_TURNS,
            CMD_NAV_LOITER_TIME,
            CMD_NAV_LAND,
            CMD_NAV_TAKEOFF,
            CMD_NAV_LOITER_TO_ALT,
            CMD_NAV_SPLINE_WAYPOINT,
            CMD_NAV_VTOL_TAKEOFF,
            CMD_NAV_VTOL_LAND,
            CMD_DO_SET_HOME,
            CMD_DO_SET_ROI,
            CMD_DO_SET_ROI_LOCATION,
            CMD_DO_LAND_START,
            30,
            83,
            94,
        }
    )
    | FENCE_COMMANDS
    | RALLY_COMMANDS
)
# ArduPilot mavlink_int_to_mission_cmd(): the (sub)set of recognised mission commands modelled here.
AP_MISSION_COMMANDS = AP_LOCATION_COMMANDS | frozenset(
    {
        CMD_NAV_RETURN_TO_LAUNCH,
        92,
        CMD_NAV_DELAY,
        CMD_CONDITION_DELAY,
        CMD_CONDITION_DISTANCE,
        CMD_CONDITION_YAW,
        CMD_DO_SET_MODE,
        CMD_DO_JUMP,
        CMD_DO_CHANGE_SPEED,
        CMD_DO_SET_RELAY,
        182,
        CMD_DO_SET_SERVO,
        184,
        191,
        CMD_DO_SET_ROI_NONE,
        CMD_DO_DIGICAM_CONFIGURE,
        CMD_DO_DIGICAM_CONTROL,
        CMD_DO_MOUNT_CONTROL,
        CMD_DO_SET_CAM_TRIGG_DIST,
        207,
        208,
        210,
        CMD_DO_GRIPPER,
        212,
        194,
        222,
        223,
        213,
        215,
        CMD_DO_VTOL_TRANSITION,
        CMD_DO_WINCH,
        CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        CMD_IMAGE_START_CAPTURE,
        CMD_IMAGE_STOP_CAPTURE,
        CMD_VIDEO_START_CAPTURE,
        CMD_VIDEO_STOP_CAPTURE,
        CMD_SET_CAMERA_ZOOM,
        CMD_SET_CAMERA_FOCUS,
        CMD_DO_SET_CAM_TRIGG_INTERVAL,
        CMD_DO_SET_ROI_WPNEXT_OFFSET,
    }
)
AP_FRAMES = (
    FRAME_GLOBAL,
    FRAME_MISSION,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
)
AP_LOCATION_ALT_MAX_M = 83000.0  # AP_Common/Location.h LOCATION_ALT_MAX_M

MAV_ROI_NONE, MAV_ROI_WPNEXT, MAV_ROI_WPINDEX, MAV_ROI_LOCATION = 0, 1, 2, 3


def received_item(msg: Any) -> MissionItem:
    """The vehicle's MissionItem of a received MISSION_ITEM_INT or (legacy, float lat/lon) MISSION_ITEM.

    Legacy float x/y are converted to degE7 for the global frames (and any command except DIGICAM, as ArduPilot's
    convert_MISSION_ITEM_to_MISSION_ITEM_INT does for location items); in MAV_FRAME_MISSION they are rounded as-is."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    x, y = msg.x, msg.y
    if not is_int:
        if msg.frame in GLOBAL_FRAMES:
            x, y = deg_to_e7(x), deg_to_e7(y)
        else:
            x, y = _round_int(x), _round_int(y)
    return MissionItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=msg.current,
        autocontinue=msg.autocontinue,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=int(x),
        y=int(y),
        z=msg.z,
        mission_type=getattr(msg, "mission_type", 0),
    )


def deg_to_e7(v: float) -> int:
    """Degrees -> int32 deg * 1e7, clamped (non-finite: an out-of-range latitude the range check rejects)."""
    if not math.isfinite(v):
        return 2**31 - 1  # becomes an out-of-range latitude -> rejected by the range check
    return int(max(min(round(v * 1e7), 2**31 - 1), -(2**31)))


def _round_int(v: float) -> int:
    if not math.isfinite(v):
        return 0
    return int(max(min(round(v), 2**31 - 1), -(2**31)))


def _f32(v: float) -> float:
    """Round to IEEE float32 (what the autopilot stores)."""
    return struct.unpack("<f", struct.pack("<f", v))[0]


def px4_wrap_yaw_deg(yaw_deg: float) -> float:
    """PX4 stores yaw as wrap_2pi(radians(param4)) and returns degrees() of it: NaN stays NaN, -90 -> 270."""
    if not math.isfinite(yaw_deg):
        return yaw_deg
    rad = _f32(math.radians(_f32(yaw_deg)))
    rad = math.fmod(rad, 2 * math.pi)
    if rad < 0:
        rad += 2 * math.pi
    return _f32(math.degrees(_f32(rad)))


# --- validation (pure functions) ---------------------------------------------------------------------------------
def _check_position(item: MissionItem, check_alt: bool) -> int:
    """Range check of a global position as AP_Mission::mavlink_int_to_mission_cmd does (check_lat/check_lng)."""
    if abs(item.x) > 90 * 10**7:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if abs(item.y) > 180 * 10**7:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if check_alt and (not math.isfinite(item.z) or abs(item.z) >= AP_LOCATION_ALT_MAX_M):
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return mavlink.MAV_MISSION_ACCEPTED


def _check_type_and_fence(item: MissionItem, mission_type: int) -> int:
    """Mission-type consistency: fence/rally commands only in their own list (PX4 rejects them in a mission with
    MAV_MISSION_ERROR); stricter than PX4: only fence/rally commands in a fence/rally list.  Polygon vertices need a
    vertex count >= 3 (PX4 'Fence: too few vertices' -> MAV_MISSION_ERROR); circles need a radius > 0."""
    cmd = item.command
    if mission_type == MISSION_TYPE_MISSION and (cmd in FENCE_COMMANDS or cmd in RALLY_COMMANDS):
        return mavlink.MAV_MISSION_ERROR
    if mission_type == MISSION_TYPE_FENCE:
        if cmd not in FENCE_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        if cmd in (CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            if not math.isfinite(item.param1) or int(item.param1 + 0.5) < 3:
                return mavlink.MAV_MISSION_ERROR
        if cmd in (CMD_NAV_FENCE_CIRCLE_INCLUSION, CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            if not math.isfinite(item.param1) or item.param1 <= 0:
                return mavlink.MAV_MISSION_INVALID_PARAM1
    if mission_type == MISSION_TYPE_RALLY and cmd not in RALLY_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    return mavlink.MAV_MISSION_ACCEPTED


def _roi_mode(item: MissionItem) -> int:
    """MAV_ROI mode in param1 of NAV_ROI/DO_SET_ROI; -1 for NaN/inf (answered INVALID_PARAM1, never a crash)."""
    return int(item.param1) if math.isfinite(item.param1) else -1


def validate_item_px4(item: MissionItem, int_mode: bool, mission_type: int) -> int:
    """MAV_MISSION_RESULT for one item, following PX4 MavlinkMissionManager::parse_mavlink_mission_item().

    Global frames 0/3 always, 5/6 only in int mode (MISSION_ITEM_INT); MAV_FRAME_MISSION only for commands without a
    position; any other frame (local frames, terrain frames) -> MAV_MISSION_UNSUPPORTED_FRAME."""
    frame, cmd = item.frame, item.command
    if frame in GLOBAL_FRAMES_FLOAT or (int_mode and frame in GLOBAL_FRAMES_INT):
        if cmd not in PX4_GLOBAL_FRAME_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        if cmd in (CMD_NAV_ROI, CMD_DO_SET_ROI) and _roi_mode(item) not in (MAV_ROI_LOCATION, MAV_ROI_NONE):
            return mavlink.MAV_MISSION_INVALID_PARAM1
        result = _check_position(item, check_alt=False)
        # stricter than PX4's upload (its feasibility check comes later): a NaN altitude is a generator bug,
        # except for NAV_LAND (lands on the ground whatever the altitude)
        if (
            result == mavlink.MAV_MISSION_ACCEPTED
            and not math.isfinite(item.z)
            and cmd not in (CMD_NAV_LAND, CMD_NAV_VTOL_LAND)
        ):
            result = mavlink.MAV_MISSION_INVALID_PARAM7
    elif frame == FRAME_MISSION:
        if cmd not in PX4_MISSION_FRAME_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        if cmd in (CMD_NAV_ROI, CMD_DO_SET_ROI) and _roi_mode(item) not in (
            MAV_ROI_NONE,
            MAV_ROI_WPNEXT,
            MAV_ROI_WPINDEX,
        ):
            return mavlink.MAV_MISSION_INVALID_PARAM1
        result = mavlink.MAV_MISSION_ACCEPTED
    else:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if result != mavlink.MAV_MISSION_ACCEPTED:
        return result
    return _check_type_and_fence(item, mission_type)


def validate_item_ardupilot(item: MissionItem, mission_type: int) -> int:
    """MAV_MISSION_RESULT for one item, following ArduPilot AP_Mission::mavlink_int_to_mission_cmd(): unknown command
    -> UNSUPPORTED; location commands need frame 0/2/3/5/6/10/11 (else UNSUPPORTED_FRAME) and a valid lat/lon/alt."""
    cmd = item.command
    if mission_type == MISSION_TYPE_MISSION and cmd not in AP_MISSION_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if cmd in AP_LOCATION_COMMANDS:
        if item.frame not in AP_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        result = _check_position(item, check_alt=True)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            return result
    return _check_type_and_fence(item, mission_type)


# commands whose x/y/z (params 5-7) Copter stores in their own content fields, not as a location
# (AP_Mission::mavlink_int_to_mission_cmd: DIGICAM_CONFIGURE exposure/cmd id/engine cut-off, DIGICAM_CONTROL
# shooting command/cmd id)
AP_XYZ_CONTENT = {CMD_DO_DIGICAM_CONFIGURE: (True, True, True), CMD_DO_DIGICAM_CONTROL: (True, True, False)}
