"""Planner steps: config validation, frames, scene distance, camera standoff, voxel map, A*, correction,
corridor boxes, metrics and the end-to-end targets of the default crane."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from mavshared.errors import ConfigError, MissionError
from mavshared.frames import (
    enu_to_geodetic,
    enu_to_ned,
    geodetic_to_enu,
    ned_to_enu,
    wrap_pi,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from mavshared.geometry import point_to_polyline_distance
from mission.config import load_config, parse_config
from mission.crane_frame import crane_to_enu
from mission.planning.camera import camera_model, place_viewpoints
from mission.planning.correction import correct_corners
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import load_plan, save_plan
from mission.planning.route import STEP_COST, astar_cells, optimise_order, path_cost, prune_line_of_sight
from mission.planning.scene import CraneScene, segment_clearance_lower_bound
from mission.planning.voxel import build_voxel_map

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "portal_crane.yaml"


@pytest.fixture(scope="module")
def config():
    return load_config(CONFIG)


@pytest.fixture(scope="module")
def scene(config):
    return CraneScene.from_config(config)


@pytest.fixture(scope="module")
def plan(config):
    return plan_mission(config)


def _raw():
    import yaml

    return yaml.safe_load(CONFIG.read_text())


# --- config -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["camera"].__setitem__("focal_length_mm", -1), "camera.focal_length_mm"),
        (lambda d: d["site"].__setitem__("latitude_deg", 123), "site.latitude_deg"),
        (lambda d: d["solids"][2].__setitem__("radius_m", 0), "solids[2:portal leg rear-left].radius_m"),
        (lambda d: d["planning"].pop("voxel_m"), "planning.voxel_m"),
        (lambda d: d["vehicle"].__setitem__("max_speed", 3), "vehicle.max_speed"),
        (lambda d: d["route"].__setitem__("order", ["L1", "X7"]), "unknown point(s) X7"),
        (lambda d: d["vulnerable_points"][0].__setitem__("outward", [0, 0, 0]), "vulnerable_points[0:L1].outward"),
    ],
)
def test_bad_config_names_the_field(mutate, field):
    data = _raw()
    mutate(data)
    with pytest.raises(ConfigError) as err:
        parse_config(data, "crane.yaml")
    assert field in str(err.value) and "\n" not in str(err.value)
    assert err.value.exit_code == 2


def test_bad_config_cli_one_line_exit_2_nothing_written(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(CONFIG.read_text().replace("voxel_m: 0.5", "voxel_m: -0.5"))
    out = tmp_path / "plan"
    res = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(bad), "--out", str(out)], capture_output=True, text=True
    )
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "planning.voxel_m" in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()
    res = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(tmp_path / "missing.yaml")], capture_output=True, text=True
    )
    assert res.returncode == 2 and "cannot read config" in res.stderr


# --- frames -------------------------------------------------------------------------------------------


def test_crane_frame_heading():
    # heading 90: the boom (+x) points east, its left (+y) north
    np.testing.assert_allclose(crane_to_enu([1, 0, 0], 90), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(crane_to_enu([0, 1, 0], 90), [0, 1, 0], atol=1e-12)
    # heading 0: the boom points north, its left west
    np.testing.assert_allclose(crane_to_enu([1, 0, 0], 0), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(crane_to_enu([0, 1, 0], 0), [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(crane_to_enu([0, 0, 3], 37), [0, 0, 3], atol=1e-12)


def test_enu_ned_round_trip_and_yaw():
    v = np.random.default_rng(1).normal(size=(10, 3))
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert yaw_enu_to_ned(0.0) == pytest.approx(np.pi / 2)  # facing east
    assert yaw_enu_to_ned(np.pi / 2) == pytest.approx(0.0)  # facing north
    yaws = np.linspace(-3, 3, 13)
    np.testing.assert_allclose(wrap_pi(yaw_ned_to_enu(yaw_enu_to_ned(yaws)) - yaws), 0, atol=1e-12)


def test_geodetic_round_trip_and_scale():
    lat0, lon0, alt0 = 31.2304, 121.4737, 10.0
    p = np.array([[100.0, 0, 0], [0, 100.0, 0], [3.0, -4.0, 40.0]])
    lla = enu_to_geodetic(p, lat0, lon0, alt0)
    np.testing.assert_allclose(geodetic_to_enu(lla, lat0, lon0, alt0), p, atol=1e-6)
    # 100 m north is ~0.000902 deg of latitude; 100 m east at 31.23 N is ~0.001052 deg of longitude
    assert lla[1, 0] - lat0 == pytest.approx(100 / 110_860, rel=2e-3)
    assert lla[0, 1] - lon0 == pytest.approx(100 / (111_320 * np.cos(np.radians(lat0))), rel=3e-3)
    assert lla[2, 2] == pytest.approx(alt0 + 40.0, abs=1e-3)


# --- scene, camera, voxels ----------------------------------------------------------------------------


def test_signed_distance_box_and_cylinder():
    data = {
        **_raw(),
        "solids": [
            {"kind": "box", "name": "b", "center_m": [0, 0, 5], "size_m": [2, 4, 6]},
            {"kind": "cylinder", "name": "c", "start_m": [10, 0, 0], "end_m": [10, 0, 10], "radius_m": 1.0},
        ],
    }
    cfg = parse_config(data)
    s = CraneScene.from_config(cfg)  # heading 90: crane x = east
    pts = np.array([[3, 0, 5], [0, 0, 5], [1, 2, 8], [2, 3, 9], [12, 0, 5], [10, 0, 12]])
    np.testing.assert_allclose(s.signed_distance(pts), [2, -1, 0, np.sqrt(3), 1, 2], atol=1e-12)


def test_camera_working_distance_eqs_1_2(config):
    cam = camera_model(config.camera)
    # 24 mm lens, 13.2 mm chip, 3.2 m object width: Om = 13.2 / 3200, d_work = 24 mm / Om
    assert cam.optical_magnification == pytest.approx(13.2 / 3200)
    assert cam.working_distance_m == pytest.approx(0.024 * 3.2 / 0.0132)
    assert cam.fov_height_m == pytest.approx(3.2 * 8.8 / 13.2)


def test_viewpoints_at_working_distance_and_safe(config, scene):
    vps = place_viewpoints(config, scene, 2.5)
    d_work = camera_model(config.camera).working_distance_m
    assert [v.name for v in vps] == config.route.order
    for v in vps:
        assert np.linalg.norm(v.position_enu_m - v.target_enu_m) == pytest.approx(d_work)
        assert scene.signed_distance(v.position_enu_m[None])[0] >= 2.5


def test_viewpoint_cone_search_and_failure(config, scene):
    # point L9 straight down into the machine house: the search must tilt away, or fail naming the point
    pts = [
        p.model_copy(update={"outward": (0.0, 0.3, -1.0)}) if p.name == "L9" else p for p in config.vulnerable_points
    ]
    cfg = config.model_copy(update={"vulnerable_points": pts})
    vps = {v.name: v for v in place_viewpoints(cfg, scene, 2.5)}
    assert vps["L9"].adjusted_deg > 0
    assert scene.signed_distance(vps["L9"].position_enu_m[None])[0] >= 2.5
    narrow = cfg.model_copy(update={"planning": cfg.planning.model_copy(update={"standoff_cone_deg": 5.0})})
    with pytest.raises(MissionError, match="viewpoint L9"):
        place_viewpoints(narrow, scene, 2.5)


def test_voxel_map_inflation_is_conservative(scene):
    vmap = build_voxel_map(scene, 0.5, 2.0, 2.0, np.zeros((1, 3)), 5.0)
    idx = np.argwhere(vmap.free)
    rng = np.random.default_rng(0)
    centres = vmap.center(idx[rng.choice(len(idx), 20000, replace=False)])
    assert scene.signed_distance(centres).min() >= 2.0 + 0.5 * np.sqrt(3) / 2 - 1e-9
    blocked = vmap.center(np.argwhere(~vmap.free))
    blocked = blocked[blocked[:, 2] >= 2.0]
    assert scene.signed_distance(blocked).max() < vmap.inflation_m
    z = vmap.origin_enu_m[2] + vmap.voxel_m * np.arange(vmap.shape[2])
    assert not vmap.free[:, :, z < 2.0].any() and vmap.free[:, :, z >= 2.0].any()


# --- A* -----------------------------------------------------------------------------------------------


def _dijkstra_cost(free: np.ndarray, start, goal) -> float:
    """Reference shortest path over the same 26-connected graph and integer step costs (scipy csgraph)."""
    shape = free.shape
    ids = np.arange(free.size).reshape(shape)
    rows, cols, w = [], [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                n = abs(dx) + abs(dy) + abs(dz)
                if n == 0:
                    continue
                src = ids[
                    max(0, -dx) : shape[0] - max(0, dx),
                    max(0, -dy) : shape[1] - max(0, dy),
                    max(0, -dz) : shape[2] - max(0, dz),
                ]
                dst = ids[
                    max(0, dx) : shape[0] - max(0, -dx) or None,
                    max(0, dy) : shape[1] - max(0, -dy) or None,
                    max(0, dz) : shape[2] - max(0, -dz) or None,
                ]
                ok = free.ravel()[src.ravel()] & free.ravel()[dst.ravel()]
                rows.append(src.ravel()[ok])
                cols.append(dst.ravel()[ok])
                w.append(np.full(ok.sum(), STEP_COST[n]))
    g = sp.csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(free.size, free.size))
    return dijkstra(g, indices=ids[start])[ids[goal]]


@pytest.mark.parametrize("seed", range(6))
def test_astar_optimal_on_small_grids(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((14, 11, 9)) > 0.3
    start, goal = (0, 0, 0), (13, 10, 8)
    free[start] = free[goal] = True
    cells = astar_cells(free, start, goal)
    ref = _dijkstra_cost(free, start, goal)
    if not np.isfinite(ref):
        assert cells is None
        return
    assert cells is not None
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    assert np.abs(np.diff(cells, axis=0)).max() <= 1  # 26-connected steps
    assert free[tuple(cells.T)].all()
    assert path_cost(cells) == ref


def test_astar_no_path():
    free = np.ones((5, 5, 5), bool)
    free[2] = False  # a full wall
    assert astar_cells(free, (0, 0, 0), (4, 4, 4)) is None


def test_prune_keeps_clearance(plan, scene, config):
    margin = config.planning.safety_margin_m
    for leg in plan.legs:
        grid_len = np.linalg.norm(np.diff(leg.grid_path_enu_m, axis=0), axis=1).sum()
        pruned_len = np.linalg.norm(np.diff(leg.pruned_enu_m, axis=0), axis=1).sum()
        assert pruned_len <= grid_len + 1e-9
        clear = segment_clearance_lower_bound(scene, leg.pruned_enu_m[:-1], leg.pruned_enu_m[1:], 0.05)
        assert clear.min() >= margin - 1e-9
    straight = np.array([[0.0, 20, 30], [1, 20, 30], [2, 20, 30], [5, 20, 30]])
    assert len(prune_line_of_sight(scene, straight, 2.0, 2.5)) == 2


def test_optimise_order_not_longer():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-30, 30, size=(12, 3))
    start = np.zeros(3)
    tour_len = lambda idx: np.linalg.norm(np.diff(np.vstack([start, pts[idx], start]), axis=0), axis=1).sum()  # noqa: E731
    idx = optimise_order(start, pts)
    assert sorted(idx.tolist()) == list(range(12))
    assert tour_len(idx) <= tour_len(np.arange(12)) + 1e-9


# --- correction and corridor --------------------------------------------------------------------------


def test_corner_correction_geometry(scene):
    a, b, c = np.array([0.0, 20, 30]), np.array([10.0, 20, 30]), np.array([10.0, 30, 30])
    out = correct_corners(scene, np.array([a, b, c]), 2.0, max_cut_m=3.0, max_offset_m=0.25)
    assert len(out) == 4
    e, f = out[1], out[2]
    assert np.linalg.norm(e - b) == pytest.approx(np.linalg.norm(f - b))  # |EB| = |BF|
    assert np.linalg.norm(np.cross(e - a, b - a)) == pytest.approx(0, abs=1e-9)  # E on AB
    assert np.linalg.norm(np.cross(f - b, c - b)) == pytest.approx(0, abs=1e-9)  # F on BC
    # the cut stays within max_offset of the original corner
    mid = (e + f) / 2
    assert point_to_polyline_distance(mid[None], np.array([a, b, c]))[0] == pytest.approx(0.25)
    length = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1).sum()  # noqa: E731
    assert length(out) < length(np.array([a, b, c]))


def test_corner_correction_respects_obstacles(scene):
    # a corner wrapped around the boom: a cut would pass closer than the margin, so it shrinks or is skipped
    b = np.array([10.0, 0.0, 26.75]) + np.array([0, 0, 0])  # boom centre
    a, c = b + np.array([-6.0, 3.5, 0]), b + np.array([6.0, 3.5, 0])
    b_out = b + np.array([0, 3.5, 0])
    out = correct_corners(scene, np.array([a, b_out, c]), 2.0, 3.0, 5.0)
    clear = segment_clearance_lower_bound(scene, out[:-1], out[1:], 0.05)
    assert len(out) == 3 or clear[1:-1].min() >= 2.0


def test_corridor_boxes_contain_segments_and_are_safe(plan, scene, config):
    margin = config.planning.safety_margin_m
    for path, boxes in zip(plan.corrected_legs, plan.corridors):
        assert len(boxes) == len(path) - 1
        for k, box in enumerate(boxes):
            a, b = box.halfspaces()
            assert (a @ path[k] <= b + 1e-9).all() and (a @ path[k + 1] <= b + 1e-9).all()
            assert box.half_extent_m[1] <= config.planning.corridor_half_width_m + 1e-12
            # certified: the whole box is within sqrt(3) w of its segment, which has that much extra clearance
            seg_clear = segment_clearance_lower_bound(scene, path[k], path[k + 1], 0.05)[0]
            if box.half_extent_m[1] > 0.021:
                assert seg_clear - np.sqrt(3) * box.half_extent_m[1] >= margin - 1e-6
            assert scene.signed_distance(box.corners_enu_m()).min() >= margin - 0.05


# --- the whole plan -----------------------------------------------------------------------------------


def test_default_plan_meets_targets(plan, config):
    before, after = plan.before_metrics, plan.after_metrics
    margin = config.planning.safety_margin_m
    assert after.collision_free and after.min_clearance_lower_bound_m >= margin - 1e-6
    assert after.max_deviation_m <= config.planning.corridor_half_width_m
    assert after.avg_deviation_m <= 0.15
    assert after.length_m < before.length_m
    assert plan.corridor_contained
    assert after.peak_speed_m_s <= config.vehicle.max_speed_m_s * 1.001
    assert after.peak_acceleration_m_s2 <= config.vehicle.max_acceleration_m_s2 * 1.001


def test_trajectory_stops_at_viewpoints_and_is_continuous(plan):
    traj = plan.after
    for v, t in zip(plan.viewpoints, plan.viewpoint_times_s):
        np.testing.assert_allclose(traj.evaluate(np.array([t]))[0], v.position_enu_m, atol=1e-6)
        np.testing.assert_allclose(traj.evaluate(np.array([t]), 1)[0], 0, atol=1e-6)
    joints = traj.segment_times_s[1:-1]
    for d in range(4):  # position through jerk (eq. 14)
        left = traj.evaluate(joints - 1e-9, d)
        right = traj.evaluate(joints + 1e-9, d)
        assert np.abs(left - right).max() < 1e-4 * (10**d)
    np.testing.assert_allclose(traj.evaluate(np.array([0.0]))[0], plan.start_enu_m, atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(np.array([traj.duration_s]))[0], plan.start_enu_m, atol=1e-6)


def test_after_trajectory_inside_corridor_everywhere(plan):
    # the legs of `after` follow the corridor boxes in order; sample densely and check each piece in its box
    t0 = 0.0
    pieces = iter(zip(plan.corrected_legs, plan.corridors))
    segs = list(zip(plan.after.durations_s, range(plan.after.num_segments)))
    k = 0
    for _path, boxes in pieces:
        for box in boxes:
            dur = plan.after.durations_s[k]
            t = np.linspace(t0, t0 + dur, 200)
            a, b = box.halfspaces()
            assert (plan.after.evaluate(t) @ a.T - b).max() <= 1e-5
            t0 += dur
            k += 1
        if k < plan.after.num_segments:  # the hover at the viewpoint
            t0 += plan.after.durations_s[k]
            k += 1
    assert k == len(segs)


def test_plan_round_trip(plan, tmp_path):
    save_plan(plan, tmp_path / "p")
    back = load_plan(tmp_path / "p")
    t = np.linspace(0, plan.after.duration_s, 500)
    np.testing.assert_allclose(back.after.evaluate(t), plan.after.evaluate(t))
    assert [v.name for v in back.viewpoints] == [v.name for v in plan.viewpoints]
    assert back.after_metrics == plan.after_metrics
    with pytest.raises(MissionError, match="not valid JSON"):
        (tmp_path / "bad.json").write_text("{")
        load_plan(tmp_path / "bad.json")


def test_cli_plan_json(tmp_path):
    rrd = tmp_path / "plan.rrd"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "plan",
            str(CONFIG),
            "--out",
            str(tmp_path / "o"),
            "--json",
            "--record",
            str(rrd),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(res.stdout)
    for side in ("before", "after"):
        assert set(data[side]) >= {
            "avg_deviation_m",
            "max_deviation_m",
            "length_m",
            "min_clearance_m",
            "collision_free",
        }
    assert (tmp_path / "o" / "plan.json").exists()
    import rerun as rr

    entities = {str(chunk.entity_path) for chunk in rr.chunk.RrdReader(str(rrd)).stream()}
    assert {"/world/path/astar", "/world/trajectory/after", "/world/cameras/L1", "/world/corridors"} <= entities
