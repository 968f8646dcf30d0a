"""Our .plan and .waypoints as the crews' tools read them: each loader of tests/loaders/ (Mission Planner's
ExtLibs/Utilities/MissionFile.cs ``WaypointFile.ReadWaypointFile`` and ``MissionFile.ReadFile`` +
``ConvertToLocationwps``; QGroundControl's src/MissionManager ``MissionController::_loadJsonMissionFileV2`` /
``_loadTextMissionFile``; pymavlink's own ``mavwp.MAVWPLoader.load``), both cranes, both firmwares: every line kept
unchanged (params as the firmware reads them, positions to 1e-7 deg / 1 mm) and the straight path through the kept
navigation items at least the safety margin from the steel. QGC's plain-text reader is the one exception, by its own
defect (issue 13167): it loses the line after the take-off, which the export says when it writes the file."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from loaders import dotnet, mission_planner, qgc
from loaders.check import kept_path_clearance_m
from loaders.readers import READERS, measure, mission_planner_waypoints
from test_exports import CONFIG

from mavshared.errors import MissionError
from mission.config import load_config
from mission.flight.items.build import build_mission
from mission.flight.items.px4_auto import PX4_ACCEPTANCE_RADIUS_M
from mission.outputs.export import export_text
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan

CRANES = ("portal_crane.yaml", "sts_crane.yaml")


@pytest.fixture(scope="session")
def plans():
    """Each crane planned once for the session."""
    return {name: plan_mission(load_config(CONFIG.parent / name)) for name in CRANES}


@pytest.fixture(scope="session")
def measured(plans):
    """readers.measure per crane and firmware (bench/crew_files.py prints the same)."""
    return {
        (name, fw): (plan, build_mission(plan, flavour=fw), measure(plan, build_mission(plan, flavour=fw), fw))
        for name, plan in plans.items()
        for fw in ("px4", "ardupilot")
    }


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("crane", CRANES)
@pytest.mark.parametrize("loader", [n for n in READERS if n != "qgc_waypoints"])
def test_every_line_kept_and_the_kept_path_clears_the_crane(measured, crane, firmware, loader):
    plan, ms, result = measured[(crane, firmware)]
    r = result[loader]
    assert "refused" not in r, r
    assert (r["kept"], r["dropped_lines"], r["differences"]) == (len(ms.mission), 0, 0), r["first_difference"]
    assert r["kept_path_clearance_m"] >= plan.config.planning.safety_margin_m


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("crane", CRANES)
def test_qgc_waypoints_loses_only_the_line_after_the_take_off(measured, crane, firmware):
    """QGC issue 13167: the line after NAV_TAKEOFF is not kept (PX4: the start waypoint at the take-off's own
    position; ArduPilot: the DO_CHANGE_SPEED). The path it keeps still clears the crane; the export says it."""
    plan, ms, result = measured[(crane, firmware)]
    r = result["qgc_waypoints"]
    assert (r["kept"], r["dropped_lines"]) == (len(ms.mission) - 1, 1)
    takeoff = next(i for i, it in enumerate(ms.mission) if it.command == 22)
    kept = READERS["qgc_waypoints"][1](export_text(plan, ms, "waypoints", firmware))
    expected = ms.mission[: takeoff + 1] + ms.mission[takeoff + 2 :]
    assert [it.command for it in kept.items] == [it.command for it in expected]
    assert r["kept_path_clearance_m"] >= plan.config.planning.safety_margin_m


def test_mission_planner_drops_a_nan_line_and_what_is_left_flies_into_the_crane(plans):
    """The defect of issue 22, reproduced on the emulated reader: .NET Framework's double.Parse takes "NaN" only;
    the transit waypoints written with "nan" are dropped and the straight line left passes inside the margin."""
    assert dotnet.parse_double("NaN") != dotnet.parse_double("NaN")
    for bad in ("nan", "-nan", "inf", "1e999", "1.5.2", ""):
        with pytest.raises(dotnet.FormatError):
            dotnet.parse_double(bad)
    assert dotnet.parse_double("-Infinity") == float("-inf") and dotnet.parse_double(" 1,000.5 ") == 1000.5
    with pytest.raises(dotnet.FormatError):
        dotnet.parse_single("1e39")
    plan = plans["portal_crane.yaml"]
    ms = build_mission(plan)
    lines = export_text(plan, ms, "waypoints").splitlines()
    # the waypoints flown through a leg's interior (the ones that route around the crane), written as NaN had them
    radius = f"{PX4_ACCEPTANCE_RADIUS_M:.8f}"
    interior = [
        n
        for n, ln in enumerate(lines[2:-1], start=2)
        if ln.split("\t")[3] == "16"
        and ln.split("\t")[5] == radius
        and ln.split("\t")[8:10] != lines[n + 1].split("\t")[8:10]
    ]  # not a viewpoint's arrival (the viewpoint's own waypoint follows it at the same place)
    assert interior
    for n in interior:
        f = lines[n].split("\t")
        lines[n] = "\t".join(f[:7] + ["nan"] + f[8:])
    kept = mission_planner_waypoints("\n".join(lines) + "\n")
    assert kept.dropped_lines == len(interior) and len(kept.items) == len(ms.mission) - len(interior)
    assert kept_path_clearance_m(plan, kept) < plan.config.planning.safety_margin_m


def test_mission_planner_refuses_a_fractional_speed_and_takes_ours(plans):
    """Mission Planner's ``Mission.cruiseSpeed`` is an ``int``: Newtonsoft throws on 3.0, so we write 3."""
    plan = plans["sts_crane.yaml"]
    doc = json.loads(export_text(plan, build_mission(plan), "plan"))
    assert isinstance(doc["mission"]["cruiseSpeed"], int) and isinstance(doc["mission"]["hoverSpeed"], int)
    mission_planner.read_plan_file(doc)
    doc["mission"]["cruiseSpeed"] = 3.0
    with pytest.raises(mission_planner.PlanReadError, match="mission.cruiseSpeed"):
        mission_planner.read_plan_file(doc)


