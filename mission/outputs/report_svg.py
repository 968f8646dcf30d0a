"""Inline SVG plots for the HTML report, drawn with numpy: axes, ticks that read well, labels placed apart, lines and
points in data coordinates (no plotting dependency, no external files)."""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*tuple(rgb))


def _colors() -> dict[str, str]:
    """The recording's colours (mission.outputs.recording.layout.COLORS_RGB), so a reviewer reads both with one legend."""
    from mission.outputs.recording.layout import COLORS_RGB, MOTOR_COLORS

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
    merged: list[list[Any]] = []  # [x, y, [texts], colour]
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

    def px(self, x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        t, _, _, l = self.margin
        (x0, x1), (y0, y1) = self.xlim, self.ylim
        return (l + (np.asarray(x) - x0) / (x1 - x0) * self.pw, t + (y1 - np.asarray(y)) / (y1 - y0) * self.ph)

    def _points(self, x: ArrayLike, y: ArrayLike, max_points: int = 1500) -> str:
        xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if len(xs) > max_points:
            k = np.unique(np.linspace(0, len(xs) - 1, max_points).astype(int))
            xs, ys = xs[k], ys[k]
        X, Y = self.px(xs, ys)
        return " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X, Y) if np.isfinite(a) and np.isfinite(b))

    def line(
        self,
        x: ArrayLike,
        y: ArrayLike,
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
        self,
        x: ArrayLike,
        y: ArrayLike,
        fill: str,
        stroke: str = "none",
        opacity: float = 0.5,
        label: str | None = None,
        width: float = 1.0,
    ) -> None:
        self.parts.append(
            f'<polygon fill="{fill}" fill-opacity="{opacity}" stroke="{stroke}" stroke-width="{width}" '
            f'points="{self._points(x, y)}"/>'
        )
        if label:
            self.legend.append((label, stroke if fill == "none" else fill, "box"))

    def triangles(self, tri: np.ndarray, fill: str, opacity: float = 0.5, label: str | None = None) -> None:
        """Filled triangles (T, 3, 2) as one SVG path painted once (overlaps not darker); all of them wound alike,
        so that the nonzero fill rule fills their union."""
        X, Y = self.px(tri[..., 0].reshape(-1), tri[..., 1].reshape(-1))
        xy = np.column_stack([X, Y]).reshape(-1, 6)
        d = "".join(f"M{a:.1f},{b:.1f}L{c:.1f},{e:.1f}L{f:.1f},{g:.1f}Z" for a, b, c, e, f, g in xy)
        self.parts.append(f'<path fill="{fill}" fill-opacity="{opacity}" stroke="none" fill-rule="nonzero" d="{d}"/>')
        if label:
            self.legend.append((label, fill, "box"))

    def points(
        self,
        x: ArrayLike,
        y: ArrayLike,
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
