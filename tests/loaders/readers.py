"""Each tool's reading of our files as a ``Kept`` (check.py): the emulated readers of mission_planner.py and qgc.py,
and pymavlink's own ``mavwp.MAVWPLoader.load`` (MAVProxy's ``wp load``), the real library."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from loaders import mission_planner, qgc
from loaders.check import Kept, item


def mission_planner_waypoints(text: str) -> Kept:
    rows, invalid = mission_planner.read_waypoint_file(text)
    home, rest = rows[0], rows[1:]
    # MP sends autocontinue 1 on every item (it reads none from the file)
    items = [item(k, r.id, r.frame, (r.p1, r.p2, r.p3, r.p4), r.lat, r.lng, r.alt, True) for k, r in enumerate(rest)]
    return Kept(items, (home.lat, home.lng, home.alt), len(invalid))


def mission_planner_plan(text: str) -> Kept:
    rows = mission_planner.read_plan_file(json.loads(text))
    home, rest = rows[0], rows[1:]
    items = [item(k, r.id, r.frame, (r.p1, r.p2, r.p3, r.p4), r.lat, r.lng, r.alt, True) for k, r in enumerate(rest)]
    return Kept(items, (home.lat, home.lng, home.alt), 0)


def _qgc_items(items) -> list:
    return [item(k, i.command, i.frame, i.params[:4], *i.params[4:], i.autocontinue) for k, i in enumerate(items)]


def qgc_plan(text: str) -> Kept:
    home, items = qgc.load_plan(json.loads(text))
    return Kept(_qgc_items(items), home, 0)


def qgc_plan_resaved(text: str, firmware: str) -> Kept:
    """The .plan opened in QGC and saved again (qgc.resave), then opened again."""
    home, items = qgc.load_plan(json.loads(text))
    return Kept(_qgc_items(qgc.resave(items, firmware)), home, 0)


def qgc_waypoints(text: str) -> Kept:
    home, items, dropped = qgc.load_waypoints(text)
    return Kept(_qgc_items(items), home, len(dropped))


def mavproxy_waypoints(text: str) -> Kept:
    """pymavlink ``mavwp.MAVWPLoader.load`` (what MAVProxy's ``wp load`` calls): line 0 is home, kept as wp 0."""
    from pymavlink import mavwp

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "m.waypoints"
        path.write_text(text)
        loader = mavwp.MAVWPLoader()
        n = loader.load(str(path))
    wps = [loader.wp(k) for k in range(n)]
    home, rest = wps[0], wps[1:]
    items = [
        item(k, w.command, w.frame, (w.param1, w.param2, w.param3, w.param4), w.x, w.y, w.z, bool(w.autocontinue))
        for k, w in enumerate(rest)
    ]
    lines = [ln for ln in text.splitlines()[1:] if ln.strip() and not ln.startswith("#")]
    return Kept(items, (home.x, home.y, home.z), len(lines) - n)


#: loader name -> (file format, reader)
READERS = {
    "mission_planner_waypoints": ("waypoints", mission_planner_waypoints),
    "mission_planner_plan": ("plan", mission_planner_plan),
    "qgc_plan": ("plan", qgc_plan),
    "qgc_waypoints": ("waypoints", qgc_waypoints),
    "mavproxy_waypoints": ("waypoints", mavproxy_waypoints),
}


def measure(plan, mission_set, firmware: str) -> dict[str, dict]:
    """Per loader (and QGC's open-then-save, ``qgc_plan_resaved``): items written, kept, lines dropped, lines changed,
    the kept path's clearance and the margin."""
    from loaders.check import differences, kept_path_clearance_m
    from mission.outputs.export import export_text

    texts = {fmt: export_text(plan, mission_set, fmt, firmware) for fmt in ("plan", "waypoints")}
    out = {}
    readers = dict(READERS, qgc_plan_resaved=("plan", lambda text: qgc_plan_resaved(text, firmware)))
    for name, (fmt, reader) in readers.items():
        try:
            kept = reader(texts[fmt])
        except ValueError as exc:  # the tool refuses the whole file
            out[name] = {"refused": str(exc), "written": len(mission_set.mission)}
            continue
        diffs = differences(mission_set, kept, firmware)
        out[name] = {
            "written": len(mission_set.mission),
            "kept": len(kept.items),
            "dropped_lines": kept.dropped_lines,
            "differences": len(diffs),
            "first_difference": diffs[0] if diffs else None,
            # with a line dropped, items are compared by position: everything after it counts as changed
            "differences_by_position_after_a_drop": len(kept.items) != len(mission_set.mission),
            "kept_path_clearance_m": round(kept_path_clearance_m(plan, kept), 3),
            "safety_margin_m": plan.config.planning.safety_margin_m,
        }
    return out
