"""What the autopilot tells us: its messages received and logged, the vehicle state they keep (mode, armed,
position, home, images, ...), its clock fed from their timestamps, and the link declared lost when they stop.
A mixin of VehicleSession (mission/flight/session/session.py)."""

from __future__ import annotations

import collections
import math
import select
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mission.flight.session.autopilot_modes import mode_name
from mission.flight.session.link import FLAVOUR_PX4, mavlink
from mission.flight.session.session_base import SessionBase


def _param_float(flavour: str, value: float, param_type: int) -> float:
    """PARAM_VALUE.param_value as a number: PX4 encodes integer parameters bytewise in the float
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), ArduPilot casts them (PARAM_ENCODE_C_CAST)."""
    import struct

    if flavour == FLAVOUR_PX4 and param_type in (1, 2, 3, 4, 5, 6):  # MAV_PARAM_TYPE_UINT8 .. INT32
        raw = struct.pack("<f", value)
        fmt = {1: "<B3x", 2: "<b3x", 3: "<H2x", 4: "<h2x", 5: "<I", 6: "<i"}[param_type]
        return float(struct.unpack(fmt, raw)[0])
    return float(value)


class LinkLost(MissionError):
    """No message from the autopilot for ``link_timeout_s`` of wall time."""


#: the messages that carry the estimate's uncertainty (TelemetryReceiver._record_uncertainty)
_UNCERTAINTY_TYPES = frozenset({"ODOMETRY", "ESTIMATOR_STATUS", "GPS_RAW_INT", "EKF_STATUS_REPORT"})

#: estimates kept in VehicleState.recent_pos: over a second at PX4's and ArduPilot's 50 Hz LOCAL_POSITION_NED
RECENT_POSITIONS = 64
#: headings kept in VehicleState.recent_yaw: a few tenths of a second of ATTITUDE (the capture gate's heading rate)
RECENT_HEADINGS = 24
#: a ``clk`` record (the autopilot's time beside the wall time it came at) at most this often: how fast the vehicle's
#: clock ran as the client saw it, in any mode (a flight without setpoints, AUTO, has no ``sp`` wall times)
CLOCK_RECORD_PERIOD_S = 0.25


@dataclass
class VehicleState:
    """What the autopilot last told us."""

    mode: str | None = None
    armed: bool = False
    pos_ned_m: np.ndarray | None = None
    pos_t_s: float | None = None  # vehicle time of pos_ned_m (LOCAL_POSITION_NED time_boot_ms)
    vel_ned_m_s: np.ndarray | None = None
    #: the last LOCAL_POSITION_NED estimates (t_s, pos, vel), for the velocity estimate's bias (position_feedback)
    recent_pos: collections.deque = field(default_factory=lambda: collections.deque(maxlen=RECENT_POSITIONS))
    yaw_ned_rad: float | None = None
    yaw_t_s: float | None = None  # vehicle time of yaw_ned_rad (ATTITUDE time_boot_ms)
    yaw_rate_rad_s: float = 0.0  # ATTITUDE yawspeed (body z; the heading's rate at small tilt)
    #: the last ATTITUDE headings (t_s, yaw_ned_rad, yawspeed), for the capture gate (mission/flight/stream
    #: /capture_gate.py) and the heading feedback (setpoint_stream)
    recent_yaw: collections.deque = field(default_factory=lambda: collections.deque(maxlen=RECENT_HEADINGS))
    lla: tuple[float, float, float] | None = None
    home: dict | None = None  # lat_deg, lon_deg, alt_m, local_ned_m
    landed_state: int | None = None
    mission_current: int | None = None
    images: int = 0  # confirmed images: CAMERA_IMAGE_CAPTURED if any came, else CAMERA_FEEDBACK (FlightLog.captures)
    image_captured: int = 0  # CAMERA_IMAGE_CAPTURED received
    camera_feedback: int = 0  # CAMERA_FEEDBACK received (ArduPilot's AP_Camera)
    camera_image_count: int | None = None  # the MAVLink camera's CAMERA_CAPTURE_STATUS.image_count (images taken)
    camera_status_received: int = 0  # CAMERA_CAPTURE_STATUS messages from it (to tell a fresh answer)
    last_text: str = ""


