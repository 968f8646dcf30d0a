"""Capture on the move in AUTO (``planning.capture: fly_through``): how each firmware passes a viewpoint's waypoint
and where the capture item after it lands, and so the items of each pass (docs/flight.md "Capture on the move").

Both autopilots run a capture item right after a navigation item when that item counts as reached (PX4: the
navigator moves on at ``MissionBlock::is_mission_item_reached_or_completed``, the capture item complete at once;
ArduCopter: ``AP_Mission`` starts the DO items after a NAV item once it is complete), so the exposure is where the
vehicle is then, at its speed then. Neither slows for a camera, so:

- **ArduCopter**: the viewpoint a fast waypoint (no hold, a waypoint next), reached when its S-curve target finishes
  the leg, at the corner's apex (``SCurve::advance_target_along_track``): at the viewpoint. A leg's speed is fixed
  when it is computed (at the start of the item before it), so a DO_CHANGE_SPEED cannot slow the leg in progress
  (the real one flew a 6 m approach at 1.9 m/s after one); instead a **brake point** follows the viewpoint, so close
  (``ardupilot_brake_m``) that the rest-to-rest S-curve over it peaks at the pass speed: the corner at the viewpoint,
  the two legs summed, is no faster. The ROI stays on (without one it faces its next waypoint, WP_YAW_BEHAVIOR):
  the heading turns at v / d_work through the exposure, so the pass speed keeps both smears within the bound
  (``roi_pass_speed_m_s``); the next ROI is set at the brake point.
- **PX4**: reached within the acceptance radius horizontally and NAV_MC_ALT_RAD (0.8 m) vertically, on its estimate,
  and passed at the mission's (horizontal) speed or the turn's. So an **approach point** ``APPROACH_M`` before the
  viewpoint on its line (a vertex stop, px4_auto.py), DO_SET_ROI_NONE and DO_CHANGE_SPEED to the pass speed's
  horizontal part, then the **pass waypoint** past the viewpoint along that line by the distance at which its
  radius' edge is met (``reach_offset_m``), so the capture runs at the viewpoint; the radius stays
  PX4_ACCEPTANCE_RADIUS_M (never off track, px4_auto.py) and its param4 holds the heading (no turn in the exposure).

A viewpoint the plan stops at (its path turns back), or one a firmware cannot pass so (``AutoPass.hover`` says why),
is hovered at as in ``capture: hover``; ``mission plan`` and ``mission upload`` print which (``passes_line``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.flight.items.px4_auto import PX4_ACCEPTANCE_RADIUS_M
from mission.flight.session.link import FLAVOUR_ARDUPILOT
from mission.planning.camera import PASS_SPEED_SHARE, capture_bounds
from mission.planning.scene import CraneScene, segment_clearance_lower_bound

#: PX4: how far before the viewpoint (along the path) the approach point is, where the pass speed is set after
#: the vertex stop there: from rest it reaches the pass speed within 0.1 m (MPC_JERK_AUTO 4 m/s^3)
APPROACH_M = 0.6
#: PX4: the share of the speed bound it passes at: the real PX4 SIH's estimated speed at a pass reads up to 1.65
#: times the pass speed PX4 is given (docs/flight.md), and 0.55 x 1.65 is still under the bound
PX4_PASS_SPEED_SHARE = 0.55
#: ArduCopter's WPNAV_JERK default (m/s^3): its S-curves' jerk (``ardupilot_brake_m``)
AP_WPNAV_JERK_M_S3 = 1.0
#: ArduCopter: a viewpoint whose leg from the last one is shorter is hovered at. Its heading turns to the new ROI
#: after the last brake point; over the default crane's 1.2 m legs (L5 -> L4, R5 -> R4) the built-in ArduPilot
#: flavour's heading still swung at 0.12-0.14 rad/s at the image (1.2-1.5 px; the real ArduCopter 0.05 rad/s)
AP_MIN_LEG_M = 2.0
#: PX4's NAV_MC_ALT_RAD default: the vertical half of its acceptance test
PX4_ALT_ACCEPTANCE_M = 0.8
#: an approach whose horizontal share is under this: its pass speed would need a vertical limit (hovered at)
MIN_HORIZONTAL_SHARE = 0.3
#: a plan's pass slower than this (m/s) is a stop (the path turns back there)
STOP_SPEED_M_S = 0.05


@dataclass(frozen=True)
class AutoPass:
    """How one viewpoint is passed in AUTO; ``hover``: why it is hovered at instead (None: it is passed)."""

    name: str
    hover: str | None
    speed_m_s: float = 0.0
    #: the approach point (site ENU m) and the index of the corrected leg's vertex it comes after
    approach_enu_m: np.ndarray | None = None
    approach_after: int = 0
    #: the pass waypoint (site ENU m): the viewpoint, or on PX4 past it by ``reach_offset_m``
    waypoint_enu_m: np.ndarray | None = None
    #: PX4: the heading (deg) held through the pass, with the ROI off
    heading_deg: float | None = None
    predicted_blur_px: float = 0.0
    #: ArduCopter: the brake point after the viewpoint (site ENU m), the first waypoint of the next leg
    brake_enu_m: np.ndarray | None = None
    #: DO_CHANGE_SPEED's ground speed: both limit the horizontal speed (PX4 the mission's cruise speed, the vertical
    #: MPC_Z_V_AUTO_UP/DN apart; ArduCopter WPNAV_SPEED through ``SCurve::set_kinematic_limits``), so the pass speed
    #: along the approach times its horizontal share
    horizontal_speed_m_s: float = 0.0

    def as_dict(self) -> dict:
        out: dict = {"name": self.name, "hover": self.hover}
        if self.hover is None:
            out |= {"speed_m_s": round(self.speed_m_s, 3), "predicted_blur_px": round(self.predicted_blur_px, 3)}
        return out


def roi_pass_speed_m_s(plan) -> float:
    """The pass speed under an ROI: motion and the heading's turn at v / d_work together within the blur bound,
    at PASS_SPEED_SHARE of it."""
    b = capture_bounds(plan.config.camera)
    per_m_s = b.exposure_s * (1.0 / b.gsd_m + b.focal_px / plan.d_work_m)  # px of smear per m/s
    return PASS_SPEED_SHARE * b.max_blur_px / per_m_s


def reach_offset_m(direction: np.ndarray, radius_m: float, alt_radius_m: float = PX4_ALT_ACCEPTANCE_M) -> float:
    """How far before a waypoint a vehicle coming along unit ``direction`` meets PX4's acceptance test (horizontal
    within ``radius_m`` and vertical within ``alt_radius_m``)."""
    h, z = float(np.hypot(direction[0], direction[1])), abs(float(direction[2]))
    return min(radius_m / h if h > 1e-9 else np.inf, alt_radius_m / z if z > 1e-9 else np.inf)


def _approach(corrected: np.ndarray, distance_m: float) -> tuple[np.ndarray, int] | None:
    """The point ``distance_m`` before the leg's end along its path and the index of the vertex it follows; None if
    the leg is shorter."""
    left = distance_m
    for j in range(len(corrected) - 1, 0, -1):
        seg = corrected[j] - corrected[j - 1]
        n = float(np.linalg.norm(seg))
        if n >= left:
            return corrected[j] - seg / n * left, j - 1
        left -= n
    return None


def mission_passes(plan, flavour: str) -> dict[str, AutoPass]:
    """Each viewpoint's pass (``AutoPass``) for ``flavour`` in a fly-through plan; {} in hover."""
    if plan.config.planning.capture != "fly_through":
        return {}
    scene = CraneScene.from_config(plan.config)

    def clear(points: np.ndarray) -> bool:  # the pass waypoint's stub past a PX4 viewpoint keeps the margin
        c = segment_clearance_lower_bound(scene, points[:-1], points[1:], step_m=0.05)
        return bool(c.min() >= plan.config.planning.safety_margin_m - 1e-6)

    return _auto_passes(plan, flavour, clear)


