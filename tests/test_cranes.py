"""The parametric cranes (mission/cranes/): each type planned at three poses (and a part of the slewed portal flown),
collision-free with every inspection point seen along a clear line of sight (checked here on the scene, not from the
planner's own flags alone); the points and solids follow the pose (a slew is a rotation about the slewing axis, a
luff keeps the nose level, a raised STS boom turns about its hinge); the default poses against the hand models
(configs/portal_crane.yaml, configs/sts_crane.yaml); bad dimensions and poses are one line at the CLI; the plan file
keeps the pose."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from mavshared.errors import ConfigError
from mission.config import load_config, parse_config
from mission.cranes.portal_jib import (
    SMALL_ROD_AT,
    PortalJibDimensions,
    PortalJibPose,
    linkages,
    portal_jib_solids_and_points,
)
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import load_plan, save_plan
from mission.planning.scene import CraneScene

REPO = Path(__file__).resolve().parents[1]
CONFIGS = {t: REPO / "configs" / f"{t}_parametric.yaml" for t in ("portal_jib", "sts", "rtg")}
#: the hand models' pins and joints are given to the centimetre; a point of the parametric crane's reference pose
#: that the derivation does not move lies within this of its hand-typed position
HAND_TOLERANCE_M = 0.05


def _config(kind: str, **pose: float | None) -> dict:
    data = yaml.safe_load(CONFIGS[kind].read_text())
    data["crane"]["pose"] = pose
    return data


POSES = [
    ("portal_jib", {"slew_deg": 0.0, "luff_deg": 40.0}),
    ("portal_jib", {"slew_deg": 120.0, "luff_deg": 55.0}),
    ("portal_jib", {"slew_deg": 250.0, "luff_deg": 70.0}),
    ("sts", {"boom_angle_deg": 0.0, "trolley_m": 30.0, "spreader_m": 20.0}),
    ("sts", {"boom_angle_deg": 45.0, "trolley_m": -10.0, "spreader_m": None}),
    ("sts", {"boom_angle_deg": 80.0, "trolley_m": 5.0, "spreader_m": 40.0}),
    ("rtg", {"trolley_m": -8.0, "spreader_m": 4.0}),
    ("rtg", {"trolley_m": 0.0, "spreader_m": None}),
    ("rtg", {"trolley_m": 8.0, "spreader_m": 12.0}),
]


@pytest.mark.parametrize("kind, pose", POSES, ids=[f"{k}-{'-'.join(f'{v}' for v in p.values())}" for k, p in POSES])
def test_each_type_plans_collision_free_and_sees_every_point(kind, pose):
    plan = plan_mission(parse_config(_config(kind, **pose), kind))
    config = plan.config
    scene = CraneScene.from_config(config)
    margin = config.planning.safety_margin_m
    assert plan.warnings == []
    assert sorted(v.name for v in plan.viewpoints) == sorted(p.name for p in config.vulnerable_points)
    m = plan.after_metrics
    assert m.collision_free and m.margin_respected and plan.corridor_contained, m
    assert m.min_clearance_m >= margin
    # the whole trajectory sampled every 5 cm of time keeps the margin (independent of the planner's own check)
    t = np.arange(0.0, plan.after.duration_s, 0.05)
    assert scene.signed_distance(plan.after.evaluate(t)).min() >= margin - 1e-6
    for v in plan.viewpoints:
        assert np.linalg.norm(v.position_enu_m - v.target_enu_m) == pytest.approx(plan.d_work_m, abs=1e-9)
        assert abs(scene.signed_distance(v.target_enu_m[None])[0]) <= 0.05, v.name  # the point is on the steel
        # the line of sight, sampled every 5 mm, touches no steel before the last 2 cm
        s = np.linspace(0.0, 1.0, int(plan.d_work_m / 0.005))[:, None]
        line = v.position_enu_m + s * (v.target_enu_m - v.position_enu_m)
        line = line[np.linalg.norm(line - v.target_enu_m, axis=1) > 0.02]
        assert scene.signed_distance(line).min() > 0.0, v.name


GRID = (
    [
        ("portal_jib", {"slew_deg": s, "luff_deg": lf})
        for s in (0.0, 90.0, 200.0, 315.0)
        for lf in (40, 47, 55, 62, 69, 75)
    ]
    + [
        ("sts", {"boom_angle_deg": b, "trolley_m": t, "spreader_m": sp})
        for b in (0.0, 25.0, 50.0, 85.0)
        for t in (-30.0, 0.0, 13.0)
        for sp in (None, 2.0, 44.0)
    ]
    + [("sts", {"boom_angle_deg": 0.0, "trolley_m": t, "spreader_m": 2.0}) for t in (30.0, 60.0)]
    + [("rtg", {"trolley_m": t, "spreader_m": sp}) for t in (-8.0, 0.0, 8.0) for sp in (None, 0.0, 16.7)]
)


def test_every_pose_on_a_grid_has_its_points_on_the_steel_and_a_clear_view():
    """Over the poses' whole ranges (not only the three planned), each point is on its member's surface and has a
    viewpoint at the working distance, clear of the margin, with a clear line of sight (the planner's own placement,
    which raises otherwise); the take-off column stays clear."""
    from mission.planning.camera import check_points_on_surfaces, place_viewpoints
    from mission.planning.pipeline import check_takeoff_point

    for kind, pose in GRID:
        config = parse_config(_config(kind, **pose), f"{kind} {pose}")
        scene = CraneScene.from_config(config)
        assert check_points_on_surfaces(config, scene) == [], (kind, pose)
        check_takeoff_point(config, scene, config.route.start_m)
        p = config.planning
        views = place_viewpoints(config, scene, p.safety_margin_m + p.voxel_m * math.sqrt(3) / 2)
        assert len(views) == len(config.vulnerable_points)


def _expanded(kind: str, **pose):
    c = parse_config(_config(kind, **pose), kind)
    return {s.name: s for s in c.solids}, {p.name: p for p in c.vulnerable_points}


def test_a_slew_turns_the_upper_works_about_the_slewing_axis_and_the_portal_stays():
    solids0, points0 = _expanded("portal_jib", slew_deg=0.0, luff_deg=50.0)
    solids90, points90 = _expanded("portal_jib", slew_deg=90.0, luff_deg=50.0)
    for name, p in points0.items():  # a quarter turn counter-clockwise: (x, y) -> (-y, x)
        x, y, z = p.position_m
        assert points90[name].position_m == pytest.approx((-y, x, z), abs=1e-5), name
        ox, oy, oz = p.outward
        assert points90[name].outward == pytest.approx((-oy, ox, oz), abs=1e-6), name
    for name in ("portal leg front-left", "portal girder", "slewing platform"):
        assert solids90[name] == solids0[name]
    assert solids90["boom"].yaw_deg == pytest.approx(90.0)
    assert solids90["boom"].center_m == pytest.approx(
        (-solids0["boom"].center_m[1], solids0["boom"].center_m[0], solids0["boom"].center_m[2]), abs=1e-5
    )


def test_the_nose_luffs_level_and_the_boom_points_follow_the_boom():
    """Level luffing: over the whole luff range the outreach changes by more than 15 m while the nose's height
    changes by under a tenth of that (a plain boom's tip would rise 9.7 m from 40 to 75 deg, 30 m * (sin 75 - sin
    40)), and stays within 1 m of its level; the boom's points stay at their distances from the root hinge."""
    d = PortalJibDimensions()
    jib, _ = linkages(d)
    noses = np.array([jib.solve(math.radians(a))[2] for a in np.arange(d.luff_min_deg, d.luff_max_deg + 0.1, 1.0)])
    outreach_change = noses[0, 0] - noses[-1, 0]
    assert outreach_change > 15.0
    assert np.ptp(noses[:, 1]) < 0.1 * outreach_change, noses[:, 1]
    assert np.abs(noses[:, 1] - d.nose_height_m).max() <= 1.0
    hinge = np.array([d.boom_hinge_m[0], 0.9, d.boom_hinge_m[1]])
    for luff in (40.0, 57.0, 75.0):
        _, points = portal_jib_solids_and_points(d, PortalJibPose(luff_deg=luff))
        by = {p["name"]: np.array(p["position_m"]) for p in points}
        assert np.linalg.norm(by["L8"] - hinge) == pytest.approx(SMALL_ROD_AT * d.boom_length_m, abs=1e-5)
        angle = math.degrees(math.atan2(by["L6"][2] - hinge[2], by["L6"][0] - hinge[0]))
        assert angle == pytest.approx(luff, abs=1.0)  # L6 is 1.1 m down the boom from its tip, on its face


