"""The built-in SITL's cameras answer MAV_CMD_IMAGE_START_CAPTURE / IMAGE_STOP_CAPTURE sent as commands (outside a
mission) as the real autopilots do, over real UDP, on the simulated clock: PX4 through its MAVLink camera component
(CAMERA_IMAGE_CAPTURED), ArduCopter through its own driver per CAM1_TYPE (CAMERA_FEEDBACK); our flight session counts
and logs them."""

from __future__ import annotations

import time

import numpy as np
import pytest
from netutil import free_udp_port

from mission.flight.report.flightlog import FlightLog
from mission.flight.session.connect import connect
from mission.flight.session.link import mavlink
from mission.flight.session.session import VehicleSession
from sitl.server import SitlServer

HOME = (31.2304, 121.4737, 10.0)
START, STOP = mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE


def _session(flavour: str, tmp_path, **kw):
    url = f"udp:127.0.0.1:{free_udp_port()}"
    srv = SitlServer(autopilot=flavour, speedup=8.0, out=url, home=HOME, ekf_ready_delay_s=0.5, **kw)
    srv.start()
    assert srv.wait_ready(10.0)
    link = connect(url, flavour=flavour)
    log = FlightLog.create(tmp_path / "cam.jsonl")
    s = VehicleSession(link, log, speedup_hint=8.0)
    s.shot_at_s = []  # each image's vehicle time as the camera stamped it (_vehicle_stamp_s)
    s.add_listener(lambda msg: s.shot_at_s.append(t) if (t := _vehicle_stamp_s(msg)) is not None else None)
    s.request_streams()
    s.wait(lambda: s.clock.started, 10.0, "telemetry")
    return srv, link, log, s


def _vehicle_stamp_s(msg) -> float | None:
    """The vehicle time an image was taken at, as its confirmation carries it: CAMERA_IMAGE_CAPTURED's time_boot_ms
    (the built-in camera stamps the vehicle's), CAMERA_FEEDBACK's time_usec (the vehicle's clock plus a fixed UTC
    offset: its differences are vehicle time). Not the receipt time: that is when this process got to it."""
    if msg.get_type() == "CAMERA_IMAGE_CAPTURED":
        return msg.time_boot_ms / 1000.0
    if msg.get_type() == "CAMERA_FEEDBACK":
        return msg.time_usec / 1e6
    return None


def _single_interval_stop(s: VehicleSession, log: FlightLog, first_idx: int, send) -> None:
    """One image (sequence number 7), three 0.5 s apart, then until stopped; ``send(command, *params)``."""
    send(START, 0, 0, 1, 7)
    s.wait(lambda: s.state.images == 1, 2.0, "one image")
    send(START, 0, 0.5, 3, 8)
    s.wait(lambda: s.state.images == 4, 5.0, "three more images")
    send(START, 0, 0.2, 0, 10)
    s.wait(lambda: s.state.images >= 6, 5.0, "interval images")
    send(STOP, 0)
    s.wait_for_s(0.3)
    n_stopped = s.state.images
    s.wait_for_s(1.0)
    assert s.state.images <= n_stopped + 1  # at most one already in flight when STOP arrived
    log.flush()
    cams = FlightLog.load(log.path).captures()
    assert [c["idx"] for c in cams] == list(range(first_idx, first_idx + len(cams)))
    # 0.5 s apart on the simulated clock (10 ms control period), as the vehicle stamped them: on a loaded machine
    # the receipt times in the log also hold how late this process read each one (28 ms seen under a full suite)
    assert len(s.shot_at_s) == len(cams)
    np.testing.assert_allclose(np.diff(s.shot_at_s[1:4]), 0.5, atol=0.021)
    # on the ground at home, as the vehicle's estimate puts it: within 3 sigma of its GPS noise (the PX4 flavour:
    # 0.05 m per horizontal axis, sitl/autopilot/px4/estimate.py)
    from mavshared.frames import geodetic_to_enu
    from sitl.autopilot.px4.estimate import Ekf2Estimate

    allowed_m = 3.0 * float(np.hypot(*Ekf2Estimate().pos_std_m[:2]))
    for c in cams:
        enu = geodetic_to_enu(np.array([c["lla"]], dtype=float), HOME[0], HOME[1], HOME[2])[0]
        assert float(np.hypot(enu[0], enu[1])) <= allowed_m, (c["lla"], enu)
        assert abs(c["rel"]) < 0.25 and c["ok"] == 1  # the vehicle's estimate (autopilot fidelity: 0.1 m off)


