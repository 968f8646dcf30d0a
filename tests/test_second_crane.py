"""A second crane of another type (configs/sts_crane.yaml, a ship-to-shore container gantry crane: 30 solids, 20
points), so the planner is not tuned to the example portal crane (issue #11): planned whole, every viewpoint checked
independently (working distance, clearance, a clear line of sight), and a part of it flown on the built-in SITL.
Its exports are tested with the portal crane's in tests/test_exports.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from harness.fidelity import fly_builtin
from mission.config import load_config, parse_config
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan
from mission.planning.scene import CraneScene

REPO = Path(__file__).resolve().parents[1]
STS = REPO / "configs" / "sts_crane.yaml"


@pytest.fixture(scope="module")
def sts_plan():
    return plan_mission(load_config(STS))


def test_the_sts_crane_is_planned_with_every_viewpoint_right(sts_plan):
    plan = sts_plan
    config = plan.config
    scene = CraneScene.from_config(config)
    assert [v.name for v in plan.viewpoints] == [p.name for p in config.vulnerable_points]
    margin = config.planning.safety_margin_m
    for v in plan.viewpoints:
        assert np.linalg.norm(v.position_enu_m - v.target_enu_m) == pytest.approx(plan.d_work_m, abs=1e-9)
        assert scene.signed_distance(v.position_enu_m[None])[0] >= margin
        # the line of sight, sampled every 5 mm, touches no steel before the last 2 cm
        s = np.linspace(0.0, 1.0, int(plan.d_work_m / 0.005))[:, None]
        line = v.position_enu_m + s * (v.target_enu_m - v.position_enu_m)
        line = line[np.linalg.norm(line - v.target_enu_m, axis=1) > 0.02]
        assert scene.signed_distance(line).min() > 0.0, v.name
    m = plan.after_metrics
    assert m.collision_free and m.margin_respected and plan.corridor_contained, m
    # the whole trajectory, sampled every 5 cm of time, keeps the margin (an independent check of the clearance)
    t = np.arange(0.0, plan.after.duration_s, 0.05)
    assert scene.signed_distance(plan.after.evaluate(t)).min() >= margin - 1e-6
    assert plan.warnings == []


def test_a_part_of_the_sts_crane_is_flown(tmp_path):
    """The boom tip (S5, S6, S7, 66 m out over the water) flown in GUIDED on the built-in SITL (ArduPilot flavour,
    autopilot-true: it reaches every viewpoint as the real ArduCopter does), each program in its own process: all
    three viewpoints reached, one image each, never closer to the crane than the margin."""
    data = yaml.safe_load(STS.read_text())
    keep = ("S5", "S6", "S7")
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in keep]
    plan = plan_mission(parse_config(data, "sts part"))
    save_plan(plan, tmp_path / "plan")
    flight = fly_builtin(tmp_path / "plan", "ardupilot", 5.0, log=tmp_path / "f.jsonl", timeout_s=400)
    assert flight["exit"] in (0, 3), flight["error"]
    rep = flight["report"]
    assert not [v for v in rep["violations"] if "of the crane" in v], rep["violations"]
    assert rep["closest_to_crane_m"] >= plan.config.planning.safety_margin_m, rep["closest_to_crane_m"]
    assert [v["name"] for v in rep["viewpoints"]] == list(keep)
    assert all(v["reached"] for v in rep["viewpoints"]), rep["viewpoints"]
    assert rep["images_captured"] == 3
