"""Fence geometry (mavshared/fence.py) and the product's guard (mission/flight/items/fence.py): zones parsed from the MAVLink
fence items we build, points inside / outside, the WGS84 tangent-plane conversion, and the refusal of a trajectory
that leaves the fence. Flights against a fence on the SITLs and the real autopilots: tests/test_fence_flight.py."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from mavshared.fence import FenceError, fence_from_items, lat_lon_to_ne_m, points_in_polygon
from mavshared.frames import enu_to_geodetic
from mission.config import load_config
from mission.flight.items.build import build_mission, fence_polygon_enu_m
from mission.flight.items.fence import FenceRefused, check_setpoints_inside, guard_from_items
from mission.flight.stream.setpoints import sample_setpoints
from mission.planning.pipeline import plan_mission

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plan():
    return plan_mission(load_config(REPO / "configs" / "portal_crane.yaml"))


def test_points_in_polygon_square_and_concave():
    square = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0]])
    pts = np.array([[5, 5], [-1, 5], [11, 5], [5, -0.01], [9.99, 9.99], [5, 10.01]])
    assert points_in_polygon(pts, square).tolist() == [True, False, False, False, True, False]
    # an L shape: the notch (7, 7) is outside although inside the bounding box and the convex hull
    ell = np.array([[0, 0], [0, 10], [5, 10], [5, 5], [10, 5], [10, 0]], dtype=float)
    assert points_in_polygon(np.array([[2, 8], [7, 2], [7, 7]]), ell).tolist() == [True, True, False]


def test_fence_frame_is_the_plans_enu_frame():
    """Fence zones are north/east of their origin: ENU points about the same origin, through WGS84 lat/lon, come back
    as the same north/east metres (to a millimetre, 500 m out)."""
    lat0, lon0 = 31.2304, 121.4737
    e_n_u = np.array([[300.0, -200.0, 0.0], [-50.0, 420.0, 0.0]])
    lla = enu_to_geodetic(e_n_u, lat0, lon0, 0.0)
    ne = lat_lon_to_ne_m(lla[:, 0], lla[:, 1], lat0, lon0)
    assert np.abs(ne - e_n_u[:, [1, 0]]).max() < 1e-3


def test_built_fence_parses_to_its_polygon_and_holds_the_trajectory(plan):
    """The inclusion polygon we upload (build_fence) comes back, through lat/lon x 1e7, as the ENU polygon it was
    built from (to a centimetre), and every planned setpoint is at least the fence margin inside it."""
    ms = build_mission(plan)
    site = plan.config.site
    fence = fence_from_items(ms.fence, (site.latitude_deg, site.longitude_deg))
    assert len(fence.zones) == 1 and fence.zones[0].inclusion and fence.zones[0].kind == "inclusion polygon"
    poly_en = fence_polygon_enu_m(plan, 10.0, plan.start_enu_m)
    assert np.abs(fence.zones[0].vertices_ne_m - poly_en[:, [1, 0]]).max() < 0.02
    margin = fence.margin_m(sample_setpoints(plan, 50.0).pos_enu_m[:, [1, 0]])
    assert margin.min() >= 10.0 - 0.05, margin.min()
    # 1 m beyond a vertex, straight out from the polygon's centre: outside
    v = fence.zones[0].vertices_ne_m[0]
    out = v + (v - fence.zones[0].vertices_ne_m.mean(axis=0)) / np.linalg.norm(
        v - fence.zones[0].vertices_ne_m.mean(axis=0)
    )
    assert not fence.allowed(out[None])[0] and fence.margin_m(out[None])[0] < 0


def test_guard_refuses_a_trajectory_that_leaves_the_fence(plan):
    """The guard in local NED about a home: the plan's own fence passes; the same fence shifted 30 m east of the
    trajectory refuses it with one line naming when and how far out."""
    ms = build_mission(plan)
    site = plan.config.site
    home = {"lat_deg": site.latitude_deg, "lon_deg": site.longitude_deg, "local_ned_m": [1.0, -2.0, 0.5]}
    table = sample_setpoints(plan, 50.0)
    pos_ned = table.local_ned(np.zeros(3), np.array(home["local_ned_m"]))["pos_ned_m"]  # home at the site origin
    guard = guard_from_items(ms.fence, home)
    assert check_setpoints_inside(guard, table.t_s, pos_ned, "the trajectory") >= 9.9
    assert guard.allows(pos_ned[0]) and not guard.allows(pos_ned[0] + [0.0, 500.0, 0.0])
    shifted = [
        replace(it, y=int(round(pymap3d.enu2geodetic(30.0, 0.0, 0.0, it.x * 1e-7, it.y * 1e-7, 0.0)[1] * 1e7)))
        for it in ms.fence
    ]
    with pytest.raises(
        FenceRefused,
        match=r"the trajectory leaves the vehicle's fence \(1 inclusion polygon\): "
        r"at t = [0-9.]+ s it is [0-9.]+ m outside",
    ):
        check_setpoints_inside(guard_from_items(shifted, home), table.t_s, pos_ned, "the trajectory")
    assert guard_from_items([], home) is None


def test_circles_exclusions_and_broken_lists():
    lat0, lon0 = 10.0, 20.0

    def item(cmd, n_m, e_m, p1, frame=5):
        lat, lon, _ = pymap3d.ned2geodetic(n_m, e_m, 0.0, lat0, lon0, 0.0)
        return type("It", (), dict(command=cmd, frame=frame, param1=p1, x=round(lat * 1e7), y=round(lon * 1e7)))()

    fence = fence_from_items([item(5003, 0, 0, 100.0), item(5004, 50, 0, 10.0)], (lat0, lon0))
    ok = fence.allowed(np.array([[0, 0], [50, 0], [0, 99], [0, 101]])).tolist()
    assert ok == [True, False, True, False]
    with pytest.raises(FenceError, match="fence item 0: circle radius 0 m"):
        fence_from_items([item(5003, 0, 0, 0.0)], (lat0, lon0))
    with pytest.raises(FenceError, match="fence item 0: frame 1 is not a global frame"):
        fence_from_items([item(5001, 0, 0, 3, frame=1)] * 3, (lat0, lon0))
    with pytest.raises(FenceError, match="fence item 0: a polygon of 4 vertices"):
        fence_from_items([item(5001, 0, 0, 4)] * 3, (lat0, lon0))
