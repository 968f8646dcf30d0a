"""The export formats by name: the suffixes that imply each, the demo's file name and the tool it is for. No heavy
imports, so the CLI builds its ``--format`` choices and help from it; ``mission.outputs.export`` adds the writers."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FormatInfo:
    name: str
    suffixes: tuple[str, ...]
    default_file: str
    tool: str


FORMAT_INFO: dict[str, FormatInfo] = {
    f.name: f
    for f in (
        FormatInfo("plan", (".plan",), "mission.plan", "QGroundControl"),
        FormatInfo("waypoints", (".waypoints", ".txt"), "mission.waypoints", "Mission Planner / MAVProxy"),
        FormatInfo("kml", (".kml",), "mission.kml", "Google Earth"),
        FormatInfo("csv", (".csv",), "setpoints.csv", "setpoints"),
    )
}
