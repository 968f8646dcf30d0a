"""The level-luffing four-link portal jib crane of Tang et al. 2022 (their figures 1-2): portal, slewing upper works,
boom, nose beam, large pull rods, balance beam with its counterweight and small pull rods, from the main dimensions
and the pose (slew, boom angle); the paper's inspection points L1-L9 / R1-R9 on them.

Crane frame as every config's: origin at the portal centre on rail level, z up, x along the boom when the crane is
slewed to 0 deg, y to its left. The portal stands; the upper works turn about the slewing axis (z) by ``slew_deg``,
counter-clockwise seen from above. The linkages are ``mission/cranes/linkage.py``; the numbers' reasoning is
docs/crane_model.md.
"""

from __future__ import annotations

import functools
import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from mission.cranes.linkage import BalanceLinkage, JibLinkage, derive_balance, derive_jib
from mission.cranes.parts import CraneType, Item, Strict, box, box_between, cylinder, point, slewed

Size = Annotated[float, Field(gt=0, le=200)]
#: the boom angle the hand model (configs/portal_crane.yaml) has: the linkages are fitted to close exactly there
REFERENCE_LUFF_DEG = 62.15
#: the balance beam's pivot from the pull rod's apex pin (x, z), its rear arm and its angle at the reference pose
BALANCE_PIVOT_FROM_APEX_M = (-0.5, -0.289)
BALANCE_REAR_ARM_M = 11.296
BALANCE_REFERENCE_DEG = 17.04
#: the small pull rod's pin on the boom, as a share of the boom's length from the hinge: at 0.3 the balance beam's
#: front end stays 2.9 m or more above the boom's centre line over the luff range (at the hand model's 0.45 the
#: linkage closes only with the beam's front end reaching over the boom, through it at 75 deg)
SMALL_ROD_AT = 0.3


class PortalJibDimensions(Strict):
    """The data sheet's numbers (metres; x, z in the slewing frame); defaults: the paper's 40 t crane."""

    rail_gauge_m: Size = 10.5
    wheelbase_m: Size = 10.5
    portal_height_m: Size = Field(default=9.0, description="top of the portal legs over the rails")
    boom_length_m: Size = 30.0
    boom_hinge_m: tuple[float, float] = Field(default=(3.0, 13.5), description="boom root hinge (x, z)")
    apex_pin_m: tuple[float, float] = Field(default=(0.8, 31.6), description="large pull rod's pin on the A-frame")
    nose_front_arm_m: Size = Field(default=10.0, description="boom tip pin to the nose (the hook's sheave)")
    nose_height_m: Size = Field(default=35.53, description="the level the nose luffs on, over the rails")
    luff_min_deg: Annotated[float, Field(ge=15, le=85)] = 40.0
    luff_max_deg: Annotated[float, Field(ge=15, le=85)] = 75.0

    @model_validator(mode="after")
    def _plausible(self) -> PortalJibDimensions:
        if self.luff_min_deg >= self.luff_max_deg:
            raise ValueError(f"luff_min_deg ({self.luff_min_deg:g}) must be below luff_max_deg ({self.luff_max_deg:g})")
        if self.boom_hinge_m[1] < self.portal_height_m + 3.0:
            raise ValueError(
                f"boom_hinge_m: at {self.boom_hinge_m[1]:g} m it is not above the slewing platform "
                f"(portal_height_m {self.portal_height_m:g} + 3 m)"
            )
        if self.apex_pin_m[1] < self.boom_hinge_m[1] + 5.0:
            raise ValueError("apex_pin_m: the A-frame's apex must be at least 5 m above the boom hinge")
        return self


class PortalJibPose(Strict):
    slew_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    luff_deg: Annotated[float, Field(ge=0, le=90, description="boom angle over the horizontal")] = REFERENCE_LUFF_DEG