def test_a_raised_sts_boom_turns_about_its_hinge():
    _, down = _expanded("sts", boom_angle_deg=0.0, trolley_m=0.0)
    _, up = _expanded("sts", boom_angle_deg=60.0, trolley_m=0.0)
    hinge = np.array([16.0, 0.0, 48.0])  # rail gauge 30 m: the hinge 1 m waterside of the rail, on the girders
    for name in ("S3", "S4", "S5", "S6", "S7"):
        r0, r1 = np.array(down[name].position_m) - hinge, np.array(up[name].position_m) - hinge
        assert np.linalg.norm(r1) == pytest.approx(np.linalg.norm(r0), abs=1e-5), name
        assert r1[1] == pytest.approx(r0[1])
        turned = math.degrees(math.atan2(r1[2], r1[0]) - math.atan2(r0[2], r0[0]))
        assert turned == pytest.approx(60.0, abs=1e-3), name
    for name in ("S1", "S2", "S12", "S14", "S15"):  # the portal, A-frame and backreach stay
        assert up[name] == down[name]


def test_the_default_sts_is_the_hand_model():
    solids, points = _expanded("sts", boom_angle_deg=0.0, trolley_m=0.0)
    hand = load_config(REPO / "configs" / "sts_crane.yaml")
    for s in hand.solids:
        assert solids[s.name] == s, s.name
    for p in hand.vulnerable_points:
        assert points[p.name].position_m == pytest.approx(p.position_m, abs=1e-9), p.name
        assert points[p.name].outward == pytest.approx(p.outward), p.name
    assert set(solids) == {s.name for s in hand.solids}
    assert set(points) - {p.name for p in hand.vulnerable_points} == {"S21", "S22"}  # the girder splices


