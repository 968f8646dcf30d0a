"""The state of `sitl.mission.executor.MissionExecutor` that its mixins (navigation, camera) share, declared once
for the type checker: the base class of each mixin and of the executor. ``MissionExecutor.__init__`` sets each
attribute; the executor's methods the mixins call are declared under TYPE_CHECKING. At run time the class holds
nothing."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mavshared.mission_item import MissionItem
    from sitl.autopilot.camera_trigger import CameraDriver
    from sitl.mission.camera import GimbalState
    from sitl.mission.legs import Leg


class MissionExecutorState:
    """What every mixin of `sitl.mission.executor.MissionExecutor` may read and write (the module docstring)."""

    # the mission, its progress, the link
    flavour: str  # "px4" or "ardupilot"
    items: list[MissionItem]
    current_seq: int
    finished: bool
    wants_land: bool
    wants_rtl: bool
    reached_seqs: list[int]
    reached_log: list[tuple[float, int, np.ndarray]]  # (t_s, seq, vehicle position NED)
    _send: Callable[[Any], None]
    _mav: Any  # the vehicle's pymavlink MAVLink encoder (pymavlink is untyped)
    _est: Any  # the newest state estimate update() was given
    # the flavour's speeds, accelerations and acceptance radii
    cruise_m_s: float
    accel_m_s2: float
    accel_up_m_s2: float
    accel_down_m_s2: float
    climb_m_s: float
    descent_m_s: float
    takeoff_m_s: float
    land_m_s: float
    acc_rad_m: float
    alt_rad_m: float
    # the navigation item in progress
    _nav_started: bool
    _leg: Leg | None
    _reached_t_s: float | None
    _hold_s: float
    _land_phase: int  # 0 = fly over the point, 1 = descend
    _takeoff_climbed: bool
    _delay_until_s: float | None
    _sp_pos: np.ndarray | None  # None before the first update()
    _sp_vel: np.ndarray
    _leg_yaw: float | None
    _pending_condition_yaw: float | None
    _repeat_reached: tuple[int, float, int] | None  # (seq, next_t, remaining)
    # the camera and the gimbal
    camera: CameraDriver  # the vehicle's (shared with its commands), else the executor's own CameraTrigger
    _owns_camera: bool
    gimbal: GimbalState
    roi_ned_m: np.ndarray | None
    _trigg_dist_m: float
    _last_trigger_pos: np.ndarray | None

    if TYPE_CHECKING:
        # sitl/mission/executor.py
        def item_ned_m(self, item: MissionItem, est_pos_ned_m: np.ndarray | None = None) -> np.ndarray: ...
        def _statustext(self, text: str) -> None: ...
