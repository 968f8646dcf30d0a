"""Images on real vehicles: the simulated MAVLink camera (``sitl camera``, camera protocol v2) and the autopilots' own
camera drivers, against a pymavlink peer and against the real PX4 SIH and ArduCopter SITL (``harness/real_sitl.py``, each in a
private network namespace, speed-up 5).

No mocks: every exchange is MAVLink over real sockets. Waits are on what the vehicle (or the peer) says and on its
time_boot_ms; wall-clock timeouts are only safety nets.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from netutil import free_udp_port
from realutil import CAMERA_PARAMS, json_out
from realutil import start_camera_process as _start_camera
from realutil import stop_camera_process as _stop_camera

from harness import real_sitl as real
from mavshared.mavlink import common as mavlink
from mavshared.mavlink import mavutil
from sitl.tools.mavlink_camera import COMPONENT_ID, MavlinkCamera

pytestmark = pytest.mark.real  # boots a real autopilot of ../shared/autopilots

ROOT = Path(__file__).resolve().parents[1]
HOME = (31.2304, 121.4737, 10.0)
START, STOP = mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE


def wait_for(pred, wall_timeout_s: float, what: str, poll=None):
    """``pred()`` until truthy (``poll()`` between tries); the wall timeout is only a safety net."""
    t_end = time.monotonic() + wall_timeout_s
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        if poll is not None:
            poll()
        else:
            time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def _drain(conn, s: float, on_msg) -> None:
    """Everything ``conn`` receives for ``s`` seconds of wall time, each message to ``on_msg``."""
    end = time.monotonic() + s
    while True:
        m = conn.recv_match(blocking=True, timeout=max(0.0, end - time.monotonic()))
        if m is not None:
            on_msg(m)
        elif time.monotonic() >= end:
            return


# ---------------------------------------------------------------------------------------------- a pymavlink peer
class FakeAutopilot:
    """A pymavlink autopilot peer for the camera: HEARTBEAT, GLOBAL_POSITION_INT and ATTITUDE_QUATERNION on a clock
    it advances itself (``advance``), and whatever the camera sends, collected by type."""

    def __init__(self):
        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=1, source_component=1)
        self.t_ms = 1000
        self.lat, self.lon, self.alt, self.rel = 31.2305, 121.4738, 25.0, 15.0
        self.q = [math.cos(0.3), 0.0, 0.0, math.sin(0.3)]  # yaw 0.6 rad
        self.got: dict[str, list] = {}

    def pump(self, s: float = 0.02) -> None:
        _drain(self.conn, s, self._on)

    def _on(self, m) -> None:
        self.got.setdefault(m.get_type(), []).append(m)
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:  # as an autopilot
            self.conn.mav.command_ack_send(
                m.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, m.get_srcSystem(), m.get_srcComponent()
            )

    def advance(self, dt_ms: int = 100) -> None:
        self.t_ms += dt_ms
        mav = self.conn.mav
        mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, mavlink.MAV_STATE_STANDBY)
        mav.global_position_int_send(
            self.t_ms, int(self.lat * 1e7), int(self.lon * 1e7), int(self.alt * 1000), int(self.rel * 1000), 0, 0, 0, 0
        )
        mav.attitude_quaternion_send(self.t_ms, *self.q, 0, 0, 0)

    def command(
        self, cmd: int, *params: float, expect: int | None = mavlink.MAV_RESULT_ACCEPTED, confirmation: int = 0
    ) -> int:
        n0 = len(self.got.get("COMMAND_ACK", []))
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, COMPONENT_ID, cmd, confirmation, *p)
        wait_for(lambda: len(self.got.get("COMMAND_ACK", [])) > n0, 5.0, f"COMMAND_ACK to {cmd}", self.pump)
        ack = self.got["COMMAND_ACK"][n0]
        assert ack.command == cmd
        if expect is not None:
            assert ack.result == expect, f"command {cmd}: result {ack.result}, expected {expect}"
        return ack.result

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def peer():
    ap = FakeAutopilot()
    cam = MavlinkCamera(f"udpout:127.0.0.1:{ap.port}", stream_rate_hz=10)
    cam.start()
    try:
        wait_for(lambda: ap.got.get("HEARTBEAT"), 5.0, "the camera's HEARTBEAT", ap.pump)
        yield ap, cam
        assert cam.error is None
    finally:
        cam.stop()
        ap.close()


def test_camera_component_protocol_answers(peer):
    ap, cam = peer
    hb = ap.got["HEARTBEAT"][0]
    assert (hb.type, hb.autopilot, hb.get_srcComponent()) == (
        mavlink.MAV_TYPE_CAMERA,
        mavlink.MAV_AUTOPILOT_INVALID,
        100,
    )
    # before the vehicle's position: no geotag, no image
    ap.command(START, 0, 0, 1, 1, expect=mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
    # ArduCopter's GLOBAL_POSITION_INT before its EKF has an origin: 0, 0 -- not a position (a loaded suite run saw
    # an image geotagged 0, 0 when the camera's first fix on SERIAL1 was still that one)
    (lat, lon), (ap.lat, ap.lon) = (ap.lat, ap.lon), (0.0, 0.0)
    ap.advance()
    wait_for(lambda: cam.vehicle_time_ms == ap.t_ms, 5.0, "the camera to see the vehicle's telemetry", ap.pump)
    ap.command(START, 0, 0, 1, 1, expect=mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
    ap.lat, ap.lon = lat, lon
    # the camera asks the autopilot for the geotag streams (MAV_CMD_SET_MESSAGE_INTERVAL, 10 Hz), to its system now
    wait_for(
        lambda: {int(c.param1) for c in ap.got.get("COMMAND_LONG", []) if c.command == 511} >= {33, 31},
        5.0,
        "SET_MESSAGE_INTERVAL requests",
        ap.pump,
    )
    req = [c for c in ap.got["COMMAND_LONG"] if c.command == 511]
    assert all(c.target_system == 1 and c.target_component == 1 and c.param2 == 1e5 for c in req)
    ap.advance()
    wait_for(lambda: cam.vehicle_time_ms == ap.t_ms, 5.0, "the camera to see the vehicle's telemetry", ap.pump)
    assert cam.system_id == 1 and cam.autopilot_component == 1

    ap.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 259)
    wait_for(lambda: ap.got.get("CAMERA_INFORMATION"), 5.0, "CAMERA_INFORMATION", ap.pump)
    info = ap.got["CAMERA_INFORMATION"][0]
    assert bytes(info.vendor_name).rstrip(b"\0") == b"Crane Mission"
    assert info.flags & mavlink.CAMERA_CAP_FLAGS_CAPTURE_IMAGE
    assert (info.focal_length, info.sensor_size_h, info.sensor_size_v) == pytest.approx((24.0, 13.2, 8.8))
    for cmd, typ in ((522, "CAMERA_SETTINGS"), (525, "STORAGE_INFORMATION"), (527, "CAMERA_CAPTURE_STATUS")):
        ap.command(cmd, 1)  # the older request commands MAVSDK and QGC send
        wait_for(lambda: ap.got.get(typ), 5.0, typ, ap.pump)
    assert ap.got["CAMERA_SETTINGS"][0].mode_id == mavlink.CAMERA_MODE_IMAGE
    assert ap.got["STORAGE_INFORMATION"][0].status == mavlink.STORAGE_STATUS_READY
    ap.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 269, expect=mavlink.MAV_RESULT_UNSUPPORTED)  # no video streams
    ap.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 263, 0, expect=mavlink.MAV_RESULT_DENIED)  # no image 0 yet
    ap.command(530, 0, 1, expect=mavlink.MAV_RESULT_DENIED)  # SET_CAMERA_MODE video: an image camera only
    ap.command(31000, expect=mavlink.MAV_RESULT_UNSUPPORTED)

    # one image: stamped with the vehicle's position and attitude and its time_boot_ms
    ap.command(START, 0, 0, 1, 5)
    wait_for(lambda: ap.got.get("CAMERA_IMAGE_CAPTURED"), 5.0, "CAMERA_IMAGE_CAPTURED", ap.pump)
    img = ap.got["CAMERA_IMAGE_CAPTURED"][0]
    assert (img.lat, img.lon, img.alt, img.relative_alt) == (int(ap.lat * 1e7), int(ap.lon * 1e7), 25000, 15000)
    assert list(img.q) == pytest.approx(ap.q, abs=1e-6)
    assert img.time_boot_ms == ap.t_ms and img.image_index == 0 and img.capture_result == 1
    assert img.file_url.startswith("file://")
    ap.command(START, 0, 0, 1, 5)  # the same sequence number again: a re-transmission, not a second image
    ap.command(START, 0, 0, 3, 0, expect=mavlink.MAV_RESULT_DENIED)  # a sequence needs an interval
    ap.pump(0.1)
    assert len(ap.got["CAMERA_IMAGE_CAPTURED"]) == 1

    # three images 2 s apart on the vehicle's clock (not the wall clock): the 2nd only once 2 s have passed there
    ap.command(START, 0, 2.0, 3, 0)
    wait_for(lambda: len(ap.got["CAMERA_IMAGE_CAPTURED"]) == 2, 5.0, "the first interval image", ap.pump)
    t_first = ap.got["CAMERA_IMAGE_CAPTURED"][1].time_boot_ms
    ap.pump(0.3)
    assert len(ap.got["CAMERA_IMAGE_CAPTURED"]) == 2  # no vehicle time has passed
    while len(ap.got["CAMERA_IMAGE_CAPTURED"]) < 4:
        assert ap.t_ms - t_first < 6000, "interval images not taken"
        ap.advance(100)
        ap.pump(0.01)
    ap.advance(5000)
    ap.pump(0.3)
    times = [m.time_boot_ms for m in ap.got["CAMERA_IMAGE_CAPTURED"]]
    assert len(times) == 4 and [m.image_index for m in ap.got["CAMERA_IMAGE_CAPTURED"]] == [0, 1, 2, 3]
    assert 2000 <= times[2] - times[1] <= 2100 and 2000 <= times[3] - times[2] <= 2100

    # until stopped; then IMAGE_STOP_CAPTURE; PX4's mission form (DO_DIGICAM_CONTROL, shoot = 1) is one image
    ap.command(START, 0, 1.0, 0, 0)
    for _ in range(25):
        ap.advance(100)
        ap.pump(0.01)
    ap.command(STOP, 0)
    n = len(ap.got["CAMERA_IMAGE_CAPTURED"])
    assert n >= 6
    for _ in range(30):
        ap.advance(100)
        ap.pump(0.01)
    assert len(ap.got["CAMERA_IMAGE_CAPTURED"]) == n
    ap.command(mavlink.MAV_CMD_DO_DIGICAM_CONTROL, 0, 0, 0, 0, 1)
    wait_for(lambda: len(ap.got["CAMERA_IMAGE_CAPTURED"]) == n + 1, 5.0, "the DO_DIGICAM_CONTROL image", ap.pump)
    # PX4 re-sends a forwarded command (confirmation 1, 2...) when our ACK is late: acknowledged, not shot again
    ap.command(mavlink.MAV_CMD_DO_DIGICAM_CONTROL, 0, 0, 0, 0, 1, confirmation=1)
    ap.pump(0.2)
    assert len(ap.got["CAMERA_IMAGE_CAPTURED"]) == n + 1
    # ... also when another command came between the first send and its repeat (here a status request)
    n_status = len(ap.got.get("CAMERA_CAPTURE_STATUS", []))
    ap.command(527)
    wait_for(lambda: len(ap.got.get("CAMERA_CAPTURE_STATUS", [])) > n_status, 5.0, "CAMERA_CAPTURE_STATUS", ap.pump)
    ap.command(mavlink.MAV_CMD_DO_DIGICAM_CONTROL, 0, 0, 0, 0, 1, confirmation=2)
    ap.pump(0.2)
    assert len(ap.got["CAMERA_IMAGE_CAPTURED"]) == n + 1
    # a lost image is fetched again by its index
    ap.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 263, 0)
    wait_for(lambda: len(ap.got["CAMERA_IMAGE_CAPTURED"]) == n + 2, 5.0, "image 0 again", ap.pump)
    again = ap.got["CAMERA_IMAGE_CAPTURED"][-1]
    assert again.image_index == 0 and again.lat == img.lat and again.time_boot_ms == img.time_boot_ms
    ap.command(527)
    wait_for(lambda: len(ap.got["CAMERA_CAPTURE_STATUS"]) == n_status + 2, 5.0, "CAMERA_CAPTURE_STATUS", ap.pump)
    assert ap.got["CAMERA_CAPTURE_STATUS"][-1].image_count == len(cam.images) == n + 1

    # the newest position is carried to the newest vehicle time on its velocity (here 2 m/s north, 0.2 s later)
    n_img = len(ap.got["CAMERA_IMAGE_CAPTURED"])
    ap.conn.mav.global_position_int_send(
        ap.t_ms + 100, int(ap.lat * 1e7), int(ap.lon * 1e7), 25000, 15000, 200, 0, -100, 0
    )
    ap.conn.mav.attitude_quaternion_send(ap.t_ms + 300, *ap.q, 0, 0, 0)
    wait_for(lambda: cam.vehicle_time_ms == ap.t_ms + 300, 5.0, "the newer telemetry", ap.pump)
    ap.command(START, 0, 0, 1, 6)
    wait_for(lambda: len(ap.got["CAMERA_IMAGE_CAPTURED"]) == n_img + 1, 5.0, "the propagated image", ap.pump)
    moved = ap.got["CAMERA_IMAGE_CAPTURED"][-1]
    assert moved.time_boot_ms == ap.t_ms + 300
    assert (moved.lat - int(ap.lat * 1e7)) * 1e-7 * 111_319.5 == pytest.approx(0.4, abs=0.01)  # 2 m/s x 0.2 s
    assert moved.lon == int(ap.lon * 1e7) and moved.alt - 25000 == pytest.approx(200, abs=1)  # climbing 1 m/s
    # the same sequence number much later is a new picture (a new flight numbering from 1 again), not a re-send
    ap.t_ms += 300
    ap.advance(6000)
    wait_for(lambda: cam.vehicle_time_ms == ap.t_ms, 5.0, "6 s of vehicle time", ap.pump)
    ap.command(START, 0, 0, 1, 6)
    wait_for(lambda: len(ap.got["CAMERA_IMAGE_CAPTURED"]) == n_img + 2, 5.0, "a new image with an old number", ap.pump)

    # a rebooted vehicle (its clock back to 0) is a fresh start: the camera asks for its streams again
    n_req = len([c for c in ap.got["COMMAND_LONG"] if c.command == 511])
    ap.pump(1.5)
    assert len([c for c in ap.got["COMMAND_LONG"] if c.command == 511]) == n_req  # asked and answered: quiet
    ap.t_ms = 500
    ap.advance()
    wait_for(
        lambda: len([c for c in ap.got["COMMAND_LONG"] if c.command == 511]) > n_req,
        5.0,
        "the stream requests again",
        ap.pump,
    )
    assert cam.vehicle_time_ms == ap.t_ms


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--autopilot", "px5"], "--autopilot"),
        (["--autopilot", "px4", "--connect", "udp:127.0.0.1:99999"], "--connect"),
        (["--autopilot", "px4", "--connect", "ftp:host:1"], "--connect"),
        (["--autopilot", "ardupilot", "--rate", "0"], "--rate"),
        (["--autopilot", "px4", "--system-id", "300"], "--system-id"),
        ([], "--autopilot"),
    ],
)
def test_camera_cli_bad_input_is_one_line_exit_2(argv, field):
    r = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "camera", *argv],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=30,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in r.stderr, r.stderr


# ---------------------------------------------------------------------------------------------- the real autopilots
def _needs(flavour: str) -> None:
    why = real.unavailable_reason(flavour)
    if why is not None:
        pytest.skip(why)


class Gcs:
    """A ground station (pymavlink, system 255) on the vehicle's link inside its namespace: collects what it hears,
    keeps the vehicle's clock (time_boot_ms of the autopilot's telemetry), mode and armed state."""

    def __init__(self, ap: real.RealAutopilot):
        self.ap = ap
        with ap.ns.entered():
            self.conn = mavutil.mavlink_connection(
                ap.url, source_system=255, source_component=190, dialect="ardupilotmega"
            )  # CAMERA_FEEDBACK; not the last link's
        self.t_ms = 0
        self.armed = False
        self.custom_mode: int | None = None
        self.got: dict[str, list] = {}
        self.gpos: list = []
        self._hb_wall = 0.0
        self.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 10, 1)  # ArduPilot: telemetry

    def pump(self, s: float = 0.05) -> None:
        if time.monotonic() - self._hb_wall > 0.2:  # PX4 forwards to a link only once it heard someone there
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._hb_wall = time.monotonic()
        _drain(self.conn, s, self._on)

    def _on(self, m) -> None:
        typ = m.get_type()
        self.got.setdefault(typ, []).append(m)
        from_ap = m.get_srcComponent() == 1
        if from_ap and typ == "GLOBAL_POSITION_INT":
            self.t_ms = max(self.t_ms, m.time_boot_ms)
            self.gpos.append(m)
        elif from_ap and typ == "HEARTBEAT":
            self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = m.custom_mode

    def n(self, typ: str, component: int | None = None) -> int:
        return len([m for m in self.got.get(typ, []) if component is None or m.get_srcComponent() == component])

    def wait(self, pred, vehicle_s: float, what: str, wall_s: float = 50.0) -> None:
        """Until ``pred()``, at most ``vehicle_s`` of the vehicle's clock (``wall_s`` of wall time as a safety net)."""
        w_end = time.monotonic() + wall_s
        self.pump()
        while self.t_ms == 0 and time.monotonic() < w_end:  # the vehicle's clock first
            self.pump()
        t0 = self.t_ms
        while not pred():
            if self.t_ms - t0 > vehicle_s * 1000 or time.monotonic() > w_end:
                raise AssertionError(
                    f"{self.ap.flavour}: no {what} within {vehicle_s:g} s of vehicle time (t={self.t_ms / 1000:.1f} s)"
                )
            self.pump()

    def command(self, cmd: int, *params: float, component: int = 1, attempts: int = 5) -> int:
        """COMMAND_LONG as the command protocol has a ground station send it: re-sent with confirmation + 1 when
        no COMMAND_ACK came within 2 s of vehicle time (a datagram lost through PX4's forwarding in a CI run: "no
        COMMAND_ACK to 2000 within 10 s"; the camera answers a re-transmission without taking another image)."""
        n0 = len(self.got.get("COMMAND_ACK", []))
        p = list(params) + [0.0] * (7 - len(params))

        def acked():
            return [a for a in self.got.get("COMMAND_ACK", [])[n0:] if a.command == cmd]

        for confirmation in range(attempts):
            self.conn.mav.command_long_send(1, component, cmd, confirmation, *p)
            try:
                self.wait(acked, 2.0, f"COMMAND_ACK to {cmd}")
                return acked()[0].result
            except AssertionError:
                if confirmation == attempts - 1:
                    raise
        raise AssertionError("unreachable")

    def command_until_accepted(self, cmd: int, *params: float, component: int = 1, vehicle_s: float = 60.0) -> None:
        """Repeat while the vehicle answers TEMPORARILY_REJECTED / FAILED (not ready yet: EKF, GPS, camera fix)."""
        t0 = self.t_ms
        while (r := self.command(cmd, *params, component=component)) != mavlink.MAV_RESULT_ACCEPTED:
            assert r in (
                mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                mavlink.MAV_RESULT_FAILED,
                mavlink.MAV_RESULT_DENIED,
            ), r
            assert self.t_ms - t0 < vehicle_s * 1000, f"command {cmd} never accepted (last result {r})"
            self.wait(lambda t=self.t_ms: self.t_ms >= t + 1000, 5.0, "a second of vehicle time")

    def nearest_gpos(self, t_ms: int):
        return min(self.gpos, key=lambda g: abs(g.time_boot_ms - t_ms))

    def close(self) -> None:
        self.conn.close()


