"""Plan -> the waypoints of one DJI wayline: what each placemark of template.kml and waylines.wpml carries.

The wayline is the straight lines ``build_mission`` flies and checks: the plan's start (above the take-off point at
the take-off altitude), per leg the interior vertices of the corrected path and the viewpoint, back to the start.
Every waypoint is flown to in a straight line and stopped at (``toPointAndStopWithDiscontinuityCurvature``), so the
checked polyline is the flown one. At a viewpoint: the heading that faces its vulnerable point (the waypoint's own
``smoothTransition`` heading, reached on arrival), then a gimbal pitch that aims at it, a hover for the plan's hold
and one photo whose file suffix is the point's name. Heights relative to the take-off point on the ground, or WGS84
ellipsoidal (AMSL through EGM96, ``mission.geoid``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from mavshared.errors import MissionError
from mavshared.frames import enu_to_geodetic
from mission.flight.items.build import check_straight_lines, heading_deg
from mission.flight.stream.setpoints import takeoff_ground_enu_m
from mission.geoid import amsl_to_ellipsoidal_m
from mission.outputs.dji_wpml.products import Drone, Payload
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene

HEIGHT_MODES = ("relative", "wgs84")
#: WPML's globalTransitionalSpeed range is [0, 15] m/s (waylines.wpml, Mission Information)
TRANSITIONAL_SPEED_MAX_M_S = 15.0
#: WPML's takeOffSecurityHeight range with a remote controller, m above the take-off point (Mission Information)
TAKEOFF_SECURITY_HEIGHT_M = (1.2, 1500.0)
#: characters a fileSuffix may hold here: it becomes part of the photo's file name on the aircraft's card
SUFFIX_RE = re.compile(r"^[A-Za-z0-9_.-]{1,32}$")
END_ACTIONS = {"land": "autoLand", "rtl": "goHome"}  # wpml:finishAction per `mission export --end`


@dataclass(frozen=True)
class Shot:
    """What a viewpoint waypoint does on arrival (one action group, in this order)."""

    name: str  # the vulnerable point: the takePhoto file suffix
    gimbal_pitch_deg: float  # gimbalRotate, negative down
    hold_s: float  # hover (omitted when 0: WPML's hoverTime must be > 0)


@dataclass(frozen=True)
class WaylinePoint:
    """One placemark: its place (ENU and WGS84) and its height in each reference WPML uses."""

    position_enu_m: np.ndarray
    lat_deg: float
    lon_deg: float
    relative_height_m: float  # above the take-off point on the ground
    amsl_m: float
    ellipsoid_height_m: float
    speed_m_s: float  # to the next waypoint
    heading_deg: float  # wpml:waypointHeadingAngle, [-180, 180], 0 = north, clockwise
    shot: Shot | None


@dataclass(frozen=True)
class Wayline:
    """The whole mission as WPML's missionConfig and one Folder hold it."""

    name: str
    drone: Drone
    payload: Payload
    height_mode: str  # "relative" or "wgs84"
    points: list[WaylinePoint]
    takeoff_lat_deg: float
    takeoff_lon_deg: float
    takeoff_ellipsoid_height_m: float
    takeoff_security_height_m: float
    transitional_speed_m_s: float
    rth_height_m: float  # wpml:globalRTHHeight, above the take-off point
    finish_action: str
    clearance_m: float  # certified clearance of the straight lines, take-off to landing

    def execute_height_m(self, p: WaylinePoint) -> float:
        """wpml:executeHeight: relativeToStartPoint, or WGS84 ellipsoidal."""
        return p.relative_height_m if self.height_mode == "relative" else p.ellipsoid_height_m

    def template_height_m(self, p: WaylinePoint) -> float:
        """template.kml wpml:height: relative to the take-off point, or EGM96 (AMSL)."""
        return p.relative_height_m if self.height_mode == "relative" else p.amsl_m


def signed_heading_deg(yaw_enu_rad: float) -> float:
    """ENU yaw -> compass heading in [-180, 180) as WPML's waypointHeadingAngle takes it."""
    h = heading_deg(yaw_enu_rad)
    return h - 360.0 if h >= 180.0 else h


def _check_viewpoints(plan: Plan, payload: Payload) -> None:
    lo, hi = payload.pitch_range_deg
    for vp in plan.viewpoints:
        pitch = math.degrees(vp.gimbal_pitch_rad)
        if not lo <= pitch <= hi:
            raise MissionError(
                f"viewpoint {vp.name}: gimbal pitch {pitch:+.1f} deg to its vulnerable point is outside the "
                f"{payload.label}'s [{lo:g}, {hi:g}] deg"
            )
        if not SUFFIX_RE.match(vp.name):
            raise MissionError(
                f"viewpoint {vp.name!r}: not usable as a photo file suffix (letters, digits, '_', '-', '.'; 1-32)"
            )


