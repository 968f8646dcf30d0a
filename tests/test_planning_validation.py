"""No silent wrong answers (issue #11): every field of a crane config set to NaN, inf, +-1e12, -1, a word or removed
gives one line naming it (exit 2) or a plan that keeps the safety margin; the camera never looks through steel; a
point inside a solid, a take-off point inside a leg, a voxel map of terabytes and implausible values are named.
Written from the config schema (mission/config.py), not from the example crane's numbers."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mavshared.errors import ConfigError, MissionError
from mission.config import parse_config
from mission.crane_frame import crane_to_enu
from mission.planning.pipeline import plan_mission
from mission.planning.scene import CraneScene

REPO = Path(__file__).resolve().parents[1]
VARIANTS = {
    "nan": math.nan,
    "inf": math.inf,
    "big": 1e12,
    "-big": -1e12,
    "negative": -1.0,
    "word": "abc",
    "removed": None,
}


def _small() -> dict:
    """The example crane with two vulnerable points (quick to plan)."""
    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = data["vulnerable_points"][:2]
    data["route"]["order"] = [p["name"] for p in data["vulnerable_points"]]
    return data


def _leaves(node, path=()):
    """Every scalar field's path: the first box, the first cylinder and the first point stand for their lists."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        if path == ("solids",):
            firsts = {}
            for i, s in enumerate(node):
                firsts.setdefault(s["kind"], i)
            picks = sorted(firsts.values())
        elif node and isinstance(node[0], (dict, list)):
            picks = [0]
        else:  # a vector: every component
            picks = range(len(node))
        for i in picks:
            yield from _leaves(node[i], path + (i,))
    else:
        yield path


def _with(data: dict, path: tuple, value) -> dict:
    out = copy.deepcopy(data)
    node = out
    for k in path[:-1]:
        node = node[k]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


FIELDS = [p for p in _leaves(_small()) if p[-1] not in ("kind",)]


@pytest.mark.parametrize("path", FIELDS, ids=lambda p: ".".join(map(str, p)))
def test_every_field_bad_value_is_named_or_planned_right(path):
    base = _small()
    for label, value in VARIANTS.items():
        if value is None and isinstance(path[-1], int):
            continue  # a vector's component cannot be removed on its own (the vector's length is checked below)
        data = _with(base, path, value)
        try:
            config = parse_config(data, "c.yaml")
        except ConfigError as exc:
            msg = str(exc)
            assert "\n" not in msg and msg.startswith("c.yaml: "), (label, msg)
            named = [str(k) for k in path if isinstance(k, str)]
            assert named[-1] in msg or (named[-1] == "name" and "route.order" in msg), (label, path, msg)
            continue
        # accepted: a right plan, or one line saying why not
        try:
            plan = plan_mission(config)
        except MissionError as exc:
            assert "\n" not in str(exc), (label, str(exc))
            continue
        m = plan.after_metrics
        assert m.collision_free and m.margin_respected, (label, path, m)
        assert all(np.isfinite(v.position_enu_m).all() for v in plan.viewpoints)


def _girder_config(gap_m: float, outward=(0.0, 1.0, 0.0)) -> dict:
    """A 20 m beam along x with one point on its +y face, and a girder crossing the point's line of sight
    ``gap_m`` in front of it (thin, so the viewpoint itself is far from it)."""
    data = _small()
    data["solids"] = [
        {"kind": "box", "name": "beam", "center_m": [0.0, 0.0, 20.0], "size_m": [20.0, 1.0, 1.0]},
        {"kind": "box", "name": "cross girder", "center_m": [0.0, 0.5 + gap_m + 0.1, 20.0], "size_m": [0.6, 0.2, 6.0]},
    ]
    data["vulnerable_points"] = [
        {"name": "P1", "part": "beam face", "position_m": [0.0, 0.5, 20.0], "outward": list(outward)}
    ]
    data["route"]["order"] = ["P1"]
    return data


def _independent_sight_clear(scene: CraneScene, camera: np.ndarray, target: np.ndarray) -> bool:
    """Dense sampling (1 mm) of the line camera -> target: no point inside any solid except the last 2 cm."""
    n = int(np.linalg.norm(target - camera) / 0.001)
    s = np.linspace(0.0, 1.0, n)[:, None]
    pts = camera + s * (target - camera)
    keep = np.linalg.norm(pts - target, axis=1) > 0.02
    return bool((scene.signed_distance(pts[keep]) > 0.0).all())