def test_the_default_portal_against_the_hand_model():
    """The reference pose (slew 0, boom 62.15 deg) against configs/portal_crane.yaml. The portal, slewing platform,
    machine house, A-frame, boom and nose point (and so L3, L6, L7, L9) are the hand model's within 5 cm. The
    linkage's moving ends are not (docs/crane_model.md): the hand model's pull rod only closes from 55 deg of boom up
    and its balance beam only by reaching over the boom, so the derived linkage moves L1, L2, L4, L5 and L8 by
    0.5-4.5 m."""
    solids, points = _expanded("portal_jib", slew_deg=0.0, luff_deg=62.15)
    hand = load_config(REPO / "configs" / "portal_crane.yaml")
    hand_solids = {s.name: s for s in hand.solids}
    for name in (
        "portal leg front-left",
        "portal leg rear-right",
        "portal girder",
        "slewing platform",
        "machine house",
    ):
        assert solids[name] == hand_solids[name], name
    for name in ("A-frame front leg left", "A-frame rear leg right", "A-frame apex"):
        assert solids[name] == hand_solids[name], name
    assert solids["boom"].center_m == pytest.approx(hand_solids["boom"].center_m, abs=HAND_TOLERANCE_M)
    assert solids["boom"].pitch_deg == pytest.approx(hand_solids["boom"].pitch_deg, abs=0.1)
    for p in hand.vulnerable_points:
        d = math.dist(points[p.name].position_m, p.position_m)
        if p.name[1:] in ("3", "6", "7", "9"):
            assert d <= HAND_TOLERANCE_M, (p.name, d)
        else:
            assert d <= 4.6, (p.name, d)  # L1 0.5 m, L2 1.4 m, L4 4.1 m, L5 3.4 m, L8 4.5 m
        assert points[p.name].outward == pytest.approx(p.outward), p.name


def _plan_cli(tmp_path: Path, data: dict, *extra: str) -> subprocess.CompletedProcess:
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    return subprocess.run(
        [sys.executable, "-m", "mission", "plan", str(path), "--out", str(tmp_path / "p"), *extra],
        capture_output=True,
        text=True,
        cwd=REPO,
    )


