"""The vehicle's camera trigger: one image counter for missions and commands.

Images are triggered by mission items (IMAGE_START_CAPTURE, DO_DIGICAM_CONTROL, DO_SET_CAM_TRIGG_DIST, in
``sitl/mission/executor.py``) and by MAV_CMD_IMAGE_START_CAPTURE / IMAGE_STOP_CAPTURE sent as commands (``sitl/autopilot/camera.py``).
Each image is reported as ``report`` says:

- ``"image"``: CAMERA_IMAGE_CAPTURED from the autopilot (camera protocol v2 fields: time_boot_ms, position WGS84 and
  relative altitude, camera attitude, image_index counting from 0 over the vehicle's life, capture_result 1): the
  default of a MissionExecutor run on its own;
- ``"feedback"``: CAMERA_FEEDBACK, as ArduPilot's own camera driver (AP_Camera, ``CAM1_TYPE`` 1 servo) reports every
  picture it triggers (AP_Camera_Backend::prep_mavlink_msg_camera_feedback: GPS time in us, img_idx from 1,
  position in 1e-7 deg and metres, attitude in degrees);
- ``None``: no camera (ArduPilot ``CAM1_TYPE`` 0): nothing is taken.

The PX4 flavour has no camera of its own: it sends commands to a MAVLink camera component (``sitl/autopilot/camera.py``,
``sitl/tools/mavlink_camera.py`` OnboardCamera).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from sitl.vehicle.dynamics import euler_from_quat


def image_captured_msg(
    mav: Any,
    time_boot_ms: int,
    lat_deg: float,
    lon_deg: float,
    alt_amsl_m: float,
    rel_alt_m: float,
    quat_wxyz,
    image_index: int,
    capture_result: int = 1,
    file_url: bytes = b"",
    time_utc_us: int = 0,
    camera_id: int = 0,
) -> Any:
    """CAMERA_IMAGE_CAPTURED (common.xml, camera protocol v2): position in 1e-7 deg and mm, ``q`` w, x, y, z (NED).
    One encoder for the built-in SITL's trigger and the MAVLink camera component (``sitl/tools/mavlink_camera.py``)."""
    return mav.camera_image_captured_encode(
        int(time_boot_ms) & 0xFFFFFFFF,
        int(time_utc_us),
        int(camera_id),
        int(round(lat_deg * 1e7)),
        int(round(lon_deg * 1e7)),
        int(round(alt_amsl_m * 1000.0)),
        int(round(rel_alt_m * 1000.0)),
        [float(c) for c in quat_wxyz],
        int(image_index),
        int(capture_result),
        file_url,
    )


class CaptureSchedule:
    """IMAGE_START_CAPTURE's image sequence on one clock (seconds): an image now and, with ``interval_s`` > 0 and
    ``total`` != 1, more every ``interval_s`` (``total`` in all, 0 = until ``stop``). Pure bookkeeping: the caller
    takes the images ``start`` and ``due`` ask for."""

    def __init__(self) -> None:
        self._interval: tuple[float, int, float, int] | None = None  # (interval, remaining, next_t, seq)

    def start(self, t_s: float, seq: int, interval_s: float, total: int) -> None:
        """Called after the first image was taken at ``t_s``."""
        self._interval = None
        if interval_s > 0 and total != 1:
            remaining = total - 1 if total > 1 else -1
            self._interval = (float(interval_s), remaining, t_s + float(interval_s), seq)

    def stop(self) -> None:
        self._interval = None

    @property
    def capturing(self) -> bool:
        return self._interval is not None

    @property
    def interval_s(self) -> float:
        return 0.0 if self._interval is None else self._interval[0]

    def due(self, t_s: float) -> int | None:
        """The sequence number of an interval image due at ``t_s`` (and count it as taken), else None."""
        ic = self._interval
        if ic is None or t_s < ic[2]:
            return None
        interval, remaining, next_t, seq = ic
        remaining = remaining - 1 if remaining > 0 else remaining
        self._interval = None if remaining == 0 else (interval, remaining, next_t + interval, seq)
        return seq


REPORTS = ("image", "feedback", None)


