"""The vehicle's camera: PX4 has none of its own (its navigator commands a MAVLink camera component, 100, which it
feeds its estimate and forwards commands to), ArduCopter its own driver (AP_Camera, CAM1_TYPE); IMAGE_START_CAPTURE
and IMAGE_STOP_CAPTURE sent to the autopilot."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from sitl.autopilot.camera_trigger import CameraTrigger
from sitl.autopilot.commands import CommandArgs, finite_or
from sitl.autopilot.flight_modes import BEHAVIOUR
from sitl.autopilot.mavlink_enums import (
    CMD_IMAGE_START_CAPTURE,
    CMD_IMAGE_STOP_CAPTURE,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
)
from sitl.autopilot.state import AutopilotState
from sitl.vehicle.dynamics import quat_from_euler, yaw_from_quat

if TYPE_CHECKING:
    from sitl.tools.onboard_camera import OnboardCamera

CAMERA_COMPONENT_ID = 100  # MAV_COMP_ID_CAMERA
CAMERA_FEED_PERIOD_S = 0.1  # PX4's onboard link streams the estimate to a camera at ~7-10 Hz of vehicle time


class AutopilotCamera(AutopilotState):
    """``camera`` (the mission's and the commands' camera) and ``onboard_camera`` (PX4's MAVLink camera component) of
    `sitl.autopilot.core.Autopilot`."""

    def _init_camera(self) -> None:
        """The vehicle's camera for missions and commands (WGS84 about the fixed EKF origin; relative altitude above
        home). PX4 has none of its own: its navigator sends camera commands to a MAVLink camera component (100),
        attached by the server (attach_camera). ArduCopter: its own driver, chosen at boot by CAM1_TYPE (0: none)."""
        self.onboard_camera = None
        self._camera_fed_s = -math.inf
        if self.px4:
            self.camera = _Px4CameraCommands(self)
        else:
            self.ap_camera_type = int(self.params.get("CAM1_TYPE", 0))
            self.camera = CameraTrigger(
                self.send,
                self.mav,
                self.tangent_plane.ned_to_geodetic_exact,
                lambda: self.home_alt_m,
                report="feedback" if self.ap_camera_type else None,
                utc_offset_s=self._unix_epoch_offset_s,
            )

    def _camera_quat_wxyz(self, s: Any) -> list[float]:
        """The camera's attitude: the mission's gimbal/ROI while a mission executor has one, else the vehicle's
        heading with the gimbal level."""
        ex = self._executor
        if BEHAVIOUR[self.mode] == "mission" and ex is not None and hasattr(ex, "camera_quat_wxyz"):
            return ex.camera_quat_wxyz(s)
        return quat_from_euler(yaw_from_quat(s.quat_wxyz), 0.0)

    def attach_camera(self, camera: OnboardCamera) -> None:
        """A MAVLink camera component on this link (sitl.tools.mavlink_camera.OnboardCamera): PX4 forwards commands for
        component 100 to it and its navigator triggers it in missions, as real PX4 with ``sitl camera``."""
        self.onboard_camera = camera
        self._feed_camera(camera)

    def _feed_camera(self, cam: OnboardCamera) -> None:
        """The vehicle's estimate as PX4's onboard link streams it to the camera (not sent to the GCS link)."""
        self._camera_fed_s = self.t_s
        for msg in (self._msg_heartbeat(), self._msg_global_position_int(), self._msg_attitude_quaternion()):
            msg._header.srcSystem, msg._header.srcComponent = self.cfg.system_id, self.cfg.component_id
            cam.handle(msg)

    def to_camera(self, msg: Any) -> None:
        """A command for the camera component: with the newest estimate first (the geotag is of now)."""
        if self.onboard_camera is not None:
            self._feed_camera(self.onboard_camera)
            self.onboard_camera.handle(msg)

    def _tick_camera(self) -> None:
        cam = self.onboard_camera
        if cam is None:
            return
        if cam.capturing or self.t_s - self._camera_fed_s >= CAMERA_FEED_PERIOD_S:
            self._feed_camera(cam)
        cam.tick()

    def _cmd_image_start_capture(self, cmd: CommandArgs) -> None:
        """MAV_CMD_IMAGE_START_CAPTURE to the autopilot outside a mission (param2 interval s, param3 total images,
        param4 sequence number). PX4 (real SIH): UNSUPPORTED, it takes no picture itself (its camera is a MAVLink
        component: ``attach_camera``). ArduCopter (real): FAILED with no camera (CAM1_TYPE 0); with its own driver
        ACK, then CAMERA_FEEDBACK per image (AP_Camera)."""
        if self.px4:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            return
        if self.camera.report is None:
            self._ack(cmd, MAV_RESULT_FAILED)
            return
        interval_s, total, seq = finite_or(cmd.p[1], 0.0), finite_or(cmd.p[2], 1.0), finite_or(cmd.p[3], 0.0)
        if interval_s < 0 or total < 0 or (interval_s == 0 and total != 1):
            self._ack(cmd, MAV_RESULT_DENIED)  # an image sequence needs an interval
            return
        self._ack(cmd, MAV_RESULT_ACCEPTED)
        s = self._estimate()
        self.camera.start(self.t_s, int(seq), interval_s, int(total), s.pos_ned_m, self._camera_quat_wxyz(s))

    def _cmd_image_stop_capture(self, cmd: CommandArgs) -> None:
        if self.px4 or self.camera.report is None:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED if self.px4 else MAV_RESULT_FAILED)
            return
        self.camera.stop()
        self._ack(cmd, MAV_RESULT_ACCEPTED)


class _Px4CameraCommands:
    """The PX4 flavour's mission camera: what the navigator does with a mission's camera items
    (``Navigator::publish_vehicle_command``, src/modules/navigator/navigator_main.cpp): a single IMAGE_START_CAPTURE
    becomes DO_DIGICAM_CONTROL (param5 shoot = 1) for the camera component, a sequence goes to it as
    IMAGE_START_CAPTURE, a stop as IMAGE_STOP_CAPTURE. Each command is sent on the link (real PX4 sends it on all
    links) and handed to the attached camera, which answers and takes the picture; without one nothing is taken (bare
    PX4). A sitl.autopilot.camera_trigger.CameraDriver for the mission executor, as CameraTrigger is."""

    report = "component"
    capturing = False

    def __init__(self, ap: Any):
        self.ap = ap
        self.images_captured: list[tuple[float, int, float, float, float]] = []  # (t_s, seq, lat, lon, alt AMSL)

    def _command(self, command: int, *params: float) -> None:
        ap = self.ap
        p = list(params) + [0.0] * (7 - len(params))
        msg = ap.mav.command_long_encode(ap.cfg.system_id, CAMERA_COMPONENT_ID, command, 0, *p)
        ap.send(msg)  # packs it: the header is the autopilot's, as the camera sees it from PX4
        ap.to_camera(msg)

    def capture(self, t_s: float, seq: int, pos_ned_m, quat_wxyz) -> None:
        self._command(203, 0, 0, 0, 0, 1, 0, float(seq))  # MAV_CMD_DO_DIGICAM_CONTROL, shoot
        if self.ap.onboard_camera is not None:
            lat, lon, alt = self.ap.tangent_plane.ned_to_geodetic_exact(pos_ned_m)
            self.images_captured.append((t_s, seq, lat, lon, alt))

    def start(self, t_s: float, seq: int, interval_s: float, total: int, pos_ned_m, quat_wxyz) -> None:
        if total == 1:
            self.capture(t_s, seq, pos_ned_m, quat_wxyz)
        else:
            self._command(CMD_IMAGE_START_CAPTURE, 0, float(interval_s), float(total), float(seq))

    def stop(self) -> None:
        self._command(CMD_IMAGE_STOP_CAPTURE, 0)

    def tick(self, t_s: float, pos_ned_m, quat_wxyz) -> None:
        pass
