"""AUTO on the real autopilots: `mission upload` (verified), then `mission fly --mode auto` as a crew would."""

from __future__ import annotations

import pytest
from netutil import ImageLosingRelay
from realutil import CAMERA_PARAMS, REAL_SPEED, json_out, mission_cli, plan_short, require, start_camera

from harness.real_sitl import RealAutopilot, client_priority, wait_heartbeat
from mission.flight.report.flightlog import FlightLog

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots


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
        # PX4 sends its GCS stream to 14540 of its namespace: the relay takes that port. It is the client's link, so
        # its thread runs at the client's priority (harness.real_sitl.client_priority): at the default one, beside two CPU
        # burners, it fell behind PX4's stream and the kernel dropped datagrams it never read, the image's record
        # among them (relay.lost read 0: the loss this test makes was not the one that happened)
        with ap.ns.entered(), client_priority(realtime=True):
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
    log = FlightLog.load(tmp_path / "auto.jsonl")
    asked = {r["index"] for r in log.of("event") if r.get("text") == "image re-requested"}
    # image 0 is the relay's; on a loaded machine another record can be lost on the way too (two CPU burners: image
    # 1's as well, both asked for and recovered). What was asked for is exactly what had not come, and came then
    recovered = {c["idx"] for c in log.captures() if c.get("recovered")}
    assert 0 in asked and asked == recovered, (asked, recovered)
    assert rep["images_captured"] == 2
    for v in rep["viewpoints"]:
        assert v["reached"] and v["capture_source"] == "image", v
        assert abs(v["working_distance_m"] - v["d_work_m"]) <= 0.10 * v["d_work_m"], v
