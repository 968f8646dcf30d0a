"""The ship-to-shore (STS) container gantry crane: portal (legs, portal and sill beams, braces), boom and backreach
girders, A-frame with fore- and backstays, machinery house, trolley and spreader, from the main dimensions and the
pose (boom angle, trolley and spreader positions); inspection points S1-S22 at its welded joints and pins.

Crane frame as every config's: origin at the portal centre on rail level, x along the boom (waterside), y to its
left (along the rails), z up. The boom turns up about its hinge pins (y axis) at the waterside legs: 0 deg is the
working position, up to ``MAX_BOOM_DEG`` raised; its stays, cab and points go with it. Defaults: the hand model
configs/sts_crane.yaml (post-Panamax).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, model_validator

from mission.cranes.parts import CraneType, Item, Strict, box, cylinder, point

Size = Annotated[float, Field(gt=0, le=300)]
MAX_BOOM_DEG = 85.0
LEG_M = 1.5  # leg section (square)
GIRDER_DEPTH_M = 3.0
TROLLEY_LENGTH_M = 6.0
SPREADER_M = (2.5, 12.2, 1.5)  # a 40 ft spreader: across the boom, along the rails (as the ships' containers), deep


class StsDimensions(Strict):
    """The data sheet's numbers (metres); defaults: configs/sts_crane.yaml."""

    rail_gauge_m: Size = 30.0
    leg_spacing_m: Size = Field(default=18.0, description="between the legs along the rails (the clearance)")
    lift_height_m: Size = Field(default=46.5, description="under the girders over the rails (the spreader's top)")
    outreach_m: Size = Field(default=51.0, description="waterside rail to the boom tip")
    backreach_m: Size = Field(default=26.0, description="landside rail to the backreach end")
    girder_spacing_m: Size = 10.0
    sill_height_m: Size = 12.0
    a_frame_height_m: Size = Field(default=23.0, description="A-frame head over the girders' centre line")

    @model_validator(mode="after")
    def _plausible(self) -> StsDimensions:
        if self.girder_spacing_m + 1.5 >= self.leg_spacing_m:
            raise ValueError("girder_spacing_m: the girders must pass between the legs (leg_spacing_m)")
        if self.sill_height_m + 5.0 >= self.lift_height_m:
            raise ValueError("sill_height_m: the sill beams must be at least 5 m below lift_height_m")
        if self.outreach_m <= 8.0 or self.backreach_m <= 8.0:
            raise ValueError("outreach_m and backreach_m must be over 8 m (the stays' pins)")
        return self


class StsPose(Strict):
    boom_angle_deg: Annotated[float, Field(ge=0, le=MAX_BOOM_DEG, description="0: working; raised up to 85")] = 0.0
    trolley_m: Annotated[float, Field(ge=-300, le=300, description="trolley centre along x")] = 0.0
    spreader_m: Annotated[float, Field(ge=0, le=300, description="spreader's underside over the rails")] | None = None


class StsCrane(CraneType):
    type: Literal["sts"]
    dimensions: StsDimensions = StsDimensions()
    pose: StsPose = StsPose()

    @model_validator(mode="after")
    def _pose_possible(self) -> StsCrane:
        d, p = self.dimensions, self.pose
        hinge_x = d.rail_gauge_m / 2 + 1.0
        lo = -(d.rail_gauge_m / 2 + d.backreach_m) + TROLLEY_LENGTH_M / 2 + 1.5
        hi = (hinge_x - TROLLEY_LENGTH_M / 2) if p.boom_angle_deg > 0 else _tip_x(d) - TROLLEY_LENGTH_M / 2 - 1.5
        if not lo <= p.trolley_m <= hi:
            why = " (the boom is raised: the trolley parks landside of its hinge)" if p.boom_angle_deg > 0 else ""
            raise ValueError(f"pose.trolley_m: {p.trolley_m:g} m is outside {lo:g}..{hi:g} m{why}")
        top = d.lift_height_m - SPREADER_M[2]
        if p.spreader_m is not None and p.spreader_m > top:
            raise ValueError(f"pose.spreader_m: {p.spreader_m:g} m is above the lift height (at most {top:g} m)")
        return self

    def summary(self) -> str:
        return f"sts, boom at {self.pose.boom_angle_deg:g} deg, {self._trolley()}"

    def parked(self, site_heading_deg: float = 0.0) -> str:
        return f"boom at {self.pose.boom_angle_deg:g} deg, {self._trolley()}"

    def _trolley(self) -> str:
        s = self.pose.spreader_m
        return f"trolley at {self.pose.trolley_m:g} m, " + ("spreader up" if s is None else f"spreader at {s:g} m")

    def expand(self) -> tuple[list[Item], list[Item]]:
        return sts_solids_and_points(self.dimensions, self.pose)


