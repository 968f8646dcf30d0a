"""A static, self-contained HTML report for crews who do not run the Rerun viewer.

Figures are inline SVG drawn here with numpy (no plotting dependency, no external files), after the paper:
plan view and side view of the crane, the A* path, the corrected path and both trajectories (Fig. 8), the
deviation from the A* path over time (Fig. 9), and, given a flight log, the tracking errors (Fig. 12). Tables: the
before/after comparison (Table 3) and the per-viewpoint working distances (planned, and at capture when flown).
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mavshared.geometry import point_to_polyline_distance
from mission.crane_frame import crane_to_enu_rotation
from mission.flight.report import tracking
from mission.outputs.units import fmt_length, length_unit
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*tuple(rgb))


def _colors() -> dict[str, str]:
    """The recording's colours (mission.outputs.recording_layout.COLORS_RGB), so a reviewer reads both with one legend."""
    from mission.outputs.recording_layout import COLORS_RGB, MOTOR_COLORS

    c = {k: _hex(v) for k, v in COLORS_RGB.items()}
    c.update(
        {
            "crane": "#8c8c99",
            "after": c["planned"],
            "flown": c["offboard"],
            "fence": "#d62728",
            "corridor": "#3aa45a",
            "frustum": "#5a7fc8",
            "x": "#d62728",
            "y": "#2ca02c",
            "z": "#1f77b4",
            "norm": "#000000",
        }
    )
    c.update({f"m{k + 1}": _hex(v) for k, v in enumerate(MOTOR_COLORS)})
    return c


COLORS = _colors()


# ---------------------------------------------------------------------------------------------------------
# A minimal SVG plotter
# ---------------------------------------------------------------------------------------------------------


def nice_ticks(lo: float, hi: float, n: int = 6) -> np.ndarray:
    """Round tick values (1, 2, 5 x 10^k steps) covering [lo, hi]."""
    if not np.isfinite(lo) or not np.isfinite(hi) or hi <= lo:
        return np.array([lo])
    raw = (hi - lo) / max(n - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    ticks = np.arange(math.ceil(lo / step) * step, hi + 1e-9 * step, step)
    return np.where(np.abs(ticks) < 1e-9 * step, 0.0, ticks)  # an exact 0, not -1e-17 ("-0.00")


def tick_labels(ticks: np.ndarray) -> list[str]:
    """Tick texts with as many decimals as the step needs (0.002, 0.004 ... not 0.00, 0.00), no "-0"."""
    ticks = np.asarray(ticks, dtype=float)
    step = float(np.min(np.diff(ticks))) if len(ticks) > 1 else (abs(float(ticks[0])) or 1.0)
    decimals = max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 0
    return [f"{v + 0.0:.{decimals}f}" for v in np.round(ticks, decimals)]


def place_labels(
    points_px: list[tuple[float, float, str, str]],
    font_px: float = 9.0,
    avoid: list[tuple[float, float, float, float]] | None = None,
) -> list[tuple[float, float, str, str, str]]:
    """Labels that do not overlap: labels of points within 4 px of each other are merged ("L4/R4", a pair seen
    edge-on), then each is put at the first of 12 positions around its point (near ones first) whose box
    overlaps no label already placed. Returns (x, y, anchor, text, colour) for SVG <text>."""
    merged: list[list] = []
    for x, y, text, color in points_px:
        for m in merged:
            if abs(m[0] - x) < 4 and abs(m[1] - y) < 4:
                m[2].append(text)
                break
        else:
            merged.append([x, y, [text], color])
    placed = list(avoid or [])
    out = []
    char_w, h = 0.6 * font_px, font_px + 1
    for x, y, texts, color in merged:
        text = "/".join(texts)
        w = char_w * len(text)
        cands = []
        for r in (1.0, 2.2, 3.6):
            d = 5 * r
            cands += [
                (x + d, y - d, "start"),
                (x + d, y + d + h - 2, "start"),
                (x - d, y - d, "end"),
                (x - d, y + d + h - 2, "end"),
            ]
        best = None
        for tx, ty, anchor in cands:
            x0 = tx if anchor == "start" else tx - w
            box = (x0, ty - h + 2, x0 + w, ty + 2)
            if not any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in placed):
                best = (tx, ty, anchor, box)
                break
        if best is None:  # nowhere free: the nearest place (a rare overlap rather than a lost name)
            tx, ty, anchor = cands[0]
            best = (tx, ty, anchor, (tx, ty - h + 2, tx + w, ty + 2))
        placed.append(best[3])
        out.append((best[0], best[1], best[2], text, color))
    return out


