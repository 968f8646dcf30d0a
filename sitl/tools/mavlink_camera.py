"""A simulated MAVLink camera component (camera protocol v2) for autopilots without a camera: real PX4 SIH, real
ArduCopter SITL, or a vehicle on the bench.

It joins one of the vehicle's MAVLink links as component MAV_COMP_ID_CAMERA (100) of the vehicle's system and
behaves as https://mavlink.io/en/services/camera.html describes:

- HEARTBEAT (MAV_TYPE_CAMERA, MAV_AUTOPILOT_INVALID) at 1 Hz of the vehicle's clock;
- MAV_CMD_REQUEST_MESSAGE for CAMERA_INFORMATION (CAMERA_CAP_FLAGS_CAPTURE_IMAGE), CAMERA_SETTINGS (image mode),
  STORAGE_INFORMATION (one ready storage), CAMERA_CAPTURE_STATUS and CAMERA_IMAGE_CAPTURED (param2 = image index,
  how a ground station re-fetches a lost one), and the older MAV_CMD_REQUEST_CAMERA_INFORMATION /
  _CAMERA_SETTINGS / _STORAGE_INFORMATION / _CAMERA_CAPTURE_STATUS / _CAMERA_IMAGE_CAPTURE that MAVSDK and QGC
  still send; MAV_CMD_SET_CAMERA_MODE (image only) and MAV_CMD_RESET_CAMERA_SETTINGS;
- MAV_CMD_IMAGE_START_CAPTURE (param2 interval s, param3 total, 0 = until stopped, param4 sequence number of a single
  capture: a repeated number is a re-transmission, acknowledged but not shot again) and MAV_CMD_IMAGE_STOP_CAPTURE,
  each acknowledged (COMMAND_ACK addressed to the sender), then one CAMERA_IMAGE_CAPTURED per image;
- MAV_CMD_DO_DIGICAM_CONTROL with param5 (shoot) = 1: one image. PX4's navigator turns a mission's single-image
  IMAGE_START_CAPTURE into exactly this command for component 100 (``Navigator::publish_vehicle_command``,
  src/modules/navigator/navigator_main.cpp), so this is what a camera receives in AUTO.

Each image is stamped with the vehicle's own estimate at the capture: the newest GLOBAL_POSITION_INT (lat, lon, alt
AMSL, relative alt) that the autopilot sent on this link, carried forward on its velocity to the newest vehicle time
seen (``propagate_fix``), the newest ATTITUDE_QUATERNION (else ATTITUDE), and that vehicle time_boot_ms (the camera
keeps no clock of its own: intervals are timed on the vehicle's time_boot_ms too, so they hold at any SITL
speed-up). The camera asks for those streams with
MAV_CMD_SET_MESSAGE_INTERVAL (PX4's onboard link sends them anyway at a few Hz; ArduPilot's SERIAL1 sends nothing
until asked). Until a position has arrived, a capture is answered MAV_RESULT_TEMPORARILY_REJECTED: an image
without a geotag is no use for an inspection.

Default links (``DEFAULT_URL``):
- PX4: its onboard payload link (``px4-rc.mavlink``: ``mavlink start -u 14280 -m onboard -o 14030 -f``) sends to
  udp 14030 and listens on 14280: the camera listens on 14030 and answers the sender (``udpin``). That link has
  forwarding on (``-f``), as the offboard (14540) and GCS links have, so commands to component 100 reach the camera
  and its HEARTBEAT, ACKs and images reach the other links (``Mavlink::forward_message``, src/modules/mavlink/
  mavlink_main.cpp: a link forwards broadcast messages only once it has heard from some component itself).
- ArduPilot: SERIAL1 (tcp 5762 in SITL), a MAVLink 2 port; ArduPilot routes between its ports
  (libraries/GCS_MAVLink/MAVLink_routing.cpp) and, with ``CAM1_TYPE`` = 5 (MAVLink camera v2), its own camera
  driver finds this camera by its HEARTBEAT and triggers it (libraries/AP_Camera/AP_Camera_MAVLinkCamV2.cpp).

This module never imports ``mission`` (the SITL side stays independent of the product).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavshared.mavlink import common as mavlink
from mavshared.mavlink import mavutil
from sitl.autopilot.camera_trigger import CaptureSchedule
from sitl.tools.camera_commands import (
    CameraCommands,
    _Cmd,
)
from sitl.tools.camera_fix import Image, VehicleFix, euler_to_quat_wxyz, propagate_fix
from sitl.tools.camera_messages import CameraMessages

PX4, ARDUPILOT = "px4", "ardupilot"
#: where the camera joins each autopilot by default (see the module docstring)
DEFAULT_URL = {PX4: "udpin:127.0.0.1:14030", ARDUPILOT: "tcp:127.0.0.1:5762"}
COMPONENT_ID = mavlink.MAV_COMP_ID_CAMERA  # 100
HEARTBEAT_PERIOD_S = 1.0
#: the vehicle's time_boot_ms going back this far means it rebooted (telemetry of one boot arrives in order to 1 ms)
REBOOT_BACKSTEP_MS = 3000

CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL  # 511

#: telemetry the geotag needs, asked of the autopilot on this link
WANTED_STREAMS = (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)


@dataclass(frozen=True)
class CameraSpec:
    """What CAMERA_INFORMATION says: by default the inspection camera of the crane model (docs/crane_model.md: a
    1-inch 13.2 x 8.8 mm sensor, 20 MP, 24 mm lens)."""

    vendor: str = "Crane Mission"
    model: str = "SimCam 1in 24mm"
    firmware_version: int = 0x00000101  # 1.1.0.0 (bytes: major, minor, patch, dev from the lowest)
    focal_length_mm: float = 24.0
    sensor_size_h_mm: float = 13.2
    sensor_size_v_mm: float = 8.8
    resolution_h_px: int = 5472
    resolution_v_px: int = 3648
    storage_total_mib: float = 64.0 * 1024.0
    image_size_mib: float = 8.0


class MavlinkCamera(CameraMessages, CameraCommands):
    """The camera component on one link. ``start()`` runs it on a thread (``stop()`` ends it); ``run(stop_event)``
    runs it on the calling thread. ``on_image(image)`` is called for every image taken."""

    def __init__(
        self,
        url: str,
        *,
        system_id: int | None = None,
        spec: CameraSpec | None = None,
        stream_rate_hz: float = 10.0,
        connect_timeout_s: float = 60.0,
        on_image: Callable[[Image], None] | None = None,
        signing_key: bytes | None = None,
    ):
        if not (0.5 <= stream_rate_hz <= 50.0):
            raise ValueError(f"stream_rate_hz: {stream_rate_hz:g} Hz is outside 0.5..50 Hz")
        self.url = url
        self.spec = spec or CameraSpec()
        self.stream_rate_hz = float(stream_rate_hz)
        self.connect_timeout_s = connect_timeout_s
        self.on_image = on_image or (lambda image: None)
        self._signing_key = signing_key  # MAVLink 2 signing with the vehicle's key (mavshared/signing.py)
        self._fixed_system = system_id
        self.system_id: int | None = system_id  # the vehicle's system (learnt from its HEARTBEAT unless given)
        self.autopilot_component: int | None = None
        self.conn: Any = None
        self.images: list[Image] = []
        self._pos: Any = None
        self._quat: tuple[float, float, float, float] | None = None
        self._quat_from_quaternion = False
        self._schedule = CaptureSchedule()
        self._last_single_seq: tuple[int, int] | None = None  # (sequence number, vehicle ms) of the last single shot
        self._last_result = mavlink.MAV_RESULT_ACCEPTED
        self._done: dict[tuple[int, int, int], tuple[_Cmd, int, int]] = {}
        self._hb_vehicle_ms: int | None = None
        self._hb_wall = -math.inf
        self._streams_asked_wall = -math.inf
        self._streams_acked = False
        self._vehicle_ms: int | None = None  # newest time_boot_ms of the autopilot's telemetry on this link
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # ------------------------------------------------------------------------------------------ life
    def connect(self, stop: threading.Event | None = None) -> bool:
        """Open the link (retrying a TCP port that is not listening yet, e.g. ArduCopter's SERIAL1 before boot);
        False if ``stop`` was set meanwhile."""
        deadline = time.monotonic() + self.connect_timeout_s
        while stop is None or not stop.is_set():
            try:
                # retries=0: one quiet attempt per round (pymavlink's own retries print a line each)
                self.conn = mavutil.mavlink_connection(
                    self.url,
                    source_system=self.system_id or 1,
                    source_component=COMPONENT_ID,
                    autoreconnect=True,
                    retries=0,
                )
                if self._signing_key is not None:
                    from mavshared.signing import CLIENT_ACCEPT_UNSIGNED, ClockedSigning, install

                    install(self.conn.mav, ClockedSigning(self._signing_key, accept_unsigned=CLIENT_ACCEPT_UNSIGNED))
                return True
            except OSError as exc:
                if time.monotonic() > deadline:
                    raise OSError(f"--connect: {self.url}: {exc.strerror or exc}") from None
                time.sleep(0.2)
        return False

    def start(self) -> MavlinkCamera:
        if self.conn is None:
            self.connect()
        self._thread = threading.Thread(target=self._run_guarded, name="mavlink-camera", daemon=True)
        self._thread.start()
        return self

    def _run_guarded(self) -> None:
        try:
            self.run(self._stop)
        except BaseException as exc:  # kept for the owner (tests, the CLI) to report
            self.error = exc

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass

    def __enter__(self) -> MavlinkCamera:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def vehicle_time_ms(self) -> int | None:
        """The vehicle's time_boot_ms as last seen on this link (None before its telemetry)."""
        return self._vehicle_ms

    # ------------------------------------------------------------------------------------------ loop
    def run(self, stop: threading.Event) -> None:
        if self.conn is None:
            self.connect()
        while not stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            while msg is not None:
                self._handle(msg)
                msg = self.conn.recv_match(blocking=False)
            self._housekeeping()

    def _send(self, msg: Any) -> None:
        self.conn.mav.send(msg)

    def _housekeeping(self) -> None:
        wall = time.monotonic()
        vt = self._vehicle_ms
        # 1 Hz of the vehicle's clock once it is known (a sped-up SITL times components out on its own clock)
        due = (
            wall - self._hb_wall >= HEARTBEAT_PERIOD_S
            if vt is None or self._hb_vehicle_ms is None
            else vt - self._hb_vehicle_ms >= HEARTBEAT_PERIOD_S * 1000 or wall - self._hb_wall >= HEARTBEAT_PERIOD_S
        )
        if due:
            self._send(
                self.conn.mav.heartbeat_encode(
                    mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
                )
            )
            self._hb_wall, self._hb_vehicle_ms = wall, vt
        if (
            self.system_id is not None
            and self.autopilot_component is not None
            and not self._streams_acked
            and wall - self._streams_asked_wall >= 1.0
        ):
            self._streams_asked_wall = wall
            for msg_id in WANTED_STREAMS:
                self._send(
                    self.conn.mav.command_long_encode(
                        self.system_id,
                        self.autopilot_component,
                        CMD_SET_MESSAGE_INTERVAL,
                        0,
                        float(msg_id),
                        1e6 / self.stream_rate_hz,
                        0,
                        0,
                        0,
                        0,
                        0,
                    )
                )
        if vt is not None and self._schedule.capturing:
            seq = self._schedule.due(vt / 1000.0)
            if seq is not None:
                self._capture()

    def _handle(self, msg: Any) -> None:
        typ = msg.get_type()
        if typ == "BAD_DATA":
            return
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if typ == "HEARTBEAT" and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID and msg.type != mavlink.MAV_TYPE_GCS:
            if self.system_id is None or (self._fixed_system is None and self.autopilot_component is None):
                self.system_id = src_sys
                self.conn.mav.srcSystem = src_sys
            if src_sys == self.system_id and self.autopilot_component is None:
                self.autopilot_component = src_comp
            return
        if self.system_id is not None and src_sys == self.system_id and src_comp == self.autopilot_component:
            tb = getattr(msg, "time_boot_ms", None)
            if tb is not None and typ in ("GLOBAL_POSITION_INT", "ATTITUDE", "ATTITUDE_QUATERNION"):
                tb = int(tb)
                if self._vehicle_ms is not None and tb < self._vehicle_ms - REBOOT_BACKSTEP_MS:
                    # the vehicle rebooted (its clock went back): ask for the streams again, drop its old state
                    self._streams_acked, self._pos, self._quat = False, None, None
                    self._quat_from_quaternion = False
                    self._schedule.stop()
                    self._vehicle_ms = None
                if self._vehicle_ms is None or tb > self._vehicle_ms:
                    self._vehicle_ms = tb
            if typ == "GLOBAL_POSITION_INT":
                if msg.lat or msg.lon:  # ArduCopter sends 0, 0 until its EKF has an origin: no position yet
                    self._pos = msg
            elif typ == "ATTITUDE_QUATERNION":
                self._quat = (msg.q1, msg.q2, msg.q3, msg.q4)
                self._quat_from_quaternion = True
            elif typ == "ATTITUDE" and not self._quat_from_quaternion:
                self._quat = euler_to_quat_wxyz(msg.roll, msg.pitch, msg.yaw)
            elif (
                typ == "COMMAND_ACK"
                and int(msg.command) == CMD_SET_MESSAGE_INTERVAL
                and int(msg.result) == mavlink.MAV_RESULT_ACCEPTED
            ):
                self._streams_acked = True
        if typ in ("COMMAND_LONG", "COMMAND_INT"):
            if int(msg.target_component) not in (0, COMPONENT_ID):
                return
            if self.system_id is not None and int(msg.target_system) not in (0, self.system_id):
                return
            if typ == "COMMAND_LONG":
                params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            else:
                params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            confirmation = int(getattr(msg, "confirmation", 0))
            self._command(_Cmd(int(msg.command), params, src_sys, src_comp, confirmation))

    def _time_ms(self) -> int:
        return int(self._vehicle_ms or 0)

    # ------------------------------------------------------------------------------------------ images
    def _current_fix(self) -> VehicleFix:
        p = self._pos
        qw, qx, qy, qz = self._quat or (1.0, 0.0, 0.0, 0.0)
        fix = VehicleFix(
            int(p.time_boot_ms),
            p.lat / 1e7,
            p.lon / 1e7,
            p.alt / 1000.0,
            p.relative_alt / 1000.0,
            (float(qw), float(qx), float(qy), float(qz)),
        )
        return propagate_fix(fix, (p.vx / 100.0, p.vy / 100.0, p.vz / 100.0), int(self._vehicle_ms or p.time_boot_ms))

    def _capture(self) -> Image:
        fix = self._current_fix()
        k = len(self.images)
        image = Image(k, fix, f"file:///sim/IMG_{k:05d}.jpg")
        self.images.append(image)
        self._send(self._image_msg(image))
        self.on_image(image)
        return image