def _tip_x(d: StsDimensions) -> float:
    return d.rail_gauge_m / 2 + d.outreach_m


def sts_solids_and_points(d: StsDimensions, pose: StsPose) -> tuple[list[Item], list[Item]]:
    """The crane's solids and its inspection points at this pose (config data, crane frame)."""
    gx, ly, gy = d.rail_gauge_m / 2, d.leg_spacing_m / 2, d.girder_spacing_m / 2
    zg = d.lift_height_m + GIRDER_DEPTH_M / 2  # girders' centre line
    zb = zg - GIRDER_DEPTH_M  # portal beams' centre line
    leg_top = zb - GIRDER_DEPTH_M / 2
    hinge_x, end_x = gx + 1.0, -(gx + d.backreach_m)
    boom_m = _tip_x(d) - hinge_x
    a = math.radians(pose.boom_angle_deg)
    ca, sa = math.cos(a), math.sin(a)

    def on_boom(u: float, y: float, w: float = 0.0) -> tuple[float, float, float]:
        """u along the boom from its hinge, w across it (up when the boom is down)."""
        return (hinge_x + u * ca - w * sa, y, zg + u * sa + w * ca)

    pitch = pose.boom_angle_deg
    solids = [
        box(f"leg {side}-{lr}", (sx * gx, sy * ly, leg_top / 2), (LEG_M, LEG_M, leg_top))
        for side, sx in (("waterside", 1), ("landside", -1))
        for lr, sy in (("left", 1), ("right", -1))
    ]
    solids += [
        box(f"portal beam {lr}", (0.0, sy * ly, zb), (2 * gx + LEG_M, 2.0, 3.0))
        for lr, sy in (("left", 1), ("right", -1))
    ]
    solids += [
        box(f"sill beam {side}", (sx * gx, 0.0, d.sill_height_m), (LEG_M, 2 * ly - LEG_M, LEG_M))
        for side, sx in (("waterside", 1), ("landside", -1))
    ]
    solids += [
        box(f"top cross beam {side}", (sx * gx, 0.0, zb), (2.0, 2 * ly - 2.0, 3.0))
        for side, sx in (("waterside", 1), ("landside", -1))
    ]
    solids += [
        cylinder("brace waterside", (gx, -(ly - 0.8), d.sill_height_m + 0.8), (gx, ly - 0.8, leg_top - 0.1), 0.3),
        cylinder("brace landside", (-gx, ly - 0.8, d.sill_height_m + 0.8), (-gx, -(ly - 0.8), leg_top - 0.1), 0.3),
    ]
    back_len = -hinge_x - end_x  # the backreach girders, from their end beam to the girders over the portal
    for lr, sy in (("left", 1), ("right", -1)):
        y = sy * gy
        solids += [
            box(f"boom girder {lr}", on_boom(boom_m / 2, y), (boom_m, 1.5, GIRDER_DEPTH_M), 0.0, pitch),
            box(f"backreach girder {lr}", (end_x + back_len / 2, y, zg), (back_len, 1.5, GIRDER_DEPTH_M)),
            box(f"girder over the portal {lr}", (0.0, y, zg), (2 * hinge_x, 1.5, GIRDER_DEPTH_M)),
        ]
    solids += [
        box("boom tip beam", on_boom(boom_m - 0.5, 0.0), (1.5, 2 * gy - 1.5, GIRDER_DEPTH_M), 0.0, pitch),
        box("backreach end beam", (end_x + 0.5, 0.0, zg), (1.5, 2 * gy - 1.5, GIRDER_DEPTH_M)),
    ]
    ax, head_z = gx - 3.0, zg + d.a_frame_height_m
    post_h = head_z - zg - 2.0
    solids += [
        box(f"A-frame post {lr}", (ax, sy * gy, zg + 1.5 + post_h / 2), (1.5, 1.5, post_h))
        for lr, sy in (("left", 1), ("right", -1))
    ]
    solids.append(box("A-frame head", (ax, 0.0, head_z), (1.5, 2 * gy + 1.5, 1.5)))
    fore_u, back_x = boom_m - 14.0, end_x + 5.0  # the stays' pins on the boom and on the backreach
    for lr, sy in (("left", 1), ("right", -1)):
        y = sy * gy
        solids += [
            cylinder(f"forestay {lr}", (ax + 0.8, y, head_z - 0.5), on_boom(fore_u, y, GIRDER_DEPTH_M / 2 + 0.1), 0.25),
            cylinder(f"backstay {lr}", (ax - 0.8, y, head_z - 0.5), (back_x, y, zg + GIRDER_DEPTH_M / 2 + 0.1), 0.25),
        ]
    solids += [
        box("machinery house", (end_x + 10.0, 0.0, zg + 4.5), (12.0, 2 * gy + 1.5, 6.0)),
        box("operator cab", on_boom(6.0, gy + 2.5, -3.0), (3.0, 3.0, 3.0), 0.0, pitch),
        box("trolley", (pose.trolley_m, 0.0, zg + 2.5), (TROLLEY_LENGTH_M, 2 * gy + 1.5, 2.0)),
    ]
    if pose.spreader_m is not None:
        top = pose.spreader_m + SPREADER_M[2]
        solids.append(box("spreader", (pose.trolley_m, 0.0, pose.spreader_m + SPREADER_M[2] / 2), SPREADER_M))
        if zg - GIRDER_DEPTH_M / 2 - top > 0.1:  # hoist ropes between the girders, trolley to spreader
            solids += [
                cylinder(
                    f"hoist ropes {lr}", (pose.trolley_m, sy * 3.0, zg + 1.5), (pose.trolley_m, sy * 3.0, top), 0.1
                )
                for lr, sy in (("left", 1), ("right", -1))
            ]
    out_x = (ca, 0.0, sa)
    face = gy + 0.75
    sill, joint = d.sill_height_m, leg_top - 1.0
    points = [
        point("S1", "waterside-left leg - sill beam joint (outer face)", (gx + 0.75, ly, sill), (1, 0, 0)),
        point("S2", "waterside-left leg - portal beam joint (outer face)", (gx + 0.75, ly, joint), (1, 0, 0)),
        point("S3", "boom girder left - boom hinge (outer face)", on_boom(2.0, face), (0, 1, 0)),
        point("S4", "boom girder left - forestay pin (outer face)", on_boom(fore_u, face, 0.5), (0, 1, 0)),
        point("S5", "boom girder left near the tip (outer face)", on_boom(boom_m - 4.0, face), (0, 1, 0)),
        point("S6", "boom tip beam (waterside face)", on_boom(boom_m + 0.25, 0.0), out_x),
        point("S7", "boom girder right near the tip (outer face)", on_boom(boom_m - 4.0, -face), (0, -1, 0)),
        point("S8", "boom girder right - forestay pin (outer face)", on_boom(fore_u, -face, 0.5), (0, -1, 0)),
        point("S9", "boom girder right - boom hinge (outer face)", on_boom(2.0, -face), (0, -1, 0)),
        point("S10", "waterside-right leg - portal beam joint (outer face)", (gx + 0.75, -ly, joint), (1, 0, 0)),
        point("S11", "waterside-right leg - sill beam joint (outer face)", (gx + 0.75, -ly, sill), (1, 0, 0)),
        point("S12", "A-frame post right - head joint (outer face)", (ax, -face, head_z - 2.0), (0, -1, 0)),
        point("S13", "A-frame post left - head joint (outer face)", (ax, face, head_z - 2.0), (0, 1, 0)),
        point("S14", "backreach girder left - backstay pin (outer face)", (back_x, face, zg + 0.5), (0, 1, 0)),
        point("S15", "backreach end beam (landside face)", (end_x - 0.25, 0.0, zg), (-1, 0, 0)),
        point("S16", "backreach girder right - backstay pin (outer face)", (back_x, -face, zg + 0.5), (0, -1, 0)),
        point("S17", "landside-right leg - portal beam joint (outer face)", (-(gx + 0.75), -ly, joint), (-1, 0, 0)),
        point("S18", "landside-right leg - sill beam joint (outer face)", (-(gx + 0.75), -ly, sill), (-1, 0, 0)),
        point("S19", "landside-left leg - sill beam joint (outer face)", (-(gx + 0.75), ly, sill), (-1, 0, 0)),
        point("S20", "landside-left leg - portal beam joint (outer face)", (-(gx + 0.75), ly, joint), (-1, 0, 0)),
        point("S21", "girder splice left, portal - backreach (outer face)", (-hinge_x, face, zg), (0, 1, 0)),
        point("S22", "girder splice right, portal - backreach (outer face)", (-hinge_x, -face, zg), (0, -1, 0)),
    ]
    return solids, points