def _metres(lat1, lon1, lat2, lon2) -> float:
    dn = (lat1 - lat2) * 111_195.0
    de = (lon1 - lon2) * 111_195.0 * math.cos(math.radians(lat1))
    return math.hypot(dn, de)


#: ArduCopter's servo camera from a fresh boot: a camera-trigger output (SERVOn_FUNCTION 10) makes AP_Camera's
#: parameter conversion pick CAM1_TYPE = 1 (Servo) when CAM1_TYPE was never saved (AP_Camera::convert_params); a
#: CAM1_TYPE in a defaults file alone is overwritten by that conversion on a wiped eeprom
ARDUPILOT_SERVO_CAMERA = CAMERA_PARAMS["ardupilot"]
#: ArduCopter's RC mode switch can put it back in STABILIZE in its first minute (FLTMODE from copter.parm): fly after
ARDUPILOT_SETTLED_MS = 60_000


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_ground_station_capture_is_confirmed_with_the_vehicles_position(flavour):
    """IMAGE_START_CAPTURE from a ground station: PX4 forwards it to the MAVLink camera on its onboard link, which
    answers with CAMERA_IMAGE_CAPTURED; ArduCopter routes it to the camera on SERIAL1 the same way, and its own servo
    camera driver answers a capture sent to the autopilot with CAMERA_FEEDBACK. Each image is where the vehicle is."""
    _needs(flavour)
    params = ARDUPILOT_SERVO_CAMERA if flavour == "ardupilot" else {}
    with real.RealAutopilot(flavour, speed=5, params=params) as ap:
        real.wait_heartbeat(ap)
        cam = _start_camera(ap)
        gcs = Gcs(ap)
        try:
            gcs.wait(lambda: gcs.n("HEARTBEAT", COMPONENT_ID), 30.0, "camera HEARTBEAT forwarded to the GCS link")
            gcs.wait(lambda: gcs.gpos and gcs.gpos[-1].lat != 0, 60.0, "a position")
            gcs.command_until_accepted(START, 0, 0, 1, 1, component=COMPONENT_ID)
            gcs.wait(lambda: gcs.n("CAMERA_IMAGE_CAPTURED", COMPONENT_ID), 5.0, "CAMERA_IMAGE_CAPTURED")
            img = gcs.got["CAMERA_IMAGE_CAPTURED"][0]
            g = gcs.nearest_gpos(img.time_boot_ms)
            assert abs(g.time_boot_ms - img.time_boot_ms) <= 200  # the geotag is the vehicle's estimate of then
            assert _metres(img.lat / 1e7, img.lon / 1e7, g.lat / 1e7, g.lon / 1e7) < 0.1
            assert abs(img.alt - g.alt) < 100 and abs(img.relative_alt - g.relative_alt) < 100  # mm
            assert img.image_index == 0 and img.capture_result == 1
            if flavour == "ardupilot":  # the autopilot's own camera driver (servo), confirmed by CAMERA_FEEDBACK
                assert gcs.command(START, 0, 0, 1, 2) == mavlink.MAV_RESULT_ACCEPTED
                gcs.wait(lambda: gcs.n("CAMERA_FEEDBACK"), 5.0, "CAMERA_FEEDBACK")
                fb = gcs.got["CAMERA_FEEDBACK"][0]
                g = gcs.gpos[-1]
                assert _metres(fb.lat / 1e7, fb.lng / 1e7, g.lat / 1e7, g.lon / 1e7) < 0.1
                assert abs(fb.alt_msl - g.alt / 1000) < 0.1 and fb.img_idx == 1
            gcs.pump(0.3)
            assert gcs.n("CAMERA_IMAGE_CAPTURED") == 1  # one image for one command
        finally:
            gcs.close()
            out = _stop_camera(cam)
        assert "image 0 at" in out