BAD = [
    ("portal_jib", {"slew_deg": 0.0, "luff_deg": 80.0}, None, "crane.pose.luff_deg: 80 deg is outside the linkage's"),
    ("portal_jib", None, ("boom_lenght_m", 30.0), "crane.dimensions.boom_lenght_m: Extra inputs are not permitted"),
    ("portal_jib", None, ("luff_min_deg", 80.0), "luff_min_deg (80) must be below luff_max_deg (75)"),
    ("sts", {"boom_angle_deg": 45.0, "trolley_m": 30.0}, None, "crane.pose.trolley_m: 30 m is outside"),
    ("sts", {"boom_angle_deg": 90.0}, None, "crane.pose.boom_angle_deg: Input should be less than or equal to 85"),
    ("rtg", {"trolley_m": 0.0, "spreader_m": 30.0}, None, "crane.pose.spreader_m: 30 m is above the lift height"),
    ("rtg", None, ("span_m", -3.0), "crane.dimensions.span_m: Input should be greater than 0"),
    ("rtg", None, ("type", "lattice"), "crane.type: 'lattice' is not one of portal_jib, sts, rtg"),
    # the take-off point stays where the site frame has it: a spreader lowered onto it is refused
    (
        "sts",
        {"trolley_m": 0.0, "spreader_m": 1.0},
        ("start", [0.0, 0.0, 0.0]),
        "route.start_m: take-off point (0, 0, 0) m is",
    ),
]


@pytest.mark.parametrize("kind, pose, dim, message", BAD, ids=[b[3][:40] for b in BAD])
def test_bad_dimensions_and_poses_are_one_line_at_the_cli(tmp_path, kind, pose, dim, message):
    data = yaml.safe_load(CONFIGS[kind].read_text())
    if pose is not None:
        data["crane"]["pose"] = pose
    if dim is not None and dim[0] == "start":
        data["route"]["start_m"] = dim[1]
    elif dim is not None and dim[0] == "type":
        data["crane"]["type"] = dim[1]
    elif dim is not None:
        data["crane"]["dimensions"][dim[0]] = dim[1]
    r = _plan_cli(tmp_path, data)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert message in lines[0], lines[0]
    assert not (tmp_path / "p").exists()  # nothing half-written


def test_extra_solids_beside_the_crane_block_are_planned_around_and_kept(tmp_path):
    """A container stack beside the RTG (an extra box, and a mesh file given relative to the config): the config's
    solids are the crane's then the extras; the plan keeps clear of the stack and, saved and read back, has the same
    config; an extra solid named as one of the crane's, or vulnerable points beside the block, are refused in one
    line."""
    data = yaml.safe_load(CONFIGS["rtg"].read_text())
    own = parse_config(yaml.safe_load(CONFIGS["rtg"].read_text()), "c")
    # a stack of containers in the way from the take-off point to the gantry's first viewpoint
    stack = {"kind": "box", "name": "container stack", "center_m": [8.0, 9.0, 3.0], "size_m": [2.4, 2.4, 6.0]}
    trimesh.creation.box(extents=[1.0, 1.0, 8.0]).export(tmp_path / "mast.stl")
    mast = {"kind": "mesh", "name": "mast", "file": "mast.stl", "transform": {"translation_m": [0.0, 30.0, 4.0]}}
    data["solids"] = [stack, mast]
    (tmp_path / "rtg_yard.yaml").write_text(yaml.safe_dump(data))
    config = load_config(tmp_path / "rtg_yard.yaml")
    assert [s.name for s in config.solids] == [s.name for s in own.solids] + ["container stack", "mast"]
    assert config.vulnerable_points == own.vulnerable_points
    assert Path(config.solids[-1].file).is_absolute()
    plan = plan_mission(config)
    assert plan.after_metrics.margin_respected and plan.corridor_contained
    stack_only = CraneScene.from_config(config.model_copy(update={"solids": [config.solids[-2]]}))
    straight = plan.start_enu_m + np.linspace(0.0, 1.0, 500)[:, None] * (
        plan.viewpoints[0].position_enu_m - plan.start_enu_m
    )
    assert stack_only.signed_distance(straight).min() < 0.0  # the direct way goes through the stack
    t = np.linspace(0.0, plan.after.duration_s, 20000)
    assert stack_only.signed_distance(plan.after.evaluate(t)).min() >= config.planning.safety_margin_m
    save_plan(plan, tmp_path / "p")
    assert load_plan(tmp_path / "p").config == config
    for bad, message in (
        ({**data, "solids": [{**stack, "name": own.solids[0].name}]}, f"(solid '{own.solids[0].name}' is the crane's)"),
        (
            {**data, "vulnerable_points": [{"name": "x", "part": "p", "position_m": [0, 0, 1], "outward": [1, 0, 0]}]},
            "not its own",
        ),
    ):
        with pytest.raises(ConfigError, match=re.escape(message)):
            parse_config(bad, "c")


