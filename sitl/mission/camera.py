"""The camera during a mission: the gimbal's last commanded attitude, the camera attitude a stabilised gimbal gives
(following the ROI when one is set), distance-triggered captures and the images taken."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavshared.frames import wrap_pi
from sitl.mission.executor_state import MissionExecutorState
from sitl.vehicle.dynamics import quat_from_euler, yaw_from_quat


@dataclass
class GimbalState:
    """Last commanded gimbal attitude (degrees). yaw_is_earth: yaw relative to north instead of the vehicle."""

    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    yaw_deg: float = 0.0
    yaw_is_earth: bool = False
    follows_roi: bool = False


class MissionCamera(MissionExecutorState):
    """MissionExecutor's camera and gimbal: its state is the executor's attributes."""

    @property
    def images_captured(self) -> list[tuple[float, int, float, float, float]]:
        """(t_s, seq, lat, lon, alt AMSL) of every image of the camera."""
        return self.camera.images_captured

    def _camera_tick(self, t_s: float, est: Any) -> None:
        if self._owns_camera:
            self.camera.tick(t_s, est.pos_ned_m, self.camera_quat_wxyz(est))
        if self._trigg_dist_m > 0 and self._last_trigger_pos is not None:
            pos = np.asarray(est.pos_ned_m, dtype=float)
            if float(np.linalg.norm(pos - self._last_trigger_pos)) >= self._trigg_dist_m:
                self._last_trigger_pos = pos.copy()
                self._capture(t_s, self.current_seq, est)

    def camera_quat_wxyz(self, est: Any) -> list[float]:
        """Camera attitude (NED) for a stabilised gimbal: vehicle yaw (+ gimbal yaw, or gimbal yaw alone when
        yaw-locked to north) and gimbal pitch/roll; the body roll/pitch is removed by the stabilisation."""
        yaw_v = yaw_from_quat(est.quat_wxyz)
        g = self.gimbal
        pitch = math.radians(g.pitch_deg)
        yaw = math.radians(g.yaw_deg) if g.yaw_is_earth else yaw_v + math.radians(g.yaw_deg)
        if g.follows_roi and self.roi_ned_m is not None:
            d = self.roi_ned_m - np.asarray(est.pos_ned_m, dtype=float)
            h = math.hypot(d[0], d[1])
            if h > 1e-3 or abs(d[2]) > 1e-3:
                pitch = math.atan2(-d[2], h)  # up positive (MAVLink gimbal pitch convention)
                yaw = math.atan2(d[1], d[0]) if h > 1e-3 else yaw
        return quat_from_euler(float(wrap_pi(yaw)), pitch, math.radians(g.roll_deg))

    def _capture(self, t_s: float, seq: int, est: Any) -> None:
        self.camera.capture(t_s, seq, est.pos_ned_m, self.camera_quat_wxyz(est))