class CameraDriver(Protocol):
    """What a mission executor asks of the vehicle's camera: a CameraTrigger, or the PX4 flavour's camera commands
    to its MAVLink camera component (sitl/autopilot/camera.py). ``images_captured``: (t_s, seq, lat, lon, alt AMSL)."""

    images_captured: list[tuple[float, int, float, float, float]]

    @property
    def report(self) -> str | None: ...

    @property
    def capturing(self) -> bool: ...

    def capture(self, t_s: float, seq: int, pos_ned_m: np.ndarray, quat_wxyz: Any) -> None: ...

    def start(self, t_s: float, seq: int, interval_s: float, total: int, pos_ned_m: Any, quat_wxyz: Any) -> None: ...

    def stop(self) -> None: ...

    def tick(self, t_s: float, pos_ned_m: Any, quat_wxyz: Any) -> None: ...


class CameraTrigger:
    """``ned_to_geodetic(pos_ned_m) -> (lat deg, lon deg, alt m AMSL)``; ``home_alt_m``: AMSL altitude the
    relative altitude is measured from (a callable: home moves when the vehicle re-arms elsewhere); ``report``: how
    an image is reported (module docstring); ``utc_offset_s``: Unix time at time_boot_ms 0 (CAMERA_FEEDBACK)."""

    def __init__(
        self,
        send: Callable[[Any], None],
        mav: Any,
        ned_to_geodetic: Callable[[np.ndarray], tuple],
        home_alt_m: Callable[[], float],
        report: str | None = "image",
        utc_offset_s: float = 0.0,
    ):
        if report not in REPORTS:
            raise ValueError(f"report: {report!r} is not one of {REPORTS}")
        self._send = send
        self._mav = mav
        self._ned_to_geodetic = ned_to_geodetic
        self._home_alt_m = home_alt_m
        self.report = report
        self._utc_offset_s = float(utc_offset_s)
        self.images_captured: list[tuple[float, int, float, float, float]] = []  # (t_s, seq, lat, lon, alt AMSL)
        self._schedule = CaptureSchedule()

    def capture(self, t_s: float, seq: int, pos_ned_m: np.ndarray, quat_wxyz) -> None:
        """One image now, at ``pos_ned_m`` with the camera attitude ``quat_wxyz`` (NED); ``seq``: the mission item
        (or command sequence number) that asked for it."""
        if self.report is None:
            return
        lat, lon, alt = self._ned_to_geodetic(np.asarray(pos_ned_m, dtype=float))
        rel_alt = alt - float(self._home_alt_m())
        if self.report == "image":
            msg = image_captured_msg(
                self._mav, int(round(t_s * 1000.0)), lat, lon, alt, rel_alt, quat_wxyz, len(self.images_captured)
            )
        else:
            roll, pitch, yaw = euler_from_quat(np.asarray(quat_wxyz, dtype=float))
            k = len(self.images_captured) + 1
            msg = self._mav.camera_feedback_encode(
                int((self._utc_offset_s + t_s) * 1e6),
                0,
                0,
                k,
                int(round(lat * 1e7)),
                int(round(lon * 1e7)),
                float(alt),
                float(rel_alt),
                math.degrees(roll),
                math.degrees(pitch),
                math.degrees(yaw) % 360.0,
                0.0,
                0,
                k,
            )
        self.images_captured.append((t_s, seq, lat, lon, alt))
        self._send(msg)

    def start(self, t_s: float, seq: int, interval_s: float, total: int, pos_ned_m, quat_wxyz) -> None:
        """IMAGE_START_CAPTURE: one image now; with ``interval_s`` > 0 and ``total`` != 1, more every ``interval_s``
        (``total`` in all, 0 = until ``stop``)."""
        self.capture(t_s, seq, pos_ned_m, quat_wxyz)
        self._schedule.start(t_s, seq, interval_s, total)

    def stop(self) -> None:
        self._schedule.stop()

    @property
    def capturing(self) -> bool:
        """An interval capture is running (``tick`` has work to do)."""
        return self._schedule.capturing

    def tick(self, t_s: float, pos_ned_m, quat_wxyz) -> None:
        """Interval captures that are due at ``t_s``."""
        seq = self._schedule.due(t_s)
        if seq is not None:
            self.capture(t_s, seq, pos_ned_m, quat_wxyz)
