"""Execution of an accepted mission in AUTO (PX4 AUTO.MISSION / ArduPilot AUTO) for the built-in quadrotor SITL.

``MissionExecutor.update(t_s, est)`` returns the ``Setpoint`` (world local NED about home, z down, metres) to fly now.
Navigation items are flown as straight lines with an acceleration-limited trapezoidal speed profile along the line
(position + velocity + acceleration feed-forward so the vehicle tracks the line), "DO" items are executed when the
sequence reaches them (between navigation items), as both flight stacks do.

Defaults (``params`` overrides them, names and units as in the flight stacks):

=============== ========================================= ============================================================
flavour          PX4 (m, m/s, m/s^2, deg/s)                ArduPilot (cm, cm/s, cm/s^2)
=============== ========================================= ============================================================
cruise           MPC_XY_CRUISE 5                           WPNAV_SPEED 1000
accel            MPC_ACC_HOR 3                             WPNAV_ACCEL 250
accel vertical   MPC_ACC_UP_MAX 4 / MPC_ACC_DOWN_MAX 3     WPNAV_ACCEL_Z 100
climb / descent  MPC_Z_V_AUTO_UP 3 / MPC_Z_V_AUTO_DN 1.5    WPNAV_SPEED_UP 250 / WPNAV_SPEED_DN 150
takeoff speed    MPC_TKO_SPEED 1.5                         WPNAV_SPEED_UP
land speed       MPC_LAND_SPEED 0.7                        LAND_SPEED 50
acceptance       item param2, else NAV_ACC_RAD 2 (horiz.)   WPNAV_RADIUS 200 (item param2 ignored on Copter)
                 + NAV_MC_ALT_RAD 0.8 (vertical)
yaw rate         MPC_YAWRAUTO_MAX 60                        ATC_SLEW_YAW 6000 (cdeg/s)
yaw default      MPC_YAW_MODE 0: face the waypoint         WP_YAW_BEHAVIOR 2: face the next waypoint
=============== ========================================= ============================================================

Reached rule: PX4 -- within the horizontal acceptance radius and the vertical NAV_MC_ALT_RAD (so a large
NAV_ACC_RAD lets the vehicle turn early, as on PX4); ArduPilot -- the line setpoint has arrived at the waypoint and
the vehicle is within WPNAV_RADIUS (3D).  Geodesy with pymap3d about the origin (mavshared/frames.py).
Take-off: both climb where they are; PX4 then flies to the item's own position and reports it reached there (its
climb is a work item, the item then a waypoint: navigator mission_base.cpp), ArduCopter's take-off is vertical only
(ModeAuto::takeoff_start) and it goes on to the next item. Already at or above the take-off altitude, the item is
reached where the vehicle is (PX4 would fly it as a waypoint at its altitude: not modelled).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from mavshared import mission_item as mi
from mavshared.frames import LocalTangentPlane, wrap_pi
from mavshared.mission_item import MissionItem
from sitl.autopilot.camera_trigger import CameraDriver, CameraTrigger
from sitl.autopilot.param_table import default_values
from sitl.link.statustext import SEV_INFO, StatusTextSender
from sitl.mission.camera import GimbalState, MissionCamera
from sitl.mission.items import MAV_ROI_LOCATION, MAV_ROI_NONE
from sitl.mission.legs import Leg
from sitl.mission.navigation import NAV_COMMANDS, MissionNavigation
from sitl.vehicle.dynamics import yaw_from_quat
from sitl.vehicle.simulator import Setpoint

AP_ALT_REACHED_M = 0.5  # model choice: takeoff altitude tolerance for the ArduPilot flavour
GIMBAL_MANAGER_FLAGS_YAW_LOCK = 16


class MissionExecutor(MissionCamera, MissionNavigation):
    """Flies ``items`` (as stored by MissionServer) and reports progress. See the module docstring."""

    def __init__(
        self,
        items: list[MissionItem],
        home_lat_deg: float,
        home_lon_deg: float,
        home_alt_amsl_m: float,
        flavour: str,
        send: Callable[[Any], None],
        mav: Any,
        params: dict | None = None,
        start_seq: int | None = None,
        origin: tuple[float, float, float] | None = None,
        camera: CameraDriver | None = None,
        statustext: Callable[[str, int], None] | None = None,
    ):
        f = flavour.lower()
        self.flavour = "px4" if f == "px4" else "ardupilot"
        self.items = list(items)
        self.home = (float(home_lat_deg), float(home_lon_deg), float(home_alt_amsl_m))
        # the local NED frame's geodetic origin (the EKF origin: fixed, unlike home, which moves to where the
        # vehicle last armed); relative altitudes are above home, positions are NED about the origin
        self.origin = self.home if origin is None else tuple(float(v) for v in origin)
        self._origin_plane = LocalTangentPlane(*self.origin)
        self._send = send
        self._mav = mav
        self.params: dict[str, float] = {**default_values(self.flavour), **(params or {})}
        p = self.params
        if self.flavour == "px4":
            self.default_cruise_m_s = float(p["MPC_XY_CRUISE"])
            self.accel_m_s2 = float(p["MPC_ACC_HOR"])
            self.accel_up_m_s2 = float(p["MPC_ACC_UP_MAX"])
            self.accel_down_m_s2 = float(p["MPC_ACC_DOWN_MAX"])
            self.climb_m_s = float(p["MPC_Z_V_AUTO_UP"])
            self.descent_m_s = float(p["MPC_Z_V_AUTO_DN"])
            self.takeoff_m_s = float(p["MPC_TKO_SPEED"])
            self.land_m_s = float(p["MPC_LAND_SPEED"])
            self.acc_rad_m = float(p["NAV_ACC_RAD"])
            self.alt_rad_m = float(p["NAV_MC_ALT_RAD"])
            self.yaw_rate_rad_s = math.radians(float(p["MPC_YAWRAUTO_MAX"]))
            self.face_travel = int(p["MPC_YAW_MODE"]) == 0
        else:
            self.default_cruise_m_s = float(p["WPNAV_SPEED"]) / 100.0
            self.accel_m_s2 = float(p["WPNAV_ACCEL"]) / 100.0
            self.accel_up_m_s2 = self.accel_down_m_s2 = float(p["WPNAV_ACCEL_Z"]) / 100.0
            self.climb_m_s = float(p["WPNAV_SPEED_UP"]) / 100.0
            self.descent_m_s = float(p["WPNAV_SPEED_DN"]) / 100.0
            self.takeoff_m_s = self.climb_m_s
            self.land_m_s = float(p["LAND_SPEED"]) / 100.0
            self.acc_rad_m = float(p["WPNAV_RADIUS"]) / 100.0
            self.alt_rad_m = AP_ALT_REACHED_M
            self.yaw_rate_rad_s = math.radians(float(p["ATC_SLEW_YAW"]) / 100.0)
            self.face_travel = int(p["WP_YAW_BEHAVIOR"]) != 0
        self.cruise_m_s = self.default_cruise_m_s
        self._init_smoothing(p)

        # public progress
        self.finished = False
        self.wants_land = False
        self.wants_rtl = False
        if start_seq is None:
            start_seq = 1 if (self.flavour == "ardupilot" and len(self.items) > 1) else 0
        self.current_seq = int(start_seq)
        self.reached_seqs: list[int] = []  # every MISSION_ITEM_REACHED, in order
        self.reached_log: list[tuple[float, int, np.ndarray]] = []  # (t_s, seq, vehicle position NED)
        # the vehicle's camera (shared with commands, which the autopilot ticks); standalone: our own
        self._owns_camera = camera is None
        self.camera = camera or CameraTrigger(send, mav, self.ned_to_geodetic, lambda: self.home[2])
        self.gimbal = GimbalState()
        self.roi_ned_m: np.ndarray | None = None
        self.statustexts: list[str] = []
        # the vehicle's STATUSTEXT sender (the autopilot's); standalone: our own
        self._statustext_out = statustext or StatusTextSender(send, mav, self.flavour, lambda: self._last_t or 0.0)

        # internal
        self._leg: Leg | None = None
        self._nav_started = False
        self._reached_t_s: float | None = None
        self._hold_s = 0.0
        self._land_phase = 0  # 0 = fly over the point, 1 = descend
        self._takeoff_climbed = False  # PX4: the take-off's climb is done, it flies to the item's position
        self._sp_pos: np.ndarray | None = None
        self._sp_vel = np.zeros(3)
        self._yaw_sp: float | None = None
        self._leg_yaw: float | None = None
        self._pending_condition_yaw: float | None = None  # ArduCopter CONDITION_YAW for the next leg
        self._last_t: float | None = None
        self._trigg_dist_m = 0.0
        self._last_trigger_pos: np.ndarray | None = None
        self._repeat_reached: tuple[int, float, int] | None = None  # (seq, next_t, remaining)
        self._delay_until_s: float | None = None
        self._est: Any = None

    # --- geodesy ---------------------------------------------------------------------------------------------
    def item_ned_m(self, item: MissionItem, est_pos_ned_m: np.ndarray | None = None) -> np.ndarray:
        """NED position (about home) of a positional item: frames 3/6 (and terrain 10/11, no terrain model) alt above
        home; 0/5 AMSL; NaN altitude = home level.  lat = lon = 0 means 'here' (current horizontal position): ArduPilot
        semantics, applied to the PX4 flavour too (real PX4 would refuse such a mission in its MIS_DIST_1WP
        feasibility check instead -- not modelled)."""
        h0 = self.home[2]
        h_o = self.origin[2]
        rel = item.frame in (
            mi.FRAME_GLOBAL_RELATIVE_ALT,
            mi.FRAME_GLOBAL_RELATIVE_ALT_INT,
            mi.FRAME_GLOBAL_TERRAIN_ALT,
            mi.FRAME_GLOBAL_TERRAIN_ALT_INT,
        )
        z = item.z if math.isfinite(item.z) else (0.0 if rel else h0)  # NaN altitude (NAV_LAND): home level
        h = h0 + z if rel else z
        if item.x == 0 and item.y == 0 and est_pos_ned_m is not None:
            return np.array([est_pos_ned_m[0], est_pos_ned_m[1], -(h - h_o)])
        # x * 1e-7 as the autopilots compute it (Location: lat * 1.0e-7), not MissionItem.lat_deg's x / 1e7
        return self._origin_plane.geodetic_to_ned(item.x * 1e-7, item.y * 1e-7, h)

    def ned_to_geodetic(self, pos_ned_m: np.ndarray) -> tuple[float, float, float]:
        return self._origin_plane.ned_to_geodetic_exact(pos_ned_m)

    # --- control -----------------------------------------------------------------------------------------------
    def set_current(self, seq: int) -> bool:
        """Jump to item ``seq`` (MISSION_SET_CURRENT while flying): the next update starts it from where we are."""
        if not 0 <= seq < len(self.items):
            return False
        self.current_seq = int(seq)
        self.finished = False
        self.wants_land = self.wants_rtl = False
        self._nav_started = False
        self._leg = None
        return True

    def update(self, t_s: float, est: Any) -> Setpoint | None:
        """Advance the mission to time ``t_s`` (simulated) with state estimate ``est``; return the setpoint."""
        if est is None:
            return None
        self._est = est
        pos = np.asarray(est.pos_ned_m, dtype=float)
        if self._sp_pos is None:
            self._sp_pos = pos.copy()
        if self._yaw_sp is None:
            self._yaw_sp = yaw_from_quat(est.quat_wxyz)
        dt = 0.0 if self._last_t is None else max(t_s - self._last_t, 0.0)
        self._last_t = t_s
        self._repeat_reached_tick(t_s)
        self._camera_tick(t_s, est)

        for _ in range(len(self.items) + 2):  # process DO items / instantly finished items in one update
            if self.finished or not self.items:
                break
            item = self.items[self.current_seq]
            if item.command not in NAV_COMMANDS:
                self._do_item(item, t_s, est)
                self._advance()
                continue
            if not self._nav_started:
                self._start_nav(item, t_s, pos)
            if not self._nav_tick(item, t_s, pos):
                break
            self._advance()
        if not self.items:
            self.finished = True
        return self._setpoint(t_s, dt, pos)

    # --- sequencing --------------------------------------------------------------------------------------------
    def _advance(self) -> None:
        """Next item; at the end of the list the mission is finished and current_seq stays on the last item."""
        self._nav_started = False
        self._reached_t_s = None
        if self.current_seq + 1 >= len(self.items):
            self.finished = True
        else:
            self.current_seq += 1

    # --- DO items ----------------------------------------------------------------------------------------------
    def _do_item(self, item: MissionItem, t_s: float, est: Any) -> None:
        c = item.command
        if c == mi.CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0:
                self.cruise_m_s = float(item.param2)
            elif item.param2 == -1 or item.param2 == -2:
                self.cruise_m_s = self.default_cruise_m_s
        elif c == mi.CMD_DO_SET_ROI_LOCATION or (
            c in (mi.CMD_DO_SET_ROI, mi.CMD_NAV_ROI)
            and math.isfinite(item.param1)
            and int(item.param1) == MAV_ROI_LOCATION
        ):
            # ArduPilot treats a location in MAV_FRAME_MISSION as absolute altitude; PX4 rejects it on upload
            located = item.has_position or (self.flavour == "ardupilot" and item.frame == mi.FRAME_MISSION)
            self.roi_ned_m = self.item_ned_m(item) if located else None
            self.gimbal.follows_roi = self.roi_ned_m is not None
        elif c == mi.CMD_DO_SET_ROI_NONE or (
            c in (mi.CMD_DO_SET_ROI, mi.CMD_NAV_ROI) and math.isfinite(item.param1) and int(item.param1) == MAV_ROI_NONE
        ):
            self.roi_ned_m = None
            self.gimbal.follows_roi = False
        elif c == mi.CMD_CONDITION_YAW and self.flavour == "ardupilot":
            # p1 target angle (deg), p4 0 = absolute (north), 1 = relative to the current heading (p3 direction)
            ang = math.radians(_finite(item.param1))
            if int(_finite(item.param4)) == 1:
                direction = -1.0 if _finite(item.param3) < 0 else 1.0
                ang = (self._yaw_sp or 0.0) + direction * ang
            self._pending_condition_yaw = float(wrap_pi(ang))
            self._leg_yaw = self._pending_condition_yaw  # also turn now (e.g. while holding at a waypoint)
        elif c == mi.CMD_DO_MOUNT_CONTROL:
            self.gimbal = GimbalState(
                pitch_deg=_finite(item.param1),
                roll_deg=_finite(item.param2),
                yaw_deg=_finite(item.param3),
                yaw_is_earth=False,
                follows_roi=False,
            )
        elif c == mi.CMD_DO_GIMBAL_MANAGER_PITCHYAW:
            flags = int(item.x)
            self.gimbal = GimbalState(
                pitch_deg=_finite(item.param1),
                yaw_deg=_finite(item.param2),
                yaw_is_earth=bool(flags & GIMBAL_MANAGER_FLAGS_YAW_LOCK),
                follows_roi=False,
            )
        elif c == mi.CMD_IMAGE_START_CAPTURE:
            self.camera.start(
                t_s,
                item.seq,
                float(_finite(item.param2)),
                int(_finite(item.param3)),
                est.pos_ned_m,
                self.camera_quat_wxyz(est),
            )
        elif c == mi.CMD_IMAGE_STOP_CAPTURE:
            self.camera.stop()
        elif c == mi.CMD_DO_DIGICAM_CONTROL:
            if int(item.x) == 1:  # param5 'shoot' = 1
                self._capture(t_s, item.seq, est)
        elif c == mi.CMD_DO_SET_CAM_TRIGG_DIST:
            self._trigg_dist_m = max(float(_finite(item.param1)), 0.0)
            self._last_trigger_pos = np.asarray(est.pos_ned_m, dtype=float).copy()
            if self._trigg_dist_m > 0 and int(_finite(item.param3)) == 1:
                self._capture(t_s, item.seq, est)
        # other DO items (servo, relay, ...) are accepted and ignored

    def _statustext(self, text: str) -> None:
        self.statustexts.append(text)
        self._statustext_out(text, SEV_INFO)

    # --- setpoint ----------------------------------------------------------------------------------------------
    def _setpoint(self, t_s: float, dt: float, pos: np.ndarray) -> Setpoint:
        acc = np.zeros(3)
        item = self.items[self.current_seq] if self.current_seq < len(self.items) else None
        if item is not None and item.command == mi.CMD_NAV_LAND and self._land_phase == 1:
            assert self._leg is not None  # descending (_land_phase 1): the land item's leg was started
            self._sp_pos = np.array([self._leg.target_ned_m[0], self._leg.target_ned_m[1], pos[2]])
            self._sp_vel = np.array([0.0, 0.0, self._land_descent_m_s(-pos[2])])
            yaw = self._yaw_target(pos, None)
            self._slew_yaw(yaw, dt)
            return Setpoint(
                pos_ned_m=np.array([self._sp_pos[0], self._sp_pos[1], math.nan]),
                vel_ned_m_s=self._sp_vel.copy(),
                acc_ned_m_s2=None,
                yaw_rad=self._yaw_sp,
            )
        if self._leg is not None and not self.finished:
            if self.smoother is not None:  # PX4: PositionSmoothing's loop (smoothing.py)
                p, v, acc = self.smoother.step(dt, self._leg.target_ned_m, pos, self._leg_end_speed_m_s)
            else:
                p, v, acc, _ = self._leg.sample(t_s)
                # ArduCopter rounding a corner: the next leg summed in from its start, or the leg before until it ends
                other = self._ap_next if self._ap_next is not None and t_s >= self._ap_next.t0_s else self._blend
                if other is not None:
                    po, vo, ao, done = other.sample(t_s)
                    p, v, acc = (
                        p + po - (other.start_ned_m if other is self._ap_next else other.target_ned_m),
                        v + vo,
                        acc + ao,
                    )
                    if done and other is self._blend:
                        self._blend = None
            self._sp_pos, self._sp_vel = p, v
        elif self.finished:
            # PX4 loiters at the last waypoint ("Mission finished, loitering"), not where it was accepted
            if self._leg is not None:
                self._sp_pos = np.asarray(self._leg.target_ned_m, dtype=float).copy()
            self._sp_vel = np.zeros(3)
        yaw = self._yaw_target(pos, self._leg)
        self._slew_yaw(yaw, dt)
        assert self._sp_pos is not None  # update() sets it first
        return Setpoint(
            pos_ned_m=self._sp_pos.copy(),
            vel_ned_m_s=self._sp_vel.copy(),
            acc_ned_m_s2=acc.copy(),
            yaw_rad=self._yaw_sp,
        )

    def _yaw_target(self, pos: np.ndarray, leg: Leg | None) -> float | None:
        if self.roi_ned_m is not None:
            d = self.roi_ned_m - self._sp_pos
            if math.hypot(d[0], d[1]) > 1.0:
                return math.atan2(d[1], d[0])
            return None
        item = self.items[self.current_seq] if self.current_seq < len(self.items) else None
        if item is not None and item.command == mi.CMD_NAV_WAYPOINT and self._nav_started and self._leg_yaw is not None:
            return self._leg_yaw
        if self.face_travel and leg is not None and not self.finished:
            d = leg.target_ned_m - leg.start_ned_m
            if math.hypot(d[0], d[1]) > 1.0:
                return math.atan2(d[1], d[0])
        return None

    def _slew_yaw(self, yaw_target: float | None, dt: float) -> None:
        if yaw_target is None:
            return
        assert self._yaw_sp is not None  # update() sets it first
        err = wrap_pi(yaw_target - self._yaw_sp)
        step = self.yaw_rate_rad_s * dt
        self._yaw_sp = float(wrap_pi(self._yaw_sp + max(-step, min(step, err))))


def _finite(v: float, default: float = 0.0) -> float:
    return float(v) if math.isfinite(v) else default
