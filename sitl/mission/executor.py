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
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavshared import mission_item as mi
from mavshared.frames import LocalTangentPlane, wrap_pi
from mavshared.mission_item import MissionItem
from sitl.autopilot.camera_trigger import CameraTrigger
from sitl.autopilot.param_table import default_values
from sitl.link.statustext import SEV_INFO, StatusTextSender
from sitl.mission.items import MAV_ROI_LOCATION, MAV_ROI_NONE
from sitl.vehicle.dynamics import quat_from_euler, yaw_from_quat
from sitl.vehicle.simulator import Setpoint

AP_ALT_REACHED_M = 0.5  # model choice: takeoff altitude tolerance for the ArduPilot flavour
LAND_ALT_FAST_M = 10.0  # PX4 MPC_LAND_ALT1 / ArduCopter LAND_ALT_LOW (1000 cm): land speed only below this
LANDED_ALT_M = 0.3  # below this height above home with |v_z| < LANDED_VZ_M_S the land item is complete
LANDED_VZ_M_S = 0.25
REACHED_REPEAT_PERIOD_S = 1.0  # PX4 re-sends MISSION_ITEM_REACHED ~1/s (recording), at most 10 times
REACHED_REPEAT_COUNT = 10
GIMBAL_MANAGER_FLAGS_YAW_LOCK = 16
AP_NAV_NAMES = {
    mi.CMD_NAV_TAKEOFF: "Takeoff",
    mi.CMD_NAV_WAYPOINT: "WP",
    mi.CMD_NAV_LAND: "Land",
    mi.CMD_NAV_RETURN_TO_LAUNCH: "RTL",
    mi.CMD_NAV_LOITER_TIME: "LoitTime",
    mi.CMD_NAV_LOITER_UNLIM: "LoitUnlim",
}
NAV_COMMANDS = frozenset(
    {
        mi.CMD_NAV_WAYPOINT,
        mi.CMD_NAV_TAKEOFF,
        mi.CMD_NAV_LAND,
        mi.CMD_NAV_RETURN_TO_LAUNCH,
        mi.CMD_NAV_LOITER_TIME,
        mi.CMD_NAV_LOITER_UNLIM,
        mi.CMD_NAV_SPLINE_WAYPOINT,
        mi.CMD_NAV_DELAY,
        mi.CMD_CONDITION_DELAY,
    }
)


# --- speed profile (pure) ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrapezoidProfile:
    """Acceleration-limited speed profile along a segment of length ``length_m``: accelerate (or decelerate) from
    ``v0`` to the peak speed, cruise, decelerate to ``v1``.  ``sample(t)`` gives (s_m, v_m_s, a_m_s2)."""

    length_m: float
    v0_m_s: float
    v_peak_m_s: float
    v1_m_s: float
    a1_m_s2: float  # signed acceleration of phase 1
    a3_m_s2: float  # signed acceleration of phase 3 (<= 0)
    t1_s: float
    t2_s: float
    t3_s: float

    @property
    def duration_s(self) -> float:
        return self.t1_s + self.t2_s + self.t3_s

    def sample(self, t_s: float) -> tuple[float, float, float]:
        if t_s <= 0.0:
            return 0.0, self.v0_m_s, self.a1_m_s2 if self.t1_s > 0 else 0.0
        if t_s < self.t1_s:
            return self.v0_m_s * t_s + 0.5 * self.a1_m_s2 * t_s**2, self.v0_m_s + self.a1_m_s2 * t_s, self.a1_m_s2
        s1 = self.v0_m_s * self.t1_s + 0.5 * self.a1_m_s2 * self.t1_s**2
        t = t_s - self.t1_s
        if t < self.t2_s:
            return s1 + self.v_peak_m_s * t, self.v_peak_m_s, 0.0
        s2 = s1 + self.v_peak_m_s * self.t2_s
        t -= self.t2_s
        if t < self.t3_s:
            return (
                s2 + self.v_peak_m_s * t + 0.5 * self.a3_m_s2 * t**2,
                self.v_peak_m_s + self.a3_m_s2 * t,
                self.a3_m_s2,
            )
        return self.length_m, self.v1_m_s, 0.0


