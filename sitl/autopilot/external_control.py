"""External control: OFFBOARD (PX4) / GUIDED (ArduCopter) position targets as received (SET_POSITION_TARGET_*,
type_mask, frames), what each flavour flies from them, and the stream's loss: PX4's offboard-loss failsafe
(COM_OF_LOSS_T, COM_OBL_RC_ACT, COM_FAIL_ACT_T), ArduCopter's GUID_TIMEOUT."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl.autopilot.flight_modes import BEHAVIOUR
from sitl.autopilot.mavlink_enums import (
    IGNORE_ACC,
    IGNORE_POS,
    IGNORE_VEL,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_BODY_OFFSET_NED,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_LOCAL_OFFSET_NED,
)
from sitl.autopilot.state import AutopilotState
from sitl.link.statustext import SEV_CRITICAL
from sitl.vehicle.dynamics import euler_from_quat
from sitl.vehicle.reference import HORIZON_S, STAMP_TOLERANCE_S, setpoint_time_s, stamp_on_clock
from sitl.vehicle.simulator import Setpoint

#: PX4 offboard loss: the failsafe action came 4.92-5.30 s after the last setpoint on the real SIH in 5 runs, with
#: COM_OF_LOSS_T 1 or 3 s and COM_FAIL_ACT_T 2 or 5 s alike (docs/sitl.md "Offboard loss")
PX4_OFFBOARD_LOSS_ACTION_S = 5.0
#: a client streaming on the vehicle's clock is late when the clock has run this far past its newest setpoint's
#: time plus the stream's own period: half of STAMP_TOLERANCE_S, so that its next setpoint, late as it is, is still
#: taken at its own time (checked once per 10 ms control period), and the reference propagates a setpoint 50 ms
#: longer at most (a whole-crane flight at 6x under a load of 6 missed its 5e-4 rad yaw target with 100 ms). Never a
#: deadlock: our streamer's clock runs up to 50 ms past the newest telemetry, so its next setpoint is due by then
CLIENT_LATE_S = STAMP_TOLERANCE_S / 2


@dataclass
class ExternalTarget:
    """Last OFFBOARD/GUIDED setpoint as received, in local NED (NaN = ignored component)."""

    t_rx_s: float
    pos: np.ndarray | None
    vel: np.ndarray | None
    acc: np.ndarray | None
    yaw: float | None
    yaw_rate: float | None
    t_ref_s: float = math.nan  # the time it is for (sitl.vehicle.reference.setpoint_time_s)
    jerk: np.ndarray | None = (
        None  # feed-forward estimated from the stream (sitl.vehicle.reference.FeedforwardEstimator)
    )
    snap: np.ndarray | None = None
    yaw_acc: float | None = None
    period_s: float = -1.0  # since the one before, both stamped on the vehicle's clock (0: the first; -1: not stamped)


class ExternalControl(AutopilotState):
    """The external target of `sitl.autopilot.core.Autopilot` (``_ext``) and the failsafe when it stops coming."""

    def _on_position_target_local(self, msg: Any) -> None:
        frame = int(msg.coordinate_frame)
        if frame not in (
            MAV_FRAME_LOCAL_NED,
            MAV_FRAME_LOCAL_OFFSET_NED,
            MAV_FRAME_BODY_NED,
            MAV_FRAME_BODY_OFFSET_NED,
        ):
            return
        pos = np.array([msg.x, msg.y, msg.z], dtype=float)
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        if frame != MAV_FRAME_LOCAL_NED:
            s = self._estimate()
            if frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
                _, _, yaw = euler_from_quat(s.quat_wxyz)
                c, sn = math.cos(yaw), math.sin(yaw)
                rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
                pos, vel, acc = rot @ pos, rot @ vel, rot @ acc
            pos = pos + s.pos_ned_m
        self._accept_external(
            int(msg.type_mask), pos, vel, acc, float(msg.yaw), float(msg.yaw_rate), int(msg.time_boot_ms)
        )

    def _on_position_target_global(self, msg: Any) -> None:
        frame = int(msg.coordinate_frame)
        if frame not in (
            MAV_FRAME_GLOBAL_INT,
            MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
            MAV_FRAME_GLOBAL,
            MAV_FRAME_GLOBAL_RELATIVE_ALT,
        ):
            return
        alt = float(msg.alt)
        if frame != MAV_FRAME_GLOBAL_INT and frame != MAV_FRAME_GLOBAL:
            alt += self.home_alt_m  # relative (terrain treated as relative: flat ground at home altitude)
        pos = self.tangent_plane.geodetic_to_ned(msg.lat_int / 1e7, msg.lon_int / 1e7, alt)
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        self._accept_external(
            int(msg.type_mask), pos, vel, acc, float(msg.yaw), float(msg.yaw_rate), int(msg.time_boot_ms)
        )

    def _accept_external(self, mask: int, pos, vel, acc, yaw: float, yaw_rate: float, stamp_ms: int) -> None:
        """Store an OFFBOARD/GUIDED setpoint honouring type_mask (ignored component -> NaN, whole vector -> None).

        A non-finite field (inf) is as unset as NaN: PX4 tests every trajectory_setpoint field with PX4_ISFINITE
        (PositionControl::_inputValid); an inf reaching the controller would turn the physics into NaN."""

        def masked(vec, bits):
            out = np.array(vec, dtype=float)
            out[~np.isfinite(out)] = math.nan
            for i, b in enumerate(bits):
                if mask & b:
                    out[i] = math.nan
            return None if np.all(np.isnan(out)) else out

        p, v, a = masked(pos, IGNORE_POS), masked(vel, IGNORE_VEL), masked(acc, IGNORE_ACC)
        y = None if (mask & IGNORE_YAW) or not math.isfinite(yaw) else float(yaw)
        yr = None if (mask & IGNORE_YAW_RATE) or not math.isfinite(yaw_rate) else float(yaw_rate)
        if p is None and v is None and a is None and y is None and yr is None:
            return
        now = self.t_s
        prev = self._ext
        gap_limit_s = self.p("COM_OF_LOSS_T") if self.px4 else self.p("GUID_TIMEOUT")
        if prev is None or now - prev.t_rx_s > gap_limit_s:
            self._ext_stream_start_s = now  # a new stream starts
            self._ff.reset()
        if not self.px4 and self.mode != "GUIDED":
            # ArduCopter ignores position targets outside GUIDED
            self._ext = None
            return
        t_ref = setpoint_time_s(stamp_ms, now)
        period = 0.0
        if stamp_on_clock(stamp_ms, now):
            jerk, snap, yaw_acc = self._ff.push(t_ref, a, yr)
            if prev is not None and prev.period_s >= 0.0 and math.isfinite(prev.t_ref_s):
                period = max(0.0, t_ref - prev.t_ref_s)
        else:  # receive times are quantised to the control period: their derivatives would be noise
            self._ff.reset()
            jerk = snap = yaw_acc = None
            period = -1.0
        self._ext = ExternalTarget(now, p, v, a, y, yr, t_ref, jerk, snap, yaw_acc, period_s=period)
        self._ext_timed_out = False
        if not self.px4:
            self._ap_guided_takeoff = False

    def late_client_setpoint(self) -> ExternalTarget | None:
        """The newest external setpoint if the vehicle flies it (OFFBOARD / GUIDED), its client stamps them on the
        vehicle's clock (our streamer: setpoint k for the moment t0 + k / rate) and the clock has run past it by more
        than the stream's period + CLIENT_LATE_S: a client that fell behind (sitl.server waits for it, once)."""
        ext = self._ext
        if ext is None or ext.period_s < 0.0 or BEHAVIOUR[self.mode] != "external":
            return None
        return ext if self.t_s - ext.t_ref_s > ext.period_s + CLIENT_LATE_S else None

    def _offboard_signal_ok(self) -> bool:
        """PX4: offboard is available while setpoints arrive within COM_OF_LOSS_T (plus the optional
        ``offboard_min_stream_s`` stream duration)."""
        ext = self._ext
        if ext is None or self._ext_stream_start_s is None:
            return False
        now = self.t_s
        if now - ext.t_rx_s > self.p("COM_OF_LOSS_T"):
            return False
        return now - self._ext_stream_start_s >= self.cfg.offboard_min_stream_s

    def _external_step(self, dt_s: float) -> Setpoint | None:
        now = self.t_s
        ext = self._ext
        if self.px4:
            if ext is None or now - ext.t_rx_s > max(self.p("COM_OF_LOSS_T"), PX4_OFFBOARD_LOSS_ACTION_S):
                self._offboard_lost()
                return self.update_after_failsafe(dt_s)
            if self.p("SIM_SP_PROPAGATE"):
                return self._propagated(ext, None)
            return Setpoint(
                pos_ned_m=ext.pos,
                vel_ned_m_s=ext.vel,
                acc_ned_m_s2=ext.acc,
                yaw_rad=ext.yaw,
                yaw_rate_rad_s=ext.yaw_rate,
            )
        # ArduCopter GUIDED
        if self._ap_guided_takeoff:
            sp = self._cruise_step(dt_s)
            if self._ref_reached():
                self._ap_guided_takeoff = False
                self._hold_here()
            return sp
        if ext is None:
            return None if self.landed else self._cruise_step(dt_s)
        has_motion = ext.vel is not None or ext.acc is not None
        age = now - ext.t_rx_s
        if has_motion and age > self.p("GUID_TIMEOUT"):
            # ArduCopter: velocity/accel targets time out after GUID_TIMEOUT -> stop and hold (recording 196.5 s)
            if not self._ext_timed_out:
                self._ext_timed_out = True
                self._event("guided timeout")
                self._hold_here()
            return self._cruise_step(dt_s)
        # ArduCopter propagates a pos+vel(+acc) target along the velocity (recording: 2 m/s kept for 3 s)
        if self.p("SIM_SP_PROPAGATE"):
            return self._propagated(ext, self.p("GUID_TIMEOUT"))
        vel = None if ext.vel is None else np.nan_to_num(ext.vel)
        acc = None if ext.acc is None else np.nan_to_num(ext.acc)
        pos = None
        if ext.pos is not None:
            pos = ext.pos.copy()
            if vel is not None:
                pos = pos + vel * age + (0.5 * acc * age * age if acc is not None else 0.0)
        if vel is not None and acc is not None:
            vel = vel + acc * age
        if ext.vel is not None and vel is not None:  # vel is None exactly when ext.vel is
            vel = np.where(np.isnan(ext.vel), math.nan, vel)
        return Setpoint(pos_ned_m=pos, vel_ned_m_s=vel, acc_ned_m_s2=acc, yaw_rad=ext.yaw, yaw_rate_rad_s=ext.yaw_rate)

    def _propagated(self, ext: ExternalTarget, coast_until_rx_plus_s: float | None) -> Setpoint:
        """The received target as a reference the controller evaluates at each step (sitl/vehicle/reference.py): the full
        polynomial until HORIZON_S after it arrived (a setpoint that arrives late is not held on arrival), then held
        (PX4) or coasting at constant acceleration until ``coast_until_rx_plus_s`` after it arrived (ArduCopter,
        GUID_TIMEOUT)."""
        horizon = max(ext.t_rx_s - ext.t_ref_s, 0.0) + HORIZON_S
        coast = (
            0.0
            if coast_until_rx_plus_s is None
            else max(ext.t_rx_s + coast_until_rx_plus_s - (ext.t_ref_s + horizon), 0.0)
        )
        return Setpoint(
            pos_ned_m=ext.pos,
            vel_ned_m_s=ext.vel,
            acc_ned_m_s2=ext.acc,
            yaw_rad=ext.yaw,
            yaw_rate_rad_s=ext.yaw_rate,
            jerk_ned_m_s3=ext.jerk,
            snap_ned_m_s4=ext.snap,
            yaw_acc_rad_s2=ext.yaw_acc,
            t_ref_s=ext.t_ref_s,
            horizon_s=horizon,
            coast_s=coast,
        )

    def _offboard_lost(self) -> None:
        """PX4 offboard loss failsafe, as measured on the real SIH (docs/sitl.md "Offboard loss"): until then the
        HEARTBEAT stays OFFBOARD and the last setpoint is flown; then the critical "Failsafe activated" and
        COM_OBL_RC_ACT: 5 Hold (AUTO.LOITER) at once; 0..2 (Position/Altitude/Manual) without RC: POSCTL shown while
        the vehicle descends and lands (measured for 0: 0.6-0.7 m/s, "Landing detected", "Disarmed by landing", then
        OFFBOARD shown again, disarmed); 3 Return / 4 Land (not measured): Hold, then the action after
        COM_FAIL_ACT_T; 7 disarms if landed."""
        act = int(self.p("COM_OBL_RC_ACT"))
        target = {3: "AUTO.RTL", 4: "AUTO.LAND"}.get(act, "AUTO.LOITER")
        self._event("offboard lost")
        self._statustext("Failsafe activated", SEV_CRITICAL)
        if act == 7 and self.landed:
            self._disarm("Disarmed by failsafe")
            return
        if act in (0, 1, 2):
            s = self._estimate()
            self._set_mode("POSCTL")
            self._descend_no_rc = True  # PX4's sticks without RC: no horizontal input, full descent: it lands
            self._start_ref(s)
            self._goal = np.array([s.pos_ned_m[0], s.pos_ned_m[1], 1.0])
            self._failsafe_left_mode = "OFFBOARD"
            return
        delay = self.p("COM_FAIL_ACT_T")
        if target == "AUTO.LOITER" or delay <= 0:
            self._set_mode(target)
            return
        self._set_mode("AUTO.LOITER")
        self._pending_failsafe = (target, self.t_s + delay)

    def _run_pending_failsafe(self) -> None:
        pending = self._pending_failsafe
        if pending is None:
            return
        if self.mode != "AUTO.LOITER":  # the user took over during the hold delay
            self._pending_failsafe = None
        elif self.t_s >= pending[1]:
            self._pending_failsafe = None
            self._event(f"failsafe action {pending[0]}")
            self._set_mode(pending[0])

    def update_after_failsafe(self, dt_s: float) -> Setpoint | None:
        beh = "land" if self._descend_no_rc else BEHAVIOUR[self.mode]
        if beh == "external":
            return None
        if beh == "land":
            return self._land_step(dt_s)
        if beh == "rtl":
            return self._rtl_step(dt_s)
        return None if self.landed else self._cruise_step(dt_s)
