"""COMMAND_LONG / COMMAND_INT: the arguments normalised, the dispatch to each command's handler (the handlers of
arming, modes, missions, streams and the camera live with their concept) and the navigation and home commands:
NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_SET_HOME, DO_REPOSITION, DO_CHANGE_SPEED."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl.autopilot.mavlink_enums import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_DO_CHANGE_SPEED,
    CMD_DO_PAUSE_CONTINUE,
    CMD_DO_REPOSITION,
    CMD_DO_SET_HOME,
    CMD_DO_SET_MISSION_CURRENT,
    CMD_DO_SET_MODE,
    CMD_GET_MESSAGE_INTERVAL,
    CMD_IMAGE_START_CAPTURE,
    CMD_IMAGE_STOP_CAPTURE,
    CMD_MISSION_START,
    CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    CMD_REQUEST_MESSAGE,
    CMD_SET_MESSAGE_INTERVAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
)
from sitl.autopilot.state import AutopilotState
from sitl.link.statustext import SEV_CRITICAL

MAX_HOME_ALT_M = 100000.0  # |DO_SET_HOME altitude| accepted, m AMSL


@dataclass
class CommandArgs:
    """COMMAND_LONG / COMMAND_INT normalised: params 1..7 (x, y as degrees for COMMAND_INT)."""

    command: int
    p: tuple[float, float, float, float, float, float, float]
    frame: int | None = None  # COMMAND_INT only
    src_system: int = 0
    src_component: int = 0


def finite_or(v: Any, default: float = math.nan) -> float:
    """A command parameter as a finite float, else ``default`` (NaN means "unset" in COMMAND_LONG/INT)."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return default
    return x if math.isfinite(x) else default