def pass_params(flavour: str, pas: AutoPass) -> tuple[float, float, float, float]:
    """NAV_WAYPOINT params of a pass waypoint: no hold, so both fly on through it; PX4 its acceptance radius
    PX4_ACCEPTANCE_RADIUS_M and the held heading; ArduCopter 0, what it stores."""
    if flavour == FLAVOUR_ARDUPILOT or pas.heading_deg is None:
        return (0.0, 0.0, 0.0, 0.0)
    return (0.0, PX4_ACCEPTANCE_RADIUS_M, 0.0, pas.heading_deg)


def leg_vertices(corrected: np.ndarray, pas: AutoPass | None) -> tuple[list[np.ndarray], int | None]:
    """The waypoints between a leg's ends (its corrected path's interior vertices) and, for a PX4 pass, the index
    among them of the approach point, inserted on its line."""
    if pas is None or pas.hover is not None or pas.approach_enu_m is None:
        return list(corrected[1:-1]), None
    j = pas.approach_after
    return [*corrected[1 : j + 1], pas.approach_enu_m, *corrected[j + 1 : -1]], j


def _heading_deg(d: np.ndarray) -> float:
    """NAV_WAYPOINT param4 (deg clockwise from north) of the horizontal direction ``d`` (ENU)."""
    return float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)


