"""The built-in SITL's camera answers MAV_CMD_IMAGE_START_CAPTURE / IMAGE_STOP_CAPTURE sent as commands (outside a
mission), over real UDP, with CAMERA_IMAGE_CAPTURED on the simulated clock; our flight session counts and logs them."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from mission.flight.flightlog import FlightLog  # noqa: E402
from mission.flight.link import connect, mavlink  # noqa: E402
from mission.flight.offboard import VehicleSession  # noqa: E402
from sitl.server import SitlServer  # noqa: E402
from netutil import free_udp_port  # noqa: E402

HOME = (31.2304, 121.4737, 10.0)
START, STOP = mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_image_capture_commands_single_interval_stop_and_refusal(flavour, tmp_path):
    url = f"udp:127.0.0.1:{free_udp_port()}"
    srv = SitlServer(autopilot=flavour, speedup=8.0, out=url, home=HOME, ekf_ready_delay_s=0.5)
    srv.start()
    assert srv.wait_ready(10.0)
    link = connect(url, flavour=flavour)
    log = FlightLog.create(tmp_path / "cam.jsonl")
    s = VehicleSession(link, log, speedup_hint=8.0)
    try:
        s.request_streams()
        s.wait(lambda: s.clock.started, 10.0, "telemetry")
        assert s.command(START, 0, 0, 1, 7) == mavlink.MAV_RESULT_ACCEPTED  # one image, sequence number 7
        s.wait(lambda: s.state.images == 1, 2.0, "one CAMERA_IMAGE_CAPTURED")
        assert s.command(START, 0, 0.5, 3, 8) == mavlink.MAV_RESULT_ACCEPTED  # three, 0.5 s apart
        s.wait(lambda: s.state.images == 4, 5.0, "three more images")
        assert s.command(START, 0, 0, 5, 9) == mavlink.MAV_RESULT_DENIED  # a sequence needs an interval
        assert s.command(START, 0, 0.2, 0, 10) == mavlink.MAV_RESULT_ACCEPTED  # until stopped
        s.wait(lambda: s.state.images >= 6, 5.0, "interval images")
        assert s.command(STOP, 0) == mavlink.MAV_RESULT_ACCEPTED
        n_stopped = s.state.images
        s.wait_for_s(1.0)
        assert s.state.images <= n_stopped + 1  # at most one already in flight when STOP arrived
        log.flush()
        cams = FlightLog.load(log.path).captures()
        assert [c["idx"] for c in cams] == list(range(len(cams)))  # image_index counts from 0
        t = np.array([c["t"] for c in cams[1:4]])
        np.testing.assert_allclose(np.diff(t), 0.5, atol=0.011)  # on the simulated clock (10 ms control period)
        for c in cams:  # on the ground at home
            assert c["lla"][0] == pytest.approx(HOME[0], abs=1e-6) and c["lla"][1] == pytest.approx(HOME[1], abs=1e-6)
            assert abs(c["rel"]) < 0.1 and c["ok"] == 1
    finally:
        log.close()
        link.close()
        srv.stop()


def test_a_mavlink_camera_component_gets_the_capture_commands_and_its_images_the_autopilot_clock(tmp_path):
    """A camera of the vehicle (same system id, its own component and HEARTBEAT type MAV_TYPE_CAMERA, e.g. compid
    100) is where camera commands go (mavlink.io camera protocol); its CAMERA_IMAGE_CAPTURED carries the camera's
    own time_boot_ms, so the session times its images on the autopilot's clock at receipt."""
    url = f"udp:127.0.0.1:{free_udp_port()}"
    srv = SitlServer(autopilot="px4", speedup=8.0, out=url, home=HOME)
    srv.start()
    assert srv.wait_ready(10.0)
    link = connect(url, flavour="px4")
    log = FlightLog.create(tmp_path / "cam.jsonl")
    s = VehicleSession(link, log, speedup_hint=8.0)
    try:
        s.wait(lambda: s.clock.started, 10.0, "telemetry")
        assert s.camera_component is None  # the SITL's camera is the autopilot itself
        camera = mavlink.MAVLink(None, srcSystem=link.target_system, srcComponent=mavlink.MAV_COMP_ID_CAMERA)
        for msg in (camera.heartbeat_encode(mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0),
                    camera.camera_image_captured_encode(123, 0, 0, 312304000, 1214737000, 10000, 0, [1, 0, 0, 0], 0,
                                                        1, b"")):
            msg.pack(camera)  # fills the header with the camera's ids, as received from the wire
            s._handle(msg, time.perf_counter())
        assert s.camera_component == mavlink.MAV_COMP_ID_CAMERA
        assert s.state.images == 1
        log.flush()
        (cam,) = FlightLog.load(log.path).captures()
        assert cam["t"] == pytest.approx(s.clock.now(), abs=0.2) and cam["t"] > 1.0  # not the camera's 0.123 s
    finally:
        log.close()
        link.close()
        srv.stop()