class Commands(AutopilotState):
    """COMMAND_LONG / COMMAND_INT for `sitl.autopilot.core.Autopilot`: one handler per command, ACK as each flavour does."""

    def _on_command(self, msg: Any) -> None:
        if msg.get_type() == "COMMAND_INT":
            x = msg.x / 1e7 if msg.frame in (0, 3, 5, 6, 10, 11) else float(msg.x)
            y = msg.y / 1e7 if msg.frame in (0, 3, 5, 6, 10, 11) else float(msg.y)
            cmd = CommandArgs(
                msg.command,
                (msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z),
                msg.frame,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
            )
        else:
            cmd = CommandArgs(
                msg.command,
                (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7),
                None,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
            )
        handler = {
            CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            CMD_NAV_TAKEOFF: self._cmd_takeoff,
            CMD_NAV_LAND: self._cmd_land,
            CMD_NAV_RETURN_TO_LAUNCH: self._cmd_rtl,
            CMD_DO_SET_MODE: self._cmd_set_mode,
            CMD_MISSION_START: self._cmd_mission_start,
            CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            CMD_REQUEST_MESSAGE: self._cmd_request_message,
            CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities,
            CMD_DO_SET_HOME: self._cmd_set_home,
            CMD_DO_REPOSITION: self._cmd_reposition,
            CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
            CMD_DO_SET_MISSION_CURRENT: self._cmd_set_mission_current,
            CMD_DO_PAUSE_CONTINUE: self._cmd_pause_continue,
            CMD_IMAGE_START_CAPTURE: self._cmd_image_start_capture,
            CMD_IMAGE_STOP_CAPTURE: self._cmd_image_stop_capture,
        }.get(cmd.command)
        if handler is None:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            return
        handler(cmd)

    def _cmd_takeoff(self, cmd: CommandArgs) -> None:
        alt_amsl = finite_or(cmd.p[6])
        if self.px4:
            # Navigator (takeoff.cpp): param7 is AMSL, NaN = MIS_TAKEOFF_ALT above the current altitude; a target
            # below the vehicle is raised to where it is ("Already higher than takeoff altitude"): never down
            default = not math.isfinite(alt_amsl)
            cur_amsl = self.tangent_plane.ned_to_geodetic(self._estimate().pos_ned_m)[2]
            target_amsl = cur_amsl + self.p("MIS_TAKEOFF_ALT") if default else alt_amsl
            higher = target_amsl < cur_amsl
            self._takeoff_alt_m = max(target_amsl, cur_amsl) - self.home_alt_m
            # state first, then the ACK: whoever sees the ACK sees the new mode (in-process readers too)
            self._set_mode("AUTO.TAKEOFF")
            self._ack(cmd, MAV_RESULT_ACCEPTED)
            if default:  # recording: ACK 3.34 s, then this text 3.38 s
                self._statustext(f"Using default takeoff altitude: {self.p('MIS_TAKEOFF_ALT'):.1f} m")
            if higher:
                self._statustext("Already higher than takeoff altitude", SEV_CRITICAL)
            return
        # ArduCopter: GUIDED, armed, on the ground; param7 is the altitude above home
        if self.mode != "GUIDED" or not self.armed or not self.landed:
            self._ack(cmd, MAV_RESULT_FAILED)
            return
        alt_rel = finite_or(cmd.p[6], 0.0)
        if alt_rel <= 0:
            self._ack(cmd, MAV_RESULT_FAILED)
            return
        self._ack(cmd, MAV_RESULT_ACCEPTED)
        s = self._estimate()
        self._ext = None
        self._ap_guided_takeoff = True
        self._start_ref(s)
        self._goal = np.array([s.pos_ned_m[0], s.pos_ned_m[1], self.home_ned_m[2] - alt_rel])

    def _cmd_land(self, cmd: CommandArgs) -> None:
        self._set_mode("AUTO.LAND" if self.px4 else "LAND")
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    def _cmd_rtl(self, cmd: CommandArgs) -> None:
        self._set_mode("AUTO.RTL" if self.px4 else "RTL")
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    def _set_home_ned(self, ned: np.ndarray) -> None:
        self.home_ned_m = np.array(ned, dtype=float)
        self.home_ned_m[2] = min(0.0, self.home_ned_m[2])
        self.home_lat_deg, self.home_lon_deg, self.home_alt_m = self.tangent_plane.ned_to_geodetic(self.home_ned_m)
        if self._mission_server is not None and hasattr(self._mission_server, "set_home"):
            self._mission_server.set_home(self.home_lat_deg, self.home_lon_deg, self.home_alt_m)

    def _cmd_set_home(self, cmd: CommandArgs) -> None:
        if finite_or(cmd.p[0], 0.0) >= 0.5:
            self._set_home_ned(self._estimate().pos_ned_m.copy())
        else:
            lat, lon, alt = finite_or(cmd.p[4]), finite_or(cmd.p[5]), finite_or(cmd.p[6])
            # ArduPilot AP_AHRS::set_home refuses what Location::check_latlng refuses; an altitude beyond
            # +-MAX_HOME_ALT_M would overflow the int32 millimetres of HOME_POSITION / CAMERA_IMAGE_CAPTURED
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and abs(alt) <= MAX_HOME_ALT_M):
                self._ack(cmd, MAV_RESULT_DENIED)
                return
            self._set_home_ned(self.tangent_plane.geodetic_to_ned(lat, lon, alt))
        self._ack(cmd, MAV_RESULT_ACCEPTED)
        self.send(self._msg_home_position())

    def _cmd_reposition(self, cmd: CommandArgs) -> None:
        """DO_REPOSITION (MAVSDK goto_location): fly to lat/lon/alt and hold there (PX4: AUTO.LOITER).

        PX4 (Commander.cpp, Navigator): param2 must be exactly MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (1) to switch to
        Hold, else UNSUPPORTED, though an armed vehicle already in Hold still takes the new target; disarmed, the
        switch to Hold is accepted and the target dropped (also when armed on the ground)."""
        flags = int(finite_or(cmd.p[1], 0.0))  # MAV_DO_REPOSITION_FLAGS (NaN: none)
        if self.px4:
            if flags != 1:
                if self.armed and not self.landed and self.mode == "AUTO.LOITER":
                    self._reposition_to(cmd)
                self._ack(cmd, MAV_RESULT_UNSUPPORTED)
                return
            if not self.armed or self.landed:  # Commander switches to Hold; the Navigator has nothing to fly
                self._set_mode("AUTO.LOITER")
                self._ack(cmd, MAV_RESULT_ACCEPTED)
                return
        elif self.mode != "GUIDED" and not flags & 1:
            self._ack(cmd, MAV_RESULT_DENIED)  # ArduCopter: outside GUIDED only with the change-mode flag
            return
        if not self.armed or self.landed:
            self._ack(cmd, MAV_RESULT_DENIED)
            return
        self._set_mode("AUTO.LOITER" if self.px4 else "GUIDED")
        self._reposition_to(cmd)
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    def _reposition_to(self, cmd: CommandArgs) -> None:
        """The hold target of a DO_REPOSITION: its lat/lon/alt, NaN fields keeping the current ones."""
        s = self._estimate()
        lat, lon, alt = finite_or(cmd.p[4]), finite_or(cmd.p[5]), finite_or(cmd.p[6])
        cur_lat, cur_lon, cur_alt = self.tangent_plane.ned_to_geodetic(s.pos_ned_m)
        lat = lat if math.isfinite(lat) else cur_lat
        lon = lon if math.isfinite(lon) else cur_lon
        if not math.isfinite(alt):
            alt = cur_alt
        elif cmd.frame in (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT):
            alt = alt + self.home_alt_m
        self._start_ref(s)
        self._goal = self.tangent_plane.geodetic_to_ned(lat, lon, alt)
        self._ext = None

    def _cmd_change_speed(self, cmd: CommandArgs) -> None:
        speed = finite_or(cmd.p[1])
        if math.isfinite(speed) and speed > 0:
            self.xy_speed_override_m_s = speed
        elif math.isfinite(speed) and speed == -2:
            self.xy_speed_override_m_s = None
        self._ack(cmd, MAV_RESULT_ACCEPTED)
