"""Geofence geometry as an autopilot holds it: the zones of a MISSION_TYPE_FENCE list, in metres north/east of a
geodetic origin, and whether points lie inside them.

The items are the MAVLink fence commands (mavlink.io/en/services/mission.html#geofence): polygon vertices
(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION, 5001 / 5002, param1 = the polygon's vertex count, the
vertices consecutive) and circles (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION / _EXCLUSION, 5003 / 5004, param1 = radius m),
positions as lat/lon x 1e7. A point is allowed when it is inside every inclusion zone and outside every exclusion
zone: ArduPilot's AC_PolyFence_loader::breached() (inside all inclusions); PX4's Geofence::checkPolygons() accepts
inside any inclusion, a superset, so "inside all" is never looser than either autopilot.

Both sides use this module: the built-in SITL's fence failsafe (sitl/autopilot/fence_failsafe.py) and the product's refusal to
stream a setpoint outside the fence it uploaded (mission/flight/items/fence.py). Zones are drawn in the local tangent
plane at the origin (pymap3d), the frame of MAVLink's local NED.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Protocol

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

from mavshared.geometry import point_to_polyline_distance

# a fence position may be given in any global frame (GLOBAL_FRAMES: 0, 3, 5, 6, 10, 11): fences are horizontal
from mavshared.mission_item import (
    CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    CMD_NAV_FENCE_CIRCLE_INCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_FENCE_RETURN_POINT,
    GLOBAL_FRAMES,
)


class FenceError(ValueError):
    """A fence list that does not describe zones (a broken polygon, a local frame, a radius <= 0)."""


class FenceItem(Protocol):
    """What a fence item needs to be read as a zone: the MISSION_ITEM_INT fields (``MissionItem`` has them)."""

    @property
    def command(self) -> int: ...
    @property
    def frame(self) -> int: ...
    @property
    def param1(self) -> float: ...
    @property
    def x(self) -> int: ...
    @property
    def y(self) -> int: ...


def lat_lon_to_ne_m(lat_deg: ArrayLike, lon_deg: ArrayLike, lat0_deg: float, lon0_deg: float) -> NDArray[np.float64]:
    """(..., 2) north, east metres of WGS84 positions (on the ellipsoid) from the origin (lat0, lon0), in its local
    tangent plane (pymap3d.geodetic2ned)."""
    n, e, _ = pymap3d.geodetic2ned(
        np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float), 0.0, lat0_deg, lon0_deg, 0.0
    )
    return np.stack([np.asarray(n, dtype=float), np.asarray(e, dtype=float)], axis=-1)


def points_in_polygon(points_ne_m: ArrayLike, vertices_ne_m: ArrayLike) -> NDArray[np.bool_]:
    """(N,) bool: each point strictly inside the simple polygon (K, 2), by the crossing number (a ray to +east),
    vectorised over points x edges."""
    p = np.atleast_2d(np.asarray(points_ne_m, dtype=float))
    a = np.asarray(vertices_ne_m, dtype=float)
    b = np.roll(a, -1, axis=0)
    pn, pe = p[:, None, 0], p[:, None, 1]
    straddles = (a[None, :, 0] > pn) != (b[None, :, 0] > pn)
    with np.errstate(divide="ignore", invalid="ignore"):
        e_cross = a[None, :, 1] + (pn - a[None, :, 0]) * (b[None, :, 1] - a[None, :, 1]) / (
            b[None, :, 0] - a[None, :, 0]
        )
    inside: NDArray[np.bool_] = (np.count_nonzero(straddles & (pe < e_cross), axis=1) % 2) == 1
    return inside


@dataclasses.dataclass(frozen=True)
class Zone:
    """One fence zone: a polygon (``vertices_ne_m`` (K, 2)) or a circle (``centre_ne_m``, ``radius_m``)."""

    inclusion: bool
    vertices_ne_m: NDArray[np.float64] | None = None
    centre_ne_m: NDArray[np.float64] | None = None
    radius_m: float = 0.0

    def inside(self, points_ne_m: ArrayLike) -> NDArray[np.bool_]:
        p = np.atleast_2d(np.asarray(points_ne_m, dtype=float))
        if self.vertices_ne_m is not None:
            return points_in_polygon(p, self.vertices_ne_m)
        inside: NDArray[np.bool_] = np.linalg.norm(p - self._centre(), axis=1) < self.radius_m
        return inside

    def distance_to_edge_m(self, points_ne_m: ArrayLike) -> NDArray[np.float64]:
        p = np.atleast_2d(np.asarray(points_ne_m, dtype=float))
        if self.vertices_ne_m is not None:
            closed = np.vstack([self.vertices_ne_m, self.vertices_ne_m[:1]])  # the polygon's edges as a polyline
            return point_to_polyline_distance(p, closed)
        distance: NDArray[np.float64] = np.abs(np.linalg.norm(p - self._centre(), axis=1) - self.radius_m)
        return distance

    def _centre(self) -> NDArray[np.float64]:
        if self.centre_ne_m is None:
            raise FenceError(f"a {self.kind} needs its centre")
        return self.centre_ne_m

    @property
    def kind(self) -> str:
        return ("inclusion " if self.inclusion else "exclusion ") + (
            "polygon" if self.vertices_ne_m is not None else "circle"
        )


@dataclasses.dataclass(frozen=True)
class Fence:
    """The zones of a fence list, north/east metres of ``origin_lat_lon_deg``."""

    zones: tuple[Zone, ...]
    origin_lat_lon_deg: tuple[float, float]

    @property
    def empty(self) -> bool:
        return not self.zones

    def allowed(self, points_ne_m: ArrayLike) -> NDArray[np.bool_]:
        """(N,) bool: inside every inclusion zone and outside every exclusion zone (no zones: all allowed)."""
        p = np.atleast_2d(np.asarray(points_ne_m, dtype=float))
        ok = np.ones(len(p), dtype=bool)
        for z in self.zones:
            inside = z.inside(p)
            ok &= inside if z.inclusion else ~inside
        return ok

    def margin_m(self, points_ne_m: ArrayLike) -> NDArray[np.float64]:
        """(N,) signed distance to the nearest zone boundary: positive when allowed, negative when not."""
        p = np.atleast_2d(np.asarray(points_ne_m, dtype=float))
        if not self.zones:
            return np.full(len(p), np.inf)
        d = np.min([z.distance_to_edge_m(p) for z in self.zones], axis=0)
        signed: NDArray[np.float64] = np.where(self.allowed(p), d, -d)
        return signed


def fence_from_items(items: Iterable[FenceItem], origin_lat_lon_deg: tuple[float, float]) -> Fence:
    """The zones of fence items in seq order (objects with command, frame, param1, x, y as in MISSION_ITEM_INT).
    Return points (5000) are not zones and are skipped. Raises FenceError naming the item."""
    item_list = list(items)
    lat0, lon0 = origin_lat_lon_deg
    zones: list[Zone] = []
    i = 0
    while i < len(item_list):
        it = item_list[i]
        where = f"fence item {i}"
        if it.command == CMD_NAV_FENCE_RETURN_POINT:
            i += 1
            continue
        if it.command not in (
            CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
            CMD_NAV_FENCE_CIRCLE_INCLUSION,
            CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        ):
            raise FenceError(f"{where}: command {it.command} is not a fence command")
        if it.frame not in GLOBAL_FRAMES:
            raise FenceError(f"{where}: frame {it.frame} is not a global frame")
        if it.command in (CMD_NAV_FENCE_CIRCLE_INCLUSION, CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            if not it.param1 > 0:
                raise FenceError(f"{where}: circle radius {it.param1:g} m is not > 0")
            zones.append(
                Zone(
                    it.command == CMD_NAV_FENCE_CIRCLE_INCLUSION,
                    centre_ne_m=lat_lon_to_ne_m(it.x * 1e-7, it.y * 1e-7, lat0, lon0),
                    radius_m=float(it.param1),
                )
            )
            i += 1
            continue
        count = int(it.param1)
        group = item_list[i : i + count]
        if count < 3 or len(group) < count or any(g.command != it.command or int(g.param1) != count for g in group):
            raise FenceError(
                f"{where}: a polygon of {it.param1:g} vertices needs at least 3, each of them a "
                "consecutive item of the same command with that count"
            )
        vertices = lat_lon_to_ne_m([g.x * 1e-7 for g in group], [g.y * 1e-7 for g in group], lat0, lon0)
        zones.append(Zone(it.command == CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, vertices_ne_m=vertices))
        i += count
    return Fence(tuple(zones), (float(lat0), float(lon0)))
