"""Comparing what the vehicle returns with what was uploaded: per field and per autopilot, what each keeps as sent,
rounds, drops or stores otherwise (PX4's dataman, ArduPilot's 15-byte AP_Mission storage; the rules and the why are in
docs/mission_protocol.md)."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from mavshared.errors import MissionError
from mavshared.mission_item import (
    CMD_DO_SET_ROI_LOCATION,
    CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_MISSION,
    GLOBAL_FRAMES,
    INT_FRAME_OF,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    MissionItem,
    command_name,
    frame_name,
)
from mission.flight.session.link import FLAVOUR_ARDUPILOT, FLAVOUR_PX4, FLAVOURS, mavlink


def _f32(value: float) -> float:
    """The value as it travels: MISSION_ITEM_INT params and z are float32."""
    if math.isnan(value):
        return value
    return struct.unpack("<f", struct.pack("<f", value))[0]


@dataclass(frozen=True)
class Tolerances:
    """Per-flavour tolerances of `compare` (all documented in docs/mission_protocol.md).

    xy_lsb: x/y, in int units (1 = 1e-7 deg ~ 1.1 cm in global frames, 0.1 mm in local frames).
    z_m: altitude/param7 in metres (plus float32 rounding). param_abs/param_rel: params 1..4 (after
    float32 rounding of what we sent).
    """

    xy_lsb: int
    z_m: float
    param_abs: float
    param_rel: float


#: PX4 stores items as float32/double (dataman): what comes back is what went out, float32-rounded.
TOLERANCES_EXACT = Tolerances(xy_lsb=1, z_m=1e-3, param_abs=1e-6, param_rel=1e-6)
#: ArduPilot packs items into 15-byte storage (AP_Mission::Mission_Command): altitude as int32 cm,
#: several params as integers or scaled -> up to 1 cm on z and 0.01 on params.
TOLERANCES_ARDUPILOT = Tolerances(xy_lsb=1, z_m=0.01, param_abs=0.01, param_rel=1e-4)


#: ArduCopter fields that come back changed by design and are therefore not compared. Learned from the real
#: ArduCopter SITL (90700977c5: every item type we generate uploaded and read back, docs/mission_protocol.md) and
#: from AP_Mission::mission_cmd_to_mavlink_int(), which starts every read-back from params 0 and fills in only
#: what the 15-byte Mission_Command keeps:
#: - NAV_WAYPOINT: Copter keeps only param1 (hold, whole seconds in cmd.p1); acceptance radius (param2), pass
#:   radius (param3) and yaw (param4) come back 0 (Copter uses WPNAV_RADIUS and its auto-yaw / ROI instead);
#: - NAV_TAKEOFF: only param1 (cmd.p1, "minimum pitch", a Plane parameter) is kept; yaw (param4) comes back 0;
#: - NAV_LAND: param4 comes back +-1 (the loiter direction, "yaw direction, plane deepstall only");
#: - NAV_LOITER_TIME: param3 comes back +-1 (loiter direction);
#: - DO_SET_ROI_LOCATION: only param1 (gimbal device id) is kept;
#: - NAV_RETURN_TO_LAUNCH: x/y/z (RTL stores no location).
ARDUPILOT_IGNORED_FIELDS: dict[int, frozenset[str]] = {
    CMD_NAV_WAYPOINT: frozenset({"param2", "param3", "param4"}),
    CMD_NAV_TAKEOFF: frozenset({"param2", "param3", "param4"}),
    CMD_NAV_LAND: frozenset({"param4"}),
    mavlink.MAV_CMD_NAV_LOITER_TIME: frozenset({"param3"}),
    CMD_DO_SET_ROI_LOCATION: frozenset({"param2", "param3", "param4"}),
    CMD_NAV_RETURN_TO_LAUNCH: frozenset({"x", "y", "z"}),
}

#: ArduCopter params kept as whole seconds (cmd.p1 is a uint16 that the C conversion from float truncates, in
#: AP_Mission::mavlink_int_to_mission_cmd()): compared with the truncated value, so 2.5 s -> 2 passes and a
#: vehicle that holds 2 s when 3 s were sent still fails.
ARDUPILOT_WHOLE_SECONDS: dict[int, frozenset[str]] = {
    CMD_NAV_WAYPOINT: frozenset({"param1"}),
    mavlink.MAV_CMD_NAV_LOITER_TIME: frozenset({"param1"}),
}

#: PX4 keeps only some params of an item in a *global* frame and returns the others as 0
#: (MavlinkMissionManager::parse_mavlink_mission_item() stores them in mission_item_s fields,
#: format_mavlink_mission_item() zeroes param1..4 and fills in only those; confirmed on the real PX4 SIH):
#: command -> params it stores. Params not listed are not compared; commands not listed are compared fully.
#: Items in MAV_FRAME_MISSION come back as stored (params[0..6] copied both ways).
PX4_STORED_PARAMS: dict[int, frozenset[str]] = {
    CMD_NAV_WAYPOINT: frozenset({"param1", "param2", "param4"}),  # hold, acceptance radius, yaw (not pass radius)
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: frozenset({"param3", "param4"}),
    mavlink.MAV_CMD_NAV_LOITER_TIME: frozenset({"param1", "param2", "param3", "param4"}),
    CMD_NAV_LAND: frozenset({"param2", "param4"}),
    CMD_NAV_TAKEOFF: frozenset({"param4"}),  # yaw; pitch (param1) is a fixed-wing parameter PX4 does not store
    mavlink.MAV_CMD_NAV_VTOL_TAKEOFF: frozenset({"param4"}),
    mavlink.MAV_CMD_NAV_VTOL_LAND: frozenset({"param4"}),
    mavlink.MAV_CMD_NAV_LOITER_TO_ALT: frozenset({"param1", "param2", "param4"}),
    CMD_DO_SET_ROI_LOCATION: frozenset(),
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: frozenset({"param1"}),
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: frozenset({"param1"}),
    mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: frozenset({"param1"}),
    mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: frozenset({"param1"}),
    mavlink.MAV_CMD_NAV_RALLY_POINT: frozenset(),
}

#: Lists whose items the autopilot stores without `autocontinue` (it comes back 0 whatever was sent):
#: PX4 keeps fence vertices in mission_fence_point_s (nav_cmd, frame, lat, lon, alt, vertex_count / radius; no
#: autocontinue; MavlinkMissionManager::send_mission_item() builds the reply from a zeroed mission_item_s);
#: ArduPilot keeps fence points in AC_PolyFence_loader (type + lat/lon) and rally points as AP_Rally's
#: RallyLocation (lat, lng, alt, flags). Observed on both real SITLs. Rally points on PX4 are whole
#: mission_item_s and keep it.
AUTOCONTINUE_NOT_STORED: dict[str, frozenset[int]] = {
    FLAVOUR_PX4: frozenset({MISSION_TYPE_FENCE}),
    FLAVOUR_ARDUPILOT: frozenset({MISSION_TYPE_FENCE, MISSION_TYPE_RALLY}),
}

#: Commands whose param4 is a yaw/heading in degrees: compared modulo 360 (PX4 returns -90 as 270).
YAW_PARAM4_COMMANDS = frozenset(
    {
        CMD_NAV_WAYPOINT,
        CMD_NAV_TAKEOFF,
        CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_VTOL_TAKEOFF,
        mavlink.MAV_CMD_NAV_VTOL_LAND,
    }
)
_PARAMS = frozenset({"param1", "param2", "param3", "param4"})


def ignored_fields(item: MissionItem, flavour: str) -> frozenset[str]:
    """Fields of `item` that `compare` skips for `flavour` (the autopilot does not keep them as sent)."""
    out = frozenset({"autocontinue"}) if item.mission_type in AUTOCONTINUE_NOT_STORED.get(flavour, ()) else frozenset()
    if flavour == FLAVOUR_ARDUPILOT:
        return out | ARDUPILOT_IGNORED_FIELDS.get(item.command, frozenset())
    if flavour == FLAVOUR_PX4 and item.frame in GLOBAL_FRAMES and item.command in PX4_STORED_PARAMS:
        return out | (_PARAMS - PX4_STORED_PARAMS[item.command])
    return out


def stored_value(item: MissionItem, name: str, flavour: str) -> float:
    """What `flavour` keeps of `item`'s param `name` (before float32 rounding): the value itself, or ArduCopter's
    whole seconds (ARDUPILOT_WHOLE_SECONDS: truncated towards 0, clamped to uint16)."""
    value = getattr(item, name)
    if flavour == FLAVOUR_ARDUPILOT and name in ARDUPILOT_WHOLE_SECONDS.get(item.command, ()) and not math.isnan(value):
        return float(min(max(math.trunc(value), 0), 65535))
    return value


def tolerances_for(flavour: str) -> Tolerances:
    if flavour not in FLAVOURS:
        raise MissionError(f"unknown autopilot flavour {flavour!r}: expected one of {', '.join(FLAVOURS)}")
    return TOLERANCES_ARDUPILOT if flavour == FLAVOUR_ARDUPILOT else TOLERANCES_EXACT


def _fmt(v: float) -> str:
    return "NaN" if isinstance(v, float) and math.isnan(v) else f"{v:g}" if isinstance(v, float) else str(v)


def _frame_matches(sent: MissionItem, got: MissionItem, flavour: str) -> bool:
    if sent.frame == got.frame:
        return True
    if flavour == FLAVOUR_PX4:
        # PX4 keeps the sent frame for RTL's safe-point check but answers a MISSION_REQUEST_INT with the INT twin
        # (format_mavlink_mission_item(): frame from altitude_is_relative, _INT in int mode): 3 -> 6, 0 -> 5.
        return INT_FRAME_OF.get(sent.frame) == got.frame and sent.frame != mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT
    if flavour != FLAVOUR_ARDUPILOT:
        return False
    # ArduPilot returns the non-INT twin (3 for 6, 0 for 5, 10 for 11): same datum, float encoding label.
    if INT_FRAME_OF.get(got.frame) == sent.frame:
        return True
    # ArduPilot has no MAV_FRAME_MISSION storage: items without a position come back in a global frame.
    return sent.frame == FRAME_MISSION


def _param_matches(a: float, b: float, tol: Tolerances, angle_deg: bool = False) -> bool:
    if math.isnan(a):
        return math.isnan(b) or b == 0.0  # NaN = "unchanged/default": PX4 may keep NaN, others store 0
    if math.isnan(b):
        return False
    a = _f32(a)
    d = abs(a - b)
    if angle_deg:
        d = abs((a - b + 180.0) % 360.0 - 180.0)
    return d <= tol.param_abs + tol.param_rel * abs(a)


def compare(sent: Sequence[MissionItem], received: Sequence[MissionItem], flavour: str) -> list[str]:
    """Human-readable differences between what we uploaded and what the vehicle returned; [] = same.

    Items are matched by position. Per field (docs/mission_protocol.md has the table and the why):
    - seq, command, autocontinue, mission_type: exact (autocontinue skipped where AUTOCONTINUE_NOT_STORED);
    - current: not compared (vehicle state, not plan content);
    - frame: exact; for "px4" also the INT twin (6 for 3, 5 for 0); for "ardupilot" the non-INT twin (3 for 6)
      and any frame for MAV_FRAME_MISSION items;
    - x, y: within `xy_lsb` (1e-7 deg);
    - z: within `z_m` (PX4/generic 1 mm, ArduPilot 1 cm) after float32 rounding;
    - param1..4: sent NaN matches NaN or 0; else within param_abs + param_rel*|v| after float32 rounding;
      a yaw param4 (YAW_PARAM4_COMMANDS) modulo 360 deg;
    - px4: params PX4 does not store for global-frame items (PX4_STORED_PARAMS) skipped;
    - ardupilot: ARDUPILOT_IGNORED_FIELDS skipped, ARDUPILOT_WHOLE_SECONDS compared as whole seconds.
    Strip ArduPilot's seq-0 home from `received` before calling (upload_verified does).
    """
    tol = tolerances_for(flavour)
    diffs: list[str] = []
    if len(sent) != len(received):
        diffs.append(f"item count: sent {len(sent)}, vehicle has {len(received)}")
    for a, b in zip(sent, received):
        label = a.describe()
        ignored = ignored_fields(a, flavour)
        if a.command != b.command:
            diffs.append(f"{label}: command sent {command_name(a.command)}, vehicle has {command_name(b.command)}")
            continue  # the other fields mean different things now
        for name in ("seq", "autocontinue", "mission_type"):
            if name not in ignored and getattr(a, name) != getattr(b, name):
                diffs.append(f"{label}: {name} sent {getattr(a, name)}, vehicle has {getattr(b, name)}")
        if not _frame_matches(a, b, flavour):
            diffs.append(f"{label}: frame sent {frame_name(a.frame)}, vehicle has {frame_name(b.frame)}")
        for name in ("x", "y"):
            if name in ignored:
                continue
            va, vb = getattr(a, name), getattr(b, name)
            if abs(va - vb) > tol.xy_lsb:
                unit = " (1e-7 deg)" if a.frame in GLOBAL_FRAMES else ""
                diffs.append(f"{label}: {name} sent {va}, vehicle has {vb}{unit}, tolerance {tol.xy_lsb}")
        if "z" not in ignored:
            za = _f32(a.z)
            if math.isnan(za) != math.isnan(b.z) or (not math.isnan(za) and abs(za - b.z) > tol.z_m + 1e-6 * abs(za)):
                diffs.append(f"{label}: z sent {_fmt(a.z)}, vehicle has {_fmt(b.z)}, tolerance {tol.z_m:g} m")
        for i in range(1, 5):
            name = f"param{i}"
            if name in ignored:
                continue
            pa, pb = stored_value(a, name, flavour), getattr(b, name)
            if not _param_matches(pa, pb, tol, angle_deg=(i == 4 and a.command in YAW_PARAM4_COMMANDS)):
                diffs.append(
                    f"{label}: {name} sent {_fmt(pa)}, vehicle has {_fmt(pb)}, "
                    f"tolerance {tol.param_abs:g}+{tol.param_rel:g}*|v|"
                )
    for b in received[len(sent) :]:
        diffs.append(f"extra item on vehicle: {b.describe()}")
    for a in sent[len(received) :]:
        diffs.append(f"missing on vehicle: {a.describe()}")
    return diffs