@dataclass
class SvgPlot:
    """Data-coordinate drawing into an SVG of ``width`` x ``height`` px; ``equal`` keeps metres square. The legend
    is in the right margin, off the data."""

    xlim: tuple[float, float]
    ylim: tuple[float, float]
    width: int = 640
    height: int = 420
    equal: bool = False
    xlabel: str = ""
    ylabel: str = ""
    title: str = ""
    margin: tuple[int, int, int, int] = (34, 250, 44, 64)  # top, right, bottom, left
    legend_outside: bool = True  # kept for callers; the legend is always in the right margin
    parts: list[str] = field(default_factory=list)
    legend: list[tuple[str, str, str]] = field(default_factory=list)
    labels: list[tuple[float, float, str, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        t, r, b, l = self.margin
        self.pw, self.ph = self.width - l - r, self.height - t - b
        (x0, x1), (y0, y1) = self.xlim, self.ylim
        if x1 - x0 <= 0:
            x0, x1 = x0 - 1, x1 + 1
        if y1 - y0 <= 0:
            y0, y1 = y0 - 1, y1 + 1
        if self.equal:  # grow the tighter axis so one metre is as long on both
            sx, sy = self.pw / (x1 - x0), self.ph / (y1 - y0)
            s = min(sx, sy)
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            x0, x1 = cx - self.pw / s / 2, cx + self.pw / s / 2
            y0, y1 = cy - self.ph / s / 2, cy + self.ph / s / 2
        self.xlim, self.ylim = (x0, x1), (y0, y1)

    def px(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t, _, _, l = self.margin
        (x0, x1), (y0, y1) = self.xlim, self.ylim
        return (l + (np.asarray(x) - x0) / (x1 - x0) * self.pw, t + (y1 - np.asarray(y)) / (y1 - y0) * self.ph)

    def _points(self, x, y, max_points: int = 1500) -> str:
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if len(x) > max_points:
            k = np.unique(np.linspace(0, len(x) - 1, max_points).astype(int))
            x, y = x[k], y[k]
        X, Y = self.px(x, y)
        return " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X, Y) if np.isfinite(a) and np.isfinite(b))

    def line(
        self,
        x,
        y,
        color: str,
        width: float = 1.5,
        label: str | None = None,
        dash: str | None = None,
        opacity: float = 1.0,
    ) -> None:
        d = f' stroke-dasharray="{dash}"' if dash else ""
        self.parts.append(
            f'<polyline fill="none" stroke="{color}" stroke-width="{width}" stroke-opacity="{opacity}"'
            f'{d} points="{self._points(x, y)}"/>'
        )
        if label:
            self.legend.append((label, color, "dash" if dash else "line"))

    def segments(
        self,
        p0: np.ndarray,
        p1: np.ndarray,
        color: str,
        width: float = 1.0,
        label: str | None = None,
        dash: str | None = None,
        opacity: float = 1.0,
    ) -> None:
        """Separate segments p0[k] -> p1[k] ((N, 2) each), as one SVG path."""
        X0, Y0 = self.px(p0[:, 0], p0[:, 1])
        X1, Y1 = self.px(p1[:, 0], p1[:, 1])
        d = " ".join(f"M{a:.1f},{b:.1f}L{c:.1f},{e:.1f}" for a, b, c, e in zip(X0, Y0, X1, Y1))
        ds = f' stroke-dasharray="{dash}"' if dash else ""
        self.parts.append(
            f'<path fill="none" stroke="{color}" stroke-width="{width}" stroke-opacity="{opacity}"{ds} d="{d}"/>'
        )
        if label:
            self.legend.append((label, color, "dash" if dash else "line"))

    def polygon(
        self, x, y, fill: str, stroke: str = "none", opacity: float = 0.5, label: str | None = None, width: float = 1.0
    ) -> None:
        self.parts.append(
            f'<polygon fill="{fill}" fill-opacity="{opacity}" stroke="{stroke}" stroke-width="{width}" '
            f'points="{self._points(x, y)}"/>'
        )
        if label:
            self.legend.append((label, stroke if fill == "none" else fill, "box"))

    def points(
        self,
        x,
        y,
        color: str,
        r: float = 3.0,
        labels: list[str] | None = None,
        label: str | None = None,
        shape: str = "circle",
    ) -> None:
        X, Y = self.px(x, y)
        for k, (a, b) in enumerate(zip(np.atleast_1d(X), np.atleast_1d(Y))):
            if shape == "square":
                self.parts.append(
                    f'<rect x="{a - r:.1f}" y="{b - r:.1f}" width="{2 * r}" height="{2 * r}" fill="{color}"/>'
                )
            else:
                self.parts.append(f'<circle cx="{a:.1f}" cy="{b:.1f}" r="{r}" fill="{color}"/>')
            if labels:
                self.labels.append((float(a), float(b), labels[k], color))
        if label:
            self.legend.append((label, color, "dot"))

    def svg(self) -> str:
        t, r, b, l = self.margin
        out = [
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{self.width}" height="{self.height}" '
            f'viewBox="0 0 {self.width} {self.height}" font-family="sans-serif" font-size="11">',
            f'<rect x="{l}" y="{t}" width="{self.pw}" height="{self.ph}" fill="#fff" stroke="#444"/>',
        ]
        xt = nice_ticks(*self.xlim)
        for v, txt in zip(xt, tick_labels(xt)):
            X, _ = self.px(v, self.ylim[0])
            out.append(
                f'<line x1="{X:.1f}" y1="{t}" x2="{X:.1f}" y2="{t + self.ph}" stroke="#eee"/>'
                f'<text x="{X:.1f}" y="{t + self.ph + 14}" text-anchor="middle">{txt}</text>'
            )
        yt = nice_ticks(*self.ylim)
        for v, txt in zip(yt, tick_labels(yt)):
            _, Y = self.px(self.xlim[0], v)
            out.append(
                f'<line x1="{l}" y1="{Y:.1f}" x2="{l + self.pw}" y2="{Y:.1f}" stroke="#eee"/>'
                f'<text x="{l - 5}" y="{Y + 4:.1f}" text-anchor="end">{txt}</text>'
            )
        out.append(f'<svg x="{l}" y="{t}" width="{self.pw}" height="{self.ph}" viewBox="{l} {t} {self.pw} {self.ph}">')
        out += self.parts
        for x, y, anchor, text, color in place_labels(self.labels):
            out.append(
                f'<text x="{x:.1f}" y="{y:.1f}" font-size="9" fill="{color}" text-anchor="{anchor}" '
                f'stroke="#fff" stroke-width="2.5" paint-order="stroke">{html.escape(text)}</text>'
            )
        out.append("</svg>")
        out.append(
            f'<text x="{l + self.pw / 2}" y="{self.height - 8}" text-anchor="middle">{html.escape(self.xlabel)}</text>'
        )
        out.append(
            f'<text transform="translate(14 {t + self.ph / 2}) rotate(-90)" text-anchor="middle">'
            f"{html.escape(self.ylabel)}</text>"
        )
        out.append(f'<text x="{l}" y="{t - 12}" font-size="13" font-weight="bold">{html.escape(self.title)}</text>')
        for k, (name, color, kind) in enumerate(self.legend):
            y = t + 10 + 15 * k
            x, tx = l + self.pw + 32, l + self.pw + 36
            if kind in ("line", "dash"):
                dash = ' stroke-dasharray="5 3"' if kind == "dash" else ""
                mark = (
                    f'<line x1="{x - 22}" y1="{y - 4}" x2="{x - 4}" y2="{y - 4}" stroke="{color}" '
                    f'stroke-width="2.5"{dash}/>'
                )
            else:
                mark = f'<rect x="{x - 18}" y="{y - 9}" width="10" height="9" fill="{color}"/>'
            out.append(mark + f'<text x="{tx}" y="{y}" text-anchor="start" font-size="10">{html.escape(name)}</text>')
        out.append("</svg>")
        return "\n".join(out)


# ---------------------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------------------


def _solid_outlines(scene: CraneScene, axes: np.ndarray) -> list[np.ndarray]:
    """Each solid projected onto the 2 rows of ``axes`` (2, 3) as a convex outline (K, 2)."""
    from mission.outputs.export import solid_point_sets_enu_m

    return [_hull(pts @ axes.T) for pts in solid_point_sets_enu_m(scene)]


def _hull(q: np.ndarray) -> np.ndarray:
    """Convex outline (K, 2) of 2-D points; a thin box for a degenerate set (a solid seen edge-on)."""
    from scipy.spatial import ConvexHull

    try:
        return q[ConvexHull(q).vertices]
    except Exception:
        lo, hi = q.min(axis=0), q.max(axis=0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def corridor_corners_enu_m(box) -> np.ndarray:
    """The 8 corners (8, 3) of a corridor box (mission.planning.corridor.CorridorBox)."""
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    return box.center_enu_m + (signs * box.half_extent_m) @ np.asarray(box.axes_enu)


def frustum_corners_enu_m(plan: Plan, vp) -> np.ndarray:
    """The camera at ``vp`` (5, 3): its position, then the 4 corners of its image plane at the working distance."""
    from mission.outputs.recording_layout import camera_rotation

    r = camera_rotation(vp.position_enu_m, vp.target_enu_m)  # columns right, down, forward
    d = vp.working_distance_m
    tx, ty = math.tan(plan.camera.hfov_rad / 2) * d, math.tan(plan.camera.vfov_rad / 2) * d
    corners = [
        vp.position_enu_m + r @ np.array([sx * tx, sy * ty, d]) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    return np.vstack([vp.position_enu_m, corners])


def _view(
    plan: Plan,
    axes: np.ndarray,
    title: str,
    xlabel: str,
    ylabel: str,
    flights: list,
    fence_enu: np.ndarray | None = None,
) -> str:
    scene = CraneScene.from_config(plan.config)
    t = np.linspace(0.0, plan.after.duration_s, 3000)
    after = plan.after.evaluate(t) @ axes.T
    before = plan.before.evaluate(np.linspace(0.0, plan.before.duration_s, 3000)) @ axes.T
    outlines = _solid_outlines(scene, axes)
    fence = None
    if fence_enu is not None:
        f3 = np.column_stack([fence_enu[:, :2], np.zeros(len(fence_enu))])
        fence = np.vstack([f3, f3[:1]]) @ axes.T
    home = (plan.start_enu_m - np.array([0.0, 0.0, plan.config.route.takeoff_altitude_m])) @ axes.T
    allpts = np.vstack(
        outlines
        + [after, before, home[None]]
        + [f.pos_enu_m @ axes.T for f in flights]
        + ([fence] if fence is not None else [])
    )
    lo, hi = allpts.min(axis=0) - 3, allpts.max(axis=0) + 3
    plot = SvgPlot(
        (lo[0], hi[0]), (lo[1], hi[1]), width=1000, height=560, equal=True, title=title, xlabel=xlabel, ylabel=ylabel
    )
    if fence is not None:
        plot.line(fence[:, 0], fence[:, 1], COLORS["fence"], 1.0, "geofence", dash="4 3")
    boxes = [b for leg in plan.corridors for b in leg]
    for k, box in enumerate(boxes):  # under everything: a light band around the planned trajectory
        o = _hull(corridor_corners_enu_m(box) @ axes.T)
        plot.polygon(o[:, 0], o[:, 1], COLORS["corridor"], "none", 0.10, "corridor (safe boxes)" if k == 0 else None)
    for k, o in enumerate(outlines):
        plot.polygon(o[:, 0], o[:, 1], COLORS["crane"], COLORS["crane"], 0.45, "crane" if k == 0 else None)
    for k, vp in enumerate(plan.viewpoints):  # camera frusta: what each image sees, at the working distance
        f = frustum_corners_enu_m(plan, vp) @ axes.T
        o = _hull(f)
        plot.polygon(o[:, 0], o[:, 1], COLORS["frustum"], "none", 0.10, "camera frustum" if k == 0 else None)
    vp = np.array([v.position_enu_m for v in plan.viewpoints]) @ axes.T
    tg = np.array([v.target_enu_m for v in plan.viewpoints]) @ axes.T
    plot.segments(vp, tg, COLORS["frustum"], 0.8, "viewing direction", dash="2 2")
    # the planned trajectory wide and pale underneath; the thin lines on top of it stay visible
    plot.line(after[:, 0], after[:, 1], COLORS["after"], 4.0, "after: corrected + corridor (planned)", opacity=0.45)
    plot.line(before[:, 0], before[:, 1], COLORS["before"], 1.0, "before: min snap on A*")
    astar = plan.astar_path_enu_m @ axes.T
    corrected = plan.corrected_path_enu_m @ axes.T
    plot.line(astar[:, 0], astar[:, 1], COLORS["astar"], 1.2, "A* path (pruned)", dash="6 3")
    plot.line(corrected[:, 0], corrected[:, 1], COLORS["corrected"], 1.2, "corrected path", dash="2 2")
    for f in flights:
        fl = f.pos_enu_m[f.inspection if f.inspection is not None else slice(None)] @ axes.T
        plot.line(
            fl[:, 0],
            fl[:, 1],
            COLORS["offboard" if f.kind == "offboard" else "auto"],
            1.0,
            f"flown ({'offboard' if f.kind == 'offboard' else 'AUTO'})",
        )
    plot.points(tg[:, 0], tg[:, 1], COLORS["target"], 2.5, label="vulnerable point")
    plot.points(vp[:, 0], vp[:, 1], COLORS["viewpoint"], 3.0, [v.name for v in plan.viewpoints], "viewpoint")
    plot.points([home[0]], [home[1]], COLORS["home"], 4.0, ["take-off / home"], "take-off / home", shape="square")
    return plot.svg()


def _flights(flight) -> list:
    return [] if flight is None else list(flight) if isinstance(flight, (list, tuple)) else [flight]


def plan_and_side_views(plan: Plan, flown=None, fence_enu: np.ndarray | None = None) -> str:
    """Fig. 8: plan view (east/north) and side view (along the boom / up), with corridors, camera frusta and viewing
    directions, take-off point and the flown tracks (``flown``: FlightData, a list of them, or an (N, 3) track)."""
    flights = (
        [
            FlightData("offboard", np.zeros(len(flown)), np.asarray(flown), None, None, None, None)
            if isinstance(flown, np.ndarray)
            else f
            for f in _flights(flown)
        ]
        if flown is not None
        else []
    )
    top = _view(plan, np.array([[1.0, 0, 0], [0, 1.0, 0]]), "Plan view", "east (m)", "north (m)", flights, fence_enu)
    boom = crane_to_enu_rotation(plan.config.site.heading_deg)[:, 0]
    side = _view(
        plan,
        np.vstack([boom, [0.0, 0.0, 1.0]]),
        "Side view (along the boom)",
        f"along the boom, heading {plan.config.site.heading_deg:g} deg (m)",
        "up (m)",
        flights,
    )
    return top + "\n" + side


def length_mean(pos_enu_m: np.ndarray, values: np.ndarray) -> float:
    """Mean of ``values`` over path length (trapezoids weighted by the step length): Table 3's average
    (mission.planning.metrics.trajectory_metrics), in which hovering counts for nothing."""
    step = np.linalg.norm(np.diff(pos_enu_m, axis=0), axis=1)
    if step.sum() <= 0:
        return float(np.mean(values)) if len(values) else float("nan")
    return float((0.5 * (values[1:] + values[:-1]) * step).sum() / step.sum())


def deviation_figure(plan: Plan, flights=None) -> str:
    """Fig. 9: distance to the pruned A* path over trajectory time, before and after, and flown: offboard on its
    setpoints' trajectory time, AUTO re-timed onto it (mission.outputs.flight_series.auto_time_map). Means are over path
    length, as Table 3's."""
    series = []
    for label, traj, color in (("before", plan.before, COLORS["before"]), ("after", plan.after, COLORS["after"])):
        t = np.linspace(0.0, traj.duration_s, 3000)
        pos = traj.evaluate(t)
        series.append((label, t, pos, point_to_polyline_distance(pos, plan.astar_path_enu_m), color))
    for f in _flights(flights):
        if f.tau_s is None:
            continue
        m = f.inspection if f.inspection is not None else np.ones(len(f.t_s), dtype=bool)
        if m.any():
            auto = f.kind != "offboard"
            series.append(
                (
                    "AUTO (re-timed)" if auto else "offboard",
                    f.tau_s[m],
                    f.pos_enu_m[m],
                    point_to_polyline_distance(f.pos_enu_m[m], plan.astar_path_enu_m),
                    COLORS["auto" if auto else "offboard"],
                )
            )
    tmax = max(s[1][-1] for s in series)
    ymax = max(float(np.max(s[3])) for s in series) * 1.1 + 1e-3
    unit, k = length_unit(ymax)
    plot = SvgPlot(
        (0.0, tmax),
        (0.0, ymax * k),
        width=1000,
        height=320,
        title="Deviation from the A* path (Fig. 9)",
        xlabel="trajectory time (s)",
        ylabel=f"deviation ({unit})",
    )
    for label, t, pos, d, color in series:
        plot.line(t, d * k, color, 1.3, f"{label}: mean {fmt_length(length_mean(pos, d))}, max {fmt_length(d.max())}")
    return plot.svg()


def tracking_figure(t_s: np.ndarray, err_enu_m: np.ndarray, title: str) -> str:
    """Fig. 12: tracking error per ENU axis and its norm over time, in mm when the errors are under 0.1 m."""
    t = np.asarray(t_s) - t_s[0]
    norm = np.linalg.norm(err_enu_m, axis=1)
    lim = max(float(np.max(np.abs(err_enu_m))), float(norm.max())) * 1.1 + 1e-6
    unit, k = length_unit(lim)
    plot = SvgPlot(
        (0.0, float(t[-1]) if len(t) > 1 else 1.0),
        (-lim * k, lim * k),
        width=1000,
        height=320,
        title=title,
        xlabel="time since the inspection start (s)",
        ylabel=f"error ({unit})",
    )
    for i, axis in enumerate("xyz"):
        plot.line(
            t,
            err_enu_m[:, i] * k,
            COLORS[axis],
            1.0,
            f"{axis} ({'east north up'.split()[i]}): max |e| {fmt_length(np.max(np.abs(err_enu_m[:, i])))}",
        )
    plot.line(
        t,
        norm * k,
        COLORS["norm"],
        1.0,
        f"|e|: max {fmt_length(norm.max())}, RMS {fmt_length(np.sqrt(np.mean(norm**2)))}",
    )
    return plot.svg()


def thrust_figure(truth: dict) -> str:
    """Fig. 10: the four motor thrusts (N) of the SITL's true state over the flight's clock."""
    t = np.asarray(truth["t_s"], dtype=float)
    f = np.asarray(truth["motor_thrust_n"], dtype=float)
    plot = SvgPlot(
        (float(t[0]), float(t[-1])),
        (0.0, float(f.max()) * 1.1 + 1e-3),
        width=1000,
        height=320,
        title="Motor thrusts (Fig. 10)",
        xlabel="autopilot time (s)",
        ylabel="thrust (N)",
    )
    for k in range(f.shape[1]):
        plot.line(
            t,
            f[:, k],
            COLORS[f"m{k % 4 + 1}"],
            0.8,
            f"motor {k + 1}: mean {f[:, k].mean():.2f} N, max {f[:, k].max():.2f} N",
        )
    return plot.svg()


# ---------------------------------------------------------------------------------------------------------
# Flight log (mission.flight.report.flightlog / tracking), guarded: the flight stage owns that format
# ---------------------------------------------------------------------------------------------------------


@dataclass
class FlightData:
    kind: str
    t_s: np.ndarray
    pos_enu_m: np.ndarray
    t_inspection_s: float | None
    error_t_s: np.ndarray | None
    error_enu_m: np.ndarray | None
    report: Any | None  # mission.flight.report.tracking.FlightReport
    inspection: np.ndarray | None = None  # (N,) mask of the samples of the inspection proper
    tau_s: np.ndarray | None = None  # (N,) trajectory time of each sample (AUTO: re-timed, record.auto_time_map)


def flight_data(plan: Plan, log: Any) -> FlightData:
    from mission.outputs.flight_series import flight_track_enu, home_of, trajectory_time

    track = flight_track_enu(plan, log)
    if track is None:
        raise MissionError(f"flight log {getattr(log, 'path', '')}: no position track with a home to place it")
    t, pos = track
    kind = log.meta.get("what", "flight")
    report = None
    try:
        report = tracking.offboard_report(log, plan) if kind == "offboard" else tracking.mission_report(log, plan)
    except (MissionError, KeyError):
        report = None
    err_t = err = None
    sp = log.setpoints("inspection")
    if len(sp["t_s"]) >= 2:
        sp_enu = tracking.ned_local_to_enu(sp["pos_ned_m"], *home_of(plan, log.meta))
        err_t, err = tracking.setpoint_error_series(t, pos, sp["t_s"], sp_enu)
    # offboard: the setpoints' trajectory time; AUTO (its own timing, from the end of its take-off item to its
    # RTL): the plan re-timed to the flight
    tau, window, _how = trajectory_time(plan, log, t, pos)
    t0 = float(t[window][0] - tau[window][0]) if window.any() else None
    return FlightData(kind, t, pos, t0, err_t, err, report, window, tau)


# ---------------------------------------------------------------------------------------------------------
# Tables and the page
# ---------------------------------------------------------------------------------------------------------

TABLE3 = (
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


def _table(header: list[str], rows: list[list[str]]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def comparison_table(plan: Plan) -> str:
    b, a = plan.before_metrics.as_dict(), plan.after_metrics.as_dict()

    def cell(fmt, v):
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
        "Hover starts (s)",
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
    return _table(["Flight", ""], rows)


CSS = """body{font-family:sans-serif;max-width:1060px;margin:24px auto;color:#222}
h1{font-size:22px}h2{font-size:17px;margin-top:28px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:13px;margin:8px 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
td:nth-child(-n+3),th{text-align:left}.figs svg{margin:4px}.note{color:#555;font-size:12px}"""


def render_report(
    plan: Plan,
    flight: FlightData | None = None,
    fence_enu: np.ndarray | None = None,
    source: str = "",
    truth: dict | None = None,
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
        if flight.error_enu_m is not None and len(flight.error_enu_m) > 1:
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
) -> Path:
    """``mission report``: ``input_path`` is a plan (dir or plan.json) or a flight log (then ``plan_path`` is the
    plan it flew); ``flight_log`` adds a flight to a plan's report; ``truth`` (the SITL's truth log as .npz, or the
    demo's .rrd, which holds its thrusts) adds the motor thrusts. Written atomically."""
    from mission.flight.items.build import fence_polygon_enu_m
    from mission.outputs.export import write_text_atomic
    from mission.planning.plan_io import load_plan

    input_path = Path(input_path)
    if not input_path.exists():
        raise MissionError(f"{input_path}: no such plan or flight log")
    if _is_flight_log(input_path):
        if plan_path is None:
            raise MissionError(f"{input_path} is a flight log: give the plan it flew with --plan")
        flight_log, plan_src = input_path, Path(plan_path)
    else:
        plan_src = input_path
    plan = load_plan(plan_src)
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


__all__ = [
    "SvgPlot",
    "deviation_figure",
    "flight_data",
    "length_mean",
    "nice_ticks",
    "place_labels",
    "plan_and_side_views",
    "render_report",
    "thrust_figure",
    "tick_labels",
    "tracking_figure",
    "write_report",
]
