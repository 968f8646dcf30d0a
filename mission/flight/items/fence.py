"""The fence on the vehicle, and the product's rule that no setpoint outside it is ever streamed.

A setpoint outside the vehicle's fence hands the vehicle to the autopilot's fence failsafe (PX4 ``GF_ACTION``,
ArduPilot ``FENCE_ACTION``) in the middle of an inspection beside steel. So before an offboard/GUIDED flight the
product reads the fence the vehicle holds (the one ``mission upload`` put there and verified), refuses the flight if
any planned setpoint is outside it (before arming where the autopilot allows), and checks every setpoint again as it
is sent: one outside stops the stream and holds the vehicle.

Frames: the fence's zones are metres north/east of the vehicle's home (WGS84 lat/lon of HOME_POSITION); setpoints
are MAVLink local NED, and home's local NED position links the two (NE of home = setpoint NE - home NE).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mavshared.fence import Fence, FenceError, fence_from_items
from mission.flight.report.flightlog import FlightLog


class FenceRefused(MissionError):
    """A setpoint outside the vehicle's fence: not sent."""


@dataclasses.dataclass(frozen=True)
class FenceGuard:
    """The vehicle's fence in its local NED frame: which setpoints it allows."""

    fence: Fence  # zones in metres north/east of home
    home_local_ned_m: np.ndarray

    def _ne_of_home(self, pos_ned_m: np.ndarray) -> np.ndarray:
        return np.atleast_2d(np.asarray(pos_ned_m, dtype=float))[:, :2] - self.home_local_ned_m[:2]

    def allows(self, pos_ned_m: np.ndarray) -> bool:
        """One setpoint (3,) inside the fence (called for every setpoint sent: one small polygon test)."""
        return bool(self.fence.allowed(self._ne_of_home(pos_ned_m))[0])

    def margins_m(self, pos_ned_m: np.ndarray) -> np.ndarray:
        """(N,) signed distance of each position to the fence's nearest boundary: negative outside."""
        return self.fence.margin_m(self._ne_of_home(pos_ned_m))

    def describe(self) -> str:
        kinds = [z.kind for z in self.fence.zones]
        return ", ".join(f"{kinds.count(k)} {k}{'s' if kinds.count(k) > 1 else ''}" for k in dict.fromkeys(kinds))


def read_vehicle_fence_items(link: Any) -> list:
    """The fence items the vehicle holds (MISSION_TYPE_FENCE download; mavlink.io mission protocol)."""
    from mavshared.mission_item import MISSION_TYPE_FENCE
    from mission.flight.transfer.download import download

    return download(link, MISSION_TYPE_FENCE)


def guard_from_items(items: list, home: dict) -> FenceGuard | None:
    """The guard of the vehicle's fence items about ``home`` (read_home's dict: lat_deg, lon_deg, local_ned_m);
    None when the vehicle holds no zone. A fence list that is not zones raises a one-line MissionError."""
    try:
        fence = fence_from_items(items, (float(home["lat_deg"]), float(home["lon_deg"])))
    except FenceError as exc:
        raise MissionError(f"the vehicle's fence: {exc}") from None
    if fence.empty:
        return None
    return FenceGuard(fence, np.asarray(home["local_ned_m"], dtype=float))


def check_setpoints_inside(guard: FenceGuard, t_s: np.ndarray, pos_ned_m: np.ndarray, what: str) -> float:
    """The smallest margin (m) of the planned setpoints inside the fence; raises FenceRefused naming the first one
    outside (its time, how far out) so that nothing is flown."""
    margins = guard.margins_m(pos_ned_m)
    if margins.size and margins.min() < 0.0:
        k = int(np.flatnonzero(margins < 0.0)[0])
        raise FenceRefused(
            f"{what} leaves the vehicle's fence ({guard.describe()}): at t = {t_s[k]:.1f} s it is "
            f"{-margins[k]:.1f} m outside (worst {-margins.min():.1f} m); not flown. Upload this "
            "plan's fence first (mission upload PLAN --connect URL)"
        )
    return float(margins.min()) if margins.size else float("inf")


def vehicle_fence_items(link: Any, status) -> list | None:
    """The fence the vehicle holds (read before the session starts: the download owns the link meanwhile), or None
    if it cannot be read (said so: setpoints then go unchecked against it)."""
    try:
        return read_vehicle_fence_items(link)
    except MissionError as exc:
        status(f"the vehicle's fence could not be read ({exc}): setpoints are not checked against it")
        return None


def arm_fence_guard(
    s: Any, fence_items: list | None, home: dict, t_s: np.ndarray, local: dict, status, log: FlightLog
) -> dict:
    """The guard of the vehicle's fence on the session ``s`` (every setpoint sent is checked) after the whole planned
    inspection is checked inside it (FenceRefused: not flown). Returns the flight JSON's ``fence`` entry."""
    if fence_items is None:
        return {"read": False}
    guard = guard_from_items(fence_items, home)
    if guard is None:
        status("the vehicle holds no fence: none checked (mission upload puts the plan's there)")
        return {"read": True, "zones": 0}
    margin = check_setpoints_inside(guard, t_s, local["pos_ned_m"], "the trajectory")
    s.fence_guard = guard
    status(
        f"the vehicle's fence ({guard.describe()}): the trajectory stays {margin:.1f} m inside it; every setpoint "
        "is checked before it is sent"
    )
    info = {
        "read": True,
        "zones": len(guard.fence.zones),
        "kinds": guard.describe(),
        "trajectory_min_margin_m": round(margin, 2),
    }
    log.record("meta", s.now(), fence=info)
    return info