def trapezoid_profile(
    length_m: float, v0_m_s: float, v1_m_s: float, v_max_m_s: float, a_max_m_s2: float
) -> TrapezoidProfile:
    """Time-optimal accel-limited profile over ``length_m`` from speed v0 to v1 with |v| <= v_max (v0 may exceed
    v_max: it then decelerates first); v1 is lowered/raised to what the length allows."""
    L = max(float(length_m), 0.0)
    a = max(float(a_max_m_s2), 1e-6)
    vmax = max(float(v_max_m_s), 1e-3)
    v0 = max(float(v0_m_s), 0.0)
    v1 = min(max(float(v1_m_s), 0.0), vmax)
    if L < 1e-9:
        return TrapezoidProfile(0.0, v0, v0, v0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # v1 reachable from v0 within L?
    if v1 < v0:
        v1 = max(v1, math.sqrt(max(v0**2 - 2 * a * L, 0.0)))
    else:
        v1 = min(v1, math.sqrt(v0**2 + 2 * a * L))
    if v0 > vmax:  # decelerate to v_max first (v1 was clamped so that (v0^2 - v1^2) / 2a <= L)
        v_peak = max(vmax, v1)
    else:  # triangle if the segment is too short to reach v_max
        v_peak = max(min(vmax, math.sqrt(max((2 * a * L + v0**2 + v1**2) / 2.0, 0.0))), v0, v1)
    a1 = a if v_peak >= v0 else -a
    t1 = abs(v_peak - v0) / a
    s1 = (v_peak**2 - v0**2) / (2 * a1) if t1 > 0 else 0.0
    t3 = (v_peak - v1) / a
    s3 = (v_peak**2 - v1**2) / (2 * a)
    s2 = L - s1 - s3
    if s2 < 0.0:  # numerical corner: shrink the deceleration phase
        s2 = 0.0
    t2 = s2 / v_peak if v_peak > 1e-9 else 0.0
    return TrapezoidProfile(L, v0, v_peak, v1, a1, -a, t1, t2, t3)


@dataclass
class _Leg:
    """A straight line from start to target flown with a trapezoid profile, started at t0."""

    start_ned_m: np.ndarray
    target_ned_m: np.ndarray
    profile: TrapezoidProfile
    t0_s: float

    @property
    def direction(self) -> np.ndarray:
        d = self.target_ned_m - self.start_ned_m
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-9 else np.zeros(3)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        s, v, a = self.profile.sample(t_s - self.t0_s)
        u = self.direction
        done = (t_s - self.t0_s) >= self.profile.duration_s
        if done:
            return self.target_ned_m.copy(), np.zeros(3), np.zeros(3), True
        return self.start_ned_m + u * s, u * v, u * a, False


@dataclass
class GimbalState:
    """Last commanded gimbal attitude (degrees). yaw_is_earth: yaw relative to north instead of the vehicle."""

    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    yaw_deg: float = 0.0
    yaw_is_earth: bool = False
    follows_roi: bool = False


class MissionExecutor:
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
        camera: CameraTrigger | None = None,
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
        self._leg: _Leg | None = None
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

    def _start_nav(self, item: MissionItem, t_s: float, pos: np.ndarray) -> None:
        self._nav_started = True
        self._reached_t_s = None
        self._land_phase = 0
        self._delay_until_s = None
        self._hold_s = 0.0
        if self.flavour == "ardupilot":
            name = AP_NAV_NAMES.get(item.command, str(item.command))
            self._statustext(f"Mission: {item.seq} {name}")
        c = item.command
        if c == mi.CMD_NAV_TAKEOFF:
            tgt = self._sp_pos.copy()
            z_tgt = self.item_ned_m(item, pos)[2]
            if pos[2] > z_tgt - self.alt_rad_m:  # climb, unless already at or above the takeoff altitude (then the
                tgt[2] = z_tgt  # item is reached where we are, as PX4 and ArduCopter do)
            self._start_leg(tgt, t_s, speed_m_s=self.takeoff_m_s)
            self._takeoff_climbed = False
        elif c in (mi.CMD_NAV_WAYPOINT, mi.CMD_NAV_SPLINE_WAYPOINT, mi.CMD_NAV_LOITER_TIME):
            self._hold_s = max(float(item.param1), 0.0) if math.isfinite(item.param1) else 0.0
            if self.flavour == "ardupilot":  # Copter stores the hold in the uint16 cmd.p1: whole seconds
                self._hold_s = float(int(self._hold_s))
            self._start_leg(self.item_ned_m(item, pos), t_s, end_speed_m_s=self._pass_speed(item, pos))
            # PX4 flies the waypoint's yaw (param4, NaN = yaw mode); ArduCopter ignores it (not stored) but a
            # CONDITION_YAW placed before this waypoint holds its heading during this leg.
            yaw = item.param4
            if self.flavour == "px4":
                self._leg_yaw = math.radians(yaw) if (math.isfinite(yaw) and c == mi.CMD_NAV_WAYPOINT) else None
            else:
                self._leg_yaw, self._pending_condition_yaw = self._pending_condition_yaw, None
        elif c == mi.CMD_NAV_LOITER_UNLIM:
            self._start_leg(self.item_ned_m(item, pos), t_s)
        elif c == mi.CMD_NAV_LAND:
            tgt = self.item_ned_m(item, pos)
            tgt[2] = self._sp_pos[2]  # fly over the point at the current altitude, then descend
            self._start_leg(tgt, t_s)
        elif c == mi.CMD_NAV_RETURN_TO_LAUNCH:
            self.wants_rtl = True
            self.finished = True
        elif c in (mi.CMD_NAV_DELAY, mi.CMD_CONDITION_DELAY):
            self._delay_until_s = t_s + max(float(item.param1), 0.0)

    def _pass_speed(self, item: MissionItem, pos: np.ndarray) -> float:
        """Speed at which to pass a waypoint: 0 if holding or the next navigation item is not a waypoint, else
        cruise * cos^2(turn angle) (straight on: full speed; 90 deg turn or more: stop)."""
        if math.isfinite(item.param1) and item.param1 > 0:
            return 0.0
        nxt = next((i for i in self.items[item.seq + 1 :] if i.command in NAV_COMMANDS), None)
        if nxt is None or nxt.command != mi.CMD_NAV_WAYPOINT:
            return 0.0
        here = self.item_ned_m(item, pos)
        d1 = here - self._sp_pos
        d2 = self.item_ned_m(nxt, here) - here
        n1, n2 = np.linalg.norm(d1), np.linalg.norm(d2)
        if n1 < 1e-6 or n2 < 1e-6:
            return 0.0
        c = float(np.dot(d1, d2) / (n1 * n2))
        return self.cruise_m_s * max(c, 0.0) ** 2

    def _start_leg(
        self, target_ned_m: np.ndarray, t_s: float, speed_m_s: float | None = None, end_speed_m_s: float = 0.0
    ) -> None:
        start = self._sp_pos.copy()
        d = target_ned_m - start
        length = float(np.linalg.norm(d))
        u = d / length if length > 1e-9 else np.zeros(3)
        v_max = self._line_speed_limit(u, speed_m_s)
        v0 = max(float(np.dot(self._sp_vel, u)), 0.0)
        prof = trapezoid_profile(length, v0, min(end_speed_m_s, v_max), v_max, self._line_accel_limit(u))
        self._leg = _Leg(start, np.asarray(target_ned_m, dtype=float), prof, t_s)

    def _line_accel_limit(self, u: np.ndarray) -> float:
        """Largest acceleration along unit direction u with horizontal <= MPC_ACC_HOR / WPNAV_ACCEL and vertical
        <= MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX / WPNAV_ACCEL_Z (one limit for the whole trapezoid, both signs)."""
        h = math.hypot(u[0], u[1])
        lim = [self.accel_m_s2 / h] if h > 1e-6 else []
        if abs(u[2]) > 1e-6:
            lim.append(min(self.accel_up_m_s2, self.accel_down_m_s2) / abs(u[2]))
        return min(lim) if lim else self.accel_m_s2

    def _line_speed_limit(self, u: np.ndarray, speed_m_s: float | None) -> float:
        """Largest speed along unit direction u with horizontal speed <= cruise and vertical <= climb/descent."""
        if speed_m_s is not None:
            return float(speed_m_s)
        h = math.hypot(u[0], u[1])
        lim = []
        if h > 1e-6:
            lim.append(self.cruise_m_s / h)
        if abs(u[2]) > 1e-6:
            vz = self.climb_m_s if u[2] < 0 else self.descent_m_s
            lim.append(vz / abs(u[2]))
        return min(lim) if lim else self.cruise_m_s

    def _within(self, target: np.ndarray, pos: np.ndarray, radius_h_m: float) -> bool:
        dh = math.hypot(target[0] - pos[0], target[1] - pos[1])
        dz = abs(target[2] - pos[2])
        if self.flavour == "px4":
            return dh <= radius_h_m and dz <= self.alt_rad_m
        return math.sqrt(dh * dh + dz * dz) <= radius_h_m

    def _nav_tick(self, item: MissionItem, t_s: float, pos: np.ndarray) -> bool:
        """Progress of the current navigation item; True when it is complete."""
        c = item.command
        if c == mi.CMD_NAV_RETURN_TO_LAUNCH:
            return False  # mission ends here; the autopilot switches to RTL (wants_rtl)
        if c in (mi.CMD_NAV_DELAY, mi.CMD_CONDITION_DELAY):
            return t_s >= (self._delay_until_s or t_s)
        leg = self._leg
        leg_done = leg is not None and (t_s - leg.t0_s) >= leg.profile.duration_s
        if c == mi.CMD_NAV_LAND:
            return self._land_tick(item, t_s, pos, leg_done)
        if c == mi.CMD_NAV_LOITER_UNLIM:
            return False
        if self._reached_t_s is None:
            if c == mi.CMD_NAV_TAKEOFF:
                reached = (
                    self._takeoff_climbed
                    or abs(leg.target_ned_m[2] - pos[2]) <= self.alt_rad_m
                    and (self.flavour == "px4" or leg_done)
                )
                if reached and self.flavour == "px4":
                    if not self._takeoff_climbed:
                        # PX4's climb is a work item (WORK_ITEM_TYPE_CLIMB, not reported); then the take-off item
                        # is flown as a waypoint to its own position (navigator mission_base.cpp), reached there
                        # within NAV_ACC_RAD (the item has no acceptance radius of its own)
                        self._takeoff_climbed = True
                        to_item = self.item_ned_m(item, pos)
                        to_item[2] = leg.target_ned_m[2]
                        self._start_leg(to_item, t_s)
                    reached = self._within(self._leg.target_ned_m, pos, self.acc_rad_m)
            else:
                radius = self._acceptance_radius(item)
                reached = self._within(leg.target_ned_m, pos, radius) and (self.flavour == "px4" or leg_done)
            if not reached:
                return False
            self._reached_t_s = t_s
            self._report_reached(item, t_s, pos)
        if t_s - self._reached_t_s < self._hold_s:
            return False
        return True

    def _acceptance_radius(self, item: MissionItem) -> float:
        if self.flavour == "px4" and math.isfinite(item.param2) and item.param2 > 0:
            return float(item.param2)
        return self.acc_rad_m

    def _land_tick(self, item: MissionItem, t_s: float, pos: np.ndarray, leg_done: bool) -> bool:
        if self._land_phase == 0:
            if (
                leg_done
                and math.hypot(*(self._leg.target_ned_m[:2] - pos[:2])) <= max(self.acc_rad_m, 1.0)
                or (self._leg.profile.length_m < 0.5)
            ):
                self._land_phase = 1
                self.wants_land = True
            return False
        vz = float(np.asarray(self._est.vel_ned_m_s)[2])
        if -pos[2] <= LANDED_ALT_M and abs(vz) < LANDED_VZ_M_S:
            self.finished = True
            return True
        return False

    def _land_descent_m_s(self, height_m: float) -> float:
        """Descent speed while landing: the auto descent speed above LAND_ALT_FAST_M (PX4 MPC_LAND_ALT1 10 m,
        ArduCopter LAND_ALT_LOW 10 m), the land speed below (PX4 blends between MPC_LAND_ALT1 and ALT2; not
        modelled)."""
        return self.descent_m_s if height_m > LAND_ALT_FAST_M else self.land_m_s

    def _report_reached(self, item: MissionItem, t_s: float, pos: np.ndarray) -> None:
        """MISSION_ITEM_REACHED (spec 'Monitor Mission Progress'); PX4 repeats it ~1/s (recording)."""
        self.reached_seqs.append(item.seq)
        self.reached_log.append((t_s, item.seq, pos.copy()))
        self._send(self._mav.mission_item_reached_encode(item.seq))
        if self.flavour == "px4":
            self._repeat_reached = (item.seq, t_s + REACHED_REPEAT_PERIOD_S, REACHED_REPEAT_COUNT)
        elif item.command == mi.CMD_NAV_WAYPOINT:
            self._statustext(f"Reached command #{item.seq}")

    def _repeat_reached_tick(self, t_s: float) -> None:
        r = self._repeat_reached
        if r is None or t_s < r[1]:
            return
        seq, _, remaining = r
        self._send(self._mav.mission_item_reached_encode(seq))
        self._repeat_reached = (seq, t_s + REACHED_REPEAT_PERIOD_S, remaining - 1) if remaining > 1 else None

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
            self._pending_condition_yaw = wrap_pi(ang)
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

    # --- camera -----------------------------------------------------------------------------------------------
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
        return quat_from_euler(wrap_pi(yaw), pitch, math.radians(g.roll_deg))

    def _capture(self, t_s: float, seq: int, est: Any) -> None:
        self.camera.capture(t_s, seq, est.pos_ned_m, self.camera_quat_wxyz(est))

    def _statustext(self, text: str) -> None:
        self.statustexts.append(text)
        self._statustext_out(text, SEV_INFO)

    # --- setpoint ----------------------------------------------------------------------------------------------
    def _setpoint(self, t_s: float, dt: float, pos: np.ndarray) -> Setpoint:
        acc = np.zeros(3)
        item = self.items[self.current_seq] if self.current_seq < len(self.items) else None
        if item is not None and item.command == mi.CMD_NAV_LAND and self._land_phase == 1:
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
            p, v, acc, _ = self._leg.sample(t_s)
            self._sp_pos, self._sp_vel = p, v
        elif self.finished:
            # PX4 loiters at the last waypoint ("Mission finished, loitering"), not where it was accepted
            if self._leg is not None:
                self._sp_pos = np.asarray(self._leg.target_ned_m, dtype=float).copy()
            self._sp_vel = np.zeros(3)
        yaw = self._yaw_target(pos, self._leg)
        self._slew_yaw(yaw, dt)
        return Setpoint(
            pos_ned_m=self._sp_pos.copy(),
            vel_ned_m_s=self._sp_vel.copy(),
            acc_ned_m_s2=acc.copy(),
            yaw_rad=self._yaw_sp,
        )

    def _yaw_target(self, pos: np.ndarray, leg: _Leg | None) -> float | None:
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
        err = wrap_pi(yaw_target - self._yaw_sp)
        step = self.yaw_rate_rad_s * dt
        self._yaw_sp = wrap_pi(self._yaw_sp + max(-step, min(step, err)))


def _finite(v: float, default: float = 0.0) -> float:
    return float(v) if math.isfinite(v) else default