def test_the_plan_keeps_the_pose_and_the_preflight_says_how_to_park(tmp_path):
    r = _plan_cli(tmp_path, yaml.safe_load(CONFIGS["portal_jib"].read_text()))
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0].startswith("crane: portal_jib, slewed 120 deg, boom luffed to 45 deg (outreach ")
    assert "warning" not in r.stderr
    plan_json = json.loads((tmp_path / "p" / "plan.json").read_text())
    assert plan_json["crane"].startswith("portal_jib, slewed 120 deg, boom luffed to 45 deg")
    assert plan_json["config"]["crane"]["pose"] == {"slew_deg": 120.0, "luff_deg": 45.0}
    back = load_plan(tmp_path / "p")  # the recorded solids are checked against the crane's expansion
    assert back.config == load_config(CONFIGS["portal_jib"])
    # the pre-flight line comes before the link is tried; site.heading_deg 90 (east) slewed 120 deg counter-clockwise:
    # the boom points 30 deg west of north (nothing listens on the discard port)
    up = subprocess.run(
        [
            sys.executable,
            "-m",
            "mission",
            "upload",
            str(tmp_path / "p"),
            "--connect",
            "udpout:127.0.0.1:9",
            "--timeout",
            "0.5",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert up.returncode != 0
    assert (
        "mission: the crane must be parked: slewed to 120 deg (boom pointing 330 deg from north), boom at 45 deg"
        in up.stderr
    ), up.stderr


def test_a_plan_with_other_solids_for_its_crane_is_refused(tmp_path):
    plan = plan_mission(load_config(CONFIGS["rtg"]))
    save_plan(plan, tmp_path / "p")
    path = tmp_path / "p" / "plan.json"
    data = json.loads(path.read_text())
    data["config"]["solids"][0]["size_m"][0] += 1.0
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="not its own"):
        load_plan(path)


def test_a_part_of_the_slewed_portal_is_flown(tmp_path):
    """The nose of the parametric portal crane, slewed 120 deg with the boom at 45 deg (L6, L7: the boom's upper end
    and the nose beam's front end, 34 m out and 35 m up), flown in offboard on the built-in SITL (PX4 flavour,
    autopilot-true), each program in its own process: both viewpoints reached with an image each, never closer to
    the crane than the margin."""
    from harness.fidelity import fly_builtin

    data = yaml.safe_load(CONFIGS["portal_jib"].read_text())
    data["route"].update(order=["L6", "L7"], optimise_order=False)  # the route's order: only these two points
    plan = plan_mission(parse_config(data, "portal part"))
    assert [v.name for v in plan.viewpoints] == ["L6", "L7"]
    save_plan(plan, tmp_path / "plan")
    flight = fly_builtin(tmp_path / "plan", "px4", 5.0, log=tmp_path / "f.jsonl", timeout_s=400)
    assert flight["exit"] in (0, 3), flight["error"]
    rep = flight["report"]
    assert not [v for v in rep["violations"] if "of the crane" in v], rep["violations"]
    assert rep["closest_to_crane_m"] >= plan.config.planning.safety_margin_m, rep["closest_to_crane_m"]
    assert all(v["reached"] for v in rep["viewpoints"]), rep["viewpoints"]
    assert rep["images_captured"] == 2


def test_plan_json_carries_the_pose_and_stdout_stays_json(tmp_path):
    r = _plan_cli(tmp_path, yaml.safe_load(CONFIGS["rtg"].read_text()), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)  # the pose line went to stderr
    assert out["crane"] == "rtg, trolley at 5 m, spreader at 10 m"
    assert "crane: rtg, trolley at 5 m, spreader at 10 m" in r.stderr
    assert out["warnings"] == [] and out["after"]["margin_respected"] is True
