"""A CAMERA_IMAGE_CAPTURED lost on the way (a radio, a busy host) is asked for again by its image_index, as the camera
protocol provides (MAV_CMD_REQUEST_MESSAGE, param2 = index), and counted once: against a vehicle peer on a real UDP
socket that is both an autopilot (component 1) and a MAVLink camera (component 100)."""

from __future__ import annotations

import threading
import time

from netutil import ImageLosingRelay, free_udp_port

from mavshared.mavlink import common as mavlink
from mavshared.mavlink import mavutil
from mission.flight.report.flightlog import FlightLog
from mission.flight.session.connect import connect
from mission.flight.session.session import VehicleSession


class VehicleWithCamera(threading.Thread):
    """Sends autopilot HEARTBEAT + SYSTEM_TIME (the clock), camera HEARTBEAT, images 0 and 2 (1 'lost'), and answers
    a REQUEST_MESSAGE for image ``i`` with it; counts the requests."""

    def __init__(self, port: int):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        self.cam = mavlink.MAVLink(self.conn, srcSystem=1, srcComponent=100)
        self.requests: list[int] = []
        self.stop = threading.Event()
        self.t_ms = 0
        self.stamps: dict[int, int] = {}

    def image(self, index: int) -> None:
        """Image ``index``'s record, stamped (camera time_boot_ms) when it was first taken, as a camera keeps it."""
        t_ms = self.stamps.setdefault(index, self.t_ms)
        self.cam.send(
            self.cam.camera_image_captured_encode(
                t_ms, 0, 0, 312304000, 1214737000, 20000, 10000, [1, 0, 0, 0], index, 1, b""
            )
        )

    def run(self) -> None:
        sent = False
        while not self.stop.is_set():
            self.t_ms += 20
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 129, 0, 4)
            self.cam.send(self.cam.heartbeat_encode(mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4))
            self.conn.mav.system_time_send(0, self.t_ms)
            if not sent and self.t_ms > 400:
                self.stamps[1] = self.t_ms  # taken with 0 and 2, its record lost
                for i in (0, 2, 0):  # 1 lost; 0 arrives twice
                    self.image(i)
                sent = True
            while (m := self.conn.recv_match(blocking=False)) is not None:
                if (
                    m.get_type() == "COMMAND_LONG"
                    and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE
                    and int(m.param1) == 263
                    and m.target_component == 100
                ):
                    self.requests.append(int(m.param2))
                    self.image(int(m.param2))
            time.sleep(0.02)


def test_a_lost_image_is_asked_for_again_and_counted_once():
    port = free_udp_port()
    vehicle = VehicleWithCamera(port)
    vehicle.start()
    link = connect(f"udp:127.0.0.1:{port}", flavour="px4", timeout_s=10.0)
    try:
        s = VehicleSession(link, FlightLog.create(None))
        s.wait(lambda: s.camera_component == 100 and s.state.image_captured >= 2, 10.0, "two images")
        assert s.state.image_captured == 2  # image 0 twice is one image
        s.wait_for_s(0.5)  # vehicle time: the image asked for comes well after it was taken
        assert s.recover_images(3) == 1
        assert vehicle.requests == [1] and s.state.image_captured == 3
        assert s.recover_images(3) == 0 and vehicle.requests == [1]  # nothing missing: nothing asked
        # the image that came again is timed when it was taken (on the autopilot's clock, through the camera's
        # images that came at once), not when it came
        cams = {r["idx"]: r for r in s.log.of("cam")}
        assert cams[1].get("recovered") == 1 and "recovered" not in cams[0]
        assert abs(cams[1]["t"] - cams[0]["t"]) < 0.05, cams
        asked = next(r["t"] for r in s.log.of("event") if r.get("text") == "image re-requested")
        assert asked - cams[1]["t"] > 0.4, (asked, cams)
    finally:
        vehicle.stop.set()
        vehicle.join(2)
        link.close()


def test_an_image_lost_in_auto_is_recovered_and_judged_at_its_viewpoint(tmp_path):
    """AUTO on the built-in PX4 (its MAVLink camera, component 100), through a relay that loses the first image's
    CAMERA_IMAGE_CAPTURED: after landing the client asks for it by index, and the report gives it to the viewpoint
    it was taken at, at its working distance (before: that viewpoint had "no confirmed image")."""
    from test_flight_cli import _config

    from mission.commands.builtin_sitl import SITL_QUIET_STREAMS
    from mission.flight.items.build import build_mission
    from mission.flight.report.mission_report import mission_report
    from mission.flight.session.auto_mission import fly_mission
    from mission.flight.session.flight_options import FlightOptions
    from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS
    from mission.flight.stream.setpoints import takeoff_ground_lla
    from mission.flight.transfer.upload_set import upload_mission_set
    from mission.planning.pipeline import plan_mission
    from sitl.server import SitlServer

    speedup = 8.0
    plan = plan_mission(_config(("L9", "L8")))
    relay = ImageLosingRelay(0).start()
    home = takeoff_ground_lla(plan)
    srv = SitlServer(
        autopilot="px4", speedup=speedup, out=relay.listen_url, home=home, params=SITL_CAMERA_PARAMS.get("px4")
    ).start()
    link = None
    try:
        assert srv.wait_ready(10.0)
        link = connect(relay.client_url, flavour="px4", timeout_s=15.0)
        ms = build_mission(plan, end="land", flavour="px4", home_alt_amsl_m=home[2])
        upload_mission_set(link, ms, "px4")
        log = FlightLog.create(tmp_path / "mission.jsonl")
        fly_mission(link, ms, log, FlightOptions(speedup_hint=speedup, quiet_streams=SITL_QUIET_STREAMS))
        log.close()
    finally:
        if link is not None:
            link.close()
        srv.stop()
        relay.stop()
    assert relay.lost == 1
    log = FlightLog.load(tmp_path / "mission.jsonl")
    assert {r["index"] for r in log.of("event") if r.get("text") == "image re-requested"} == {0}
    rep = mission_report(log, plan)
    assert rep.images_captured == 2
    for v in rep.viewpoints:
        assert v.reached and v.capture_source == "image", v
        assert abs(v.working_distance_m - v.d_work_m) <= 0.1 * v.d_work_m, v