def _upload(gcs: Gcs, items: list[tuple]) -> None:
    """The mission protocol, as simple as a ground station does it: MISSION_COUNT, one MISSION_ITEM_INT per
    MISSION_REQUEST(_INT), MISSION_ACK accepted. ``items``: (frame, command, p1..p4, lat deg, lon deg, alt m)."""
    n0 = len(gcs.got.get("MISSION_ACK", []))
    gcs.conn.mav.mission_count_send(1, 1, len(items), 0)
    sent = set()
    while len(gcs.got.get("MISSION_ACK", [])) == n0:
        reqs = gcs.got.get("MISSION_REQUEST_INT", []) + gcs.got.get("MISSION_REQUEST", [])
        for r in reqs:
            if (r.seq, id(r)) in sent:
                continue
            sent.add((r.seq, id(r)))
            f, c, p1, p2, p3, p4, lat, lon, alt = items[r.seq]
            gcs.conn.mav.mission_item_int_send(
                1, 1, r.seq, f, c, 0, 1, p1, p2, p3, p4, int(round(lat * 1e7)), int(round(lon * 1e7)), alt, 0
            )
        gcs.wait(
            lambda: (
                len(gcs.got.get("MISSION_ACK", [])) > n0
                or len(gcs.got.get("MISSION_REQUEST_INT", []) + gcs.got.get("MISSION_REQUEST", [])) > len(reqs)
            ),
            10.0,
            "a MISSION_REQUEST or MISSION_ACK",
        )
    assert gcs.got["MISSION_ACK"][n0].type == mavlink.MAV_MISSION_ACCEPTED