@pytest.mark.parametrize("gap_m", [0.6, 0.9, 1.2])
def test_a_girder_across_the_line_of_sight_moves_the_viewpoint_or_fails(gap_m):
    config = parse_config(_girder_config(gap_m), "girder.yaml")
    scene = CraneScene.from_config(config)
    try:
        plan = plan_mission(config)
    except MissionError as exc:
        assert "P1" in str(exc) and "\n" not in str(exc)
        return
    vp = plan.viewpoints[0]
    assert vp.adjusted_deg > 0.0  # the configured direction is blocked by the girder
    assert _independent_sight_clear(scene, vp.position_enu_m, vp.target_enu_m)


def test_an_outward_vector_into_the_structure_never_looks_through_steel():
    """The sign error of the issue: outward -y points into the beam; the camera must not sit behind it."""
    data = _girder_config(3.0, outward=(0.0, -1.0, 0.0))
    data["solids"] = data["solids"][:1]
    config = parse_config(data, "sign.yaml")
    scene = CraneScene.from_config(config)
    try:
        plan = plan_mission(config)
    except MissionError as exc:
        assert "P1" in str(exc)
        return
    vp = plan.viewpoints[0]
    assert _independent_sight_clear(scene, vp.position_enu_m, vp.target_enu_m)


def test_a_point_inside_a_solid_is_an_error_naming_point_and_solid():
    data = _girder_config(3.0)
    data["vulnerable_points"][0]["position_m"] = [0.0, 0.2, 20.0]  # 0.3 m deep in the beam
    with pytest.raises(ConfigError, match=r"vulnerable_points\[P1\].position_m: 0.30 m inside solid 'beam'"):
        plan_mission(parse_config(data, "inside.yaml"))


def test_a_point_far_from_every_surface_is_a_warning():
    data = _girder_config(3.0)
    data["vulnerable_points"][0]["position_m"] = [0.0, 1.5, 20.0]  # 1 m off the beam's face
    plan = plan_mission(parse_config(data, "far.yaml"))
    assert any("P1 is 1.00 m from the nearest surface" in w for w in plan.warnings), plan.warnings


def test_a_take_off_point_inside_a_leg_names_route_start_and_its_coordinates():
    data = _small()
    leg = next(s for s in data["solids"] if s["kind"] == "cylinder")
    data["route"]["start_m"] = [leg["start_m"][0], leg["start_m"][1], 0.0]
    with pytest.raises(ConfigError, match=r"route.start_m: take-off point \(.*\) m is inside solid"):
        plan_mission(parse_config(data, "leg.yaml"))


def test_a_voxel_map_of_terabytes_is_refused_before_allocating():
    data = _small()
    data["solids"].append({"kind": "box", "name": "far shed", "center_m": [4000.0, 0.0, 2.0], "size_m": [1, 1, 1]})
    data["planning"]["voxel_m"] = 0.05
    with pytest.raises(ConfigError, match=r"planning.voxel_m: the voxel map would have .* cells"):
        plan_mission(parse_config(data, "huge.yaml"))


def test_implausible_altitude_and_heading_are_warned(tmp_path):
    data = _small()
    for p in data["vulnerable_points"]:
        p["position_m"][2] += 0.0
    data["planning"]["max_altitude_agl_m"] = 20.0  # the example's points are 25-40 m up
    data["site"]["heading_deg"] = 400.0
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    r = subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(path), "--out", str(tmp_path / "p"), "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert any("above planning.max_altitude_agl_m = 20 m" in w for w in out["warnings"])
    assert any("site.heading_deg: 400 is outside [0, 360)" in w for w in out["warnings"])
    assert "mission plan: warning:" in r.stderr
    assert out["after"]["margin_respected"] is True


def test_experiments_start_from_the_config_and_write_one_plan_each(tmp_path):
    data = _small()
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "plan",
            str(path),
            "--experiments",
            "3",
            "--out",
            str(tmp_path / "ex"),
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    start = data["route"]["start_m"]
    assert f"start {start[0]:g}, {start[1]:g}" in out["experiments"][0]["title"]
    for k in range(3):
        plan = json.loads((tmp_path / "ex" / f"experiment_{k + 1}" / "plan.json").read_text())
        assert plan["config"]["route"]["start_m"][:2] == pytest.approx(
            [float(v) for v in out["experiments"][k]["title"].split("start ")[1].rstrip(")").split(", ")]
        )
    # every take-off point keeps the margin from the crane (the old fixed 20 m ring could land in a wide crane's legs)
    config = parse_config(data, "c.yaml")
    scene = CraneScene.from_config(config)
    for e in out["experiments"]:
        xy = [float(v) for v in e["title"].split("start ")[1].rstrip(")").split(", ")]
        assert scene.signed_distance(crane_to_enu(np.array([[xy[0], xy[1], 1.0]]), config.site.heading_deg))[0] >= 2.0
