"""What a loader kept of a file, against the items we built: lines dropped or changed (mission.flight.transfer.readback.compare
with the firmware's rules: params as that firmware reads them, positions to 1e-7 deg and 1 mm), and the clearance of
the straight path through the navigation items it kept (mission/planning/scene.py's certified segment bound)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavshared.frames import geodetic_to_enu
from mavshared.mission_item import (
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    GLOBAL_FRAMES,
    INT_FRAME_OF,
    MISSION_TYPE_MISSION,
    MissionItem,
)
from mission.flight.items.build import MissionSet
from mission.flight.transfer.readback import compare
from mission.planning.pipeline import Plan
from mission.planning.scene import CraneScene, segment_clearance_lower_bound

NAVIGATION = (CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, CMD_NAV_LAND)


@dataclass(frozen=True)
class Kept:
    """One loader's reading of one file."""

    items: list[MissionItem]
    home_lla: tuple[float, float, float]
    dropped_lines: int


def item(seq: int, command: int, frame: int, params, lat: float, lon: float, alt: float, auto: bool) -> MissionItem:
    """A loader's row as the MISSION_ITEM_INT its tool sends (INT frame, deg * 1e7)."""
    int_frame = INT_FRAME_OF.get(frame, frame)
    glob = int_frame in GLOBAL_FRAMES
    if not glob:  # QGC writes NaN for the unused params 5-7 of a position-less item; MISSION_ITEM_INT sends 0
        lat, lon, alt = (0.0 if v != v else v for v in (lat, lon, alt))
    return MissionItem(
        seq=seq,
        frame=int_frame,
        command=command,
        current=0,
        autocontinue=int(auto),
        param1=float(params[0]),
        param2=float(params[1]),
        param3=float(params[2]),
        param4=float(params[3]),
        x=round(lat * 1e7) if glob else round(lat),
        y=round(lon * 1e7) if glob else round(lon),
        z=float(alt),
        mission_type=MISSION_TYPE_MISSION,
    )


def differences(built: MissionSet, kept: Kept, flavour: str) -> list[str]:
    """``compare``'s list: empty when every line was kept unchanged."""
    return compare(built.mission, kept.items, flavour)


def kept_path_enu_m(plan: Plan, kept: Kept) -> np.ndarray:
    """The straight path a vehicle flies through the kept navigation items: home, straight up to the first one's
    altitude, then each navigation item's position (RTL is the autopilot's own return, not a mission line)."""
    s = plan.config.site
    ref = (s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m)
    home_up = kept.home_lla[2] - s.ground_altitude_amsl_m
    e, n, _ = geodetic_to_enu(np.array([kept.home_lla[0], kept.home_lla[1], ref[2]]), *ref)
    home = np.array([e, n, home_up])
    pts = [home]
    for it in kept.items:
        if it.command in NAVIGATION and it.frame in GLOBAL_FRAMES:
            e, n, _ = geodetic_to_enu(np.array([it.x / 1e7, it.y / 1e7, ref[2]]), *ref)
            p = np.array([e, n, home_up + it.z])
            if len(pts) == 1:
                pts.append(np.array([home[0], home[1], p[2]]))
            pts.append(p)
    return np.array(pts)


def kept_path_clearance_m(plan: Plan, kept: Kept) -> float:
    """Certified lower bound of the kept straight path's distance to the crane's steel."""
    path = kept_path_enu_m(plan, kept)
    scene = CraneScene.from_config(plan.config)
    return float(segment_clearance_lower_bound(scene, path[:-1], path[1:], step_m=0.05).min())