def build_wayline(
    plan: Plan, drone: Drone, payload: Payload, height_mode: str = "relative", end: str = "land"
) -> Wayline:
    """The wayline of ``plan`` for ``drone`` with ``payload``; a ``MissionError`` naming the cause when the plan
    cannot be flown as WPML says (gimbal range, speed, heights, a straight line too close to the crane)."""
    if height_mode not in HEIGHT_MODES:
        raise MissionError(f"--height-mode: {height_mode!r} is not one of {', '.join(HEIGHT_MODES)}", exit_code=2)
    if end not in END_ACTIONS:
        raise MissionError(f"--end: {end!r} is not one of {', '.join(END_ACTIONS)}", exit_code=2)
    if payload not in drone.payloads:
        raise MissionError(f"--payload: {payload.name} does not fit the {drone.label}", exit_code=2)
    _check_viewpoints(plan, payload)
    cfg = plan.config
    speed = float(cfg.vehicle.max_speed_m_s)
    if not 0.0 < speed <= drone.max_speed_m_s:
        raise MissionError(
            f"vehicle.max_speed_m_s: {speed:g} m/s is outside the {drone.label}'s (0, {drone.max_speed_m_s:g}] m/s"
        )
    security = float(cfg.route.takeoff_altitude_m)
    if not TAKEOFF_SECURITY_HEIGHT_M[0] <= security <= TAKEOFF_SECURITY_HEIGHT_M[1]:
        raise MissionError(
            f"route.takeoff_altitude_m: {security:g} m is outside WPML's take-off security height "
            f"[{TAKEOFF_SECURITY_HEIGHT_M[0]:g}, {TAKEOFF_SECURITY_HEIGHT_M[1]:g}] m"
        )

    home = takeoff_ground_enu_m(plan)
    positions: list[np.ndarray] = [plan.start_enu_m]
    headings: list[float] = []
    shots: list[Shot | None] = [None]
    for k, corrected in enumerate(plan.corrected_legs):
        vp = plan.viewpoints[k] if k < len(plan.viewpoints) else None
        leg_heading = signed_heading_deg((vp or plan.viewpoints[-1]).yaw_enu_rad)
        if k == 0:
            headings.append(leg_heading)  # the start already turns to the first viewpoint
        for p in corrected[1:-1]:
            positions.append(p)
            headings.append(leg_heading)
            shots.append(None)
        positions.append(corrected[-1])
        headings.append(leg_heading)
        shots.append(
            Shot(vp.name, math.degrees(vp.gimbal_pitch_rad), float(cfg.planning.hold_s)) if vp is not None else None
        )
    enu = np.array(positions)
    # the climb above the take-off point, the wayline, the landing below its last waypoint (the start)
    clearance = check_straight_lines(plan, np.vstack([home, enu, home]), "kmz")

    site = cfg.site
    lla = enu_to_geodetic(enu, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m)
    amsl = site.ground_altitude_amsl_m + enu[:, 2]  # the mission items' convention (export.plan_lla)
    ellipsoid = amsl_to_ellipsoidal_m(lla[:, 0], lla[:, 1], amsl)
    home_lla = enu_to_geodetic(home, site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m)
    home_h = float(amsl_to_ellipsoidal_m(home_lla[0], home_lla[1], site.ground_altitude_amsl_m + home[2]))
    points = [
        WaylinePoint(
            position_enu_m=enu[i],
            lat_deg=float(lla[i, 0]),
            lon_deg=float(lla[i, 1]),
            relative_height_m=float(enu[i, 2] - home[2]),
            amsl_m=float(amsl[i]),
            ellipsoid_height_m=float(ellipsoid[i]),
            speed_m_s=speed,
            heading_deg=float(headings[i]),
            shot=shots[i],
        )
        for i in range(len(enu))
    ]
    if min(p.relative_height_m for p in points) <= 0.0:
        raise MissionError("kmz: a waypoint at or below the take-off point's ground: not flyable as a wayline")
    top = float(CraneScene.from_config(cfg).bounds_enu_m()[1][2] - home[2])
    return Wayline(
        name=cfg.name,
        drone=drone,
        payload=payload,
        height_mode=height_mode,
        points=points,
        takeoff_lat_deg=float(home_lla[0]),
        takeoff_lon_deg=float(home_lla[1]),
        takeoff_ellipsoid_height_m=home_h,
        takeoff_security_height_m=security,
        transitional_speed_m_s=min(speed, TRANSITIONAL_SPEED_MAX_M_S),
        rth_height_m=float(math.ceil(top + cfg.planning.safety_margin_m)),
        finish_action=END_ACTIONS[end],
        clearance_m=clearance,
    )