def _auto_passes(plan, flavour: str, clear) -> dict[str, AutoPass]:
    b = capture_bounds(plan.config.camera)
    vel = plan.after.evaluate(np.asarray(plan.viewpoint_times_s, dtype=float), 1)
    out = {}
    for k, vp in enumerate(plan.viewpoints):
        if float(np.linalg.norm(vel[k])) < STOP_SPEED_M_S:
            out[vp.name] = AutoPass(vp.name, "the plan stops there: its path turns back")
        elif flavour == FLAVOUR_ARDUPILOT:
            out[vp.name] = _ardupilot_pass(plan, k)
        else:
            out[vp.name] = _px4_pass(plan, k, clear, PX4_PASS_SPEED_SHARE * b.speed_m_s)
    return out


def ardupilot_brake_m(speed_m_s: float, jerk_m_s3: float = AP_WPNAV_JERK_M_S3) -> float:
    """The leg after which ArduCopter's S-curve peaks at ``speed_m_s``: a rest-to-rest leg of length L too short to
    reach its speed limit peaks at v with L = 2 v sqrt(v / jerk) (jerk up, jerk down each way, no constant
    acceleration at these speeds: v jerk < WPNAV_ACCEL^2)."""
    return 2.0 * speed_m_s * math.sqrt(speed_m_s / jerk_m_s3)


def _ardupilot_pass(plan, k: int) -> AutoPass:
    """ArduCopter: the viewpoint a fast waypoint, the brake point ``ardupilot_brake_m`` after it on the next leg."""
    vp = plan.viewpoints[k]
    leg = np.asarray(plan.corrected_legs[k], dtype=float)
    if k > 0 and float(np.linalg.norm(np.diff(leg, axis=0), axis=1).sum()) < AP_MIN_LEG_M:
        return AutoPass(
            vp.name, f"its leg from the last viewpoint is under {AP_MIN_LEG_M:g} m: the heading would still turn"
        )
    speed = roi_pass_speed_m_s(plan)
    brake = ardupilot_brake_m(speed)
    nxt = np.asarray(plan.corrected_legs[k + 1], dtype=float)
    first = float(np.linalg.norm(nxt[1] - nxt[0]))
    if first < 2.0 * brake:
        return AutoPass(vp.name, "its next leg's first line is too short for the brake point")
    b = capture_bounds(plan.config.camera)
    point = nxt[0] + (nxt[1] - nxt[0]) / first * brake
    return AutoPass(vp.name, None, speed, None, 0, vp.position_enu_m, None, b.blur_px(speed, speed / plan.d_work_m),
                    brake_enu_m=point)  # fmt: skip


def _px4_pass(plan, k: int, clear, speed: float) -> AutoPass:
    """PX4: the approach point (its vertex stop, then DO_CHANGE_SPEED), the pass waypoint past the viewpoint."""
    vp = plan.viewpoints[k]
    got = _approach(np.asarray(plan.corrected_legs[k], dtype=float), APPROACH_M)
    if got is None:
        return AutoPass(vp.name, "no room on its leg for the approach point")
    a, after = got
    u = vp.position_enu_m - a
    u = u / np.linalg.norm(u)
    horizontal = float(np.hypot(u[0], u[1]))
    if horizontal < MIN_HORIZONTAL_SHARE:
        return AutoPass(vp.name, "its approach is too steep for a horizontal speed limit to slow it")
    wp = vp.position_enu_m + u * reach_offset_m(u, PX4_ACCEPTANCE_RADIUS_M)
    if not clear(np.array([vp.position_enu_m, wp])):
        return AutoPass(vp.name, "its pass waypoint past it would not keep the safety margin")
    d = vp.target_enu_m - a
    heading = _heading_deg(d)
    blur = capture_bounds(plan.config.camera).blur_px(speed, 0.0)
    return AutoPass(vp.name, None, speed, a, after, wp, heading, blur, horizontal_speed_m_s=speed * horizontal)


def passes_line(passes: dict, flavour: str) -> str | None:
    """One line on how a fly-through mission takes its images in AUTO on ``flavour``; None for a hover plan."""
    if not passes:
        return None
    hovered = [f"{n} ({p.hover})" for n, p in passes.items() if p.hover]
    flown = [p for p in passes.values() if not p.hover]
    speed = f" at {max(p.speed_m_s for p in flown):.3f} m/s" if flown else ""
    line = f"fly-through in AUTO on {flavour}: {len(flown)} of {len(passes)} viewpoints passed{speed}"
    return line + (f"; hovered at (as in capture: hover): {', '.join(hovered)}" if hovered else "")
