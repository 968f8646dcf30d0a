"""Plan -> MAVLink mission, geofence and rally point (MISSION_ITEM_INT lists) for PX4 or ArduPilot.

Mission (mavlink.io mission protocol, MAV_CMD semantics as PX4 and ArduPilot execute them):
  NAV_TAKEOFF above the take-off point; DO_CHANGE_SPEED to the planned cruise speed; NAV_WAYPOINT at the
  plan's start (ArduCopter's take-off ignores its position, PX4's flies to it); then per viewpoint
  DO_SET_ROI_LOCATION at its vulnerable point (the nose, and a gimbal that supports ROI, turn to it),
  NAV_WAYPOINTs at the interior vertices of the leg's corrected path (points the trajectory passes through, whose
  straight lines are the corridor axes: inside the corridor and collision-free, which is checked again here),
  NAV_WAYPOINT at the viewpoint with the hover time, and IMAGE_START_CAPTURE (one image), which both autopilots
  run when the waypoint and its hover are done (PX4 runs items in order; ArduPilot's AP_Mission starts the DO
  items after a NAV item once that NAV item is complete, AP_Mission::advance_current_nav_cmd). Finally
  DO_SET_ROI_NONE, the way back and NAV_RETURN_TO_LAUNCH (or NAV_LAND). A fly-through plan's viewpoints are passed
  instead (a waypoint without a hold, the capture after it; mission/flight/items/passes.py).

What each autopilot does with it, and so what we send (``flavour``; docs/mission_protocol.md has the tables):
- no NaN in any param (Mission Planner drops a .waypoints line with one): where PX4 reads NaN as "as it is", the
  finite value it flies the same way (``WaypointParams.yaw_unchanged``, ``passing_heading_deg``).
- heading at a viewpoint: the DO_SET_ROI_LOCATION before the leg on both. ArduCopter ignores NAV_WAYPOINT param4
  and does not even store it; with no gimbal that pans, its ROI yaws the vehicle to face the ROI (Copter
  ModeAuto::do_roi -> AutoYaw::set_roi, kept across waypoints, AutoYaw::Mode::ROI). PX4 also gets the heading
  in NAV_WAYPOINT param4 (it flies the waypoint's yaw, MPC_YAW_MODE 0); ArduPilot gets 0 there, what it stores.
- hold: NAV_WAYPOINT param1. ArduCopter keeps whole seconds (cmd.p1, uint16): it gets ceil(hold_s), so it never
  holds shorter than planned; PX4 keeps the float. PX4 also holds VERTEX_HOLD_S_PX4 at each waypoint between
  viewpoints, so that it flies the checked lines from vertex to vertex (``vertex_hold_s``).
- acceptance radius: NAV_WAYPOINT param2 on PX4, PX4_ACCEPTANCE_RADIUS_M (1 m) at every waypoint that ends a
  line, and each viewpoint a second waypoint at the same place with its hold and 0.25 m (mission/flight/items/
  px4_auto.py: PX4 leaves a line it is farther from than the radius); ArduCopter ignores it (WPNAV_RADIUS) and
  gets 0, what it stores, and has one waypoint per viewpoint.
- rally point: MAV_FRAME_GLOBAL_RELATIVE_ALT (3) on both: PX4's RTL takes a safe point only in frames 0 and 3
  ("RTL: unsupported MAV_FRAME" otherwise, navigator rtl.cpp setSafepointAsDestination at 752ecd3d1b);
  ArduPilot's AP_Rally keeps relative altitude as a flag and returns frame 3.
- fence vertices and the rally point carry autocontinue 0: neither autopilot stores it for them (they are not
  mission steps), so what we send is what the read-back returns.
Frames: mission items with a position in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (x, y = deg * 1e7, z = m above home), or
for PX4 with an altitude anchor in MAV_FRAME_GLOBAL_INT (z = the anchor + m above home: ``build_mission``'s
``home_alt_amsl_m``, the vehicle's home altitude or for exports ``px4_anchor_amsl_m``: PX4 moves relative items
with its home in flight); items without one in MAV_FRAME_MISSION (PX4 rejects the whole mission otherwise). Positions are converted from the
plan's ENU (about the crane site) to WGS84 with pymap3d, through ``mavshared.frames``.
Geofence: an inclusion polygon (the convex hull of the flight, grown by ``fence_margin_m``); rally: the take-off
point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import ConvexHull

from mavshared.errors import MissionError
from mavshared.frames import enu_to_geodetic, yaw_enu_to_ned
from mavshared.mission_item import (
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission.flight.items.passes import leg_vertices, mission_passes, pass_params
from mission.flight.items.px4_auto import PX4_ACCEPTANCE_RADIUS_M, PX4_VIEWPOINT_ACCEPTANCE_M, vertex_hold_s
from mission.flight.session.link import FLAVOUR_ARDUPILOT, FLAVOUR_PX4, FLAVOURS, mavlink
from mission.flight.stream.setpoints import takeoff_ground_enu_m
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene, segment_clearance_lower_bound

CMD = mavlink  # MAV_CMD_* constants from pymavlink
#: how close the flight report requires the vehicle to come to a viewpoint (PX4's hold item asks for less)
VIEWPOINT_ACCEPTANCE_M = 0.3
#: a passing waypoint's heading follows the leg arriving unless that leg is shorter than this (``passing_heading_deg``)
HEADING_MIN_LEG_M = 0.5
#: rally points: PX4 RTL takes safe points in frames 0 and 3 only; ArduPilot returns 3 for 3 and 6
RALLY_FRAME = FRAME_GLOBAL_RELATIVE_ALT
#: fence vertices PX4 stores (dataman.h DM_KEY_FENCE_POINTS_MAX, 64); a hull grown into more is replaced by the
#: polygon of this many supporting lines (``fence_polygon_enu_m``)
FENCE_MAX_VERTICES = 64
FENCE_SUPPORT_LINES = 32
#: an AMSL mission (build_mission's home_alt_amsl_m) is flown only while the vehicle's home altitude is within this
#: of the one it was built on: PX4 re-sets its home on the ground when its estimate moves past twice its vertical
#: accuracy (HomePosition::hasMovedFromCurrentHomeLocation); farther, the mission would be flown that much off
AMSL_ANCHOR_DRIFT_MAX_M = 3.0


@dataclass(frozen=True)
class WaypointParams:
    """NAV_WAYPOINT / NAV_TAKEOFF / NAV_LAND params as one autopilot flavour keeps and honours them."""

    flavour: str

    @property
    def ardupilot(self) -> bool:
        return self.flavour == FLAVOUR_ARDUPILOT

    def viewpoint(self, hold_s: float, heading_deg_: float) -> tuple[float, float, float, float]:
        """Hold (s), acceptance radius (m), pass radius, yaw (deg). ArduCopter: whole seconds, rounded up (it
        truncates), and 0 for what it does not store (radius, yaw: WPNAV_RADIUS and the ROI govern there)."""
        if self.ardupilot:
            return (float(math.ceil(hold_s - 1e-9)), 0.0, 0.0, 0.0)
        return (hold_s, PX4_VIEWPOINT_ACCEPTANCE_M, 0.0, heading_deg_)

    def passing(self, heading_deg_: float) -> tuple[float, float, float, float]:
        """A waypoint that ends a line: a short stop there (``vertex_hold_s``), PX4_ACCEPTANCE_RADIUS_M and
        ``heading_deg_`` (``passing_heading_deg``, or a viewpoint's heading at its arrival) on PX4; ArduCopter flies
        through it and stores 0 there. Never NaN: Mission Planner drops a line with one (mission/outputs/files/wpl.py)."""
        if self.ardupilot:
            return (0.0, 0.0, 0.0, 0.0)
        return (vertex_hold_s(self.flavour), PX4_ACCEPTANCE_RADIUS_M, 0.0, heading_deg_)

    def yaw_unchanged(self) -> tuple[float, float, float, float]:
        """NAV_TAKEOFF / NAV_LAND: 0 on both. A multicopter PX4 never flies their yaw (navigator mission.cpp
        set_mission_items: the climb holds the current heading, "ignore yaw" sets NAN after it and for landing items),
        so 0 flies the same as NaN; ArduCopter stores 0 there."""
        return (0.0, 0.0, 0.0, 0.0)


def passing_heading_deg(at_enu_m: np.ndarray, from_enu_m: np.ndarray, to_enu_m: np.ndarray, roi_enu_m) -> float:
    """PX4's param4 for a waypoint flown through, finite and flown as NaN would be. Under a DO_SET_ROI_LOCATION PX4
    replaces the yaw with the bearing to the ROI (navigator mission_base.cpp MissionBase::heading_sp_update), so: the
    bearing from the waypoint to it. Without one NaN means the yaw mode (MPC_YAW_MODE 0, the default: face the
    waypoint flown to), so: the bearing of the leg arriving (``from`` -> ``at``), or of the leg leaving (``at`` ->
    ``to``) when the arriving one is under half a metre long."""
    if roi_enu_m is not None:
        d = np.asarray(roi_enu_m, dtype=float)[:2] - at_enu_m[:2]
    else:
        d = at_enu_m[:2] - from_enu_m[:2]
        if np.hypot(*d) < HEADING_MIN_LEG_M:
            d = to_enu_m[:2] - at_enu_m[:2]
    return heading_deg(float(np.arctan2(d[1], d[0])))


@dataclass(frozen=True)
class MissionSet:
    """The three lists a vehicle stores, plus what the flight report needs to read them."""

    mission: list[MissionItem]
    fence: list[MissionItem]
    rally: list[MissionItem]
    home_lla: tuple[float, float, float]  # latitude deg, longitude deg, altitude AMSL m
    viewpoint_seqs: dict[str, int]  # viewpoint name -> seq of its NAV_WAYPOINT
    capture_seqs: dict[str, int]  # viewpoint name -> seq of its IMAGE_START_CAPTURE
    cruise_speed_m_s: float
    #: mission items in AMSL (MAV_FRAME_GLOBAL_INT): their altitude is this + the height above home (PX4, the
    #: vehicle's HOME_POSITION altitude when it was built); None: relative to home (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    altitude_anchor_amsl_m: float | None = None
    #: (N, 3) site ENU m: the straight lines the navigation items fly (home, the climb over it, the start, every
    #: corrected leg), checked clear of the crane by the safety margin (``check_straight_lines``)
    checked_lines_enu_m: np.ndarray | None = None
    #: fly-through plans: each viewpoint's AUTO pass (mission/flight/items/passes.py), {} in hover
    passes: dict = field(default_factory=dict)


class _Items:
    """Builder that numbers items and converts ENU positions to global ones relative to home."""

    def __init__(self, plan: Plan, home_enu_m: np.ndarray, mission_type: int, anchor_amsl_m: float | None = None):
        self.site = plan.config.site
        self.home_enu = home_enu_m
        self.mission_type = mission_type
        self.anchor_amsl_m = anchor_amsl_m  # items in AMSL, anchored here (MissionSet.altitude_anchor_amsl_m)
        self.items: list[MissionItem] = []

    def lla(self, p_enu: np.ndarray) -> tuple[float, float, float]:
        lat, lon, _ = enu_to_geodetic(
            p_enu, self.site.latitude_deg, self.site.longitude_deg, self.site.ground_altitude_amsl_m
        )
        return float(lat), float(lon), float(p_enu[2] - self.home_enu[2])

    def add(
        self,
        command: int,
        params=(0.0, 0.0, 0.0, 0.0),
        p_enu: np.ndarray | None = None,
        frame: int = FRAME_GLOBAL_RELATIVE_ALT_INT,
    ) -> int:
        if p_enu is None:
            frame, x, y, z = FRAME_MISSION, 0, 0, 0.0
        else:
            lat, lon, rel = self.lla(np.asarray(p_enu, dtype=float))
            x, y, z = round(lat * 1e7), round(lon * 1e7), rel
            if self.anchor_amsl_m is not None and frame == FRAME_GLOBAL_RELATIVE_ALT_INT:
                frame, z = FRAME_GLOBAL_INT, rel + self.anchor_amsl_m
        seq = len(self.items)
        self.items.append(
            MissionItem(
                seq=seq,
                frame=frame,
                command=command,
                current=int(seq == 0),
                autocontinue=1,
                param1=float(params[0]),
                param2=float(params[1]),
                param3=float(params[2]),
                param4=float(params[3]),
                x=x,
                y=y,
                z=float(z),
                mission_type=self.mission_type,
            ).require_finite()
        )
        return seq


def heading_deg(yaw_enu_rad: float) -> float:
    """NAV_WAYPOINT param4: heading in degrees, clockwise from north, in [0, 360)."""
    return float(np.degrees(yaw_enu_to_ned(yaw_enu_rad)) % 360.0)


def check_straight_lines(plan: Plan, points_enu_m: np.ndarray, what: str) -> float:
    """Certified clearance of the straight lines an autopilot flies between ``points``; raises if below margin."""
    scene = CraneScene.from_config(plan.config)
    clear = segment_clearance_lower_bound(scene, points_enu_m[:-1], points_enu_m[1:], step_m=0.05)
    worst = int(np.argmin(clear))
    if clear[worst] < plan.config.planning.safety_margin_m - 1e-6:
        raise MissionError(
            f"{what}: the straight line {worst}->{worst + 1} passes {clear[worst]:.2f} m from the "
            f"crane (margin {plan.config.planning.safety_margin_m} m)"
        )
    return float(clear.min())


def build_mission(
    plan: Plan,
    home_enu_m: np.ndarray | None = None,
    end: str = "rtl",
    fence_margin_m: float = 10.0,
    flavour: str = "px4",
    home_alt_amsl_m: float | None = None,
) -> MissionSet:
    """The mission, fence and rally lists of ``plan`` for ``flavour`` ("px4", "ardupilot" = ArduCopter, or
    "generic", encoded as PX4). ``home_enu_m``: where the vehicle armed (its HOME_POSITION), default the take-off
    point on the ground. Relative altitudes are above that home.

    ``home_alt_amsl_m`` (PX4 only, the vehicle's HOME_POSITION altitude): the mission's positions in AMSL
    (MAV_FRAME_GLOBAL_INT), that altitude + their height above home. PX4 converts a relative item with the home
    it has *now*, and it republishes its home in flight (px4_auto.py): each viewpoint's target altitude jumped with
    it. Exports and a vehicle without a home stay relative: the anchor must be the vehicle's own altitude
    reference, not the plan's ground."""
    if end not in ("rtl", "land"):
        raise MissionError(f"end must be 'rtl' or 'land', got {end!r}")
    if flavour not in FLAVOURS:
        raise MissionError(f"autopilot: {flavour!r} is not one of {', '.join(FLAVOURS)}")
    wp = WaypointParams(flavour)
    start = plan.start_enu_m
    home = takeoff_ground_enu_m(plan) if home_enu_m is None else np.asarray(home_enu_m, dtype=float)
    speed = plan.config.vehicle.max_speed_m_s
    anchor = float(home_alt_amsl_m) if home_alt_amsl_m is not None and flavour == FLAVOUR_PX4 else None
    m = _Items(plan, home, MISSION_TYPE_MISSION, anchor_amsl_m=anchor)
    # both climb where they armed (home, up to max_home_offset_m from the take-off point). PX4 then flies to the
    # take-off item's position (its climb is a work item, after which the item is flown as a waypoint: navigator
    # mission_base.cpp) at the cruise speed it has then: so its DO_CHANGE_SPEED comes first (PX4's feasibility
    # check allows it before the take-off; after it, the real PX4 flew the 16.8 m from its home to the start at
    # up to 3.9 m/s on a 3 m/s mission). ArduCopter's take-off is vertical only (ModeAuto::takeoff_start)
    # and it goes on to the next navigation item, so the start is a waypoint of its own (the real one cut from its
    # take-off straight to L1, through the crane, without it), flown after its DO_CHANGE_SPEED (it runs
    # a DO item once the navigation item before it is done). Both fly the lines checked below; the items do not
    # depend on where home is horizontally (a mission uploaded before the vehicle had its home stays valid)
    change_speed = (CMD.MAV_CMD_DO_CHANGE_SPEED, (1.0, speed, -1.0, 0.0))  # 1 = ground speed, -1 = throttle as is
    if flavour == FLAVOUR_ARDUPILOT:
        m.add(CMD.MAV_CMD_NAV_TAKEOFF, wp.yaw_unchanged(), start)
        m.add(*change_speed)
    else:
        m.add(*change_speed)
        m.add(CMD.MAV_CMD_NAV_TAKEOFF, wp.yaw_unchanged(), start)
    first_leg = plan.corrected_legs[0] if plan.corrected_legs else [start, start]
    m.add(CMD.MAV_CMD_NAV_WAYPOINT, wp.passing(passing_heading_deg(start, start, first_leg[1], None)), start)
    flown = [home, np.array([home[0], home[1], start[2]]), start]
    viewpoint_seqs, capture_seqs = {}, {}
    passes = mission_passes(plan, flavour)
    for k, corrected in enumerate(plan.corrected_legs):
        vp = plan.viewpoints[k] if k < len(plan.viewpoints) else None
        roi = vp.target_enu_m if vp is not None else None
        before = passes.get(plan.viewpoints[k - 1].name) if k > 0 else None
        if before is not None and before.brake_enu_m is not None:  # ArduCopter: past the last pass, then its ROI
            m.add(CMD.MAV_CMD_NAV_WAYPOINT, wp.passing(0.0), before.brake_enu_m)
            flown.append(before.brake_enu_m)
        if vp is not None:
            m.add(CMD.MAV_CMD_DO_SET_ROI_LOCATION, (0.0, 0.0, 0.0, 0.0), vp.target_enu_m)
        else:
            m.add(CMD.MAV_CMD_DO_SET_ROI_NONE)
        pas = passes.get(vp.name) if vp is not None else None
        vertices, slow_after = leg_vertices(corrected, pas)
        nxt = [*vertices[1:], corrected[-1]]
        for j, p in enumerate(vertices):
            m.add(CMD.MAV_CMD_NAV_WAYPOINT, wp.passing(passing_heading_deg(p, flown[-1], nxt[j], roi)), p)
            flown.append(p)
            if j == slow_after and pas is not None:  # PX4's approach point: its heading held, not the ROI's
                m.add(CMD.MAV_CMD_DO_SET_ROI_NONE)
                m.add(CMD.MAV_CMD_DO_CHANGE_SPEED, (1.0, pas.horizontal_speed_m_s, -1.0, 0.0))
        if pas is not None and pas.hover is None and vp is not None and pas.waypoint_enu_m is not None:
            viewpoint_seqs[vp.name] = m.add(CMD.MAV_CMD_NAV_WAYPOINT, pass_params(flavour, pas), pas.waypoint_enu_m)
            capture_seqs[vp.name] = m.add(CMD.MAV_CMD_IMAGE_START_CAPTURE, (0.0, 0.0, 1.0, float(k + 1)))
            if slow_after is not None:  # PX4: back to the cruise speed
                m.add(*change_speed)
        elif vp is not None:
            if not wp.ardupilot:  # PX4: the line ends here like any vertex; the hold follows on the point itself
                m.add(CMD.MAV_CMD_NAV_WAYPOINT, wp.passing(heading_deg(vp.yaw_enu_rad)), vp.position_enu_m)
            viewpoint_seqs[vp.name] = m.add(
                CMD.MAV_CMD_NAV_WAYPOINT,
                wp.viewpoint(plan.config.planning.hold_s, heading_deg(vp.yaw_enu_rad)),
                vp.position_enu_m,
            )
            # param1 target camera id (0 = all), param2 interval 0, param3 one image, param4 sequence number
            capture_seqs[vp.name] = m.add(CMD.MAV_CMD_IMAGE_START_CAPTURE, (0.0, 0.0, 1.0, float(k + 1)))
        else:
            end_heading = passing_heading_deg(corrected[-1], flown[-1], corrected[-1], None)
            m.add(CMD.MAV_CMD_NAV_WAYPOINT, wp.passing(end_heading), corrected[-1])
        flown.append(corrected[-1])
    if end == "rtl":
        m.add(CMD.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    else:
        m.add(CMD.MAV_CMD_NAV_LAND, wp.yaw_unchanged(), np.array([start[0], start[1], home[2]]))
    checked_lines = np.array(flown)
    check_straight_lines(plan, checked_lines, "mission")
    lat, lon, _ = m.lla(home)
    home_lla = (lat, lon, plan.config.site.ground_altitude_amsl_m + float(home[2]))
    return MissionSet(
        mission=m.items,
        fence=build_fence(plan, home, fence_margin_m),
        rally=build_rally(plan, home),
        home_lla=home_lla,
        viewpoint_seqs=viewpoint_seqs,
        capture_seqs=capture_seqs,
        cruise_speed_m_s=speed,
        altitude_anchor_amsl_m=anchor,
        checked_lines_enu_m=checked_lines,
        passes=passes,
    )


def amsl_anchor_of(items: list[MissionItem], relative: list[MissionItem]) -> float | None:
    """The AMSL anchor a vehicle's mission ``items`` was built with (``build_mission``'s ``home_alt_amsl_m``), read
    off them against the same plan's ``relative`` build: the median of (item altitude - its height above home) over
    the AMSL items that the relative build has at the same seq; None if there are none (a relative mission). The
    full comparison then checks every item against the mission rebuilt on this anchor."""
    offsets = [
        b.z - r.z
        for b, r in zip(items, relative)
        if b.frame == FRAME_GLOBAL_INT and r.frame == FRAME_GLOBAL_RELATIVE_ALT_INT and b.command == r.command
    ]
    return float(np.median(offsets)) if offsets else None


def fence_polygon_enu_m(plan: Plan, margin_m: float, home_enu_m: np.ndarray | None = None) -> np.ndarray:
    """Counter-clockwise (K, 2) east/north vertices: hull of the trajectory and the crane, grown by ``margin_m``.

    The growth is the Minkowski sum with a regular octagon that circumscribes the margin circle (radius
    margin / cos 22.5 deg), so every point of the inner hull is at least ``margin_m`` inside the fence.
    """
    t = np.linspace(0.0, plan.after.duration_s, 2000)
    lo, hi = CraneScene.from_config(plan.config).bounds_enu_m()
    crane = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
    pts = [plan.after.evaluate(t)[:, :2], plan.start_enu_m[None, :2], crane]
    # a home within a metre of the take-off point adds nothing but a near-duplicate hull vertex
    if home_enu_m is not None and np.linalg.norm(np.asarray(home_enu_m)[:2] - plan.start_enu_m[:2]) > 1.0:
        pts.append(np.asarray(home_enu_m, dtype=float)[None, :2])
    points_en_m = np.vstack(pts)
    hull = points_en_m[ConvexHull(points_en_m).vertices]
    ring = np.radians(np.arange(0.0, 360.0, 45.0))
    octagon = margin_m / np.cos(np.radians(22.5)) * np.stack([np.cos(ring), np.sin(ring)], axis=1)
    grown = (hull[:, None, :] + octagon[None]).reshape(-1, 2)
    fence = grown[ConvexHull(grown).vertices]  # scipy returns 2-D hull vertices counter-clockwise
    if len(fence) <= FENCE_MAX_VERTICES:
        return fence
    # too many for PX4: the polygon of FENCE_SUPPORT_LINES lines each ``margin_m`` out from a supporting line of the
    # hull, so every point of the hull is at least ``margin_m`` from each of them, and so inside by that much
    angle = np.radians(np.arange(FENCE_SUPPORT_LINES) * 360.0 / FENCE_SUPPORT_LINES)
    u = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    h = (hull @ u.T).max(axis=0) + margin_m
    nxt = np.roll(np.arange(FENCE_SUPPORT_LINES), -1)
    corners: np.ndarray = np.linalg.solve(np.stack([u, u[nxt]], axis=1), np.stack([h, h[nxt]], axis=1)[..., None])
    return corners[..., 0]  # counter-clockwise: the lines' normals turn that way


def build_fence(plan: Plan, home_enu_m: np.ndarray, margin_m: float) -> list[MissionItem]:
    """Inclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1 = vertex count), MAV_FRAME_GLOBAL_INT,
    autocontinue 0 (neither autopilot stores it for fence points)."""
    poly = fence_polygon_enu_m(plan, margin_m, home_enu_m)  # the vehicle must arm inside its own fence
    f = _Items(plan, home_enu_m, MISSION_TYPE_FENCE)
    for e, n in poly:
        f.add(
            CMD.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            (float(len(poly)), 0.0, 0.0, 0.0),
            np.array([e, n, home_enu_m[2]]),
            frame=FRAME_GLOBAL_INT,
        )
    return [replace(it, z=0.0, current=0, autocontinue=0) for it in f.items]


def build_rally(plan: Plan, home_enu_m: np.ndarray) -> list[MissionItem]:
    """One rally point above the take-off point at the take-off altitude (MAV_CMD_NAV_RALLY_POINT) in RALLY_FRAME
    (altitude above home), autocontinue 0 (ArduPilot does not store it for rally points)."""
    r = _Items(plan, home_enu_m, MISSION_TYPE_RALLY)
    r.add(CMD.MAV_CMD_NAV_RALLY_POINT, (0.0, 0.0, 0.0, 0.0), plan.start_enu_m, frame=RALLY_FRAME)
    return [replace(it, current=0, autocontinue=0) for it in r.items]