def _offset(lat: float, lon: float, north_m: float, east_m: float) -> tuple[float, float]:
    return lat + north_m / 111_195.0, lon + east_m / (111_195.0 * math.cos(math.radians(lat)))


def _ardupilot_mavlink_camera(ap: real.RealAutopilot) -> None:
    """CAM1_TYPE = 5 (MAVLink camera v2) saved, then a reboot: AP_Camera makes its backends at boot only, and a
    CAM1_TYPE from a defaults file does not survive AP_Camera::convert_params on a wiped eeprom (crews set it from
    their ground station and reboot, the same way). The SITL keeps its eeprom over the reboot."""
    gcs = Gcs(ap)
    try:
        gcs.wait(lambda: gcs.t_ms > 0, 20.0, "telemetry")
        gcs.conn.mav.param_set_send(1, 1, b"CAM1_TYPE", 5, mavlink.MAV_PARAM_TYPE_INT8)
        gcs.wait(
            lambda: [m for m in gcs.got.get("PARAM_VALUE", []) if m.param_id == "CAM1_TYPE" and m.param_value == 5],
            10.0,
            "CAM1_TYPE = 5",
        )
        gcs.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0)
        try:  # the ACK, or the SITL closing the link as it restarts (often before the ACK is read)
            gcs.wait(
                lambda: [a for a in gcs.got.get("COMMAND_ACK", []) if a.command == 246 and a.result == 0],
                10.0,
                "the reboot's ACK",
            )
        except (ConnectionError, OSError):
            pass
    finally:
        gcs.close()
    # it boots again once a client is on 5760; a connection made just before the old process went is reset
    wait_for(lambda: _heartbeat_after_reboot(ap), 60.0, "ArduCopter back after its reboot")


