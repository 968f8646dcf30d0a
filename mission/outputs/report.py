"""A static, self-contained HTML report for crews who do not run the Rerun viewer.

The page and its tables: the before/after comparison (Table 3), the per-viewpoint working distances (planned, and
at capture when flown) and each flight's figures; the figures are inline SVG (report_figures.py, report_svg.py).
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from mavshared.errors import MissionError
from mission.flight.report.exposures import SPEED_HALF_WINDOW_S
from mission.flight.report.violations import judging_summary
from mission.outputs.report_figures import (
    FlightData,
    deviation_figure,
    flight_data,
    plan_and_side_views,
    thrust_figure,
    tracking_figure,
)
from mission.outputs.units import fmt_length
from mission.planning.pipeline import Plan

# ---------------------------------------------------------------------------------------------------------
# Flight log (mission.flight.report.flightlog / tracking), guarded: the flight stage owns that format
# ---------------------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------------------
# Tables and the page
# ---------------------------------------------------------------------------------------------------------

#: Table 3's rows: (metrics key, label, a formatter or a format string for the value)
TABLE3: tuple[tuple[str, str, Callable[[float], str] | str], ...] = (
    ("avg_deviation_m", "Average deviation distance, over path length", fmt_length),
    ("max_deviation_m", "Maximum deviation distance", fmt_length),
    ("length_m", "Track length (m)", "{:.2f}"),
    ("min_clearance_m", "Minimum clearance", fmt_length),
    ("collision_free", "Collision-free", "{}"),
    ("margin_respected", "Safety margin respected", "{}"),
    ("peak_speed_m_s", "Peak speed (m/s)", "{:.2f}"),
    ("peak_acceleration_m_s2", "Peak acceleration (m/s²)", "{:.2f}"),
    ("duration_s", "Duration (s)", "{:.1f}"),
)


def _table(header: list[str], rows: Sequence[Sequence[object]]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def sortie_table(plan: Plan) -> str:
    """One row per sortie flown (a plan that fits its battery is one): viewpoints, duration, energy, what is left."""
    from mission.planning.sorties import sortie_rows

    def wh(v: float | None) -> str:
        return "" if v is None else f"{v:.1f}"

    rows = [
        (r["sortie"], len(r["viewpoints"]), " ".join(r["viewpoints"]), f"{r['duration_s']:.1f}")
        + (wh(r["energy_wh"]), wh(r["left_wh"]), wh(r["reserve_wh"]), "" if r["fits"] is None else r["fits"])
        for r in sortie_rows(plan)
    ]
    header = ["Sortie", "Viewpoints", "Order", "Duration (s)", "Energy (Wh)", "Left (Wh)", "Reserve (Wh)", "Fits"]
    split = plan.split
    why = (
        ""
        if split is None
        else f"<p class='note'>The single tour needs {split.needed_j / 3600:.1f} Wh, one sortie may spend "
        f"{split.available_j / 3600:.1f} Wh (the reserve kept): lower bound {split.lower_bound} sorties, "
        f"{'met' if len(rows) == split.lower_bound else 'not met'}.</p>"
    )
    return _table(header, rows) + why


def comparison_table(plan: Plan) -> str:
    b, a = plan.before_metrics.as_dict(), plan.after_metrics.as_dict()

    def cell(fmt: Callable[[float], str] | str, v: float) -> str:
        return fmt(v) if callable(fmt) else fmt.format(v)

    rows = [[label, cell(fmt, b[key]), cell(fmt, a[key])] for key, label, fmt in TABLE3 if key in b]
    rows.append(["Inside the corridor", "-", "yes" if plan.corridor_contained else "NO"])
    return _table(["", "Before (min snap on A*)", "After (corrected + corridor)"], rows)


def viewpoint_table(plan: Plan, flight: FlightData | None) -> str:
    flown = {}
    if flight is not None and flight.report is not None:
        flown = {v.name: v for v in flight.report.viewpoints}
    header = [
        "#",
        "Viewpoint",
        "Part",
        "Working distance planned (m)",
        "Standoff adjusted (deg)",
        "Clearance (m)",
        "Hover starts (s)" if plan.hold_s > 0 else "Passed at (s)",
    ]
    if flown:
        header += ["Reached", "Working distance at capture (m)", "Source"]
    rows = []
    for k, (vp, t) in enumerate(zip(plan.viewpoints, plan.viewpoint_times_s)):
        row = [
            k + 1,
            vp.name,
            vp.part,
            f"{vp.working_distance_m:.4f}",
            f"{vp.adjusted_deg:.0f}",
            f"{vp.clearance_m:.2f}",
            f"{t:.1f}",
        ]
        if flown:
            f = flown.get(vp.name)
            row += (
                [
                    "yes" if f.reached else "NO",
                    "-" if f.working_distance_m is None else f"{f.working_distance_m:.4f}",
                    f.capture_source,
                ]
                if f is not None
                else ["-", "-", "-"]
            )
        rows.append(row)
    return _table(header, rows)


def flight_table(flight: FlightData) -> str:
    r = flight.report
    if r is None:
        return "<p>No flight report (mission.flight.report.tracking could not read this log).</p>"
    rows = [["Kind", r.kind], ["Images captured", r.images_captured], ["Flown length (m)", f"{r.flown_length_m:.2f}"]]
    if r.closest_to_crane_m is not None:
        rows.append(["Closest to the crane (m)", f"{r.closest_to_crane_m:.2f}"])
    for label, tr in (("raw", r.tracking), ("lag removed", r.tracking_shifted)):
        if tr is not None:
            rows += [
                [
                    f"Tracking error {label}: max x / y / z",
                    " / ".join(fmt_length(v) for v in (tr.max_x_m, tr.max_y_m, tr.max_z_m)),
                ],
                [f"Tracking error {label}: max / RMS", f"{fmt_length(tr.max_error_m)} / {fmt_length(tr.rms_error_m)}"],
                [f"Tracking error {label}: max yaw (deg)", f"{math.degrees(tr.max_yaw_error_rad):.2f}"],
                ["Time shift (s)", f"{tr.time_shift_s:.3f}"],
            ]
    if r.astar_deviation_mean_m is not None:
        rows.append(
            [
                "Flown deviation from the A* path: mean / max",
                f"{fmt_length(r.astar_deviation_mean_m)} / {fmt_length(r.astar_deviation_max_m)}",
            ]
        )
    rows += [["VIOLATION", v] for v in r.violations] or [["Violations", "none"]]
    if r.judging:
        rows.append(["Judged with the estimate's uncertainty", judging_summary(r.judging)])
    return _table(["Flight", ""], rows)


def exposure_table(plan: Plan, flight: FlightData) -> str:
    """Each image as a capture on the move (mission/flight/report/exposures.py): where it was taken against its
    viewpoint and d_work, the speed and heading rate then, the blur they imply and the camera's latency."""
    r = flight.report
    if r is None or not r.exposures:
        return ""
    from mission.planning.camera import capture_bounds

    b = capture_bounds(plan.config.camera)
    rows = [
        [
            e.name,
            fmt_length(e.position_error_m),
            f"{e.working_distance_m:.3f} ({100 * (e.working_distance_m / e.d_work_m - 1):+.1f} %)",
            "-" if e.speed_m_s is None else f"{e.speed_m_s:.3f}",
            "-" if e.yaw_rate_rad_s is None else f"{e.yaw_rate_rad_s:.4f}",
            "-" if e.blur_px is None else f"{e.blur_px:.2f}" + ("" if e.within_blur else " OVER"),
            "-" if e.latency_s is None else f"{1000 * e.latency_s:.0f}",
        ]
        for e in r.exposures
    ]
    header = [
        "Image",
        "Off its viewpoint",
        f"Working distance (m; d_work {plan.d_work_m:.3f})",
        "Speed (m/s)",
        "Heading rate (rad/s)",
        f"Blur (px; max {b.max_blur_px:g})",
        "Latency (ms)",
    ]
    note = (
        f"<p class='note'>Blur = (speed / GSD + f_px x heading rate) x exposure: GSD {1000 * b.gsd_m:.3f} mm at "
        f"d_work, f_px {b.focal_px:.0f}, exposure {1000 * b.exposure_s:g} ms; speed: the rate of the vehicle's "
        f"LOCAL_POSITION_NED position (its own estimate) over +-{SPEED_HALF_WINDOW_S:g} s. Corridor half-width "
        f"{plan.config.planning.corridor_half_width_m:g} m.</p>"
    )
    return "<h2>Exposures</h2>" + _table(header, rows) + note


