"""Telemetry: the streams each flavour sends by default, their rates (SET_MESSAGE_INTERVAL, ArduPilot's old
REQUEST_DATA_STREAM groups, REQUEST_MESSAGE) and every message the vehicle sends, as the recordings show them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl.autopilot.commands import CommandArgs, finite_or
from sitl.autopilot.flight_modes import BEHAVIOUR
from sitl.autopilot.mavlink_enums import (
    IGNORE_ACC,
    IGNORE_POS,
    IGNORE_VEL,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_FRAME_LOCAL_NED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SYS_STATUS_PREARM_CHECK,
    MAV_TYPE_QUADROTOR,
)
from sitl.link.estimate_reports import EstimateReports
from sitl.link.stream_rates import (
    _AP_STREAM_GROUPS,
    AP_SENSORS_NOT_READY,
    AP_SENSORS_READY,
    MSG_NAMES,
    PX4_AUTOPILOT_VERSION,
    PX4_ONLY_MESSAGES,
    PX4_SENSORS,
)
from sitl.vehicle.dynamics import euler_from_quat


@dataclass
class Stream:
    interval_s: float
    next_due_s: float = 0.0


class Telemetry(EstimateReports):
    """The streams of `sitl.autopilot.core.Autopilot` (``streams``: name -> interval, next due time) and its messages:
    ``_msg_<name>()`` builds message <NAME> (None: nothing to send now)."""

    def _set_stream(self, name: str, rate_hz: float | None) -> None:
        if rate_hz is None or rate_hz <= 0:
            self.streams.pop(name, None)
            return
        self.streams[name] = Stream(interval_s=1.0 / rate_hz, next_due_s=self.t_s)

    def _on_request_data_stream(self, msg: Any) -> None:
        """Old ArduPilot/MAVProxy stream request: groups of messages at req_message_rate Hz."""
        sid = int(msg.req_stream_id)
        groups = list(_AP_STREAM_GROUPS) if sid == 0 else [sid]
        for g in groups:
            for name in _AP_STREAM_GROUPS.get(g, []):
                self._set_stream(name, float(msg.req_message_rate) if msg.start_stop else None)

    def send_telemetry(self) -> None:
        """Send every stream that is due at the current simulated time (at most once per call)."""
        t = self.t_s
        for name, st in list(self.streams.items()):
            if t + 1e-9 >= st.next_due_s:
                st.next_due_s = max(st.next_due_s + st.interval_s, t)
                self._send_message_by_name(name)

    def _send_message_by_name(self, name: str) -> bool:
        builder = getattr(self, "_msg_" + name.lower(), None)
        if builder is None:
            return False
        if name in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN") and not self.origin_set:
            return True  # ArduPilot: a request is ACCEPTED, but send_home_position() has no home to send yet
        msg = builder()
        if msg is not None:
            self.send(msg)
        return True

    def _msg_heartbeat(self):
        autopilot = MAV_AUTOPILOT_PX4 if self.px4 else MAV_AUTOPILOT_ARDUPILOTMEGA
        return self.mav.heartbeat_encode(
            MAV_TYPE_QUADROTOR, autopilot, self.base_mode(), self.custom_mode(), self.system_status()
        )

    def _msg_sys_status(self):
        if self.px4:
            present, enabled, health = PX4_SENSORS
            if not self.px4_armable:  # Commander: the pre-arm bit's health is pre_flight_checks_pass
                health &= ~MAV_SYS_STATUS_PREARM_CHECK
            volt, cur = 16200, -100
        else:
            present, enabled, health = AP_SENSORS_READY if self.ekf_ready else AP_SENSORS_NOT_READY
            volt, cur = 12600, 0
        return self.mav.sys_status_encode(
            present, enabled, health, 100 if self.px4 else 0, volt, cur, 100, 0, 0, 0, 0, 0, 0
        )

    def _msg_extended_sys_state(self):
        return self.mav.extended_sys_state_encode(0, self.landed_state())

    def _msg_attitude(self):
        s = self._estimate()
        r, p, y = euler_from_quat(s.quat_wxyz)
        w = s.omega_frd_rad_s
        return self.mav.attitude_encode(self.time_boot_ms, r, p, y, float(w[0]), float(w[1]), float(w[2]))

    def _msg_attitude_quaternion(self):
        s = self._estimate()
        q = [float(c) for c in s.quat_wxyz]
        w = s.omega_frd_rad_s
        return self.mav.attitude_quaternion_encode(
            self.time_boot_ms, q[0], q[1], q[2], q[3], float(w[0]), float(w[1]), float(w[2]), [0.0] * 4
        )

    def _msg_local_position_ned(self):
        if not self.ekf_ready:
            return None  # ArduCopter has no local position before the EKF origin is set
        s = self._estimate()
        p, v = s.pos_ned_m, s.vel_ned_m_s
        return self.mav.local_position_ned_encode(
            self.time_boot_ms, float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]), float(v[2])
        )

    def _msg_global_position_int(self):
        s = self._estimate()
        if not self.ekf_ready:  # ArduCopter recording: zeros until the EKF has a position
            return self.mav.global_position_int_encode(self.time_boot_ms, 0, 0, 0, 0, 0, 0, 0, 0)
        p, v = s.pos_ned_m, s.vel_ned_m_s
        lat, lon, alt = self.tangent_plane.ned_to_geodetic(p)
        _, _, yaw = euler_from_quat(s.quat_wxyz)
        hdg = int(round(math.degrees(yaw) % 360.0 * 100)) % 36000
        rel_mm = int(round((-(float(p[2]) - self.home_ned_m[2])) * 1000))
        return self.mav.global_position_int_encode(
            self.time_boot_ms,
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round(alt * 1000)),
            rel_mm,
            int(round(v[0] * 100)),
            int(round(v[1] * 100)),
            int(round(v[2] * 100)),
            hdg,
        )

    def _msg_vfr_hud(self):
        s = self._estimate()
        v = s.vel_ned_m_s
        gs = math.hypot(float(v[0]), float(v[1]))
        _, _, yaw = euler_from_quat(s.quat_wxyz)
        _, _, alt = self.tangent_plane.ned_to_geodetic(s.pos_ned_m)
        thrust = float(np.sum(self.sim.last_thrusts_n)) / max(1e-6, 4 * self.sim.params.max_thrust_per_rotor_n)
        return self.mav.vfr_hud_encode(
            gs, gs, int(math.degrees(yaw) % 360.0), int(round(100 * thrust)), float(alt), float(-v[2])
        )

    def _msg_altitude(self):
        """ALTITUDE (MAVSDK telemetry.altitude); no terrain model: flat ground at the home altitude."""
        s = self._estimate()
        d = float(s.pos_ned_m[2])
        amsl = self.cfg.home_alt_m - d
        rel = -(d - self.home_ned_m[2])
        return self.mav.altitude_encode(self.time_usec, amsl, amsl, -d, rel, -d, max(0.0, -d))

    def _msg_home_position(self):
        h = self.home_ned_m
        return self.mav.home_position_encode(
            int(round(self.home_lat_deg * 1e7)),
            int(round(self.home_lon_deg * 1e7)),
            int(round(self.home_alt_m * 1000)),
            float(h[0]),
            float(h[1]),
            float(h[2]),
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            self.time_usec,
        )

    def _msg_gps_global_origin(self):
        return self.mav.gps_global_origin_encode(
            int(round(self.cfg.home_lat_deg * 1e7)),
            int(round(self.cfg.home_lon_deg * 1e7)),
            int(round(self.cfg.home_alt_m * 1000)),
            self.time_usec,
        )

    def _msg_system_time(self):
        return self.mav.system_time_encode(int((self._unix_epoch_offset_s + self.t_s) * 1e6), self.time_boot_ms)

    def _msg_battery_status(self):
        return self.mav.battery_status_encode(
            0, 1, 1, 32767, [16200 if self.px4 else 12600] + [65535] * 9, -100, 0, -1, 100, 0, 1
        )

    def _msg_attitude_target(self):
        at = self.sim.last_attitude_target
        q = [float(c) for c in at.quat_wxyz]
        w = at.body_rate_frd_rad_s
        return self.mav.attitude_target_encode(
            self.time_boot_ms, 0, q, float(w[0]), float(w[1]), float(w[2]), float(at.thrust_normalized)
        )

    def _msg_position_target_local_ned(self):
        sp = self._setpoint
        nan = math.nan
        pos = vel = acc = None
        yaw, yaw_rate = nan, nan
        mask = 0
        if sp is not None:
            pos, vel, acc = sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2
            yaw = nan if sp.yaw_rad is None else sp.yaw_rad
            yaw_rate = nan if sp.yaw_rate_rad_s is None else sp.yaw_rate_rad_s
        vals = []
        for vec, bits in ((pos, IGNORE_POS), (vel, IGNORE_VEL), (acc, IGNORE_ACC)):
            for i in range(3):
                x = nan if vec is None else float(vec[i])
                if math.isnan(x):
                    mask |= bits[i]
                vals.append(x)
        if math.isnan(yaw):
            mask |= IGNORE_YAW
        if math.isnan(yaw_rate):
            mask |= IGNORE_YAW_RATE
        return self.mav.position_target_local_ned_encode(
            self.time_boot_ms, MAV_FRAME_LOCAL_NED, mask, *vals, yaw, yaw_rate
        )

    def _msg_mission_current(self):
        items = self.mission_items
        if not items:
            return self.mav.mission_current_encode(0, 65535 if self.px4 else 0, 1, 0 if not self.px4 else 2)
        ex = self._executor
        src = ex if ex is not None else self._mission_server
        seq = int(getattr(src, "current_seq", 0))
        in_mission = BEHAVIOUR[self.mode] == "mission"
        total = len(items) if self.px4 else len(items) - 1
        if ex is not None and getattr(ex, "finished", False):
            state = 5
        elif in_mission and self.armed:
            state = 3
        elif self._mission_started:
            state = 4
        else:
            state = 2
        return self.mav.mission_current_encode(seq, total, state, 1 if in_mission else (2 if self.px4 else 0))

    def _msg_nav_controller_output(self):
        s = self._estimate()
        d = self._goal - s.pos_ned_m
        bearing = int(math.degrees(math.atan2(d[1], d[0]))) % 360
        return self.mav.nav_controller_output_encode(
            0.0, 0.0, bearing, bearing, int(min(65535, np.hypot(d[0], d[1]))), float(-d[2]), 0.0, 0.0
        )

    def _msg_autopilot_version(self):
        if self.px4:
            return self.mav.autopilot_version_encode(**PX4_AUTOPILOT_VERSION)
        # Not in the ArduPilot recording: MISSION_FLOAT|PARAM_FLOAT|MISSION_INT|COMMAND_INT|SET_ATTITUDE_TARGET|
        # SET_POSITION_TARGET_LOCAL_NED|SET_POSITION_TARGET_GLOBAL_INT|FLIGHT_TERMINATION|MAVLINK2|FENCE|RALLY
        caps = 1 | 2 | 4 | 8 | 64 | 128 | 256 | 2048 | 8192 | 16384 | 32768
        return self.mav.autopilot_version_encode(caps, 0x04070000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)

    def _cmd_set_message_interval(self, cmd: CommandArgs) -> None:
        msg_id = int(finite_or(cmd.p[0], -1.0))
        interval_us = finite_or(cmd.p[1], 0.0)
        name = MSG_NAMES.get(msg_id)
        if name is None or not hasattr(self, "_msg_" + name.lower()):
            self._ack(cmd, MAV_RESULT_UNSUPPORTED if self.px4 else MAV_RESULT_FAILED)
            return
        if not self.px4 and name in PX4_ONLY_MESSAGES:
            self._ack(cmd, MAV_RESULT_DENIED)  # real ArduCopter: DENIED for ODOMETRY and ESTIMATOR_STATUS
            return
        if name == "HEARTBEAT":
            # PX4 MavlinkReceiver::set_message_interval refuses HEARTBEAT (PX4_ERROR): one unsigned command must not
            # silence the vehicle (a GCS would declare it lost); the ArduPilot flavour refuses it the same way
            self._ack(cmd, MAV_RESULT_FAILED)
            return
        if interval_us < 0:  # -1: disable
            self._set_stream(name, None)
        elif interval_us == 0:  # 0: default rate
            self._set_stream(name, self._default_rates_hz.get(name))
        else:
            self._set_stream(name, 1e6 / interval_us)
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    def _cmd_get_message_interval(self, cmd: CommandArgs) -> None:
        msg_id = int(finite_or(cmd.p[0], -1.0))
        name = MSG_NAMES.get(msg_id)
        st = self.streams.get(name) if name else None
        self._ack(cmd, MAV_RESULT_ACCEPTED if name else MAV_RESULT_UNSUPPORTED)
        if name:
            self.send(self.mav.message_interval_encode(msg_id, int(st.interval_s * 1e6) if st else -1))

    def _cmd_request_message(self, cmd: CommandArgs) -> None:
        msg_id = int(finite_or(cmd.p[0], -1.0))
        name = MSG_NAMES.get(msg_id)
        if name is None or not hasattr(self, "_msg_" + name.lower()):
            self._ack(cmd, MAV_RESULT_UNSUPPORTED if self.px4 else MAV_RESULT_FAILED)
            return
        # recording: the requested message goes out before the ACK
        self._send_message_by_name(name)
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    def _cmd_request_capabilities(self, cmd: CommandArgs) -> None:
        self._ack(cmd, MAV_RESULT_ACCEPTED)
        self.send(self._msg_autopilot_version())