def _heartbeat_after_reboot(ap: real.RealAutopilot) -> bool:
    try:
        real.wait_heartbeat(ap)
        return True
    except (ConnectionError, OSError):
        time.sleep(0.2)
        return False


def _product_counts_one_image_per_trigger(ap: real.RealAutopilot, tmp_path: Path) -> None:
    """The product's session on ArduCopter with its MAVLink camera driver: one IMAGE_START_CAPTURE to the autopilot
    comes back twice, as the camera's CAMERA_IMAGE_CAPTURED and as ArduPilot's CAMERA_FEEDBACK: one image."""
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.connect import connect
    from mission.flight.session.session import VehicleSession

    with ap.ns.entered():
        link = connect(ap.url, flavour="ardupilot", timeout_s=30.0)
    log = FlightLog.create(tmp_path / "capture.jsonl")
    try:
        s = VehicleSession(link, log, speedup_hint=5.0)
        s.request_streams()
        s.wait(lambda: s.clock.started and s.state.lla is not None, 60.0, "telemetry with a position")
        # the camera on SERIAL1 hears ArduCopter's first fix up to one of its stream periods after we do on SERIAL0,
        # and refuses a capture without one (sitl camera: no image geotagged at 0, 0): a CI run's first trigger
        # came 'EKF3 IMU0 origin set' and got no image
        s.wait_for_s(2.0)
        s.wait(lambda: s.camera_component == COMPONENT_ID, 30.0, "the camera's HEARTBEAT")
        while s.command(START, 0, 0, 1, 1) != mavlink.MAV_RESULT_ACCEPTED:  # AP_Camera finds the camera >= 10 s
            s.wait_for_s(1.0)
        s.wait(lambda: s.state.image_captured and s.state.camera_feedback, 10.0, "the image and its feedback")
        s.wait_for_s(1.0)
        assert (s.state.images, s.state.image_captured, s.state.camera_feedback) == (1, 1, 1)
        log.flush()
        assert [c["k"] for c in FlightLog.load(log.path).captures()] == ["cam"]
    finally:
        log.close()
        link.close()