CSS = """body{font-family:sans-serif;max-width:1060px;margin:24px auto;color:#222}
h1{font-size:22px}h2{font-size:17px;margin-top:28px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:13px;margin:8px 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
td:nth-child(-n+3),th{text-align:left}.figs svg{margin:4px}.note{color:#555;font-size:12px}"""


def render_report(
    plan: Plan,
    flight: FlightData | None = None,
    fence_enu: np.ndarray | None = None,
    source: str = "",
    truth: dict[str, np.ndarray] | None = None,
) -> str:
    """The whole HTML page (pure: no I/O). ``truth``: the SITL's true state ({"t_s", "motor_thrust_n"}) for the
    thrust figure."""
    cfg = plan.config
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(cfg.name)}: inspection report"
        f"</title><style>{CSS}</style></head><body>",
        f"<h1>{html.escape(cfg.name)}: UAV inspection report</h1>",
        f"<p class='note'>{html.escape(source)} · site {cfg.site.latitude_deg:.6f}, {cfg.site.longitude_deg:.6f}, "
        f"ground {cfg.site.ground_altitude_amsl_m:g} m AMSL, crane heading {cfg.site.heading_deg:g} deg · "
        f"{len(plan.viewpoints)} viewpoints, d_work {plan.d_work_m:.3f} m · generated "
        f"{_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}. ENU metres about the site.</p>",
        "<h2>Paths and trajectories (Fig. 8)</h2><div class='figs'>",
        plan_and_side_views(plan, flight, fence_enu),
        "</div>",
        "<h2>Before / after (Table 3)</h2>",
        comparison_table(plan),
        "<h2>Sorties</h2>",
        sortie_table(plan),
        "<p class='note'>Averages are over path length (hovering counts for nothing), here and in Fig. 9's "
        "legend; maxima over all samples.</p>",
        "<h2>Deviation (Fig. 9)</h2><div class='figs'>",
        deviation_figure(plan, flight),
        "</div>",
    ]
    if flight is not None and flight.kind != "offboard":
        parts.append(
            "<p class='note'>The AUTO flight follows the waypoints on the autopilot's own timing: its "
            "samples are put on the plan's trajectory time by the viewpoints (each hover's middle where the "
            "flight was nearest that viewpoint, linear in between).</p>"
        )
    if flight is not None:
        parts.append("<h2>Flight</h2>")
        if flight.error_t_s is not None and flight.error_enu_m is not None and len(flight.error_enu_m) > 1:
            parts += [
                "<div class='figs'>",
                tracking_figure(flight.error_t_s, flight.error_enu_m, "Tracking error: flown - setpoint (Fig. 12)"),
                "</div>",
            ]
        else:
            parts.append(
                "<p>No offboard setpoints in this log (a mission flown in AUTO has no time reference for "
                "a tracking error; Fig. 9 shows its distance to the A* path).</p>"
            )
        parts.append(flight_table(flight))
        parts.append(exposure_table(plan, flight))
    if truth is not None and len(truth.get("t_s", [])) > 1:
        parts += ["<h2>Motor thrusts (Fig. 10)</h2><div class='figs'>", thrust_figure(truth), "</div>"]
    parts += ["<h2>Viewpoints</h2>", viewpoint_table(plan, flight), "</body></html>"]
    return "\n".join(parts)