def test_qgc_plan_required_keys_and_versions(plans):
    plan = plans["portal_crane.yaml"]
    doc = json.loads(export_text(plan, build_mission(plan), "plan"))
    qgc.load_plan(doc)
    for mutate, expect in (
        (lambda d: d["mission"].pop("firmwareType"), "firmwareType"),
        (lambda d: d.__setitem__("version", 2), "version 2"),
        (lambda d: d["geoFence"].__setitem__("version", 1), "geoFence"),
        (lambda d: d["mission"]["items"][0]["params"].pop(), "params"),
    ):
        d = json.loads(json.dumps(doc))
        mutate(d)
        with pytest.raises(qgc.QgcLoadError, match=expect):
            qgc.load_plan(d)


def test_no_nan_anywhere_and_a_nan_is_refused(plans):
    from dataclasses import replace

    plan = plans["sts_crane.yaml"]
    for fw in ("px4", "ardupilot"):
        ms = build_mission(plan, flavour=fw)
        assert all(p == p for it in ms.mission for p in it.params)
        assert "nan" not in export_text(plan, ms, "waypoints", fw).lower()
        doc = json.loads(export_text(plan, ms, "plan", fw))
        assert all(v is not None for it in doc["mission"]["items"] for v in it["params"])
    bad = replace(ms, mission=[replace(ms.mission[3], param4=float("nan"))] + ms.mission[4:])
    with pytest.raises(MissionError, match="param4"):
        export_text(plan, bad, "waypoints")


def test_export_cli_says_the_qgc_take_off_line(plans, tmp_path):
    save_plan(plans["portal_crane.yaml"], tmp_path / "plan")
    r = subprocess.run(
        [sys.executable, "-m", "mission", "export", str(tmp_path / "plan"), "--out", str(tmp_path / "m.waypoints")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "13167" in r.stdout and "open the .plan in QGroundControl" in r.stdout


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("crane", CRANES)
def test_a_qgc_resave_keeps_our_items_but_the_capture_sequence_numbers(measured, crane, firmware):
    """QGC folds our first DO_CHANGE_SPEED (PX4 only: ArduPilot's comes after its take-off) into Mission Start and
    each IMAGE_START_CAPTURE into its viewpoint's camera section, and writes them back as its sections make them: the
    same items in the same places, except each capture's param4 (our sequence number 1..N, which a MAVLink camera
    uses to tell a re-sent command from a new one) becomes 0, "no sequence number"."""
    from loaders.check import differences
    from loaders.readers import qgc_plan_resaved

    plan, ms, _ = measured[(crane, firmware)]
    kept = qgc_plan_resaved(export_text(plan, ms, "plan", firmware), firmware)
    assert [(it.command, it.frame, it.x, it.y) for it in kept.items] == [
        (it.command, it.frame, it.x, it.y) for it in ms.mission
    ]
    diffs = differences(ms, kept, firmware)
    captures = [it for it in ms.mission if it.command == 2000]
    assert len(diffs) == len(captures) and all("param4" in d and "vehicle has 0" in d for d in diffs), diffs[:3]
    assert kept_path_clearance_m(plan, kept) >= plan.config.planning.safety_margin_m
