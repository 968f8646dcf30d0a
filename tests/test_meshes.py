"""Cranes given as meshes and scans plan as their primitives do (issue 24): the STS crane's 30 solids exported as a
1,800-triangle glTF of named parts, and sampled as a 40 points/m^2 scan with 2 cm noise; defects accepted, repaired
or refused as mission/planning/surfaces/mesh_io.py documents; the distance exact and 1-Lipschitz."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from harness.crane_meshes import primitive_meshes, primitive_scene
from mavshared.errors import ConfigError
from mission.config import load_config
from mission.planning.pipeline import plan_mission
from mission.planning.scene import CraneScene
from mission.planning.surfaces.mesh_distance import MeshPart, TriangleMesh
from mission.planning.voxel import blocked_cells

REPO = Path(__file__).resolve().parents[1]
STS = REPO / "configs" / "sts_crane.yaml"
PORTAL = REPO / "configs" / "portal_crane.yaml"


def _config_with(tmp_path: Path, source: Path, solids: list[dict]) -> Path:
    data = yaml.safe_load(source.read_text())
    data["solids"] = solids
    path = tmp_path / f"{source.stem}_files.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def sts_plans(tmp_path_factory):
    """The STS crane planned from its primitives and from its own mesh export (one glTF node per solid)."""
    tmp = tmp_path_factory.mktemp("sts_mesh")
    config = load_config(STS)
    mesh = primitive_scene(config)
    mesh.export(tmp / "sts.glb")
    mesh_config = load_config(_config_with(tmp, STS, [{"kind": "mesh", "name": "sts", "file": "sts.glb"}]))
    return config, plan_mission(config), mesh_config, plan_mission(mesh_config), mesh


def test_sts_from_its_mesh_plans_the_same_viewpoints_and_clearance(sts_plans):
    config, prim, mesh_config, from_mesh, mesh = sts_plans
    assert sum(len(g.faces) for g in mesh.geometry.values()) <= 1800
    assert [v.name for v in from_mesh.viewpoints] == [v.name for v in prim.viewpoints]
    a = np.array([v.position_enu_m for v in prim.viewpoints])
    b = np.array([v.position_enu_m for v in from_mesh.viewpoints])
    assert np.linalg.norm(a - b, axis=1).max() <= 0.02
    clearance_prim, clearance_mesh = prim.after_metrics.min_clearance_m, from_mesh.after_metrics.min_clearance_m
    assert abs(clearance_mesh - clearance_prim) <= 0.01
    assert from_mesh.after_metrics.margin_respected and from_mesh.corridor_contained
    # measured against the true geometry (the primitives), the mesh plan keeps the margin: the mesh holds the solids
    t = np.linspace(0.0, from_mesh.after.duration_s, 20000)
    true_clearance = CraneScene.from_config(config).signed_distance(from_mesh.after.evaluate(t))
    assert true_clearance.min() >= config.planning.safety_margin_m - 1e-6


def test_mesh_parts_keep_their_names(sts_plans):
    config, _, mesh_config, from_mesh, _ = sts_plans
    scene = CraneScene.from_config(mesh_config)
    assert set(scene.names) == {f"sts/{s.name}" for s in config.solids}
    prim_scene = CraneScene.from_config(config)
    for vp in from_mesh.viewpoints:
        expected, _ = prim_scene.nearest_solid(vp.target_enu_m)
        got, d = scene.nearest_solid(vp.target_enu_m)
        assert got == f"sts/{expected}" or abs(d) < 0.05, (vp.name, got, expected)


def test_sts_from_a_noisy_scan_keeps_the_margin_to_the_true_steel(tmp_path):
    """A 40 points/m^2 scan of the STS crane with 2 cm noise, as LAS: the plan's clearance against the true geometry
    stays at or above the safety margin."""
    import laspy

    config = load_config(STS)
    rng = np.random.default_rng(7)
    surface = trimesh.util.concatenate(list(primitive_meshes(config).values()))
    count = int(surface.area * 40.0)
    points, _ = trimesh.sample.sample_surface_even(surface, count, seed=7)
    points = points + rng.normal(0.0, 0.02, points.shape)
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = points.min(axis=0)
    las = laspy.LasData(header)
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    las.write(tmp_path / "sts.las")
    # the largest gap, measured on the true surface: what a crew reads off its scanner's specification
    probe, _ = trimesh.sample.sample_surface(surface, 200_000, seed=8)
    gap = float(np.max(np.asarray(__import__("scipy.spatial").spatial.cKDTree(points).query(probe)[0])))
    solid = {"kind": "point_cloud", "name": "scan", "file": "sts.las", "point_spacing_m": gap, "noise_m": 0.02}
    scan_config = load_config(_config_with(tmp_path, STS, [solid]))
    plan = plan_mission(scan_config)
    assert len(plan.viewpoints) == len(config.vulnerable_points)
    t = np.linspace(0.0, plan.after.duration_s, 20000)
    true_clearance = CraneScene.from_config(config).signed_distance(plan.after.evaluate(t))
    assert true_clearance.min() >= config.planning.safety_margin_m
    assert plan.after_metrics.margin_respected


def test_mesh_distance_is_the_exact_signed_distance_of_a_box_and_one_lipschitz():
    rng = np.random.default_rng(3)
    box = trimesh.creation.box(extents=[4.0, 2.0, 1.0])
    part = MeshPart.build("box", np.asarray(box.vertices), np.asarray(box.faces), closed=True)
    p = rng.uniform(-4.0, 4.0, (20000, 3))
    q = np.abs(p) - np.array([2.0, 1.0, 0.5])
    exact = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    d = part.distance_m(p)
    assert np.abs(d - exact).max() < 1e-9
    step = rng.normal(0.0, 0.3, p.shape)
    assert (np.abs(part.distance_m(p + step) - d) <= np.linalg.norm(step, axis=1) + 1e-9).all()
    plate = MeshPart.build("plate", np.asarray(box.vertices), np.asarray(box.faces)[:2], closed=False)
    assert (plate.distance_m(p) >= 0.0).all()


def test_voxel_blocks_from_coarse_to_fine_are_the_cell_by_cell_ones():
    scene = CraneScene.from_config(load_config(PORTAL))
    lo, hi = scene.solid_bounds_enu_m()
    for k in (0, 5, 14, 19):
        distance = lambda p, k=k: scene.per_solid_distance(p, np.array([k]))[:, 0]  # noqa: E731
        origin = lo[k] - 3.0
        shape = tuple(int(n) for n in np.ceil((hi[k] - lo[k] + 6.0) / 0.5).astype(int) + 1)
        axes = [origin[i] + 0.5 * np.arange(shape[i]) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        expected = (distance(grid) < 2.43).reshape(shape)
        assert np.array_equal(blocked_cells(distance, origin, 0.5, shape, 2.43), expected), scene.names[k]


def _plan_cli(config: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(config), "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )


def _small_crane_mesh(tmp_path: Path, mesh: trimesh.Trimesh, name: str = "part.ply", **extra) -> Path:
    """configs/portal_crane.yaml with its counterweight box replaced by ``mesh`` (in the crane frame)."""
    mesh.export(tmp_path / name)
    data = yaml.safe_load(PORTAL.read_text())
    data["solids"] = [s for s in data["solids"] if s["name"] != "counterweight"]
    data["solids"].append({"kind": "mesh", "name": "counterweight", "file": name, **extra})
    path = tmp_path / "crane.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _counterweight(**kwargs) -> trimesh.Trimesh:
    transform = np.eye(4)
    transform[:3, 3] = [-10.8, 0.0, 26.3]
    return trimesh.creation.box(extents=[3.0, 3.2, 2.6], transform=transform, **kwargs)


def test_usual_defects_are_repaired_or_accepted_and_said(tmp_path):
    box = _counterweight()
    faces = np.asarray(box.faces)
    defective = trimesh.Trimesh(
        np.asarray(box.vertices),
        np.vstack([faces[:1, ::-1], faces[1:], faces[:3]]),  # one face wound inward, three duplicated
        process=False,
    )
    r = _plan_cli(_small_crane_mesh(tmp_path, defective, "defective.stl"), tmp_path / "plan")
    assert r.returncode == 0, r.stderr
    notes = [line for line in r.stderr.splitlines() if line.startswith("mission plan: mesh:")]
    assert any("degenerate or duplicate faces dropped" in n for n in notes), r.stderr
    assert any("winding made consistent" in n for n in notes), r.stderr
    scene = CraneScene.from_config(load_config(tmp_path / "crane.yaml"))
    inside = scene.signed_distance(np.array([[-10.8, 0.0, 26.3]]) @ np.diag([1.0, 1.0, 1.0]))
    # the crane is heading east: crane x is ENU east, y north
    assert inside[0] < -1.0
    # a box with one face missing (a hole of a sixth of its area) is not capped but accepted as an open shell
    normals = np.asarray(box.face_normals)
    open_box = trimesh.Trimesh(np.asarray(box.vertices), faces[normals[:, 2] < 0.5], process=False)
    assert not open_box.is_watertight
    plate = open_box
    r = _plan_cli(_small_crane_mesh(tmp_path, plate, "plate.ply"), tmp_path / "plan2")
    assert r.returncode == 0, r.stderr
    assert "open: distance to its surface, unsigned" in r.stderr


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("points", "no triangles in the file (a scan? use kind: point_cloud)"),
        ("millimetres", "is the file in millimetres? set scale: 0.001"),
        ("missing", "cannot read the mesh"),
        ("garbage", "no triangles in the file"),
        ("suffix", "is not one of .stl, .obj, .ply, .gltf, .glb"),
    ],
)
def test_bad_meshes_are_refused_in_one_line_naming_the_file(tmp_path, case, message):
    box = _counterweight()
    if case == "points":
        path = _small_crane_mesh(tmp_path, trimesh.PointCloud(np.asarray(box.vertices)), "cloud.ply")
    elif case == "millimetres":
        path = _small_crane_mesh(tmp_path, box.apply_scale(1000.0), "mm.stl")
    else:
        path = _small_crane_mesh(tmp_path, box, "cw.stl")
        data = yaml.safe_load(path.read_text())
        name = {"missing": "absent.stl", "garbage": "garbage.stl", "suffix": "cw.step"}[case]
        (tmp_path / "garbage.stl").write_bytes(b"\x00\x01 not a mesh")
        data["solids"][-1]["file"] = name
        path.write_text(yaml.safe_dump(data))
    r = _plan_cli(path, tmp_path / "out")
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_scale_and_transform_place_the_mesh_in_the_crane_frame(tmp_path):
    box = trimesh.creation.box(extents=[3000.0, 3200.0, 2600.0])  # millimetres, centred on its own origin
    placement = {"translation_m": [-10.8, 0.0, 26.3], "yaw_deg": 90.0}
    path = _small_crane_mesh(tmp_path, box, "cw_mm.stl", scale=0.001, transform=placement)
    scene = CraneScene.from_config(load_config(path))
    part = scene.surfaces[0]
    # yawed 90 deg: the 3.0 m side lies along the crane's y; crane x is east, y north (heading 90)
    extent = part.upper_enu_m - part.lower_enu_m
    assert np.allclose(extent, [3.2, 3.0, 2.6], atol=1e-9)
    assert np.allclose((part.upper_enu_m + part.lower_enu_m) / 2, [-10.8, 0.0, 26.3], atol=1e-9)
    with pytest.raises(ConfigError, match="give either matrix or translation_m"):
        _small_crane_mesh(tmp_path, box, "cw2.stl", transform={"matrix": np.eye(4).tolist(), "yaw_deg": 3.0})
        load_config(tmp_path / "crane.yaml")


def test_obj_objects_are_parts_and_a_text_scan_is_read(tmp_path):
    """An OBJ of two objects gives two named parts; an XYZ text scan gives its points' distance less the allowance."""
    a = trimesh.creation.box(extents=[1.0, 1.0, 1.0])
    b = trimesh.creation.box(extents=[1.0, 1.0, 1.0], transform=trimesh.transformations.translation_matrix([3, 0, 0]))
    lines = []
    offset = 1
    for name, mesh in (("left beam", a), ("right beam", b)):
        lines.append(f"o {name}")
        lines += [f"v {x} {y} {z}" for x, y, z in mesh.vertices]
        lines += [f"f {i + offset} {j + offset} {k + offset}" for i, j, k in mesh.faces]
        offset += len(mesh.vertices)
    (tmp_path / "two.obj").write_text("\n".join(lines) + "\n")
    points = np.array([[0.0, 0.0, 10.0], [1.0, 0.0, 10.0]])
    np.savetxt(tmp_path / "scan.xyz", points)
    data = yaml.safe_load(PORTAL.read_text())
    data["solids"] = [
        {"kind": "mesh", "name": "beams", "file": "two.obj"},
        {"kind": "point_cloud", "name": "scan", "file": "scan.xyz", "point_spacing_m": 0.1, "noise_m": 0.01},
    ]
    data["site"]["heading_deg"] = 0.0  # crane x north, y west
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(data))
    scene = CraneScene.from_config(load_config(tmp_path / "c.yaml"))
    assert scene.names == ("beams/left beam", "beams/right beam", "scan")
    assert scene.nearest_solid(np.array([0.0, 3.0, 0.0]))[0] == "beams/right beam"  # crane (3, 0, 0) is north
    d = scene.per_solid_distance(np.array([[0.0, 0.0, 12.0]]))[0]
    assert d[2] == pytest.approx(2.0 - 0.13)
    assert d[0] == pytest.approx(11.5)


