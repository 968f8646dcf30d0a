"""The autopilot's own position reference for its auto modes (hold, takeoff, land, return): a goal approached with
the flavour's speed and acceleration limits (MPC_* / WPNAV_*), a crude PX4 / ArduCopter position smoother; the
physics and the position controller are the simulator's."""

from __future__ import annotations

import math

import numpy as np

from sitl.autopilot.state import AutopilotState
from sitl.vehicle.dynamics import euler_from_quat
from sitl.vehicle.simulator import Setpoint


class PositionReference(AutopilotState):
    """``_goal``, ``_ref_pos``, ``_ref_vel``, ``_yaw_hold`` of `sitl.autopilot.core.Autopilot`: the setpoint of its auto
    modes."""

    def _xy_cruise_m_s(self) -> float:
        if self.xy_speed_override_m_s is not None:
            return self.xy_speed_override_m_s
        return self.p("MPC_XY_CRUISE") if self.px4 else self.p("WPNAV_SPEED") / 100.0

    def _v_up_m_s(self) -> float:
        return self.p("MPC_Z_V_AUTO_UP") if self.px4 else self.p("WPNAV_SPEED_UP") / 100.0

    def _v_dn_m_s(self) -> float:
        return self.p("MPC_Z_V_AUTO_DN") if self.px4 else self.p("WPNAV_SPEED_DN") / 100.0

    def _land_speed_m_s(self) -> float:
        return self.p("MPC_LAND_SPEED") if self.px4 else self.p("LAND_SPEED") / 100.0

    def _acc_m_s2(self) -> float:
        return self.p("MPC_ACC_HOR") if self.px4 else self.p("WPNAV_ACCEL") / 100.0

    def _start_ref(self, s) -> None:
        self._ref_pos = np.array(s.pos_ned_m, dtype=float)
        self._ref_vel = np.array(s.vel_ned_m_s, dtype=float)
        _, _, self._yaw_hold = euler_from_quat(s.quat_wxyz)

    def _hold_here(self) -> None:
        """Hold (PX4 AUTO.LOITER / ArduCopter LOITER): brake to a stop, then hold that point."""
        s = self._estimate()
        self._start_ref(s)
        v = np.array(s.vel_ned_m_s, dtype=float)
        speed = float(np.linalg.norm(v))
        self._goal = np.array(s.pos_ned_m, dtype=float) + v * speed / (2.0 * max(0.5, self._acc_m_s2()))

    def _ref_step(self, dt: float, v_xy: float, v_up: float, v_dn: float) -> Setpoint:
        """Move the reference toward ``_goal`` with speed and acceleration limits (a crude PX4/AC position
        smoother); returns the setpoint (pos + feed-forward vel)."""
        a = self._acc_m_s2()
        # horizontal
        d = self._goal[:2] - self._ref_pos[:2]
        dist = float(np.hypot(d[0], d[1]))
        v_des = d / dist * min(v_xy, math.sqrt(2.0 * a * dist)) if dist > 1e-4 else np.zeros(2)
        dv = v_des - self._ref_vel[:2]
        n = float(np.hypot(dv[0], dv[1]))
        if n > a * dt:
            dv *= a * dt / n
        self._ref_vel[:2] += dv
        # vertical (NED: up is negative)
        dz = float(self._goal[2] - self._ref_pos[2])
        vmax = v_dn if dz > 0 else v_up
        vz_des = math.copysign(min(vmax, math.sqrt(2.0 * a * abs(dz))), dz) if abs(dz) > 1e-4 else 0.0
        dvz = max(-a * dt, min(a * dt, vz_des - self._ref_vel[2]))
        self._ref_vel[2] += dvz
        self._ref_pos += self._ref_vel * dt
        if dist < 0.02 and abs(dz) < 0.02 and float(np.linalg.norm(self._ref_vel)) < 0.1:
            self._ref_pos = self._goal.copy()
            self._ref_vel[:] = 0.0
        return Setpoint(pos_ned_m=self._ref_pos.copy(), vel_ned_m_s=self._ref_vel.copy(), yaw_rad=self._yaw_hold)

    def _cruise_step(self, dt_s: float) -> Setpoint:
        """Reference step at the cruise / auto climb / auto descent speeds."""
        return self._ref_step(dt_s, self._xy_cruise_m_s(), self._v_up_m_s(), self._v_dn_m_s())

    def _ref_reached(self, tol_m: float = 0.3) -> bool:
        s = self._estimate()
        return float(np.linalg.norm(self._goal - s.pos_ned_m)) < tol_m and float(np.linalg.norm(s.vel_ned_m_s)) < 0.5
