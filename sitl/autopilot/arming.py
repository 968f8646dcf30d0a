"""Arming and the ground: COMPONENT_ARM_DISARM as PX4's Commander and ArduCopter answer it, the arming checks the
SITL models, arming and disarming, the land detector (takeoff / landing detected) and auto-disarm (COM_DISARM_LAND,
COM_DISARM_PRFLT, DISARM_DELAY)."""

from __future__ import annotations

import math
from collections.abc import Callable

from sitl.autopilot.commands import CommandArgs, finite_or
from sitl.autopilot.flight_modes import BEHAVIOUR
from sitl.autopilot.mavlink_enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
)
from sitl.autopilot.state import AutopilotState
from sitl.link.statustext import SEV_CRITICAL

#: vehicle time (s) from which the PX4 flavour's estimate is ready and it arms. Real PX4 SIH (v1.16, fresh boots,
#: arming asked every 0.5 s): TEMPORARILY_REJECTED up to 3.29 s, accepted from 3.80 s at speed-up 5 (4.04-4.15 s at
#: speed-up 1); its home came at 2.2 s, its global position at 2.7 s
PX4_ESTIMATE_READY_S = 3.8
#: what PX4's Commander::arm says when the health and arming checks refuse (``canArm`` false: here
#: modeCheck.cpp's "No valid global position estimate", check_modes_global_pos, until EKF2 has a global position)
PX4_ARMING_DENIED = "Arming denied: Resolve system health failures first"


