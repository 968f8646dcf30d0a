"""AUTO on the real autopilots: `mission upload` (verified), then `mission fly --mode auto` as a crew would."""

from __future__ import annotations

import pytest
from netutil import ImageLosingRelay
from realutil import CAMERA_PARAMS, REAL_SPEED, json_out, mission_cli, plan_short, require, start_camera

from harness.real_sitl import RealAutopilot, wait_heartbeat
from mission.flight.report.flightlog import FlightLog


@pytest.mark.timeout(600)
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_uploaded_mission_flown_in_auto_on_the_real_autopilot(flavour, tmp_path):
    """Every viewpoint's waypoint reached, one image per viewpoint confirmed by the camera, each taken within 10 %
    of the camera's working distance from its target."""
    require(flavour)
    plan = plan_short(tmp_path)
    with RealAutopilot(flavour, speed=REAL_SPEED, params=CAMERA_PARAMS.get(flavour, {})) as ap:
        wait_heartbeat(ap)  # ArduCopter boots (and opens SERIAL1 for the camera) once a client is on 5760
        with start_camera(ap):
            up = json_out(mission_cli(ap, "upload", str(plan), "--json", "--end", "land", timeout_s=200))
            assert up["mission"]["verified"] and up["fence"]["verified"] and up["rally"]["verified"]
            rep = json_out(
                mission_cli(
                    ap,
                    "fly",
                    str(plan),
                    "--mode",
                    "auto",
                    "--json",
                    "--log",
                    str(tmp_path / "auto.jsonl"),
                    timeout_s=500,
                )
            )
    assert rep["mode"] == "auto" and len(rep["viewpoints"]) == 2
    for v in rep["viewpoints"]:
        assert v["reached"], v
        assert v["capture_source"] in ("image", "feedback"), v
        assert abs(v["working_distance_m"] - v["d_work_m"]) <= 0.10 * v["d_work_m"], v
    assert rep["images_captured"] == 2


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
        with ap.ns.entered():  # PX4 sends its GCS stream to 14540 of its namespace: the relay takes that port
            relay = ImageLosingRelay(0, listen=ap.url).start()
        try:
            with start_camera(ap):
                up = json_out(
                    mission_cli(ap, "upload", str(plan), "--json", "--end", "land", timeout_s=200, url=relay.client_url)
                )
                assert up["mission"]["verified"]
                rep = json_out(
                    mission_cli(
                        ap,
                        "fly",
                        str(plan),
                        "--mode",
                        "auto",
                        "--json",
                        "--log",
                        str(tmp_path / "auto.jsonl"),
                        timeout_s=500,
                        url=relay.client_url,
                    )
                )
        finally:
            relay.stop()
    assert relay.lost == 1
    asked = {
        r["index"] for r in FlightLog.load(tmp_path / "auto.jsonl").of("event") if r.get("text") == "image re-requested"
    }
    assert asked == {0}
    assert rep["images_captured"] == 2
    for v in rep["viewpoints"]:
        assert v["reached"] and v["capture_source"] == "image", v
        assert abs(v["working_distance_m"] - v["d_work_m"]) <= 0.10 * v["d_work_m"], v