def test_voxel_blocks_of_a_fine_mesh_from_its_cheap_bounds_are_the_cell_by_cell_ones():
    """A sphere of 81,920 triangles (fine enough for surface samples) overlapping a box: the cells decided from the
    union's sample bounds where the blocks lie outside, exactly elsewhere, are those of the exact distance."""
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=3.0)
    box = trimesh.creation.box(extents=[6.0, 1.0, 1.0], transform=trimesh.transformations.translation_matrix([3, 0, 0]))
    parts = [
        MeshPart.build(n, np.asarray(m.vertices), np.asarray(m.faces), True) for n, m in (("s", sphere), ("b", box))
    ]
    union = TriangleMesh.union([p.mesh for p in parts])
    assert union.sample_spacing_m() is not None

    def exact(q):
        return np.minimum(parts[0].distance_m(q), parts[1].distance_m(q))

    origin, shape = np.array([-6.0, -6.0, -6.0]), (37, 25, 25)
    axes = [origin[i] + 0.5 * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    expected = (exact(grid) < 2.43).reshape(shape)
    got = blocked_cells(exact, origin, 0.5, shape, 2.43, bounds_m=union.distance_bounds_m)
    assert np.array_equal(got, expected)
    lower, upper = union.distance_bounds_m(grid)
    d = exact(grid)
    assert (upper >= d - 1e-9).all() and (lower[d > 0] <= d[d > 0] + 1e-9).all()


def _refined_parts(max_edge_m: float) -> list[MeshPart]:
    """A box and a 63-sided tube, their flat sides split into many triangles (the slivers of a fine CAD export)."""
    box = trimesh.creation.box(extents=[6.0, 2.0, 3.0])
    tube = trimesh.creation.cylinder(radius=0.4, segment=[[-4.0, 2.5, -1.0], [5.0, 2.5, 2.0]], sections=63)
    parts = []
    for name, mesh in (("box", box), ("tube", tube)):
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge_m, max_iter=30)
        parts.append(MeshPart.build(name, np.asarray(v), np.asarray(f), True))
    return parts