@pytest.mark.parametrize("setup", ["px4", "ardupilot-servo", "ardupilot-mavlink"])
def test_auto_mission_gives_one_image_per_capture_item(setup, tmp_path):
    """A short mission in AUTO: take off to 5 m, two waypoints 6 m apart, each followed by IMAGE_START_CAPTURE (one
    image), land. PX4's navigator sends the camera DO_DIGICAM_CONTROL (shoot) for each, the camera answers with
    CAMERA_IMAGE_CAPTURED; ArduCopter's servo camera answers each with CAMERA_FEEDBACK; with CAM1_TYPE = 5 its
    MAVLink camera driver triggers sitl camera on SERIAL1 (CAMERA_IMAGE_CAPTURED, and CAMERA_FEEDBACK as well).
    Two images, at the two waypoints, no more."""
    flavour = setup.split("-")[0]
    _needs(flavour)
    px4, mavlink_camera = flavour == "px4", setup != "ardupilot-servo"
    with real.RealAutopilot(
        flavour, speed=5, params=ARDUPILOT_SERVO_CAMERA if setup == "ardupilot-servo" else {}
    ) as ap:
        real.wait_heartbeat(ap)
        if setup == "ardupilot-mavlink":
            _ardupilot_mavlink_camera(ap)
        cam = _start_camera(ap) if mavlink_camera else None
        try:
            if setup == "ardupilot-mavlink":
                _product_counts_one_image_per_trigger(ap, tmp_path)
            # the ground station in this process, at the vehicle's priority (harness.real_sitl.client_priority): on a busy
            # machine (a fresh-clone suite at load 5) ArduCopter cancelled its upload (MISSION_ACK 13) waiting for it
            with real.client_priority():
                gcs = Gcs(ap)
                try:
                    _fly_capture_mission(gcs, px4, mavlink_camera)
                finally:
                    gcs.close()
        finally:
            if cam is not None:
                _stop_camera(cam)


