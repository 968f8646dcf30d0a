"""AUTO on the real autopilots: `mission upload` (verified), then `mission fly --mode auto` as a crew would, with a
MAVLink camera. What the items mean in flight is judged from the flight log (``realutil.viewpoint_holds``): per
viewpoint, over the last second before the vehicle moves on (when the image is taken), the heading error (ATTITUDE
yaw vs the viewpoint's planned heading), the aim error (yaw vs the bearing from where the vehicle's own estimate
puts it to the target) and the hold (arriving within 0.5 m horizontally by GLOBAL_POSITION_INT to leaving). On
ArduCopter the aim is the ROI alone (it ignores NAV_WAYPOINT yaw; without the ROI it would face along its path: 0.7
and 1.6 rad off at L9 and L8); on PX4 the ROI and the waypoint's yaw. A vehicle 0.5 m off its viewpoint that faces
the target is aiming right; the heading error then is up to 0.5/5.8 rad. PX4 is flown through a relay that loses
one image record: one flight checks both the mission's meaning and the image recovery."""

from __future__ import annotations

import pytest
from netutil import ImageLosingRelay
from realutil import (
    CAMERA_PARAMS,
    REAL_SPEED,
    json_out,
    mission_cli,
    plan_short,
    require,
    start_camera,
    viewpoint_holds,
)

from harness.real_sitl import RealAutopilot, client_priority, wait_heartbeat
from mission.flight.report.flightlog import FlightLog
from mission.planning.plan_io import load_plan

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots


def _fly_auto(ap: RealAutopilot, plan, log_path, url: str | None = None) -> dict:
    """`mission upload` (mission, fence and rally verified by read-back), then `mission fly --mode auto`: its JSON."""
    with start_camera(ap):
        up = json_out(mission_cli(ap, "upload", str(plan), "--json", "--end", "land", timeout_s=200, url=url))
        assert up["mission"]["verified"] and up["fence"]["verified"] and up["rally"]["verified"], up
        return json_out(
            mission_cli(
                ap, "fly", str(plan), "--mode", "auto", "--json", "--log", str(log_path), timeout_s=500, url=url
            )
        )


def _check_auto(rep: dict, log_path, plan) -> None:
    """Every viewpoint's waypoint reached, held for the plan's hold_s, the nose (the camera) on its target, one
    image per viewpoint confirmed by the camera, each taken within 10 % of the working distance from its target."""
    assert rep["mode"] == "auto" and len(rep["viewpoints"]) == 2
    for v in rep["viewpoints"]:
        assert v["reached"], v
        assert v["capture_source"] in ("image", "feedback"), v
        assert abs(v["working_distance_m"] - v["d_work_m"]) <= 0.10 * v["d_work_m"], v
    assert rep["images_captured"] == 2
    plan = load_plan(plan)
    rows = viewpoint_holds(FlightLog.load(log_path), plan)
    print("AUTO viewpoints:", rows)  # the figures of docs/mission_protocol.md (pytest -s shows them)
    hold = plan.config.planning.hold_s
    for row in rows:
        assert row["reached"], rows
        assert row["hold_s"] >= hold - 0.2, rows  # the hold is honoured (ArduCopter: whole seconds, rounded up)
        assert row["aim_error_rad"] <= 0.08, rows  # nose on the target: 0.08 rad is 0.46 m at 5.8 m
        assert row["heading_error_rad"] <= 0.25, rows


@pytest.mark.timeout(600)
def test_uploaded_mission_flown_in_auto_on_the_real_arducopter(tmp_path):
    """The short plan (L9, L8) in AUTO on a fresh ArduCopter with its MAVLink camera driver (CAM1_TYPE 5)."""
    require("ardupilot")
    plan = plan_short(tmp_path)
    with RealAutopilot("ardupilot", speed=REAL_SPEED, params=CAMERA_PARAMS["ardupilot"]) as ap:
        wait_heartbeat(ap)  # ArduCopter boots (and opens SERIAL1 for the camera) once a client is on 5760
        rep = _fly_auto(ap, plan, tmp_path / "auto.jsonl")
    _check_auto(rep, tmp_path / "auto.jsonl", plan)


@pytest.mark.timeout(600)
def test_an_image_lost_on_the_way_is_recovered_through_the_real_px4(tmp_path):
    """The first image's CAMERA_IMAGE_CAPTURED lost between the real PX4 and the client (a relay on its GCS port,
    otherwise clean): after landing `mission fly --mode auto` asks the camera for it through PX4's forwarding, and
    both viewpoints have their image at the working distance. Seen on the full crane under load (2026-12-24):
    the camera took 18 images, 16 records came."""
    require("px4")
    plan = plan_short(tmp_path)
    with RealAutopilot("px4", speed=REAL_SPEED) as ap:
        wait_heartbeat(ap)
        # PX4 sends its GCS stream to 14540 of its namespace: the relay takes that port. It is the client's link, so
        # its thread runs at the client's priority (harness.real_sitl.client_priority): at the default one, beside two CPU
        # burners, it fell behind PX4's stream and the kernel dropped datagrams it never read, the image's record
        # among them (relay.lost read 0: the loss this test makes was not the one that happened)
        with ap.ns.entered(), client_priority(realtime=True):
            relay = ImageLosingRelay(0, listen=ap.url).start()
        try:
            rep = _fly_auto(ap, plan, tmp_path / "auto.jsonl", url=relay.client_url)
        finally:
            relay.stop()
    assert relay.lost == 1
    log = FlightLog.load(tmp_path / "auto.jsonl")
    asked = {r["index"] for r in log.of("event") if r.get("text") == "image re-requested"}
    # image 0 is the relay's; on a loaded machine another record can be lost on the way too (two CPU burners: image
    # 1's as well, both asked for and recovered). What was asked for is exactly what had not come, and came then
    recovered = {c["idx"] for c in log.captures() if c.get("recovered")}
    assert 0 in asked and asked == recovered, (asked, recovered)
    assert all(v["capture_source"] == "image" for v in rep["viewpoints"]), rep["viewpoints"]
    _check_auto(rep, tmp_path / "auto.jsonl", plan)