class PortalJibCrane(CraneType):
    type: Literal["portal_jib"]
    dimensions: PortalJibDimensions = PortalJibDimensions()
    pose: PortalJibPose = PortalJibPose()

    @model_validator(mode="after")
    def _pose_in_range(self) -> PortalJibCrane:
        d, luff = self.dimensions, self.pose.luff_deg
        if not d.luff_min_deg <= luff <= d.luff_max_deg:
            raise ValueError(
                f"pose.luff_deg: {luff:g} deg is outside the linkage's luff range "
                f"{d.luff_min_deg:g}..{d.luff_max_deg:g}"
                " deg (dimensions.luff_min_deg / luff_max_deg)"
            )
        linkages(d)  # the linkage closes over the range, or a one-line error
        return self

    def summary(self) -> str:
        jib, _ = linkages(self.dimensions)
        closed = jib.solve(math.radians(self.pose.luff_deg))
        assert closed is not None  # checked over the whole range by linkages()
        return (
            f"portal_jib, slewed {self.pose.slew_deg:g} deg, boom luffed to {self.pose.luff_deg:g} deg "
            f"(outreach {closed[2][0]:.1f} m)"
        )

    def parked(self, site_heading_deg: float = 0.0) -> str:
        """What must be true on site; the boom's compass heading from the site's heading of the crane frame's +x
        (a slew is counter-clockwise seen from above, a compass heading clockwise)."""
        boom = (site_heading_deg - self.pose.slew_deg) % 360.0
        return (
            f"slewed to {self.pose.slew_deg:g} deg (boom pointing {boom:.0f} deg from north), "
            f"boom at {self.pose.luff_deg:g} deg"
        )

    def expand(self) -> tuple[list[Item], list[Item]]:
        return portal_jib_solids_and_points(self.dimensions, self.pose)


@functools.lru_cache(maxsize=32)
def linkages(d: PortalJibDimensions) -> tuple[JibLinkage, BalanceLinkage]:
    """The jib and balance linkages of these dimensions, checked to close at every degree of the luff range."""
    hinge, apex = np.array(d.boom_hinge_m, dtype=float), np.array(d.apex_pin_m, dtype=float)
    lo, hi = math.radians(d.luff_min_deg), math.radians(d.luff_max_deg)
    ref = min(max(math.radians(REFERENCE_LUFF_DEG), lo), hi)
    jib = derive_jib(hinge, d.boom_length_m, apex, d.nose_front_arm_m, d.nose_height_m, (lo, hi), ref)
    balance = derive_balance(
        hinge,
        SMALL_ROD_AT * d.boom_length_m,
        apex + np.array(BALANCE_PIVOT_FROM_APEX_M),
        BALANCE_REAR_ARM_M,
        math.radians(BALANCE_REFERENCE_DEG),
        (lo, hi),
        ref,
    )
    for deg in np.arange(d.luff_min_deg, d.luff_max_deg + 1e-9, 1.0):
        if jib.solve(math.radians(deg)) is None or balance.solve(math.radians(deg)) is None:
            raise ValueError(
                f"dimensions: the four-link linkage does not close with the boom at {deg:g} deg: narrow the luff range "
                "or change the boom, apex pin or nose beam"
            )
    return jib, balance


def _xyz(p: np.ndarray, y: float = 0.0) -> tuple[float, float, float]:
    return (float(p[0]), y, float(p[1]))


def _along(a: np.ndarray, b: np.ndarray, metres: float) -> np.ndarray:
    return a + (b - a) / np.linalg.norm(b - a) * metres