def test_px4_autopilot_refuses_captures_and_its_camera_component_takes_them(tmp_path):
    """Real PX4 SIH answers IMAGE_START_CAPTURE to the autopilot (component 1 or 0) UNSUPPORTED (result 3, no
    STATUSTEXT; measured 2026-12-18); the built-in PX4 flavour, like real PX4 with ``sitl camera``, has a MAVLink
    camera component 100 (HEARTBEAT MAV_TYPE_CAMERA) that takes them: CAMERA_IMAGE_CAPTURED from component 100,
    image_index from 0, on the simulated clock."""
    srv, link, log, s = _session("px4", tmp_path)
    try:
        assert s.command(START, 0, 0, 1, 1) == mavlink.MAV_RESULT_UNSUPPORTED
        assert s.command(STOP, 0) == mavlink.MAV_RESULT_UNSUPPORTED
        s.wait_for_s(0.5)
        assert s.state.images == 0
        s.wait(lambda: s.camera_component == mavlink.MAV_COMP_ID_CAMERA, 3.0, "the camera's HEARTBEAT")
        _single_interval_stop(s, log, 0, lambda *a: s.send_command(*a, target_component=s.camera_component))
        assert {k for k, _ in s._images_seen} == {mavlink.MAV_COMP_ID_CAMERA}
    finally:
        log.close()
        link.close()
        srv.stop()


def test_px4_without_camera_takes_no_pictures(tmp_path):
    srv, link, log, s = _session("px4", tmp_path, camera=False)
    try:
        s.send_command(START, 0, 0, 1, 1, target_component=mavlink.MAV_COMP_ID_CAMERA)
        s.wait_for_s(1.5)
        assert s.camera_component is None and s.state.images == 0
    finally:
        log.close()
        link.close()
        srv.stop()


def test_ardupilot_capture_follows_cam1_type(tmp_path):
    """Real ArduCopter: FAILED with no camera (CAM1_TYPE 0, the SITL default; measured 2026-12-18); with its own
    servo camera driver (CAM1_TYPE 1) ACCEPTED and one CAMERA_FEEDBACK per picture, img_idx from 1."""
    srv, link, log, s = _session("ardupilot", tmp_path)
    try:
        assert s.command(START, 0, 0, 1, 7) == mavlink.MAV_RESULT_FAILED
        s.wait_for_s(0.5)
        assert s.state.images == 0
    finally:
        log.close()
        link.close()
        srv.stop()
    srv, link, log, s = _session("ardupilot", tmp_path, params={"CAM1_TYPE": 1})
    try:

        def send(*a):
            assert s.command(*a) == mavlink.MAV_RESULT_ACCEPTED

        assert s.command(START, 0, 0, 5, 9) == mavlink.MAV_RESULT_DENIED  # a sequence needs an interval
        _single_interval_stop(s, log, 1, send)
        assert s.state.image_captured == 0 and s.state.camera_feedback == s.state.images
    finally:
        log.close()
        link.close()
        srv.stop()


def test_a_mavlink_camera_component_gets_the_capture_commands_and_its_images_the_autopilot_clock(tmp_path):
    """A camera of the vehicle (same system id, its own component and HEARTBEAT type MAV_TYPE_CAMERA, e.g. compid
    100) is where camera commands go (mavlink.io camera protocol); its CAMERA_IMAGE_CAPTURED carries the camera's
    own time_boot_ms, so the session times its images on the autopilot's clock at receipt."""
    url = f"udp:127.0.0.1:{free_udp_port()}"
    srv = SitlServer(autopilot="px4", speedup=8.0, out=url, home=HOME, camera=False)
    srv.start()
    assert srv.wait_ready(10.0)
    link = connect(url, flavour="px4")
    log = FlightLog.create(tmp_path / "cam.jsonl")
    s = VehicleSession(link, log, speedup_hint=8.0)
    try:
        s.wait(lambda: s.clock.started, 10.0, "telemetry")
        assert s.camera_component is None  # camera=False: a bare PX4
        camera = mavlink.MAVLink(None, srcSystem=link.target_system, srcComponent=mavlink.MAV_COMP_ID_CAMERA)
        for msg in (
            camera.heartbeat_encode(mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0),
            camera.camera_image_captured_encode(123, 0, 0, 312304000, 1214737000, 10000, 0, [1, 0, 0, 0], 0, 1, b""),
        ):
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