class TelemetryReceiver(SessionBase):
    """VehicleSession's receiving side: every message from the vehicle's system goes through ``_handle`` (the
    autopilot's own drive the clock, the state and the command ACKs; a camera's images are taken from any component)."""

    def _from_target(self, msg: Any) -> bool:
        return msg.get_srcSystem() == self.link.target_system and msg.get_srcComponent() == self.link.target_component

    def _image_time(self, msg: Any, own: bool, key: tuple[int, int]) -> tuple[float | None, dict]:
        """When a CAMERA_IMAGE_CAPTURED is on the autopilot's clock, and the log record's extra keys. The autopilot's
        own image: its time_boot_ms. A camera's: its time_boot_ms is its own clock, so an image that came as it was
        taken is timed at receipt; one that came again when asked (recover_images, perhaps minutes later) is timed
        at its stamp plus the median (receipt - stamp) of that camera's images that came at once (``recovered``:
        1), so the report still finds the mission item it was taken at; with none to go by, at receipt."""
        if own:
            return msg.time_boot_ms / 1000.0, {}
        now = self._t()
        offsets = self._camera_clock_offsets_s.setdefault(key[0], [])
        if key not in self._images_asked:
            if now is not None:
                offsets.append(now - msg.time_boot_ms / 1000.0)
            return now, {}
        if not offsets:
            return now, {"recovered": 1}
        return msg.time_boot_ms / 1000.0 + float(np.median(offsets)), {"recovered": 1}

    def add_listener(self, listener: Callable[[Any], None]) -> None:
        """``listener(msg)`` for every message received from now on, before the session reads it."""
        self._listeners.append(listener)

    def link_heard_now(self) -> None:
        """Restart the link-loss watchdog's clock: the link was busy elsewhere (an upload read its messages)."""
        self._last_rx_wall = time.perf_counter()

    def _handle(self, msg: Any, wall_s: float) -> None:
        for listener in self._listeners:
            listener(msg)
        typ = msg.get_type()
        if typ == "BAD_DATA" or msg.get_srcSystem() != self.link.target_system:
            return
        self._last_rx_wall = wall_s
        # other components of the vehicle (a camera, a companion computer) share its system id: only the
        # autopilot's own messages drive the clock, the vehicle state and the command ACKs; CAMERA_IMAGE_CAPTURED
        # is taken from any component (a MAVLink camera sends it itself), and a camera's HEARTBEAT tells where
        # camera commands go (mavlink.io camera protocol: to the camera component)
        own = self._from_target(msg)
        if not own:
            if typ == "HEARTBEAT" and int(msg.type) == mavlink.MAV_TYPE_CAMERA:
                self.camera_component = msg.get_srcComponent()
            if typ == "CAMERA_CAPTURE_STATUS" and msg.get_srcComponent() == self.camera_component:
                self.state.camera_image_count = int(msg.image_count)
                self.state.camera_status_received += 1
            if typ != "CAMERA_IMAGE_CAPTURED":
                return
        tb = getattr(msg, "time_boot_ms", None)
        t_msg_s = None if tb is None else tb / 1000.0  # the message's own time on the autopilot's clock, if stamped
        if t_msg_s is not None and typ in (
            "LOCAL_POSITION_NED",
            "ATTITUDE",
            "GLOBAL_POSITION_INT",
            "SYSTEM_TIME",
            "ATTITUDE_QUATERNION",
        ):
            self.clock.observe(t_msg_s, wall_s)
            if wall_s - self._clk_logged_wall_s >= CLOCK_RECORD_PERIOD_S:
                self._clk_logged_wall_s = wall_s
                self.log.record("clk", t_msg_s, w=wall_s)
        st, log = self.state, self.log
        if typ == "LOCAL_POSITION_NED":
            st.pos_ned_m = np.array([msg.x, msg.y, msg.z])
            st.pos_t_s = t_msg_s
            st.vel_ned_m_s = np.array([msg.vx, msg.vy, msg.vz])
            st.recent_pos.append((st.pos_t_s, st.pos_ned_m, st.vel_ned_m_s))
            log.record("pos", t_msg_s, p=st.pos_ned_m, v=st.vel_ned_m_s)
            if self.capture is not None:  # telemetry kept for the feedforward's identification (feedforward.py)
                self.capture["pos"].append((t_msg_s, msg.vx, msg.vy, msg.vz))
        elif typ == "ATTITUDE":
            st.yaw_ned_rad, st.yaw_t_s, st.yaw_rate_rad_s = float(msg.yaw), t_msg_s, float(msg.yawspeed)
            st.recent_yaw.append((t_msg_s, st.yaw_ned_rad, st.yaw_rate_rad_s))
            log.record("att", t_msg_s, rpy=[msg.roll, msg.pitch, msg.yaw])
            if self.capture is not None:
                self.capture["att"].append((t_msg_s, msg.roll, msg.pitch, msg.yaw))
        elif typ == "POSITION_TARGET_LOCAL_NED" and t_msg_s is not None:
            # the autopilot's own setpoint: in AUTO the path its trajectory generator plans (PX4's
            # vehicle_local_position_setpoint), which the AUTO report tells from how the vehicle followed it
            p = (msg.x, msg.y, msg.z)
            if all(math.isfinite(v) for v in p):
                log.record("tgt", t_msg_s, p=p)
        elif typ == "GLOBAL_POSITION_INT":
            if msg.lat or msg.lon:
                st.lla = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)
                log.record(
                    "gpos",
                    t_msg_s,
                    lla=[msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0],
                    rel=msg.relative_alt / 1000.0,
                )
        elif typ in _UNCERTAINTY_TYPES:
            self._record_uncertainty(typ, msg, t_msg_s)
        elif typ == "HEARTBEAT":
            self._n_heartbeats += 1
            self._texts_in(self._texts.flush(wall_s))  # a text whose last chunk never came
            name = mode_name(self.flavour, int(msg.custom_mode))
            armed = bool(msg.base_mode & 128)
            if name != st.mode or armed != st.armed:
                st.mode, st.armed = name, armed
                log.record("mode", self._t(), name=name, armed=armed)
        elif typ == "HOME_POSITION":
            st.home = {
                "lat_deg": msg.latitude / 1e7,
                "lon_deg": msg.longitude / 1e7,
                "alt_m": msg.altitude / 1000.0,
                "local_ned_m": [float(msg.x), float(msg.y), float(msg.z)],
            }
        elif typ == "EXTENDED_SYS_STATE":
            st.landed_state = int(msg.landed_state)
        elif typ == "MISSION_CURRENT":
            if msg.seq != st.mission_current:
                st.mission_current = int(msg.seq)
                log.record("cur", self._t(), seq=int(msg.seq))
        elif typ == "MISSION_ITEM_REACHED":
            log.record("reached", self._t(), seq=int(msg.seq))
        elif typ == "CAMERA_IMAGE_CAPTURED":
            key = (msg.get_srcComponent(), int(msg.image_index))
            if key in self._images_seen:  # one we asked for again (recover_images), or a duplicate
                return
            self._images_seen.add(key)
            st.image_captured += 1
            st.images = st.image_captured
            t_cam, extra = self._image_time(msg, own, key)
            log.record(
                "cam",
                t_cam,
                lla=[msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0],
                rel=msg.relative_alt / 1000.0,
                idx=int(msg.image_index),
                ok=int(msg.capture_result),
                tb=msg.time_boot_ms / 1000.0,  # the stamp as sent: the camera latency (flight/report/exposures.py)
                **extra,
            )
        elif typ == "CAMERA_FEEDBACK":
            # ArduPilot's AP_Camera reports every picture it triggers (servo, relay, MAVLink camera...) with the
            # vehicle's position and attitude (AP_Camera_Backend::prep_mavlink_msg_camera_feedback); time_usec is
            # GPS time, so it is timed at receipt; with a MAVLink camera that also sends CAMERA_IMAGE_CAPTURED, the
            # camera's own images are the count and these stay trigger records (FlightLog.captures)
            st.camera_feedback += 1
            st.images = st.image_captured or st.camera_feedback
            log.record(
                "camfb",
                self._t(),
                lla=[msg.lat / 1e7, msg.lng / 1e7, float(msg.alt_msl)],
                rel=float(msg.alt_rel),
                idx=int(msg.img_idx),
                ok=1,
            )
        elif typ == "STATUSTEXT":
            # a text longer than the field's 50 bytes comes in chunks (id, chunk_seq): joined before it is read
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
            sender = (msg.get_srcSystem(), msg.get_srcComponent())
            cut = text.split("\x00", 1)[0]
            sev = int(msg.severity)
            self._texts_in(
                self._texts.add(sender, sev, cut, getattr(msg, "id", 0), getattr(msg, "chunk_seq", 0), wall_s)
            )
        elif typ == "PARAM_VALUE":  # answers to read_params (PARAM protocol, mavlink.io/en/services/parameter.html)
            name = msg.param_id if isinstance(msg.param_id, str) else bytes(msg.param_id).decode(errors="replace")
            self.params[name.split("\x00", 1)[0]] = _param_float(self.flavour, msg.param_value, int(msg.param_type))
        elif typ == "COMMAND_ACK":
            if getattr(msg, "target_system", 0) not in (0, self.link.source_system):
                return  # the answer to another ground station's command
            self._acks.append((int(msg.command), int(msg.result), self._t()))
            log.record("ack", self._t(), cmd=int(msg.command), result=int(msg.result))

    def _texts_in(self, texts: list[tuple[int, str]]) -> None:
        for sev, text in texts:
            self.state.last_text = text
            self._n_text += 1
            self.log.record("text", self._t(), sev=sev, text=text)

    def _record_uncertainty(self, typ: str, msg: Any, t_msg_s: float | None) -> None:
        """The estimate's own uncertainty as the autopilot reports it, logged for the report's judging
        (mission/flight/report/uncertainty.py): ODOMETRY's covariance diagonals (PX4: NED position and velocity
        variances, m^2 and m^2/s^2; NaN where unknown), ESTIMATOR_STATUS's accuracies (PX4 EKF2: horizontal =
        sqrt of the sum of the two horizontal position variances, vertical; m), GPS_RAW_INT's receiver accuracies
        (h_acc, v_acc m, vel_acc m/s; 0 = not reported) and EKF_STATUS_REPORT's normalised innovation test
        ratios (ArduPilot EKF3: sqrt(innovation^2 / (gate^2 variance)), < 1 passes its gate; not metres)."""
        t = t_msg_s if t_msg_s is not None else self._t()
        if typ == "ODOMETRY":
            pc, vc = list(msg.pose_covariance), list(msg.velocity_covariance)
            self.log.record("odo", t, pv=[pc[0], pc[6], pc[11]], vv=[vc[0], vc[6], vc[11]], f=int(msg.frame_id))
        elif typ == "ESTIMATOR_STATUS":
            self.log.record("est", t, h=float(msg.pos_horiz_accuracy), v=float(msg.pos_vert_accuracy))
        elif typ == "GPS_RAW_INT":
            self.log.record(
                "gps",
                t,
                fix=int(msg.fix_type),
                h=getattr(msg, "h_acc", 0) / 1000.0,
                v=getattr(msg, "v_acc", 0) / 1000.0,
                vel=getattr(msg, "vel_acc", 0) / 1000.0,
            )
        elif typ == "EKF_STATUS_REPORT":
            self.log.record(
                "ekf",
                t,
                vel=float(msg.velocity_variance),
                ph=float(msg.pos_horiz_variance),
                pv=float(msg.pos_vert_variance),
                flags=int(msg.flags),
            )

    def _receive(self, timeout_wall_s: float) -> None:
        conn = self.link.conn
        if self._fd is not None:
            try:
                ready, _, _ = select.select([self._fd], [], [], max(0.0, timeout_wall_s))
            except (OSError, ValueError):
                ready = [True]
            if not ready:
                return
            # drain what is queued, but return in time for the next setpoint: a backlog must not stop the stream
            stop_at = time.perf_counter() + max(timeout_wall_s, 0.0005)
            while True:
                msg = conn.recv_msg()
                if msg is None:
                    return
                wall = time.perf_counter()
                self._handle(msg, wall)
                if wall >= stop_at:
                    return
        msg = conn.recv_match(blocking=True, timeout=max(0.001, timeout_wall_s))
        if msg is not None:
            self._handle(msg, time.perf_counter())