def portal_jib_solids_and_points(d: PortalJibDimensions, pose: PortalJibPose) -> tuple[list[Item], list[Item]]:
    """The crane's solids and its 18 inspection points at this pose (config data, crane frame)."""
    jib, balance = linkages(d)
    luff = math.radians(pose.luff_deg)
    tip, rear, nose = jib.solve(luff)  # type: ignore[misc]  # closes: checked over the range
    pin, front, back = balance.solve(luff)  # type: ignore[misc]
    hinge, apex = np.array(d.boom_hinge_m, dtype=float), np.array(d.apex_pin_m, dtype=float)
    gx, gy, h = d.rail_gauge_m / 2, d.wheelbase_m / 2, d.portal_height_m
    lean = 1.25  # the legs lean in to carry the girder
    portal = [
        cylinder(f"portal leg {fr}-{side}", (sx * gx, sy * gy, 0.0), (sx * (gx - lean), sy * (gy - lean), h), 0.6)
        for fr, sx in (("front", 1), ("rear", -1))
        for side, sy in (("left", 1), ("right", -1))
    ]
    portal += [
        box("portal girder", (0.0, 0.0, h + 0.5), (2 * (gx - 0.25), 2 * (gy - 0.25), 1.0)),
        cylinder("slewing platform", (0.0, 0.0, h + 1.0), (0.0, 0.0, h + 2.5), 4.5),
    ]
    ax, az = float(apex[0]), float(apex[1])
    upper = [
        box("machine house", (-3.5, 0.0, h + 5.0), (9.0, 7.0, 5.0)),
        cylinder("A-frame front leg left", (2.5, 2.2, h + 2.5), (ax - 0.3, 0.9, az - 0.6), 0.5),
        cylinder("A-frame front leg right", (2.5, -2.2, h + 2.5), (ax - 0.3, -0.9, az - 0.6), 0.5),
        cylinder("A-frame rear leg left", (-4.5, 2.2, h + 7.5), (ax - 0.8, 0.9, az - 1.1), 0.4),
        cylinder("A-frame rear leg right", (-4.5, -2.2, h + 7.5), (ax - 0.8, -0.9, az - 1.1), 0.4),
        box("A-frame apex", (ax - 0.5, 0.0, az - 0.6), (1.6, 2.4, 1.2)),
        box_between("boom", _xyz(hinge), _xyz(tip), 1.8, 1.4),
        box_between("nose beam", _xyz(tip), _xyz(nose), 1.4, 1.2),
        box_between("nose beam rear arm", _xyz(rear), _xyz(tip), 1.4, 1.2),
        cylinder("large pull rod left", _xyz(apex, 0.8), _xyz(rear, 0.8), 0.35),
        cylinder("large pull rod right", _xyz(apex, -0.8), _xyz(rear, -0.8), 0.35),
        box_between("balance beam", _xyz(back), _xyz(front), 1.2, 1.0),
        box("counterweight", (float(back[0]) - 0.3, 0.0, float(back[1]) - 1.7), (3.0, 3.2, 2.6)),
        cylinder("small pull rod left", _xyz(front, 0.6), _xyz(pin, 0.6), 0.25),
        cylinder("small pull rod right", _xyz(front, -0.6), _xyz(pin, -0.6), 0.25),
    ]
    rod_lo, rod_hi = _along(apex, rear, 0.707), _along(rear, apex, 0.99)
    spots = (  # name, part, (x, z), its member's half-width (the face the point is on)
        ("1", "balance beam-counterweight joint", back + np.array([0.0, -0.4]), 1.6),
        ("2", "middle of the small pull rod", (front + pin) / 2, 0.85),
        ("3", "lower end of the large pull rod", rod_lo, 1.15),
        ("4", "upper end of the large pull rod", rod_hi, 1.15),
        ("5", "nose beam rear end", _along(rear, tip, 1.5), 0.7),  # clear of the pull rods' ends at any luff
        ("6", "upper end of the boom", _along(tip, hinge, 1.12), 0.9),
        ("7", "nose beam front end", _along(nose, tip, 0.49), 0.7),
        ("8", "boom-small pull rod joint", pin, 0.9),
        ("9", "boom root hinge", _along(hinge, tip, 0.9), 0.9),
    )
    points = [
        point(side + n, part, _xyz(xz, sy * half), (0.0, sy, 0.0))
        for side, sy in (("L", 1.0), ("R", -1.0))
        for n, part, xz, half in spots
    ]
    return portal + slewed(upper, pose.slew_deg), slewed(points, pose.slew_deg)
