"""Capture on the move on the real autopilots (issue #26): the boom's left face (L6, L5, L4, L7) flown through offboard
on a fresh real PX4 SIH / ArduCopter SITL with ``sitl camera`` on its camera link (harness/real_imaging.py): one
image at each viewpoint, each exposure within the corridor's half-width of its viewpoint, within 10 % of d_work and
within the camera's blur bound; and the default crane's fly-through mission flown in AUTO on the real ArduCopter
within those bounds (PX4 SIH's estimate reads exposures off their viewpoints in AUTO hover too: docs/flight.md)."""

from __future__ import annotations

import pytest
from realutil import REAL_SPEED, require
from test_flythrough import _data, assert_exposures_within_bounds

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
    assert_exposures_within_bounds(plan, shots)


def test_an_auto_fly_through_on_the_real_arducopter_images_each_viewpoint_within_the_bounds(tmp_path):
    """The default crane's fly-through mission (mission/flight/items/passes.py: each passed viewpoint a fast
    waypoint with its brake point after it) exported, uploaded and flown in AUTO on a fresh real ArduCopter with its
    servo camera: one image per viewpoint, each within the corridor half-width of its viewpoint, within 10 % of d_work
    and within the blur bound (the vehicle's speed and heading rate at the image)."""
    from harness.fidelity_auto import fly_auto_real

    require("ardupilot")
    plan = plan_mission(parse_config(_data(), "crane"))
    save_plan(plan, tmp_path / "plan")
    flight = fly_auto_real(tmp_path / "plan", "ardupilot", REAL_SPEED, tmp_path / "f.jsonl", timeout_s=1200)
    assert flight["exit"] == 0, flight["error"]
    rep = flight["report"]
    print(rep["exposure_summary"], rep.get("inspection_duration_s"))
    assert rep["images_captured"] == len(plan.viewpoints)
    assert sorted(e["name"] for e in rep["exposures"]) == sorted(v.name for v in plan.viewpoints)
    assert_exposures_within_bounds(plan, rep["exposures"])


def test_an_auto_fly_through_on_the_real_px4_images_each_viewpoint_at_its_working_distance(tmp_path):
    """The same on a fresh real PX4 SIH with ``sitl camera`` (each passed viewpoint: approach point, DO_CHANGE_SPEED,
    the pass waypoint past it): one image per viewpoint, each within 10 % of d_work. Its corridor and blur bounds are
    not asserted: by SIH's own estimate its hover misses them too (docs/flight.md)."""
    from harness.fidelity_auto import fly_auto_real

    require("px4")
    plan = plan_mission(parse_config(_data(), "crane"))
    save_plan(plan, tmp_path / "plan")
    flight = fly_auto_real(tmp_path / "plan", "px4", REAL_SPEED, tmp_path / "f.jsonl", timeout_s=1200)
    assert flight["exit"] in (0, 3), flight["error"]  # 3: flown, with violations (a pass off its line by > 0.3 m)
    rep = flight["report"]
    print(rep["exposure_summary"], rep.get("inspection_duration_s"))
    assert not [v for v in rep["violations"] if "image" in v], rep["violations"]
    assert rep["images_captured"] == len(plan.viewpoints)
    assert sorted(e["name"] for e in rep["exposures"]) == sorted(v.name for v in plan.viewpoints)
    for e in rep["exposures"]:
        assert abs(e["working_distance_m"] - plan.d_work_m) <= 0.1 * plan.d_work_m, e
