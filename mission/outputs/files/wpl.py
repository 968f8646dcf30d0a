"""``QGC WPL 110`` ``.waypoints`` (Mission Planner, MAVProxy, QGC), written and read back.

https://mavlink.io/en/file_formats/: tab-separated, line 0 the planned home (frame 0, AMSL) as Mission Planner writes
it, then the mission items from seq 1. No field is ``nan``: Mission Planner parses each with .NET Framework's
``double.Parse(..., InvariantCulture)`` (ExtLibs/Utilities/MissionFile.cs ``WaypointFile.ReadWaypointFile``), which
takes only ``NaN`` and drops the line on anything else; the items are built without NaN (mission/flight/items/build.py) and
a list that still has one is refused here.
"""

from __future__ import annotations

import math

from mavshared.errors import MissionError
from mavshared.mission_item import CMD_NAV_WAYPOINT, FRAME_GLOBAL, MISSION_TYPE_MISSION, MissionItem
from mission.flight.items.build import MissionSet
from mission.outputs.files.items_io import file_frame, item_from_file, speed_of, xy_values


def _field(v: float, fmt: str, where: str) -> str:
    if not math.isfinite(v):
        raise MissionError(f"{where}: {v} has no form every QGC WPL 110 reader takes (Mission Planner drops the line)")
    return fmt % v


def waypoints_text(mission_set: MissionSet) -> str:
    """``QGC WPL 110`` text: the header, home at seq 0 (frame 0, AMSL), the items from seq 1, '\\n' line ends
    (MAVSDK's parser rejects a trailing '\\r' on the last field). A NaN or infinite value is refused, naming it."""
    lat, lon, alt = mission_set.home_lla
    rows = [(0, 1, FRAME_GLOBAL, CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), lat, lon, alt, 1)]
    for it in mission_set.mission:
        x, y = xy_values(it)
        rows.append((it.seq + 1, 0, file_frame(it), it.command, it.params, x, y, it.z, it.autocontinue))
    lines = ["QGC WPL 110"]
    for seq, current, frame, command, params, x, y, z, auto in rows:
        where = f"waypoints line seq {seq} (command {command})"
        fields = [str(seq), str(current), str(frame), str(command)]
        fields += [_field(float(p), "%.8f", f"{where} param{k + 1}") for k, p in enumerate(params)]
        fields += [_field(float(x), "%.8f", f"{where} x"), _field(float(y), "%.8f", f"{where} y")]
        fields += [_field(float(z), "%.6f", f"{where} z"), str(int(auto))]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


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
    mission: list[MissionItem] = []
    for n, (seq, _current, frame, command, auto), nums in rows[1:]:
        if seq != len(mission) + 1:
            raise MissionError(f"{source}: line {n}: seq {seq} out of order (expected {len(mission) + 1})")
        mission.append(
            item_from_file(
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
        cruise_speed_m_s=speed_of(mission, math.nan),
    )


#: QGroundControl's plain-text reader keeps the NAV_TAKEOFF but not the line after it (QGC issue 13167, open); what
#: we write cannot avoid it for every reader of the format, so it is said when the file is written.
QGC_TAKEOFF_NOTE = (
    "QGroundControl drops the line after the take-off when it opens a .waypoints (its issue 13167): "
    "open the .plan in QGroundControl"
)
