"""How the built-in autopilot flies a mission's navigation items in AUTO: the leg to each item, the speed it passes at,
when an item is reached (PX4's acceptance radius and NAV_MC_ALT_RAD, ArduPilot's WPNAV_RADIUS), landing.

The trajectory along the legs is each firmware's (sitl/mission/smoothing.py): PX4 flies them on PositionSmoothing's
jerk-limited loop (``Px4Smoother``, continuous across items: a leg starts from the trajectory's state, which is still
closing on the last waypoint while its hold runs), ArduCopter's waypoint legs are AC_WPNav S-curves
(``scurve_profile``); the take-off climb and the land descent keep their trapezoids."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mavshared import mission_item as mi
from mavshared.mission_item import MissionItem
from sitl.mission.executor_state import MissionExecutorState
from sitl.mission.legs import Leg, trapezoid_profile
from sitl.mission.smoothing import (
    Px4Limits,
    Px4Smoother,
    SCurveProfile,
    px4_max_speed_from_distance,
    px4_max_speed_in_waypoint,
    scurve_profile,
)

LAND_ALT_FAST_M = 10.0  # PX4 MPC_LAND_ALT1 / ArduCopter LAND_ALT_LOW (1000 cm): land speed only below this


LANDED_ALT_M = 0.3  # below this height above home with |v_z| < LANDED_VZ_M_S the land item is complete


LANDED_VZ_M_S = 0.25


REACHED_REPEAT_PERIOD_S = 1.0  # PX4 re-sends MISSION_ITEM_REACHED ~1/s (recording), at most 10 times


REACHED_REPEAT_COUNT = 10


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


class MissionNavigation(MissionExecutorState):
    """MissionExecutor's navigation: its state is the executor's attributes."""

    _ap_turn_s: float | None  # ArduCopter: when a waypoint it rounds is reached
    _ap_next: Leg | None  # ArduCopter: the next leg, started before the corner
    _blend: Leg | None  # ArduCopter: the leg before, still finishing while the next one runs

    def _start_nav(self, item: MissionItem, t_s: float, pos: np.ndarray) -> None:
        assert self._sp_pos is not None  # update() sets it before an item starts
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
            if self.flavour == "ardupilot":
                self._ap_turn_s = self._ap_turn_time(item)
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

    def _init_smoothing(self, p: dict[str, float]) -> None:
        """The trajectory's jerk and the PX4 loop's limits (MPC_JERK_AUTO, MPC_XY_ERR_MAX, MPC_XY_TRAJ_P;
        ArduCopter WPNAV_JERK, m/s^3)."""
        self.smoother: Px4Smoother | None = None
        self._leg_end_speed_m_s = 0.0
        self._ap_turn_s = self._ap_next = self._blend = None
        if self.flavour == "px4":
            self.jerk_m_s3 = float(p["MPC_JERK_AUTO"])
            self.xy_err_max_m = float(p["MPC_XY_ERR_MAX"])
            self.traj_gain = float(p["MPC_XY_TRAJ_P"])
        else:
            self.jerk_m_s3 = float(p["WPNAV_JERK"])

    def _pass_speed(self, item: MissionItem, pos: np.ndarray) -> float:
        """Speed at which to pass a waypoint: 0 if holding or the next navigation item is not a waypoint, else PX4's
        ``computeMaxSpeedInWaypoint`` at its acceptance radius (smoothing.py); ArduCopter's S-curves end each leg
        at rest, the next one summed in at a corner (``_ap_turn_time``)."""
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
        if self.flavour != "px4":
            return 0.0
        alpha = math.acos(max(-1.0, min(1.0, float(np.dot(-d1, d2) / (n1 * n2)))))  # pi: straight on
        speed = px4_max_speed_in_waypoint(min(alpha, math.pi - 1e-6), self.traj_gain * self.accel_m_s2,
                                          self._acceptance_radius(item))  # fmt: skip
        # ... and no faster than it can stop from at the next one (TrajMath computeXYSpeedFromWaypoints: the speed
        # at the last of the three waypoints it plans through is zero), horizontally
        stop = px4_max_speed_from_distance(self.jerk_m_s3, self.accel_m_s2, math.hypot(d2[0], d2[1]), 0.0)
        return min(speed, stop, self.cruise_m_s)

    def _ap_turn_time(self, item: MissionItem) -> float | None:
        """When ArduCopter's S-curve to a waypoint without a hold, followed by another waypoint, hands over to the
        next leg (SCurve::advance_target_along_track, fast waypoint): the next leg starts when this one has its
        deceleration left, or the next one's acceleration if shorter, and both are summed from then on (the corner is
        rounded), provided the target is then within WPNAV_RADIUS of the corner halfway through that overlap
        (else later, with a shorter overlap); the waypoint is reached halfway (``s_finished``: the next leg's elapsed
        time is this one's remaining). Sets ``_ap_next``; returns the time it is reached, None where it stops."""
        leg = self._leg
        if leg is None or self._hold_s > 0 or not isinstance(leg.profile, SCurveProfile):
            return None
        nxt = next((i for i in self.items[item.seq + 1 :] if i.command in NAV_COMMANDS), None)
        if nxt is None or nxt.command != mi.CMD_NAV_WAYPOINT:
            return None
        d2 = self.item_ned_m(nxt, leg.target_ned_m) - leg.target_ned_m
        length2 = float(np.linalg.norm(d2))
        if length2 < 1e-6 or leg.profile.length_m < 1e-6:
            return None
        u2 = d2 / length2
        prof2 = scurve_profile(length2, self._line_speed_limit(u2, None), self._line_accel_limit(u2), self.jerk_m_s3)
        p1, end1 = leg.profile, leg.profile.duration_s
        overlap = min(p1.accel_phase_s, prof2.accel_phase_s)
        while overlap > 0.02:
            offset = (
                -leg.direction * (p1.length_m - p1.sample(end1 - overlap / 2)[0]) + u2 * prof2.sample(overlap / 2)[0]
            )
            if float(np.linalg.norm(offset)) < self.acc_rad_m:
                t_turn = leg.t0_s + end1 - overlap
                self._ap_next = Leg(leg.target_ned_m.copy(), leg.target_ned_m + d2, prof2, t_turn)
                return t_turn + overlap / 2
            overlap -= 0.05
        return None

    def _start_leg(
        self, target_ned_m: np.ndarray, t_s: float, speed_m_s: float | None = None, end_speed_m_s: float = 0.0
    ) -> Leg:
        """Start (and return) the leg from the setpoint to ``target_ned_m``."""
        assert self._sp_pos is not None  # update() sets it before an item starts
        # ArduCopter after a corner it rounds: the leg started there, the leg before summed in until it ends
        nxt, self._ap_next, self._ap_turn_s = self._ap_next, None, None
        if nxt is not None and self._blend is not None and np.allclose(nxt.target_ned_m, target_ned_m, atol=1e-6):
            self._leg = nxt
            return nxt
        self._blend = None
        start = self._sp_pos.copy()
        d = target_ned_m - start
        length = float(np.linalg.norm(d))
        u = d / length if length > 1e-9 else np.zeros(3)
        v_max = self._line_speed_limit(u, speed_m_s)
        v0 = max(float(np.dot(self._sp_vel, u)), 0.0)
        self._leg_end_speed_m_s = min(end_speed_m_s, v_max)
        if self.flavour == "ardupilot" and speed_m_s is None:
            prof: Any = scurve_profile(length, v_max, self._line_accel_limit(u), self.jerk_m_s3)
        else:
            prof = trapezoid_profile(length, v0, self._leg_end_speed_m_s, v_max, self._line_accel_limit(u))
        self._leg = Leg(start, np.asarray(target_ned_m, dtype=float), prof, t_s)
        if self.flavour == "px4":  # the trajectory goes on from where it is, towards the new target
            limits = Px4Limits(
                self.cruise_m_s,
                self.climb_m_s if speed_m_s is None else float(speed_m_s),
                self.descent_m_s,
                self.accel_m_s2,
                self.accel_up_m_s2,
                self.accel_down_m_s2,
                self.jerk_m_s3,
                self.xy_err_max_m,
                self.traj_gain,
            )
            if self.smoother is None or float(np.linalg.norm(self.smoother.pos - start)) > 0.01:
                self.smoother = Px4Smoother(limits, start.copy(), self._sp_vel.copy())
            else:
                self.smoother.limits = limits
        return self._leg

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
            assert leg is not None  # _start_nav started the leg of each item that gets here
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
                        leg = self._start_leg(to_item, t_s)
                    reached = self._within(leg.target_ned_m, pos, self.acc_rad_m)
            else:
                radius = self._acceptance_radius(item)
                reached = self._within(leg.target_ned_m, pos, radius) and (self.flavour == "px4" or leg_done)
                if self._ap_turn_s is not None and t_s >= self._ap_turn_s:  # ArduCopter rounding the corner
                    reached, self._blend = True, leg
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
            assert self._leg is not None  # _start_nav started the land item's leg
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
