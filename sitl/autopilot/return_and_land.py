"""Return and land: RTL's climb, return and landing phases, where it returns to (PX4's navigator: home or the
closest usable rally point, rtl.cpp, and its RTL estimate every 2 s; ArduCopter: home) and the landing descent."""

from __future__ import annotations

import math

import numpy as np

from sitl.autopilot.mavlink_enums import MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT
from sitl.autopilot.state import AutopilotState
from sitl.link.statustext import SEV_CRITICAL
from sitl.vehicle.simulator import Setpoint

PX4_RTL_ESTIMATE_PERIOD_S = 2.0  # navigator: RTL destination / time estimate (measured 2.00-2.02 s on the real SIH)


class ReturnAndLand(AutopilotState):
    """RTL (``_rtl_phase``) and landing of `sitl.autopilot.core.Autopilot`, on its position reference."""

    def _rtl_climb_z_ned(self, pos_ned_m: np.ndarray) -> float:
        """The NED z RTL climbs to from ``pos_ned_m`` (never down), lowered near its destination as each firmware
        does. PX4 (navigator rtl.cpp ``computeReturnAltitude``, RTL_CONE_ANG > 0): within NAV_ACC_RAD of the
        destination 2 x its distance, within RTL_MIN_DIST the cone's height ``dist / tan(RTL_CONE_ANG)``, at least
        2 x NAV_ACC_RAD, constrained to [the current height, RTL_RETURN_ALT]. ArduCopter (ModeRTL
        ``compute_return_target``): max(RTL_ALT, RTL_ALT_MIN 2 m, current + RTL_CLIMB_MIN), then with
        RTL_CONE_SLOPE >= 0.5 at most max(dist x slope, current + RTL_ABS_MIN_CLIMB 2.5 m), never below current."""
        home_z = float(self.home_ned_m[2])
        h_now = home_z - float(pos_ned_m[2])
        dest = self._rtl_destination_ned()
        dist = math.hypot(float(dest[0] - pos_ned_m[0]), float(dest[1] - pos_ned_m[1]))
        if self.px4:
            top = self.p("RTL_RETURN_ALT")
            cone, acc_rad = self.p("RTL_CONE_ANG"), self.p("NAV_ACC_RAD")
            if cone <= 0:
                return home_z - max(h_now, top)
            if dist <= acc_rad:
                h = 2.0 * dist
            else:
                h = top
                if dist <= self.p("RTL_MIN_DIST"):
                    h = min(dist / math.tan(math.radians(min(max(cone, 1.0), 89.0))), h)
                h = max(h, 2.0 * acc_rad)
            h = h_now if h < h_now else min(h, top)  # math::constrain(h, current, RTL_RETURN_ALT)
            return home_z - h
        h = max(self.p("RTL_ALT") / 100.0, 2.0, h_now + max(0.0, self.p("RTL_CLIMB_MIN") / 100.0))
        slope = self.p("RTL_CONE_SLOPE")
        if slope >= 0.5:
            h = max(h_now, min(h, max(dist * slope, h_now + 2.5)))
        return home_z - h

    def _land_step(self, dt_s: float) -> Setpoint | None:
        if self.landed:
            return None  # idle on the ground until auto-disarm
        s = self._estimate()
        # descend fast to 10 m above home like PX4/AC, then at the land speed
        h = -(float(s.pos_ned_m[2]) - self.home_ned_m[2])
        v_dn = self._v_dn_m_s() if h > 10.0 else self._land_speed_m_s()
        return self._ref_step(dt_s, self._xy_cruise_m_s(), self._v_up_m_s(), v_dn)

    def _rtl_step(self, dt_s: float) -> Setpoint | None:
        if self._rtl_phase == "climb":
            sp = self._cruise_step(dt_s)
            if self._ref_reached(0.5):
                self._rtl_phase = "return"
                dest = self._rtl_destination_ned()
                self._goal = np.array([dest[0], dest[1], self._goal[2]])
            return sp
        if self._rtl_phase == "return":
            sp = self._cruise_step(dt_s)
            if self._ref_reached(0.5):
                self._rtl_phase = "land"
                self._goal = np.array([self._goal[0], self._goal[1], 1.0])
            return sp
        return self._land_step(dt_s)

    def _rtl_destination_ned(self) -> np.ndarray:
        """Where RTL goes: PX4 (RTL_TYPE 0) the closest of home and its usable safe points
        (``_px4_safe_points_ned``); ArduCopter home (rally points are not modelled for Copter)."""
        home = self.home_ned_m
        if not self.px4:
            return home
        pos = self._estimate().pos_ned_m
        cands = [home] + self._px4_safe_points_ned(complain=False)
        return min(cands, key=lambda p: math.hypot(float(p[0] - pos[0]), float(p[1] - pos[1])))

    def _px4_safe_points_ned(self, complain: bool) -> list[np.ndarray]:
        """The rally points PX4's RTL can use, in local NED: navigator rtl.cpp ``setSafepointAsDestination`` (at
        752ecd3d1b) takes frames 0 (AMSL) and 3 (above home) only; for any other frame it logs the critical
        "RTL: unsupported MAV_FRAME" (``complain``) and the point is not used."""
        server = self._mission_server
        out = []
        for item in server.rally if server is not None else []:
            if item.frame == MAV_FRAME_GLOBAL:
                alt_amsl = item.z
            elif item.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT:
                alt_amsl = item.z + self.home_alt_m
            else:
                if complain:
                    self._statustext("RTL: unsupported MAV_FRAME", SEV_CRITICAL)
                continue
            out.append(self.tangent_plane.geodetic_to_ned(item.x * 1e-7, item.y * 1e-7, alt_amsl))
        return out

    def _px4_rtl_estimate(self) -> None:
        """PX4's navigator works out its RTL destination every 2 s, armed or not (the RTL time estimate), so a
        rally point in an unsupported frame gives "RTL: unsupported MAV_FRAME" every 2.0 s of vehicle time, on the
        ground, disarmed, in flight (measured on the real SIH: 2.00-2.02 s apart, severity 2)."""
        if self.t_s >= self._next_rtl_estimate_s:
            self._next_rtl_estimate_s = self.t_s + PX4_RTL_ESTIMATE_PERIOD_S
            self._px4_safe_points_ned(complain=True)
