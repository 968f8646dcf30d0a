"""The messages a MAVLink camera sends when asked (camera protocol v2, https://mavlink.io/en/services/camera.html):
CAMERA_INFORMATION, CAMERA_SETTINGS, STORAGE_INFORMATION, CAMERA_CAPTURE_STATUS, CAMERA_IMAGE_CAPTURED."""

from __future__ import annotations

import math
from typing import Any

from mavshared.mavlink import common as mavlink
from sitl.autopilot.camera_trigger import image_captured_msg
from sitl.tools.camera_commands import (
    MSG_CAMERA_CAPTURE_STATUS,
    MSG_CAMERA_IMAGE_CAPTURED,
    MSG_CAMERA_INFORMATION,
    MSG_CAMERA_SETTINGS,
    MSG_STORAGE_INFORMATION,
)
from sitl.tools.camera_fix import Image
from sitl.tools.camera_state import CameraState


def _text(s: str, n: int) -> list[int]:
    """A uint8_t[n] text field (CAMERA_INFORMATION vendor/model names), NUL padded."""
    b = s.encode()[:n]
    return list(b) + [0] * (n - len(b))


class CameraMessages(CameraState):
    """MavlinkCamera's messages: its state is the camera's attributes."""

    def _message(self, msg_id: int, index: float) -> Any:
        mav, spec, t = self.conn.mav, self.spec, self._time_ms()
        if msg_id == MSG_CAMERA_INFORMATION:
            return mav.camera_information_encode(
                t,
                _text(spec.vendor, 32),
                _text(spec.model, 32),
                spec.firmware_version,
                spec.focal_length_mm,
                spec.sensor_size_h_mm,
                spec.sensor_size_v_mm,
                spec.resolution_h_px,
                spec.resolution_v_px,
                0,
                mavlink.CAMERA_CAP_FLAGS_CAPTURE_IMAGE,
                0,
                b"",
            )
        if msg_id == MSG_CAMERA_SETTINGS:
            return mav.camera_settings_encode(t, mavlink.CAMERA_MODE_IMAGE, math.nan, math.nan)
        if msg_id == MSG_STORAGE_INFORMATION:
            used = len(self.images) * spec.image_size_mib
            return mav.storage_information_encode(
                t,
                1,
                1,
                mavlink.STORAGE_STATUS_READY,
                spec.storage_total_mib,
                used,
                spec.storage_total_mib - used,
                90.0,
                90.0,
            )
        if msg_id == MSG_CAMERA_CAPTURE_STATUS:
            status = 3 if self._schedule.capturing else 0  # interval set and capturing / idle
            left = self.spec.storage_total_mib - len(self.images) * spec.image_size_mib
            return mav.camera_capture_status_encode(t, status, 0, self._schedule.interval_s, 0, left, len(self.images))
        if msg_id == MSG_CAMERA_IMAGE_CAPTURED:
            k = int(index) if math.isfinite(index) else -1
            if k < 0:  # -1 (or NaN): the newest one
                k = len(self.images) - 1
            return self._image_msg(self.images[k]) if 0 <= k < len(self.images) else None
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return mav.heartbeat_encode(
                mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
        return None

    def _image_msg(self, image: Image) -> Any:
        f = image.fix
        return image_captured_msg(
            self.conn.mav,
            f.time_boot_ms,
            f.lat_deg,
            f.lon_deg,
            f.alt_amsl_m,
            f.rel_alt_m,
            f.quat_wxyz,
            image.index,
            1,
            image.file_url.encode(),
        )