def _is_flight_log(path: Path) -> bool:
    if path.is_dir():
        return False
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline()
        return '"k"' in first and json.loads(first).get("k") is not None
    except (OSError, ValueError, AttributeError):
        return False


def write_report(
    input_path: str | Path,
    out: str | Path,
    flight_log: str | Path | None = None,
    plan_path: str | Path | None = None,
    truth: str | Path | None = None,
    sortie: int | None = None,
) -> Path:
    """``mission report``: ``input_path`` is a plan (dir or plan.json) or a flight log (then ``plan_path`` is the
    plan it flew); ``flight_log`` adds a flight to a plan's report; ``truth`` (the SITL's truth log as .npz, or the
    demo's .rrd, which holds its thrusts) adds the motor thrusts; ``sortie`` (1-based): the report of that sortie of a
    plan split into battery sorties, which a flight log of one needs. Written atomically."""
    from mission.flight.items.build import fence_polygon_enu_m
    from mission.outputs.export import write_text_atomic
    from mission.planning.plan_io import load_plan
    from mission.planning.sorties import select_sortie

    input_path = Path(input_path)
    if not input_path.exists():
        raise MissionError(f"{input_path}: no such plan or flight log")
    if _is_flight_log(input_path):
        if plan_path is None:
            raise MissionError(f"{input_path} is a flight log: give the plan it flew with --plan")
        flight_log, plan_src = input_path, Path(plan_path)
    else:
        plan_src = input_path
    plan = select_sortie(load_plan(plan_src), sortie, allow_all=flight_log is None)
    flight = None
    if flight_log is not None:
        from mission.flight.report.flightlog import FlightLog

        flight = flight_data(plan, FlightLog.load(flight_log))
    truth_data = None
    if truth is not None:
        from mission.outputs.flight_series import truth_arrays

        if not Path(truth).is_file():
            raise MissionError(f"--truth {truth}: no such file")
        truth_data = truth_arrays(truth)
    fence = fence_polygon_enu_m(plan, 10.0)
    source = f"plan {plan_src}" + (f", flight log {flight_log}" if flight_log is not None else "")
    return write_text_atomic(out, render_report(plan, flight, fence, source, truth_data))
