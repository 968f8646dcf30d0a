"""The vehicle's camera trigger: one image counter for missions and commands, CAMERA_IMAGE_CAPTURED out.

Images are triggered by mission items (IMAGE_START_CAPTURE, DO_DIGICAM_CONTROL, DO_SET_CAM_TRIGG_DIST, in
``sitl/mission_exec.py``) and by MAV_CMD_IMAGE_START_CAPTURE / IMAGE_STOP_CAPTURE sent as commands, as PX4's camera
trigger and ArduPilot's AP_Camera accept them outside a mission (``sitl/autopilot.py``). The vehicle itself reports
each image with CAMERA_IMAGE_CAPTURED (camera protocol v2 fields: time_boot_ms, position WGS84 and relative
altitude, camera attitude, image_index counting from 0 over the vehicle's life, capture_result 1).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np


class CameraTrigger:
    """``ned_to_geodetic(pos_ned_m) -> (lat deg, lon deg, alt m AMSL)``; ``home_alt_m``: AMSL altitude the
    relative altitude is measured from (a callable: home moves when the vehicle re-arms elsewhere)."""

    def __init__(self, send: Callable[[Any], None], mav: Any, ned_to_geodetic: Callable[[np.ndarray], tuple],
                 home_alt_m: Callable[[], float]):
        self._send = send
        self._mav = mav
        self._ned_to_geodetic = ned_to_geodetic
        self._home_alt_m = home_alt_m
        self.images_captured: list[tuple[float, int, float, float, float]] = []  # (t_s, seq, lat, lon, alt AMSL)
        self._interval: tuple[float, int, float, int] | None = None  # (interval, remaining, next_t, seq)

    def capture(self, t_s: float, seq: int, pos_ned_m: np.ndarray, quat_wxyz) -> None:
        """One image now, at ``pos_ned_m`` with the camera attitude ``quat_wxyz`` (NED); ``seq``: the mission item
        (or command sequence number) that asked for it."""
        lat, lon, alt = self._ned_to_geodetic(np.asarray(pos_ned_m, dtype=float))
        rel_alt = alt - float(self._home_alt_m())
        msg = self._mav.camera_image_captured_encode(
            int(round(t_s * 1000.0)), 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
            int(round(rel_alt * 1000.0)), [float(c) for c in quat_wxyz], len(self.images_captured), 1, b"")
        self.images_captured.append((t_s, seq, lat, lon, alt))
        self._send(msg)

    def start(self, t_s: float, seq: int, interval_s: float, total: int, pos_ned_m, quat_wxyz) -> None:
        """IMAGE_START_CAPTURE: one image now; with ``interval_s`` > 0 and ``total`` != 1, more every ``interval_s``
        (``total`` in all, 0 = until ``stop``)."""
        self.capture(t_s, seq, pos_ned_m, quat_wxyz)
        self._interval = None
        if interval_s > 0 and total != 1:
            remaining = total - 1 if total > 1 else -1
            self._interval = (float(interval_s), remaining, t_s + float(interval_s), seq)

    def stop(self) -> None:
        self._interval = None

    @property
    def capturing(self) -> bool:
        """An interval capture is running (``tick`` has work to do)."""
        return self._interval is not None

    def tick(self, t_s: float, pos_ned_m, quat_wxyz) -> None:
        """Interval captures that are due at ``t_s``."""
        ic = self._interval
        if ic is not None and t_s >= ic[2]:
            interval, remaining, next_t, seq = ic
            self.capture(t_s, seq, pos_ned_m, quat_wxyz)
            remaining = remaining - 1 if remaining > 0 else remaining
            self._interval = None if remaining == 0 else (interval, remaining, next_t + interval, seq)