def _fly_capture_mission(gcs: Gcs, px4: bool, mavlink_camera: bool) -> None:
    gcs.wait(lambda: gcs.gpos and gcs.gpos[-1].lat != 0, 60.0, "a position")
    if not px4:
        gcs.wait(lambda: gcs.t_ms >= ARDUPILOT_SETTLED_MS, 80.0, "the first minute after boot")
    lat0, lon0 = gcs.gpos[-1].lat / 1e7, gcs.gpos[-1].lon / 1e7
    wps = [_offset(lat0, lon0, 6.0, 0.0), _offset(lat0, lon0, 6.0, 6.0)]
    rel, cmd_frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_MISSION
    items = [] if px4 else [(mavlink.MAV_FRAME_GLOBAL_INT, 16, 0, 0, 0, 0, lat0, lon0, 0.0)]  # ArduPilot seq 0: home
    items.append((rel, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, lat0, lon0, 5.0))
    for k, (la, lo) in enumerate(wps):
        items.append((rel, mavlink.MAV_CMD_NAV_WAYPOINT, 1, 0, 0, math.nan, la, lo, 5.0))  # hold 1 s
        items.append((cmd_frame, START, 0, 0, 1, k + 1, 0.0, 0.0, 0.0))
    items.append((rel, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, *wps[-1], 0.0))
    _upload(gcs, items)
    if not px4:
        gcs.command_until_accepted(mavlink.MAV_CMD_DO_SET_MODE, 1, 4)  # GUIDED
    gcs.command_until_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    if px4:  # AUTO.MISSION: main mode 4 (AUTO), sub mode 4 (MISSION) (PX4 px4_custom_mode.h)
        assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 4) == mavlink.MAV_RESULT_ACCEPTED
    else:
        assert gcs.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: gcs.armed and gcs.gpos[-1].relative_alt > 3000, 30.0, "the take-off")
    gcs.wait(lambda: not gcs.armed, 90.0, "the mission to end landed and disarmed")
    gcs.pump(0.5)
    images = gcs.got.get("CAMERA_IMAGE_CAPTURED" if mavlink_camera else "CAMERA_FEEDBACK", [])
    assert len(images) == 2, f"{len(images)} images"
    if not px4:  # ArduPilot reports every trigger by CAMERA_FEEDBACK, whichever its camera
        assert gcs.n("CAMERA_FEEDBACK") == 2
    for img, (la, lo) in zip(images, wps):
        lat_i, lon_i = img.lat / 1e7, (img.lng if img.get_type() == "CAMERA_FEEDBACK" else img.lon) / 1e7
        if mavlink_camera:  # the geotag is the vehicle's estimate at the image's time_boot_ms
            g = gcs.nearest_gpos(img.time_boot_ms)
            assert abs(g.time_boot_ms - img.time_boot_ms) <= 200
            # (measured 0.04-0.06 m at 0.75 m/s on PX4, 0.00-0.01 m hovering on ArduCopter)
            # plus what the camera's own 10 Hz position stream, carried forward on the velocity, can lag on a busy
            # host: 0.17 and 0.26 m at 0.72 m/s seen in full-suite runs (0.04-0.06 m alone); 0.5 s of the
            # vehicle's speed keeps the check a geotag check (an image 0.36 m off is still well inside 10 % of d_work)
            dt_s = abs(g.time_boot_ms - img.time_boot_ms) / 1000.0 + 0.5
            assert _metres(lat_i, lon_i, g.lat / 1e7, g.lon / 1e7) < 0.1 + dt_s * math.hypot(g.vx, g.vy) / 100.0
        # at its waypoint, within the 2 m at which both autopilots call it reached (PX4 NAV_ACC_RAD, ArduPilot
        # WPNAV_RADIUS defaults); PX4 ends a 1 s hold still moving (measured 1.3-1.5 m at 0.7 m/s)
        assert _metres(lat_i, lon_i, la, lo) < 2.0


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    """Two viewpoints on the boom's left side (L9, L8: ~46 s of trajectory), saved for ``mission fly``."""
    import yaml

    from mission.config import parse_config
    from mission.planning.pipeline import plan_mission
    from mission.planning.plan_io import save_plan

    data = yaml.safe_load((ROOT / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in ("L9", "L8")]
    data["route"]["order"] = ["L9", "L8"]
    data["route"]["optimise_order"] = False  # visited in that order, not reordered by the tour
    d = tmp_path_factory.mktemp("plan")
    save_plan(plan_mission(parse_config(data, "two viewpoints")), d)
    return d


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_offboard_flight_gives_one_image_per_viewpoint(flavour, short_plan, tmp_path):
    """``mission fly PLAN --connect URL --json`` with sitl camera on the vehicle's camera link: the product sees the
    camera's HEARTBEAT (forwarded by PX4, routed by ArduCopter), sends IMAGE_START_CAPTURE to it at every hover and
    counts its CAMERA_IMAGE_CAPTURED: one image per viewpoint, matched to it (capture_source image)."""
    _needs(flavour)
    with real.RealAutopilot(flavour, speed=5) as ap:
        real.wait_heartbeat(ap)
        cam = _start_camera(ap)
        try:
            if flavour == "ardupilot":  # see ARDUPILOT_SETTLED_MS; the GCS leaves 5760 to the product
                gcs = Gcs(ap)
                try:
                    gcs.wait(lambda: gcs.t_ms >= ARDUPILOT_SETTLED_MS, 80.0, "the first minute after boot")
                finally:
                    gcs.close()
            r = ap.ns.run(
                [
                    sys.executable,
                    "-m",
                    "mission",
                    "fly",
                    str(short_plan),
                    "--connect",
                    ap.url,
                    "--json",
                    "--speedup",
                    "5",
                    "--log",
                    str(tmp_path / "flight.jsonl"),
                ],
                capture_output=True,
                text=True,
                env={**os.environ, "PYTHONPATH": str(ROOT)},
                timeout=240,
            )
        finally:
            out = _stop_camera(cam)
    rep = json_out(r)  # exit 0, or 3 with its violations (PX4 SIH's tracking leaves the 0.5 m corridor, as it does)
    assert not [v for v in rep["violations"] if "image" in v], rep["violations"]
    assert rep["images_captured"] == 2, (rep["images_captured"], out)
    assert [v["capture_source"] for v in rep["viewpoints"]] == ["image", "image"]
    assert out.count("sitl camera: image ") == 2  # the camera took exactly two
    print(
        flavour,
        "images",
        rep["images_captured"],
        "working distances",
        [(v["name"], v["working_distance_m"], v["d_work_m"]) for v in rep["viewpoints"]],
        "tracking max",
        rep["tracking"]["max_error_m"],
    )
    for v in rep["viewpoints"]:  # the image is where the vehicle was: near d_work from its vulnerable point (a
        # loose bound: how well the vehicle holds the viewpoint is the tracking's figure, not the camera's)
        assert abs(v["working_distance_m"] - v["d_work_m"]) < 0.25 * v["d_work_m"], v


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_a_fresh_vehicle_without_a_camera_is_refused_before_it_arms(flavour, short_plan, tmp_path):
    """The default parameters and no camera (real ArduCopter CAM1_TYPE 0; PX4 without a MAVLink camera):
    ``mission fly`` refuses in one line naming what to set, and the vehicle never arms (mission/flight/session/
    camera_check.py)."""
    from mission.flight.report.flightlog import FlightLog

    _needs(flavour)
    log = tmp_path / "flight.jsonl"
    with real.RealAutopilot(flavour, speed=5) as ap:
        real.wait_heartbeat(ap)
        r = ap.ns.run(
            [sys.executable, "-m", "mission", "fly", str(short_plan), "--connect", ap.url, "--log", str(log)],
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            timeout=240,
        )
    err = r.stderr.strip().splitlines()
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert [e for e in err if e.startswith("mission: error")] == err[-1:], r.stderr[-2000:]
    assert "no camera" in err[-1] and ("CAM1_TYPE" if flavour == "ardupilot" else "MAVLink camera") in err[-1], err
    assert not any(m["armed"] for m in FlightLog.load(log).of("mode"))
