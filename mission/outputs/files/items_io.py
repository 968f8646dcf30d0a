"""Mission items as the crews' files hold them, and back: non-INT frames and degrees in files, MISSION_ITEM_INT
(INT frames, deg * 1e7) on the wire (mavlink.io "Frames & Positional Information")."""

from __future__ import annotations

import math
from collections.abc import Sequence

from mavshared.errors import MissionError
from mavshared.mission_item import CMD_DO_CHANGE_SPEED, FRAME_MISSION, GLOBAL_FRAMES, INT_FRAME_OF, MissionItem

#: INT frame -> the non-INT twin QGC and Mission Planner store in files (same datum).
FILE_FRAME_OF: dict[int, int] = {v: k for k, v in INT_FRAME_OF.items()}


def file_frame(item: MissionItem) -> int:
    return FILE_FRAME_OF.get(item.frame, item.frame)


def xy_values(item: MissionItem) -> tuple[float, float]:
    """params[4:6] as files store them: degrees in global frames, the raw integers otherwise."""
    if item.frame in GLOBAL_FRAMES:
        return item.x / 1e7, item.y / 1e7
    return float(item.x), float(item.y)


def num(value: object, where: str, allow_null: bool = True) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionError(f"{where}: expected a number, got {value!r}")
    return float(value)


def item_from_file(
    seq: int,
    frame: int,
    command: int,
    current: int,
    autocontinue: int,
    params: Sequence[float],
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


def speed_of(mission: list[MissionItem], default: float) -> float:
    for it in mission:
        if it.command == CMD_DO_CHANGE_SPEED and it.param2 > 0:
            return float(it.param2)
    return default
