"""Flight modes of both flavours: PX4's custom_mode main/sub numbers (px4_custom_mode.h) and ArduCopter's mode
numbers (ArduCopter/mode.h), what each mode does, the mode fields of HEARTBEAT / EXTENDED_SYS_STATE, and mode
changes (DO_SET_MODE, SET_MODE, Commander's / ArduCopter's refusals, each mode's entry)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mavshared.flight_modes import AP_MODES as AP_CUSTOM_MODES
from mavshared.flight_modes import PX4_MODES as PX4_CUSTOM_MODES
from sitl.autopilot.commands import CommandArgs, finite_or
from sitl.autopilot.mavlink_enums import (
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_LANDED_STATE_TAKEOFF,
    MAV_MODE_FLAG_AUTO_ENABLED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_BOOT,
    MAV_STATE_STANDBY,
)
from sitl.autopilot.state import AutopilotState
from sitl.link.statustext import SEV_CRITICAL, SEV_WARNING

#: the PX4 modes this vehicle flies (custom_mode numbers: mavshared/flight_modes.py); another is refused
PX4_MODES: dict[str, tuple[int, int]] = {
    name: PX4_CUSTOM_MODES[name]
    for name in ("MANUAL", "POSCTL", "AUTO.TAKEOFF", "AUTO.LOITER", "AUTO.MISSION", "AUTO.RTL", "AUTO.LAND", "OFFBOARD")
}
PX4_BY_MAIN_SUB = {v: k for k, v in PX4_MODES.items()}
# base_mode flags per mode as PX4 reports them (recording: 29 disarmed AUTO, 157 armed AUTO, 145 armed OFFBOARD)
_PX4_BASE_FLAGS = {
    "MANUAL": MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED,
    "POSCTL": MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED,
    "OFFBOARD": MAV_MODE_FLAG_STABILIZE_ENABLED,
}
_PX4_AUTO_FLAGS = MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED

#: the ArduCopter modes this vehicle flies (numbers: mavshared/flight_modes.py); another is refused
AP_MODES: dict[str, int] = {
    name: AP_CUSTOM_MODES[name] for name in ("STABILIZE", "AUTO", "GUIDED", "LOITER", "RTL", "LAND")
}
AP_BY_NUMBER = {v: k for k, v in AP_MODES.items()}

# What each mode does (one behaviour per concept; both flavours share them).
BEHAVIOUR = {
    "MANUAL": "hold",
    "POSCTL": "hold",
    "AUTO.LOITER": "hold",
    "LOITER": "hold",
    "STABILIZE": "hold",
    "AUTO.TAKEOFF": "takeoff",
    "AUTO.MISSION": "mission",
    "AUTO": "mission",
    "AUTO.RTL": "rtl",
    "RTL": "rtl",
    "AUTO.LAND": "land",
    "LAND": "land",
    "OFFBOARD": "external",
    "GUIDED": "external",
}


class FlightModes(AutopilotState):
    """The mode machine of `sitl.autopilot.core.Autopilot`: ``mode`` (a name of PX4_MODES or AP_MODES) and its changes."""

    def custom_mode(self) -> int:
        if self.px4:
            main, sub = PX4_MODES[self.mode]
            return (main << 16) | (sub << 24)
        return AP_MODES[self.mode]

    def base_mode(self) -> int:
        if self.px4:
            flags = _PX4_BASE_FLAGS.get(self.mode, _PX4_AUTO_FLAGS)
        else:  # ArduCopter recording: 81 STABILIZE, 89 GUIDED/AUTO/LAND disarmed, 217 armed
            flags = MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
            if self.mode != "STABILIZE":
                flags |= MAV_MODE_FLAG_GUIDED_ENABLED
        flags |= MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            flags |= MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def system_status(self) -> int:
        if self.px4:  # PX4: ACTIVE whenever armed (recording 3.34 s)
            return MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY
        if self.booting:
            return MAV_STATE_BOOT
        return MAV_STATE_ACTIVE if (self.armed and not self.landed) else MAV_STATE_STANDBY  # ArduCopter: flying

    def landed_state(self) -> int:
        if self.landed:
            return MAV_LANDED_STATE_ON_GROUND
        beh = BEHAVIOUR[self.mode]
        if beh == "takeoff" or (self._ap_guided_takeoff and beh == "external"):
            return MAV_LANDED_STATE_TAKEOFF
        if beh == "land" or (beh == "rtl" and self._rtl_phase == "land") or (beh == "mission" and self._mission_land):
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    def _cmd_set_mode(self, cmd: CommandArgs) -> None:
        if self.px4:
            base = int(finite_or(cmd.p[0], 0.0))
            if not base & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED)
                return
            main, sub = int(finite_or(cmd.p[1], 0.0)), int(finite_or(cmd.p[2], 0.0))
            if main != 4:
                sub = 0
            elif sub == 0:  # Commander.cpp: an AUTO main mode without a sub mode is Mission
                sub = PX4_MODES["AUTO.MISSION"][1]
            name = PX4_BY_MAIN_SUB.get((main, sub))
            if name is None and main == 4:
                self._statustext("Unsupported auto mode", SEV_CRITICAL)
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                return
        else:
            name = AP_BY_NUMBER.get(int(finite_or(cmd.p[1], -1.0)))
        if name is None:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            return
        self._ack(cmd, self.request_mode(name))

    def _on_set_mode_msg(self, msg: Any) -> None:
        """Legacy SET_MODE message (no ACK on the wire besides the HEARTBEAT)."""
        if self.px4:
            cm = int(msg.custom_mode)
            name = PX4_BY_MAIN_SUB.get(((cm >> 16) & 0xFF, (cm >> 24) & 0xFF if (cm >> 16) & 0xFF == 4 else 0))
        else:
            name = AP_BY_NUMBER.get(int(msg.custom_mode))
        if name is not None:
            self.request_mode(name)

    def request_mode(self, name: str) -> int:
        """Mode change as commanded by a GCS; returns the MAV_RESULT."""
        self._failsafe_left_mode = None  # the user's own choice now
        if name == self.mode:
            return MAV_RESULT_ACCEPTED
        if name == "OFFBOARD" and not self._offboard_signal_ok():
            # PX4 commander: "Switching to <mode> is currently not available" + TEMPORARILY_REJECTED
            self._statustext("Switching to Offboard is currently not available", SEV_CRITICAL)
            return MAV_RESULT_TEMPORARILY_REJECTED
        if name == "AUTO.MISSION" and not self._mission_has_nav_items():
            self._statustext("Switching to Mission is currently not available", SEV_CRITICAL)
            return MAV_RESULT_TEMPORARILY_REJECTED
        if name == "AUTO" and not self._mission_has_nav_items():
            self._statustext("Mode change to AUTO failed: no mission", SEV_WARNING)
            return MAV_RESULT_FAILED
        if name == "AUTO.TAKEOFF":  # as a NAV_TAKEOFF without an altitude: MIS_TAKEOFF_ALT above where it is
            cur_amsl = self.tangent_plane.ned_to_geodetic(self._estimate().pos_ned_m)[2]
            self._takeoff_alt_m = cur_amsl - self.home_alt_m + self.p("MIS_TAKEOFF_ALT")
        self._set_mode(name)
        return MAV_RESULT_ACCEPTED

    def _set_mode(self, name: str) -> None:
        if name == self.mode and BEHAVIOUR[name] != "takeoff":
            return
        self._descend_no_rc = False
        old = self.mode
        self.mode = name
        self._event(f"mode {old} -> {name}")
        beh = BEHAVIOUR[name]
        s = self._estimate()
        if beh != "mission":
            self._mission_land = False
        if beh == "hold":
            self._hold_here()
        elif beh == "takeoff":
            self._start_ref(s)
            self._goal = np.array([s.pos_ned_m[0], s.pos_ned_m[1], self.home_ned_m[2] - self._takeoff_alt_m])
        elif beh == "land":
            if self.px4:
                self._statustext("Landing at current position")
            self._start_ref(s)
            self._goal = np.array([s.pos_ned_m[0], s.pos_ned_m[1], 1.0])
        elif beh == "rtl":
            self._rtl_phase = "climb"
            self._start_ref(s)
            # ArduCopter climbs at its stopping point (ModeRTL's path starts from get_stopping_point(): after a
            # fence breach at 3 m/s it climbed outside and came back in 6.5 s later, bench/fence_breach.py)
            xy = np.array(s.pos_ned_m[:2], dtype=float)
            if not self.px4:
                v = np.array(s.vel_ned_m_s[:2], dtype=float)
                xy = xy + v * float(np.linalg.norm(v)) / (2.0 * max(0.5, self._acc_m_s2()))
            self._goal = np.array([xy[0], xy[1], self._rtl_climb_z_ned(s.pos_ned_m)])
            if self.px4:
                self._statustext(f"RTL: climb to {self.home_ned_m[2] - self._goal[2]:.0f} m above home")
        elif beh == "mission":
            self._enter_mission()
        elif beh == "external":
            self._ap_guided_takeoff = False
            if not self.px4:
                self._hold_here()  # GUIDED with no target yet: hold
