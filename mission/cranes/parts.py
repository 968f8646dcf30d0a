"""The pieces every crane type is built from: boxes, cylinders and points as the config's own data, turned about the
slewing axis.

They are the dicts ``mission/config.py`` validates into its BoxSolid / CylinderSolid / VulnerablePoint (the config
imports this package to expand a ``crane`` block, so this package gives config data and never imports the config).
Numbers are rounded to the micrometre so a crane's expansion reads back from a plan file unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel, ConfigDict

Vec = Sequence[float]
Item = dict[str, Any]


class Strict(BaseModel):
    """A crane spec's part: unknown fields refused, NaN and inf refused, frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class CraneType(Strict):
    """What every crane type gives (``portal_jib``, ``sts``, ``rtg``): its summary line, what must be true on site,
    and its solids and vulnerable points as config data."""

    type: str

    def summary(self) -> str:
        raise NotImplementedError

    def parked(self, site_heading_deg: float = 0.0) -> str:
        raise NotImplementedError

    def expand(self) -> tuple[list[Item], list[Item]]:
        raise NotImplementedError


def _r(v: float) -> float:
    return round(float(v), 6) + 0.0  # + 0.0: no -0.0 in the files


def _v(v: Vec) -> list[float]:
    return [_r(c) for c in v]


def box(name: str, center: Vec, size: Vec, yaw_deg: float = 0.0, pitch_deg: float = 0.0) -> Item:
    return {
        "kind": "box",
        "name": name,
        "center_m": _v(center),
        "size_m": _v(size),
        "yaw_deg": _r(yaw_deg),
        "pitch_deg": _r(pitch_deg),
    }


def box_between(name: str, a: Vec, b: Vec, width_m: float, depth_m: float) -> Item:
    """A beam from ``a`` to ``b`` (its own x axis), ``width_m`` across (horizontal) and ``depth_m`` deep."""
    d = [b[i] - a[i] for i in range(3)]
    yaw = math.degrees(math.atan2(d[1], d[0])) if math.hypot(d[0], d[1]) > 1e-9 else 0.0
    pitch = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
    center = [(a[i] + b[i]) / 2 for i in range(3)]
    return box(name, center, (math.dist(a, b), width_m, depth_m), yaw, pitch)


def cylinder(name: str, start: Vec, end: Vec, radius_m: float) -> Item:
    return {"kind": "cylinder", "name": name, "start_m": _v(start), "end_m": _v(end), "radius_m": _r(radius_m)}


def point(name: str, part: str, position: Vec, outward: Vec) -> Item:
    return {"name": name, "part": part, "position_m": _v(position), "outward": _v(outward)}


def _turn(v: Vec, c: float, s: float) -> list[float]:
    return [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]


def slewed(items: list[Item], slew_deg: float) -> list[Item]:
    """Solids and points turned by ``slew_deg`` about the slewing axis (the crane frame's z axis, counter-clockwise
    seen from above): positions, cylinder ends and outward directions turn, a box's yaw grows by the slew."""
    c, s = math.cos(math.radians(slew_deg)), math.sin(math.radians(slew_deg))
    out = []
    for item in items:
        new = dict(item)
        for key in ("center_m", "start_m", "end_m", "position_m", "outward"):
            if key in item:
                new[key] = _v(_turn(item[key], c, s))
        if item.get("kind") == "box":
            new["yaw_deg"] = _r((item["yaw_deg"] + slew_deg + 180.0) % 360.0 - 180.0)
        out.append(new)
    return out
