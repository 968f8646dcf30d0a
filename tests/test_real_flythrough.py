"""Capture on the move on the real autopilots (issue #26): the boom's left face (L6, L5, L4, L7) flown through offboard
on a fresh real PX4 SIH / ArduCopter SITL with ``sitl camera`` on its camera link (harness/real_imaging.py): one
image at each viewpoint, each exposure within the corridor's half-width of its viewpoint, within 10 % of d_work and
within the camera's blur bound."""

from __future__ import annotations

import pytest
from realutil import REAL_SPEED, require
from test_flythrough import _data

from harness.real_imaging import fly_real_imaging
from mission.config import parse_config
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots

NAMES = ("L6", "L5", "L4", "L7")


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_a_fly_through_images_each_viewpoint_within_the_corridor(flavour, tmp_path):
    require(flavour)
    plan = plan_mission(parse_config(_data(NAMES), "boom"))
    save_plan(plan, tmp_path / "plan")
    flight = fly_real_imaging(tmp_path / "plan", flavour, REAL_SPEED, tmp_path / "f.jsonl", timeout_s=600)
    assert flight["exit"] in (0, 3), flight["error"]  # 3: flown, with violations (PX4 SIH's tracking, as it does)
    rep = flight["report"]
    assert not [v for v in rep["violations"] if "image" in v], rep["violations"]
    assert rep["images_captured"] == len(NAMES)
    shots = rep["exposures"]
    print(flavour, rep["exposure_summary"])
    assert [e["name"] for e in shots] == list(NAMES)
    half = plan.config.planning.corridor_half_width_m
    for e in shots:
        assert e["position_error_m"] <= half, e
        assert abs(e["working_distance_m"] - plan.d_work_m) <= 0.1 * plan.d_work_m, e
        assert e["blur_px"] <= plan.config.camera.max_blur_px, e
