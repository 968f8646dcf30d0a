"""The rubber-tyred / rail-mounted gantry crane (RTG / RMG): two portal frames (legs on sill beams) carrying two main
girders across the span, with the trolley and spreader on them, from the main dimensions and the pose (trolley and
spreader positions); inspection points G1-G10 at the leg joints and the girders' midspan.

Crane frame as every config's, with x across the span (the trolley's travel), y along the runway (the gantry's
travel, the stacked containers' length), z up, origin at the gantry's centre on the ground. An RMG is this crane on
rails with its girders cantilevered past the legs (``cantilever_m``).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from mission.cranes.parts import CraneType, Item, Strict, box, cylinder, point

Size = Annotated[float, Field(gt=0, le=100)]
LEG_M = 1.2
GIRDER_DEPTH_M = 1.8
SILL_Z_M = 1.0  # sill beams' centre line over the ground (on the wheel bogies)
TROLLEY_M = (5.0, 2.5)  # trolley's length across the span and height
SPREADER_M = (2.5, 12.2, 1.5)


class RtgDimensions(Strict):
    """The data sheet's numbers (metres); defaults: a 6 + 1 wide, 1-over-5 high RTG."""

    span_m: Size = Field(default=23.47, description="between the legs' centre lines (across the stack)")
    wheelbase_m: Size = Field(default=6.4, description="between the portal frames along the runway")
    lift_height_m: Size = Field(default=18.2, description="under the girders over the ground (the spreader's top)")
    cantilever_m: Annotated[float, Field(ge=0, le=30, description="girders past the legs each side (RMG)")] = 0.0

    @model_validator(mode="after")
    def _plausible(self) -> RtgDimensions:
        if self.lift_height_m < 6.0:
            raise ValueError(f"lift_height_m: {self.lift_height_m:g} m is under one container high (6 m)")
        if self.span_m < 8.0:
            raise ValueError(f"span_m: {self.span_m:g} m leaves no room between the legs (at least 8 m)")
        return self


class RtgPose(Strict):
    trolley_m: Annotated[float, Field(ge=-100, le=100, description="trolley centre along x")] = 0.0
    spreader_m: Annotated[float, Field(ge=0, le=100, description="spreader's underside over the ground")] | None = None


class RtgCrane(CraneType):
    type: Literal["rtg"]
    dimensions: RtgDimensions = RtgDimensions()
    pose: RtgPose = RtgPose()

    @model_validator(mode="after")
    def _pose_possible(self) -> RtgCrane:
        d, p = self.dimensions, self.pose
        reach = d.span_m / 2 + d.cantilever_m - TROLLEY_M[0] / 2 - (0.0 if d.cantilever_m else LEG_M)
        if abs(p.trolley_m) > reach:
            raise ValueError(f"pose.trolley_m: {p.trolley_m:g} m is outside -{reach:g}..{reach:g} m")
        top = d.lift_height_m - SPREADER_M[2]
        if p.spreader_m is not None and p.spreader_m > top:
            raise ValueError(f"pose.spreader_m: {p.spreader_m:g} m is above the lift height (at most {top:g} m)")
        return self

    def summary(self) -> str:
        return f"rtg, {self.parked()}"

    def parked(self, site_heading_deg: float = 0.0) -> str:
        s = self.pose.spreader_m
        return f"trolley at {self.pose.trolley_m:g} m, " + ("spreader up" if s is None else f"spreader at {s:g} m")

    def expand(self) -> tuple[list[Item], list[Item]]:
        return rtg_solids_and_points(self.dimensions, self.pose)


def rtg_solids_and_points(d: RtgDimensions, pose: RtgPose) -> tuple[list[Item], list[Item]]:
    """The crane's solids and its inspection points at this pose (config data, crane frame)."""
    gx, gy = d.span_m / 2, d.wheelbase_m / 2
    zg = d.lift_height_m + GIRDER_DEPTH_M / 2
    sill_top = SILL_Z_M + LEG_M / 2
    leg_top = d.lift_height_m
    sides = (("left", 1.0), ("right", -1.0))
    ends = (("east", 1.0), ("west", -1.0))  # the two legs' sides of the span (+x, -x)
    solids = [box(f"sill beam {e}", (sx * gx, 0.0, SILL_Z_M), (LEG_M, d.wheelbase_m + 3.0, LEG_M)) for e, sx in ends]
    solids += [
        box(f"leg {e}-{lr}", (sx * gx, sy * gy, (sill_top + leg_top) / 2), (LEG_M, LEG_M, leg_top - sill_top))
        for e, sx in ends
        for lr, sy in sides
    ]
    girder_len = d.span_m + 2 * max(d.cantilever_m, LEG_M / 2 + 0.3)
    solids += [box(f"main girder {lr}", (0.0, sy * gy, zg), (girder_len, LEG_M, GIRDER_DEPTH_M)) for lr, sy in sides]
    solids += [
        box(f"end tie {e}", (sx * gx, 0.0, zg), (LEG_M, d.wheelbase_m - LEG_M, GIRDER_DEPTH_M - 0.4)) for e, sx in ends
    ]
    solids += [
        box("power house", (gx, gy + 2.75, sill_top + 1.3), (2.4, 2.5, 2.6)),  # past the east sill beam's end
        box(
            "trolley",
            (pose.trolley_m, 0.0, zg + GIRDER_DEPTH_M / 2 + TROLLEY_M[1] / 2),
            (TROLLEY_M[0], d.wheelbase_m + LEG_M, TROLLEY_M[1]),
        ),
    ]
    if pose.spreader_m is not None:
        top = pose.spreader_m + SPREADER_M[2]
        solids.append(box("spreader", (pose.trolley_m, 0.0, pose.spreader_m + SPREADER_M[2] / 2), SPREADER_M))
        if leg_top - top > 0.1:
            solids += [
                cylinder(
                    f"hoist ropes {lr}",
                    (pose.trolley_m, sy * 1.5, zg + GIRDER_DEPTH_M / 2),
                    (pose.trolley_m, sy * 1.5, top),
                    0.1,
                )
                for lr, sy in sides
            ]
    face_x, face_y = gx + LEG_M / 2, gy + LEG_M / 2
    points = []
    for k, (e, sx) in enumerate(ends):
        for j, (lr, sy) in enumerate(sides):
            n = 1 + 2 * k + j
            points += [
                point(
                    f"G{n}",
                    f"leg {e}-{lr} - sill beam joint (outer face)",
                    (sx * face_x, sy * gy, sill_top + 0.5),
                    (sx, 0, 0),
                ),
                point(
                    f"G{n + 4}",
                    f"leg {e}-{lr} - main girder joint (outer face)",
                    (sx * face_x, sy * gy, leg_top - 0.5),
                    (sx, 0, 0),
                ),
            ]
    points.sort(key=lambda p: int(p["name"][1:]))
    points += [
        point(f"G{9 + j}", f"main girder {lr} at midspan (outer face)", (0.0, sy * face_y, zg), (0, sy, 0))
        for j, (lr, sy) in enumerate(sides)
    ]
    return solids, points