class Arming(AutopilotState):
    """Arm state of `sitl.autopilot.core.Autopilot` (the simulator's ``armed``, ``landed``, the times on the ground)."""

    def _cmd_arm_disarm(self, cmd: CommandArgs) -> None:
        """PX4 (Commander.cpp): param1 rounded; anything but 0/1 gets a critical text and no ACK at all; a refused arm
        or a disarm in the air (without 21196) is TEMPORARILY_REJECTED, and 21196 does not skip the arming checks
        of a MAVLink command. ArduCopter: exactly 0/1 else UNSUPPORTED, refusals FAILED, 21196 forces both."""
        p1 = finite_or(cmd.p[0])
        if self.px4 and math.isfinite(p1):
            p1 = float(math.floor(p1 + 0.5))
        if p1 not in (0.0, 1.0):
            if self.px4:
                self._statustext(f"Unsupported ARM_DISARM param: {finite_or(cmd.p[0]):.3f}", SEV_CRITICAL)
                return  # PX4 leaves the result UNSUPPORTED, which it does not acknowledge
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            return
        want_arm = p1 == 1.0
        force = abs(finite_or(cmd.p[1], 0.0) - 21196.0) < 0.5
        if want_arm:
            if self.armed:
                self._ack(cmd, MAV_RESULT_ACCEPTED)
                return
            reason = self._arming_refusal()
            if reason is not None and (self.px4 or not force):
                self._statustext(reason, SEV_CRITICAL)
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED if self.px4 else MAV_RESULT_FAILED)
                return
            self._arm()
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            if not self.armed:
                self._ack(cmd, MAV_RESULT_ACCEPTED)
                return
            if not self.landed and not force:
                if self.px4:
                    self._statustext("Disarming denied: not landed", SEV_CRITICAL)
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED if self.px4 else MAV_RESULT_FAILED)
                return
            # state first, then the ACK (whoever sees the ACK sees the vehicle disarmed), then the text
            self._disarm(
                "Disarmed by external command" if self.px4 else "Disarming motors",
                before_text=lambda: self._ack(cmd, MAV_RESULT_ACCEPTED),
            )

    @property
    def px4_armable(self) -> bool:
        """The PX4 flavour's estimate is ready (``cfg.px4_estimate_ready_s``): it arms, and SYS_STATUS says its pre-arm
        checks pass (MAVSDK's ``health().is_armable``)."""
        return self.t_s >= self.cfg.px4_estimate_ready_s

    def _arming_refusal(self) -> str | None:
        if self.px4 and not self.px4_armable:
            # Commander::arm: ``_health_and_arming_checks.canArm`` false until the estimator's position is valid;
            # mavlink_log_critical("Arming denied: Resolve system health failures first\t") and TRANSITION_DENIED,
            # which the command answers MAV_RESULT_TEMPORARILY_REJECTED
            return PX4_ARMING_DENIED
        if not self.origin_set:
            # ArduCopter until its EKF origin: in every mode (real: with "Accels inconsistent" and others early on)
            return "Arm: AHRS: waiting for home"
        if not self.ekf_ready and self.mode in ("GUIDED", "LOITER", "AUTO", "RTL"):
            # ArduCopter recording (GUIDED), until "EKF3 IMU0 is using GPS"; only modes that need a position
            return "Arm: Need Position Estimate"
        if not self.px4 and self.mode == "AUTO":
            return "Arm: Mode not armable"
        return None

    def _arm(self, text: str | None = None) -> None:
        self.sim.arm()
        self._armed_at_s = self.t_s
        self._took_off_since_arm = False
        self._on_ground_since_s = self.t_s
        self._statustext(text or ("Armed by external command" if self.px4 else "Arming motors"))
        self._event("armed")
        # ArduCopter re-sends HOME_POSITION on arming (recording 43.16 s): home = the arming position
        s = self._estimate()
        self._set_home_ned(s.pos_ned_m.copy())
        if not self.px4:
            self.send(self._msg_gps_global_origin())
            self.send(self._msg_home_position())
        if BEHAVIOUR[self.mode] == "takeoff":
            # PX4: a NAV_TAKEOFF accepted while disarmed flies once armed (real SIH: takeoff, then arm, "Takeoff
            # detected"); not a hold where it stands, which would end the takeoff at once
            self._set_mode(self.mode)
        else:
            self._hold_here()

    def _disarm(self, text: str, before_text: Callable[[], None] | None = None) -> None:
        self.sim.disarm()
        if before_text is not None:
            before_text()
        self._statustext(text)
        self._event("disarmed")
        self._setpoint = None
        self._ap_guided_takeoff = False
        if self._failsafe_left_mode is not None:  # PX4: disarmed, the failsafe ends: the user's mode is shown again
            self._set_mode(self._failsafe_left_mode)
            self._failsafe_left_mode = None

    def _update_landed(self) -> None:
        s = self.sim.state
        now = self.t_s
        on_ground = bool(self.sim.on_ground)
        if on_ground:
            if self._on_ground_since_s is None:
                self._on_ground_since_s = now
        else:
            self._on_ground_since_s = None
        if self.landed:
            if self.armed and not on_ground and -(float(s.pos_ned_m[2]) - self.home_ned_m[2]) > 0.3:
                self.landed = False
                self._took_off_since_arm = True
                self._event("takeoff detected")
                if self.px4:
                    self._statustext("Takeoff detected")
        else:
            descending_or_idle = BEHAVIOUR[self.mode] in ("land", "rtl", "mission", "external", "hold")
            on_ground_s = self._on_ground_since_s  # set above while on the ground
            if on_ground and on_ground_s is not None and now - on_ground_s >= 0.3 and descending_or_idle:
                self.landed = True
                self._event("landing detected")
                if self.px4:
                    self._statustext("Landing detected")
                else:
                    self._statustext(f"SIM Hit ground at {abs(float(s.vel_ned_m_s[2])):.6f} m/s")

    def _check_auto_disarm(self) -> None:
        if not self.armed or not self.landed or self._on_ground_since_s is None:
            return
        now = self.t_s
        since = now - max(self._on_ground_since_s, self._armed_at_s)
        if self.px4:
            limit = self.p("COM_DISARM_LAND") if self._took_off_since_arm else self.p("COM_DISARM_PRFLT")
            if limit > 0 and since >= limit:
                self._disarm("Disarmed by landing" if self._took_off_since_arm else "Disarmed: no takeoff")
        else:
            landing = BEHAVIOUR[self.mode] in ("land", "rtl") or self._mission_land
            limit = 2.0 if (landing and self._took_off_since_arm) else self.p("DISARM_DELAY")
            if limit > 0 and since >= limit:
                self._disarm("Disarming motors")
