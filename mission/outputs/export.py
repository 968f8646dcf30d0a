"""The export formats the crews' tools read, one registry entry per format, and the way back in.

Each format is one module under ``mission/outputs/files/`` (``qgc_plan``, ``wpl``, ``kml``, ``setpoints_csv``); this
module names them, picks one by ``--format`` or the file suffix, and writes it atomically (``files/atomic.py``), so a
failure leaves nothing half-written. A new format is one entry in ``FORMAT_INFO`` (``formats.py``) and one in
``WRITERS``. The DJI WPML ``kmz`` is a zip with its own drone options: ``mission/outputs/dji_wpml/``, called by
``mission export`` directly.
``load_mission_file`` parses ``.plan`` / ``.waypoints`` back into ``MissionItem`` lists so a crew can re-upload what it
exported (and what QGC or Mission Planner saved).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from mavshared.errors import MissionError
from mission.flight.items.build import MissionSet
from mission.outputs.files.atomic import write_text_atomic
from mission.outputs.files.geometry import (
    crane_footprint_enu_m,
    home_enu_m,
    solid_outline_points_enu_m,
    solid_point_sets_enu_m,
)
from mission.outputs.files.kml import kml_text, plan_lla
from mission.outputs.files.qgc_plan import parse_plan_document, plan_document, plan_text
from mission.outputs.files.setpoints_csv import CSV_COLUMNS, CSV_RATE_HZ, setpoints_csv
from mission.outputs.files.wpl import QGC_TAKEOFF_NOTE, parse_waypoints_text, waypoints_text
from mission.outputs.formats import FORMAT_INFO
from mission.planning.pipeline import Plan

#: format name -> its content from (plan, mission set, autopilot, CSV rate); the names, suffixes and file names are
#: FORMAT_INFO's (mission/outputs/formats.py)
WRITERS: dict[str, Callable[[Plan, MissionSet, str, float], str]] = {
    "plan": lambda p, ms, ap, r: plan_text(ms, ap),
    "waypoints": lambda p, ms, ap, r: waypoints_text(ms),
    "kml": lambda p, ms, ap, r: kml_text(p, ms),
    "csv": lambda p, ms, ap, r: setpoints_csv(p, ms, r),
}
FORMATS = FORMAT_INFO
SUFFIX_FORMAT = {s: f.name for f in FORMATS.values() for s in f.suffixes}
EXPORT_FILES = {f.name: f.default_file for f in FORMATS.values()}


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
    if fmt not in FORMATS:
        raise MissionError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    return WRITERS[fmt](plan, mission_set, autopilot, rate_hz)


def export(
    plan: Plan, mission_set: MissionSet, fmt: str, out: str | Path, autopilot: str = "px4", rate_hz: float = CSV_RATE_HZ
) -> Path:
    """Write one export atomically; returns its path."""
    return write_text_atomic(out, export_text(plan, mission_set, fmt, autopilot, rate_hz))


def write_exports(plan: Plan, mission_set: MissionSet, out_dir: str | Path, autopilot: str = "px4") -> list[Path]:
    """Every export into ``out_dir`` under its default file name. Every content is built before the first file is
    written, so bad input writes nothing."""
    texts = {name: export_text(plan, mission_set, name, autopilot) for name in FORMATS}
    return [write_text_atomic(Path(out_dir) / EXPORT_FILES[name], texts[name]) for name in FORMATS]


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


__all__ = [
    "CSV_COLUMNS",
    "EXPORT_FILES",
    "FORMATS",
    "QGC_TAKEOFF_NOTE",
    "WRITERS",
    "crane_footprint_enu_m",
    "export",
    "export_text",
    "format_of",
    "home_enu_m",
    "kml_text",
    "load_mission_file",
    "parse_plan_document",
    "parse_waypoints_text",
    "plan_document",
    "plan_lla",
    "plan_text",
    "setpoints_csv",
    "solid_outline_points_enu_m",
    "solid_point_sets_enu_m",
    "waypoints_text",
    "write_exports",
    "write_text_atomic",
]
