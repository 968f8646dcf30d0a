"""The raw mission item: one MISSION_ITEM_INT exactly as https://mavlink.io/en/messages/common.html#MISSION_ITEM_INT defines it.

The one type both the mission client (``mission``) and the built-in vehicle's mission store (``sitl``) hold items in,
with its wire encoding and the MAV_FRAME / MAV_MISSION_TYPE / MAV_CMD numbers under short names (pymavlink's, never
re-numbered). Turning a plan into items is the generator's job, accepting them each autopilot's (sitl/mission/items.py).

Encoding of x/y (https://mavlink.io/en/services/mission.html "Frames & Positional Information"):
- global frames (MAV_FRAME_GLOBAL*_INT): x = latitude deg * 1e7, y = longitude deg * 1e7, z = altitude m,
- local frames: x, y = metres * 1e4,
- MAV_FRAME_MISSION: x, y are param5/param6 sent as-is (integers), z = param7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mavshared.errors import MissionError
from mavshared.mavlink import ardupilotmega as mavlink

# Frames (MAV_FRAME)
FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL  # 0, float lat/lon, AMSL alt
FRAME_MISSION = mavlink.MAV_FRAME_MISSION  # 2, no position: params 5..7 are free
FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT  # 3, float lat/lon, alt above home
FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT  # 5
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # 6
FRAME_GLOBAL_TERRAIN_ALT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT  # 10
FRAME_GLOBAL_TERRAIN_ALT_INT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT  # 11

#: Frames whose x/y are latitude/longitude.
GLOBAL_FRAMES = frozenset(
    {
        FRAME_GLOBAL,
        FRAME_GLOBAL_RELATIVE_ALT,
        FRAME_GLOBAL_INT,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        FRAME_GLOBAL_TERRAIN_ALT,
        FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Frames whose altitude is above home.
RELATIVE_ALT_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)
#: Non-INT global frame -> its INT twin (same datum; only the float/int encoding in the message differs).
INT_FRAME_OF = {
    FRAME_GLOBAL: FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT: FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT: FRAME_GLOBAL_TERRAIN_ALT_INT,
}

# Mission types (MAV_MISSION_TYPE): stored and transferred independently on the vehicle.
MISSION_TYPE_MISSION = mavlink.MAV_MISSION_TYPE_MISSION  # 0
MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE  # 1
MISSION_TYPE_RALLY = mavlink.MAV_MISSION_TYPE_RALLY  # 2
MISSION_TYPE_ALL = mavlink.MAV_MISSION_TYPE_ALL  # 255, only for MISSION_CLEAR_ALL
MISSION_TYPES = (MISSION_TYPE_MISSION, MISSION_TYPE_FENCE, MISSION_TYPE_RALLY)

# Commands (MAV_CMD) the generator writes, the compare rules name or the vehicle's mission store models
CMD_NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT  # 16
CMD_NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM  # 17
CMD_NAV_LOITER_TURNS = mavlink.MAV_CMD_NAV_LOITER_TURNS  # 18
CMD_NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME  # 19
CMD_NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH  # 20
CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND  # 21
CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF  # 22
CMD_NAV_LOITER_TO_ALT = mavlink.MAV_CMD_NAV_LOITER_TO_ALT  # 31
CMD_NAV_ROI = mavlink.MAV_CMD_NAV_ROI  # 80
CMD_NAV_SPLINE_WAYPOINT = mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT  # 82
CMD_NAV_VTOL_TAKEOFF = mavlink.MAV_CMD_NAV_VTOL_TAKEOFF  # 84
CMD_NAV_VTOL_LAND = mavlink.MAV_CMD_NAV_VTOL_LAND  # 85
CMD_NAV_DELAY = mavlink.MAV_CMD_NAV_DELAY  # 93
CMD_CONDITION_DELAY = mavlink.MAV_CMD_CONDITION_DELAY  # 112
CMD_CONDITION_DISTANCE = mavlink.MAV_CMD_CONDITION_DISTANCE  # 114
CMD_CONDITION_YAW = mavlink.MAV_CMD_CONDITION_YAW  # 115
CMD_DO_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE  # 176
CMD_DO_JUMP = mavlink.MAV_CMD_DO_JUMP  # 177
CMD_DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED  # 178
CMD_DO_SET_HOME = mavlink.MAV_CMD_DO_SET_HOME  # 179
CMD_DO_SET_RELAY = mavlink.MAV_CMD_DO_SET_RELAY  # 181
CMD_DO_SET_SERVO = mavlink.MAV_CMD_DO_SET_SERVO  # 183
CMD_DO_SET_ACTUATOR = mavlink.MAV_CMD_DO_SET_ACTUATOR  # 187
CMD_DO_LAND_START = mavlink.MAV_CMD_DO_LAND_START  # 189
CMD_DO_SET_ROI_LOCATION = mavlink.MAV_CMD_DO_SET_ROI_LOCATION  # 195
CMD_DO_SET_ROI_WPNEXT_OFFSET = mavlink.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET  # 196
CMD_DO_SET_ROI_NONE = mavlink.MAV_CMD_DO_SET_ROI_NONE  # 197
CMD_DO_CONTROL_VIDEO = mavlink.MAV_CMD_DO_CONTROL_VIDEO  # 200
CMD_DO_SET_ROI = mavlink.MAV_CMD_DO_SET_ROI  # 201
CMD_DO_DIGICAM_CONFIGURE = mavlink.MAV_CMD_DO_DIGICAM_CONFIGURE  # 202
CMD_DO_DIGICAM_CONTROL = mavlink.MAV_CMD_DO_DIGICAM_CONTROL  # 203
CMD_DO_MOUNT_CONFIGURE = mavlink.MAV_CMD_DO_MOUNT_CONFIGURE  # 204
CMD_DO_MOUNT_CONTROL = mavlink.MAV_CMD_DO_MOUNT_CONTROL  # 205
CMD_DO_SET_CAM_TRIGG_DIST = mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST  # 206
CMD_DO_GRIPPER = mavlink.MAV_CMD_DO_GRIPPER  # 211
CMD_DO_SET_CAM_TRIGG_INTERVAL = mavlink.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL  # 214
CMD_OBLIQUE_SURVEY = mavlink.MAV_CMD_OBLIQUE_SURVEY  # 260
CMD_SET_CAMERA_MODE = mavlink.MAV_CMD_SET_CAMERA_MODE  # 530
CMD_SET_CAMERA_ZOOM = mavlink.MAV_CMD_SET_CAMERA_ZOOM  # 531
CMD_SET_CAMERA_FOCUS = mavlink.MAV_CMD_SET_CAMERA_FOCUS  # 532
CMD_SET_CAMERA_SOURCE = mavlink.MAV_CMD_SET_CAMERA_SOURCE  # 534
CMD_DO_GIMBAL_MANAGER_PITCHYAW = mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW  # 1000
CMD_DO_GIMBAL_MANAGER_CONFIGURE = mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE  # 1001
CMD_IMAGE_START_CAPTURE = mavlink.MAV_CMD_IMAGE_START_CAPTURE  # 2000
CMD_IMAGE_STOP_CAPTURE = mavlink.MAV_CMD_IMAGE_STOP_CAPTURE  # 2001
CMD_DO_TRIGGER_CONTROL = mavlink.MAV_CMD_DO_TRIGGER_CONTROL  # 2003
CMD_VIDEO_START_CAPTURE = mavlink.MAV_CMD_VIDEO_START_CAPTURE  # 2500
CMD_VIDEO_STOP_CAPTURE = mavlink.MAV_CMD_VIDEO_STOP_CAPTURE  # 2501
CMD_DO_VTOL_TRANSITION = mavlink.MAV_CMD_DO_VTOL_TRANSITION  # 3000
CMD_CONDITION_GATE = mavlink.MAV_CMD_CONDITION_GATE  # 4501
CMD_NAV_FENCE_RETURN_POINT = mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT  # 5000
CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION  # 5001
CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION  # 5002
CMD_NAV_FENCE_CIRCLE_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION  # 5003
CMD_NAV_FENCE_CIRCLE_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION  # 5004
CMD_NAV_RALLY_POINT = mavlink.MAV_CMD_NAV_RALLY_POINT  # 5100
CMD_DO_WINCH = mavlink.MAV_CMD_DO_WINCH  # 42600
FENCE_COMMANDS = frozenset(
    {
        CMD_NAV_FENCE_RETURN_POINT,
        CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        CMD_NAV_FENCE_CIRCLE_INCLUSION,
        CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
RALLY_COMMANDS = frozenset({CMD_NAV_RALLY_POINT})

_INT32 = (-(2**31), 2**31 - 1)
DEG_E7 = 1e7  # global frames: degrees * 1e7 in x/y
LOCAL_E4 = 1e4  # local frames: metres * 1e4 in x/y


def enum_name(enum: str, value: int) -> str:
    """pymavlink's name for an enum value (e.g. enum_name("MAV_FRAME", 6) -> "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT")."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