def test_planar_proxy_bounds_the_exact_distance_and_decides_as_it_does():
    """A fine box and tube (flat sides of many triangles): each part's planar proxy has its few flat sides'
    triangles; its bounds hold against the exact signed distance (the upper everywhere, the lower outside), the voxel
    cells decided with them are the cell-by-cell ones, and the line checks' minima are the exact ones."""
    from mission.planning.scene import CraneScene, segment_minima

    parts = _refined_parts(0.3)
    for part in parts:
        proxy = part.mesh.proxy()
        assert proxy is not None and len(proxy.faces) <= 0.05 * len(part.faces)
        assert proxy.slack_m <= 1e-6
    union = TriangleMesh.union([p.mesh for p in parts])
    assert len(union.faces) >= 20_000 and union.proxy() is not None

    def exact(q):
        return np.minimum(parts[0].distance_m(q), parts[1].distance_m(q))

    origin, shape = np.array([-7.0, -5.0, -5.0]), (31, 25, 23)
    axes = [origin[i] + 0.5 * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(3)
    probe = np.vstack([grid, rng.uniform([-7, -5, -5], [8, 7, 6], (5000, 3))])
    d = exact(probe)
    lower, upper = union.distance_bounds_m(probe)
    assert (upper >= d - 1e-9).all() and (lower[d > 0] <= d[d > 0] + 1e-9).all()
    assert np.abs(upper - np.abs(d)).max() <= 1e-6  # the proxy is the same surface: the bounds are tight
    expected = (exact(grid) < 2.43).reshape(shape)
    for part in parts:  # as the voxel map takes them: each part alone
        got = blocked_cells(part.distance_m, origin, 0.5, shape, 2.43, bounds_m=part.mesh.distance_bounds_m)
        assert np.array_equal(got, (part.distance_m(grid) < 2.43).reshape(shape))
    got = blocked_cells(exact, origin, 0.5, shape, 2.43, bounds_m=union.distance_bounds_m)
    assert np.array_equal(got, expected)
    # straight lines past the parts, sampled 5 cm apart: per line the exact least distance over its samples
    scene = CraneScene(
        ("box", "tube"),
        *[np.zeros((0, 3))] * 3,
        *[np.zeros((0, 3))] * 2,
        np.zeros(0),
        np.zeros(0),
        surfaces=tuple(parts),
    )
    a, b = rng.uniform([-8, -6, -6], [9, 8, 7], (200, 3)), rng.uniform([-8, -6, -6], [9, 8, 7], (200, 3))
    n = 60
    s = np.repeat(np.linspace(0.0, 1.0, n)[None], len(a), axis=0).reshape(-1)
    seg = np.repeat(np.arange(len(a)), n)
    pts = a[seg] + s[:, None] * (b - a)[seg]
    d_pts = exact(pts)
    want = np.full(len(a), np.inf)
    np.minimum.at(want, seg, d_pts)
    got_min = segment_minima(scene, pts, seg, len(a))
    outside = want > 0
    assert outside.sum() >= 50
    assert np.allclose(got_min[outside], want[outside], atol=1e-9)


def test_fine_mesh_plans_as_its_full_evaluation(tmp_path, monkeypatch):
    """The STS crane's mesh refined to some 60,000 triangles plans, with its planar proxy's bounds deciding where
    they can, what it plans with every distance evaluated exactly (no proxy, no surface samples): the same A* path,
    corrected corners, corridor boxes and viewpoints, and the same minimum clearance."""
    from harness.crane_meshes import refined_scene
    from mission.planning.surfaces import clear_caches, mesh_distance

    config = load_config(STS)
    refined_scene(config, 60_000).export(tmp_path / "fine.glb")
    mesh_config = load_config(_config_with(tmp_path, STS, [{"kind": "mesh", "name": "sts", "file": "fine.glb"}]))
    clear_caches()
    fast = plan_mission(mesh_config)
    parts = CraneScene.from_config(mesh_config).surfaces
    assert sum(len(p.faces) for p in parts) >= 50_000
    assert any(p.mesh.proxy() is not None for p in parts)
    monkeypatch.setattr(mesh_distance, "MIN_PROXY_FACES", 10**9)
    monkeypatch.setattr(mesh_distance, "MIN_SAMPLED_FACES", 10**9)
    clear_caches()
    full = plan_mission(mesh_config)
    assert not any(p.mesh.has_cheap_bounds() for p in CraneScene.from_config(mesh_config).surfaces)
    clear_caches()
    assert [v.name for v in fast.viewpoints] == [v.name for v in full.viewpoints]
    np.testing.assert_allclose(
        [v.position_enu_m for v in fast.viewpoints], [v.position_enu_m for v in full.viewpoints], atol=1e-9
    )
    for a, b in zip(fast.legs, full.legs, strict=True):
        np.testing.assert_allclose(a.pruned_enu_m, b.pruned_enu_m, atol=1e-9)
    for a, b in zip(fast.corrected_legs, full.corrected_legs, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    for boxes_a, boxes_b in zip(fast.corridors, full.corridors, strict=True):
        assert len(boxes_a) == len(boxes_b)
        for a, b in zip(boxes_a, boxes_b):
            np.testing.assert_allclose(a.center_enu_m, b.center_enu_m, atol=1e-9)
            np.testing.assert_allclose(a.half_extent_m, b.half_extent_m, atol=1e-9)
    assert fast.after_metrics.min_clearance_m == pytest.approx(full.after_metrics.min_clearance_m, abs=1e-9)
    assert fast.after_metrics.margin_respected and fast.corridor_contained


def test_report_views_draw_a_mesh_as_its_triangles(tmp_path):
    """The STS crane as one mesh part (its 30 solids in one body, far from convex): the report's plan and side
    views draw its triangles, whose union is the crane's own projection (the primitives' on a 1 m grid, but for the
    cells its outline crosses), where the part's convex outline would cover more than twice that."""
    from mission.crane_frame import crane_to_enu_rotation
    from mission.outputs.report_figures import _hull, _solid_outlines

    config = load_config(STS)
    trimesh.util.concatenate(list(primitive_meshes(config).values())).export(tmp_path / "body.stl")
    mesh_config = load_config(_config_with(tmp_path, STS, [{"kind": "mesh", "name": "sts", "file": "body.stl"}]))
    scene, truth = CraneScene.from_config(mesh_config), CraneScene.from_config(config)
    assert len(scene.surfaces) == 1

    def cross(a, b):
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

    lo, hi = truth.bounds_enu_m()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    boom = crane_to_enu_rotation(config.site.heading_deg)[:, 0]
    for axes in (np.array([[1.0, 0, 0], [0, 1.0, 0]]), np.vstack([boom, [0.0, 0.0, 1.0]])):
        outlines, meshes = _solid_outlines(scene, axes)
        assert outlines == [] and len(meshes) == 1
        tri, flat, depth_axis = meshes[0], corners @ axes.T, np.cross(axes[0], axes[1])
        grid = np.stack(
            np.meshgrid(*[np.arange(a - 1, b + 1, 1.0) for a, b in zip(flat.min(0), flat.max(0))], indexing="ij"), -1
        ).reshape(-1, 2)
        drawn = np.zeros(len(grid), dtype=bool)  # inside a triangle: all wound alike, three edge functions >= 0
        for chunk in np.array_split(np.arange(len(tri)), max(1, len(tri) // 100)):
            t = tri[chunk]
            e = [cross(t[None, :, (i + 1) % 3] - t[None, :, i], grid[:, None] - t[None, :, i]) for i in range(3)]
            drawn |= ((e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)).any(axis=1)
        # the truth, from the line along the view through each grid point, sampled 0.5 m apart: a sample inside a
        # primitive puts the point surely in the projection; none within half the step of one, surely out of it
        d_lo, d_hi = np.sort(corners @ depth_axis)[[0, -1]]
        depths = np.arange(d_lo - 0.5, d_hi + 0.5, 0.5)
        nearest = np.zeros(len(grid))
        for i in range(0, len(grid), 400):
            line = (grid[i : i + 400] @ axes)[:, None] + depths[None, :, None] * depth_axis
            nearest[i : i + 400] = truth.signed_distance(line.reshape(-1, 3)).reshape(len(line), -1).min(axis=1)
        inside, reach = nearest < 0.0, nearest <= 0.25 + 0.01  # the mesh's prisms hold the cylinders: +0.1 %
        assert inside.sum() >= 60
        assert not (drawn & ~reach).any() and (inside & ~drawn).sum() <= 0.005 * inside.sum()
        hull = _hull(np.asarray(scene.surfaces[0].vertices_enu_m) @ axes.T)
        in_hull = np.all(cross(np.roll(hull, -1, axis=0)[None] - hull[None], grid[:, None] - hull[None]) >= 0, axis=1)
        assert in_hull.sum() >= 2 * reach.sum()


def test_planar_proxy_keeps_the_facets_it_cannot_replace():
    """An L-shaped beam (its two end caps flat but not convex) and a flat plate with a square hole (a facet that is no
    disc), finely split: the caps and the plate stay as their own triangles, the beam's six sides become fans, and
    the bounds still hold against the exact distance."""
    outline = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    # the L beam by hand: two caps (fans from the inner corner, which see every edge) and six side quads
    n = len(outline)
    v = np.vstack([np.column_stack([outline, np.zeros(n)]), np.column_stack([outline, np.full(n, 5.0)])])
    cap = [[3, (3 + k) % n, (4 + k) % n] for k in range(1, n - 1)]
    faces = [[a, c, b] for a, b, c in cap] + [[a + n, b + n, c + n] for a, b, c in cap]
    for k in range(n):
        a, b = k, (k + 1) % n
        faces += [[a, b, b + n], [a, b + n, a + n]]
    beam = trimesh.Trimesh(v, faces, process=False)
    assert beam.is_watertight and beam.volume > 0
    hole = np.array([[-1, -1], [5, -1], [5, 4], [-1, 4], [1.5, 1.5], [3, 1.5], [3, 2.5], [1.5, 2.5]], dtype=float)
    plate_v = np.column_stack([hole, np.full(8, -2.0)])
    plate_f = [[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]]
    parts = []
    for name, mv, mf, closed in (("beam", beam.vertices, beam.faces, True), ("plate", plate_v, plate_f, False)):
        sv, sf = trimesh.remesh.subdivide_to_size(np.asarray(mv, float), np.asarray(mf), max_edge=0.2, max_iter=30)
        parts.append(MeshPart.build(name, np.asarray(sv), np.asarray(sf), closed))
    assert min(len(p.faces) for p in parts) >= 1000  # both tried (``MIN_PROXY_FACES``)
    proxy = parts[0].mesh.proxy()
    assert proxy is not None
    cap_faces = sum(1 for t in parts[0].faces if np.ptp(parts[0].vertices_enu_m[t][:, 2]) == 0)
    assert len(proxy.faces) == cap_faces + 6 * 2  # the caps as they were, each side as two triangles
    assert parts[1].mesh.proxy() is None  # nothing to replace: the plate keeps all its triangles
    rng = np.random.default_rng(5)
    probe = rng.uniform([-3, -3, -4], [7, 6, 8], (20000, 3))
    for part in parts:
        d = part.distance_m(probe)
        lower, upper = part.mesh.distance_bounds_m(probe)
        assert (upper >= d - 1e-9).all() and (lower[d > 0] <= d[d > 0] + 1e-9).all()
        assert (lower <= np.abs(d) + 1e-9).all()
