"""Geofences in flight, on the built-in SITL and the real autopilots (#12):

- the autopilot's own failsafe on the fence ``mission upload`` puts there (harness/fidelity.py
  ``fly_across_fence``: a raw stream straight out across it): PX4 GF_ACTION 2 holds just inside where it left;
  ArduCopter does nothing with FENCE_ENABLE 0 (its default) and goes RTL with FENCE_ENABLE 1. The same assertions
  hold for the built-in flavour and the real binary (sitl/autopilot/fence_failsafe.py reproduces them);
- the product never streams a setpoint outside the vehicle's fence: ``mission fly`` refuses a trajectory that leaves
  it before anything flies, and stops the stream and holds when a setpoint of its own manoeuvres would leave it.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pymap3d
import pytest
from realutil import require

from harness.fidelity import fly_across_fence, short_crane_config
from harness.real_sitl import RealAutopilot, wait_heartbeat
from mavshared.mission_item import MISSION_TYPE_FENCE
from mission.config import load_config
from mission.flight.items.build import build_fence
from mission.flight.items.fence import guard_from_items
from mission.flight.report.flightlog import FlightLog
from mission.flight.session.connect import connect
from mission.flight.session.sitl_process import REPO, SitlProcess, project_env
from mission.flight.stream.setpoints import takeoff_ground_enu_m, takeoff_ground_lla
from mission.flight.transfer.verified_upload import upload_verified
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan

TARGETS = ["builtin", "real"]
#: how far past the fence the raw stream aims (m): far enough to see the failsafe, short enough for a fast test
PAST_M = 8.0


def _texts(run: dict) -> list[str]:
    return [e["text"].rstrip("\t") for e in run["events"] if "text" in e]


def _first_answer(run: dict, prefix: str) -> dict:
    """The vehicle's first answer to the breach near the fence: its text or its mode change, whichever it sent
    first. Real PX4 sends the STATUSTEXT after the mode change at times: seen 1.03-1.05 m out at 3 m/s with the
    mode changed at 0.51-0.53 m (2 of 7 flights, old and new code alike), 0.11-0.34 m out otherwise, and once not
    at all (PX4 rate-limits that report to one per 2 s: test_px4_holds_just_inside_where_it_left_the_fence)."""
    return next(
        e for e in run["events"] if e["margin_m"] < 1.0 and (e.get("text", "").startswith(prefix) or "mode" in e)
    )


@pytest.mark.parametrize("target", TARGETS)
def test_px4_holds_just_inside_where_it_left_the_fence(target, tmp_path):
    """GF_ACTION 2 (PX4's default): the breach is seen at the boundary, "Failsafe activated", Hold; the vehicle
    stops about 1.5 m out at 3 m/s and comes back to the boundary (real SIH: seen 0.11-0.34 m out, stopped 1.47-1.79 m
    out, held 0.2-0.5 m inside after 15 s)."""
    if target == "real":
        require("px4")
    run = fly_across_fence("px4", target, tmp_path, past_m=PAST_M, watch_s=15.0)
    assert run["params"]["GF_ACTION"] == 2 and run["params"]["GF_PREDICT"] == 0, run["params"]
    texts = _texts(run)
    assert "Failsafe activated" in texts, run["events"]
    # "Geofence: approaching or outside geofence" is PX4's legacy text of its health report, which it sends at most
    # every 2 s (Report::report, min_reporting_interval) and only while the check still fails then: the real SIH
    # left it out once (CI, 2026-12-23: Hold at -0.51 m, "Failsafe activated" at -0.68 m, no geofence text). The
    # built-in always sends it; when it comes, it comes near the boundary.
    assert target == "real" or "Geofence: approaching or outside geofence" in texts, run["events"]
    assert all(e["margin_m"] > -2.5 for e in run["events"] if e.get("text", "").startswith("Geofence")), run["events"]
    assert -1.0 < _first_answer(run, "Geofence")["margin_m"] <= 0.05, run["events"]
    assert run["left_offboard"] and run["final_mode"] == "AUTO.LOITER", run
    assert -3.0 < run["deepest_margin_m"] < -0.5, run
    assert run["final_margin_m"] > -0.6, run  # back at the boundary: without the hold point it stays ~1.5 m out


@pytest.mark.parametrize("target", TARGETS)
def test_ardupilot_ignores_the_fence_unless_enabled(target, tmp_path):
    """FENCE_ENABLE 0 (ArduCopter's default): an uploaded fence is not enforced, the vehicle flies on."""
    if target == "real":
        require("ardupilot")
    run = fly_across_fence("ardupilot", target, tmp_path, past_m=PAST_M, watch_s=5.0)
    assert run["params"]["FENCE_ENABLE"] == 0, run["params"]
    assert not run["left_offboard"] and run["final_mode"] == "GUIDED", run
    assert not [t for t in _texts(run) if "fence" in t.lower()], run["events"]
    assert run["final_margin_m"] < run["target_margin_m"] + 0.5 < 0, run  # it reached the point it was sent to


@pytest.mark.parametrize("target", TARGETS)
def test_ardupilot_returns_on_a_breach_when_enabled(target, tmp_path):
    """FENCE_ENABLE 1, FENCE_ACTION 1: RTL at the boundary with "Polygon fence breached" (real: 0.13 m out, then
    "Manual recovery started"), and "Fence breach cleared" once it is back inside (real: 6.5 s later)."""
    if target == "real":
        require("ardupilot")
    run = fly_across_fence("ardupilot", target, tmp_path, params={"FENCE_ENABLE": 1}, past_m=PAST_M, watch_s=15.0)
    texts = _texts(run)
    assert texts[:2] == ["Polygon fence breached", "Manual recovery started"], run["events"]
    assert -1.0 < _first_answer(run, "Polygon fence breached")["margin_m"] <= 0.05, run["events"]
    assert run["left_offboard"] and run["final_mode"] == "RTL", run
    assert "Fence breach cleared" in texts and run["final_margin_m"] > 0.0, run


# ---------------------------------------------------------------------------------------------- the product's guard
@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fence-plan")
    plan = plan_mission(load_config(short_crane_config(tmp / "short.yaml")))
    save_plan(plan, tmp / "plan")
    return plan, tmp / "plan"


@contextlib.contextmanager
def _vehicle_with_fence(flavour: str, target: str, plan, fence_items_of):
    """A fresh vehicle (home at the plan's take-off point) holding the fence ``fence_items_of(plan, home_enu)``,
    uploaded and verified; yields (url, run, items) where run(argv) runs ``mission`` in the vehicle's network."""
    home_lla = takeoff_ground_lla(plan)
    items = fence_items_of(plan, takeoff_ground_enu_m(plan))
    env = project_env()
    if target == "real":
        require(flavour)
        with RealAutopilot(flavour, speed=5.0, home=home_lla) as ap:
            if flavour == "px4":
                wait_heartbeat(ap)
            with ap.ns.entered():
                link = connect(ap.url, flavour=flavour, timeout_s=60.0)
            try:
                upload_verified(link, items, MISSION_TYPE_FENCE, flavour=flavour)
            finally:
                link.close()
            yield (
                ap.url,
                lambda argv: ap.ns.run(argv, capture_output=True, text=True, cwd=REPO, env=env, timeout=400),
                items,
            )
    else:
        with SitlProcess(flavour, 5.0, home_lla) as sitl:
            link = connect(sitl.url, flavour=flavour, timeout_s=30.0)
            try:
                upload_verified(link, items, MISSION_TYPE_FENCE, flavour=flavour)
            finally:
                link.close()
            yield (
                sitl.url,
                lambda argv: subprocess.run(argv, capture_output=True, text=True, cwd=REPO, env=env, timeout=400),
                items,
            )


def _shifted_fence(plan, home_enu, east_m: float = 30.0):
    """The plan's own fence (5 m margin) moved ``east_m`` east: the trajectory's west part is outside it."""
    fence = build_fence(plan, home_enu, 5.0)
    return [
        replace(it, y=int(round(pymap3d.enu2geodetic(east_m, 0.0, 0.0, it.x * 1e-7, it.y * 1e-7, 0.0)[1] * 1e7)))
        for it in fence
    ]


@pytest.mark.parametrize("flavour,target", [("px4", "builtin"), ("ardupilot", "builtin"), ("px4", "real")])
def test_mission_fly_refuses_a_trajectory_outside_the_vehicles_fence(flavour, target, short_plan, tmp_path):
    """The vehicle holds a fence the trajectory leaves: ``mission fly`` says so in one line, exits 1, and the
    vehicle never leaves the ground (PX4: refused before arming; ArduCopter arms in GUIDED first, which it needs
    for its home, and is disarmed at once)."""
    plan, plan_dir = short_plan
    log = tmp_path / "f.jsonl"
    with _vehicle_with_fence(flavour, target, plan, _shifted_fence) as (url, run, _):
        r = run(
            [sys.executable, "-m", "mission", "fly", str(plan_dir), "--connect", url, "--log", str(log), "--no-camera"]
        )
    assert r.returncode == 1, (r.returncode, r.stderr[-2000:])
    err = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr and [e for e in err if e.startswith("mission: error")] == err[-1:], r.stderr
    assert "the trajectory leaves the vehicle's fence (1 inclusion polygon)" in err[-1] and "m outside" in err[-1], err
    back = FlightLog.load(log)
    assert not back.of("sp") or all(sp.get("seg") == "ground" for sp in back.of("sp")), "no setpoint beyond the ground"
    pos = np.array([p["p"] for p in back.of("pos")])
    assert len(pos) and np.ptp(pos[:, 2]) < 0.5, "it never took off"
    if flavour == "px4":
        assert not any(e.get("text", "").startswith("armed") for e in back.of("event"))


def _tight_fence(plan, home_enu):
    """A fence 1.5 m around the planned trajectory (and the crane): the trajectory is inside, the feedforward's
    identification manoeuvre at its start (a few metres out in the clearest direction) is not."""
    return build_fence(plan, home_enu, 1.5)


def test_a_setpoint_outside_the_fence_is_never_sent(short_plan, tmp_path):
    """Mid-flight: the first setpoint outside the fence stops the stream (not sent), the vehicle is held, one line
    names the manoeuvre; every setpoint that went out is inside the fence."""
    plan, plan_dir = short_plan
    log = tmp_path / "f.jsonl"
    with _vehicle_with_fence("px4", "builtin", plan, _tight_fence) as (url, run, fence_items):
        r = run(
            [sys.executable, "-m", "mission", "fly", str(plan_dir), "--connect", url, "--log", str(log), "--no-camera"]
        )
    assert r.returncode == 1, (r.returncode, r.stderr[-2000:])
    last = r.stderr.strip().splitlines()[-1]
    assert "is outside the vehicle's fence: not sent, stream stopped; the vehicle was commanded to hold" in last, last
    assert "identify" in last, last
    back = FlightLog.load(log)
    home = next(m["home"] for m in back.of("meta") if "home" in m)
    guard = guard_from_items(fence_items, home)
    sent = np.array([sp["p"] for sp in back.of("sp")])
    assert len(sent) > 100 and guard.margins_m(sent).min() >= 0.0, guard.margins_m(sent).min()
    assert any(e.get("text") == "setpoint outside the fence" for e in back.of("event"))
    assert any(e.get("text") == "hold" for e in back.of("event"))