def frame_name(frame: int) -> str:
    return enum_name("MAV_FRAME", frame)


def command_name(command: int) -> str:
    return enum_name("MAV_CMD", command)


def mission_type_name(mission_type: int) -> str:
    return enum_name("MAV_MISSION_TYPE", mission_type)


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT, field for field (https://mavlink.io/en/messages/common.html#MISSION_ITEM_INT).

    x/y are int32 (lat/lon deg*1e7 in global frames), z float (m, datum given by `frame`), params float
    (NaN allowed: "use the current value"/"unchanged" for many MAV_CMDs). Checked on construction to fit the
    message (integers in their field's range, numbers, a known mission type) so a bad item fails here with a
    one-line MissionError rather than as a struct.error deep in pymavlink. An infinite number fits the message too
    (a vehicle receives them and answers with a MAV_MISSION_RESULT): ``require_finite`` refuses them, for items
    the client makes or reads.
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    def __post_init__(self) -> None:
        where = f"mission item seq {self.seq!r}"
        for name, lo, hi in (
            ("seq", 0, 65535),
            ("frame", 0, 255),
            ("command", 0, 65535),
            ("current", 0, 255),
            ("autocontinue", 0, 255),
            ("x", *_INT32),
            ("y", *_INT32),
            ("mission_type", 0, 255),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise MissionError(f"{where}: {name} must be an integer, got {value!r}")
            if not lo <= value <= hi:
                raise MissionError(f"{where}: {name}={value} is outside {lo}..{hi}")
        for name in ("param1", "param2", "param3", "param4", "z"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise MissionError(f"{where}: {name} must be a number, got {value!r}")
        if self.mission_type not in MISSION_TYPES:
            raise MissionError(f"{where}: mission_type={self.mission_type} is not MISSION (0), FENCE (1) or RALLY (2)")

    def require_finite(self) -> MissionItem:
        """This item, if its params and z are finite or NaN; a one-line MissionError for an infinite one."""
        for name in ("param1", "param2", "param3", "param4", "z"):
            if math.isinf(getattr(self, name)):
                raise MissionError(f"mission item seq {self.seq!r}: {name} is infinite")
        return self

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (global frames only)."""
        return self.x / DEG_E7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (global frames only)."""
        return self.y / DEG_E7

    @property
    def has_position(self) -> bool:
        """True if x/y/z carry a global position (a global frame, not MAV_FRAME_MISSION)."""
        return self.frame in GLOBAL_FRAMES

    @property
    def alt_is_relative(self) -> bool:
        return self.frame in RELATIVE_ALT_FRAMES

    def describe(self) -> str:
        """Short label for messages: 'seq 3 MAV_CMD_NAV_WAYPOINT'."""
        return f"seq {self.seq} {command_name(self.command)}"

    def to_msg(self, mav: Any, target_system: int, target_component: int) -> Any:
        """Encode as MISSION_ITEM_INT with pymavlink encoder `mav` (e.g. `link.mav`), ready for `link.send`."""
        return mav.mission_item_int_encode(
            target_system,
            target_component,
            self.seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            float(self.param1),
            float(self.param2),
            float(self.param3),
            float(self.param4),
            self.x,
            self.y,
            float(self.z),
            self.mission_type,
        )

    @classmethod
    def from_msg(cls, msg: Any) -> MissionItem:
        """The client's decode of a MISSION_ITEM_INT, or a legacy MISSION_ITEM (float x/y converted to the INT
        encoding); strict: a value that does not fit, or an infinite one, is a MissionError (the vehicle's own decode,
        which clamps as the autopilots do, is sitl/mission/items.py ``received_item``).

        Legacy MISSION_ITEM carries x/y as float32: degrees in global frames (-> round(deg * 1e7)),
        metres in local frames (-> round(m * 1e4)), raw param5/6 in MAV_FRAME_MISSION (-> round()).
        float32 holds ~7 significant digits, so a legacy latitude is only good to ~1e-5 deg (~1 m):
        that is why the protocol moved to MISSION_ITEM_INT.
        """
        kind = msg.get_type()
        mission_type = getattr(msg, "mission_type", 0)  # MAVLink 1 peers leave the extension out
        common = dict(
            seq=msg.seq,
            frame=msg.frame,
            command=msg.command,
            current=msg.current,
            autocontinue=msg.autocontinue,
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            z=float(msg.z),
            mission_type=mission_type,
        )
        if kind == "MISSION_ITEM_INT":
            return cls(x=int(msg.x), y=int(msg.y), **common).require_finite()
        if kind == "MISSION_ITEM":
            if msg.frame in GLOBAL_FRAMES:
                scale = DEG_E7
            elif msg.frame == FRAME_MISSION:
                scale = 1.0
            else:
                scale = LOCAL_E4
            return cls(
                x=_float_to_int32(msg.x, scale, "x", msg.seq), y=_float_to_int32(msg.y, scale, "y", msg.seq), **common
            ).require_finite()
        raise MissionError(f"expected MISSION_ITEM_INT or MISSION_ITEM, got {kind}")


def _float_to_int32(value: float, scale: float, name: str, seq: int) -> int:
    if math.isnan(value):
        return 0
    out = round(value * scale)
    if not _INT32[0] <= out <= _INT32[1]:
        raise MissionError(f"legacy MISSION_ITEM seq {seq}: {name}={value} does not fit MISSION_ITEM_INT (x{scale:g})")
    return out


__all__ = [
    name
    for name in dir()
    if (name.isupper() and not name.startswith("_"))
    or name in ("MissionItem", "enum_name", "frame_name", "command_name", "mission_type_name")
]
