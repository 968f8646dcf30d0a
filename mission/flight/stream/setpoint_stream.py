"""The setpoint stream and its watchdog: every SET_POSITION_TARGET_LOCAL_NED comes from the source at the moment it
is due on the autopilot's clock (setpoint k of a stream started at t0 at t0 + k / rate_hz); when the source has
nothing for that moment the stream STOPS (not re-sent: a stalled planner must reach the autopilot's loss failsafe),
and a setpoint outside the vehicle's fence is never sent. A mixin of VehicleSession (mission/flight/session/session.py)."""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mission.flight.session.link import mavlink
from mission.flight.session.session_base import SessionBase
from mission.flight.stream.position_feedback import (
    carried_error_ned,
    feedback_offset_ned,
    feedback_velocity_ned,
    feedback_yaw_rate_ned,
    velocity_estimate_bias_ned,
    within_pass_heading,
    within_pass_speed,
    within_speed,
)
from mission.flight.stream.setpoint_sources import ChainSource, Setpoint

#: SET_POSITION_TARGET type_mask: 0 = use position, velocity, acceleration, yaw and yaw rate.
TYPE_MASK_FULL = 0
#: position + velocity only (the hold after an abort: stop here, no acceleration or yaw change).
TYPE_MASK_POS_VEL = 64 | 128 | 256 | 1024 | 2048


def _on_ms_grid(t_s: float) -> float:
    """``t_s`` rounded to the millisecond, the resolution of a setpoint's time_boot_ms."""
    return round(t_s * 1000.0) / 1000.0


def _on_estimate_grid(t_s: float, period_s: float, estimate_t_s: float | None) -> float:
    """The first moment at or after ``t_s`` that is a whole number of ``period_s`` after the newest estimate's
    stamp ``estimate_t_s`` (LOCAL_POSITION_NED; without one, after the clock's zero), to the millisecond. The
    autopilot sends its estimate on its own clock at a phase of its own (PX4's MavlinkStream counts the interval from
    its first send), so a stream started on that grid has its setpoints at the same moments of every estimate period,
    whenever its client happened to start it: the feedback reads an estimate of the same age, the feedforward's fits
    sample the manoeuvre at the same moments, flight after flight."""
    period_ms = max(1, round(period_s * 1000.0))
    ref_ms = 0 if estimate_t_s is None else round(estimate_t_s * 1000.0)
    ahead_ms = max(0, math.ceil(t_s * 1000.0 - 1e-6) - ref_ms)
    return (ref_ms + -(-ahead_ms // period_ms) * period_ms) / 1000.0


def _newest_until(recent, t_max_s: float):
    """The newest of ``recent`` (a deque of (t_s, ...) in arrival order) stamped at or before ``t_max_s``, else the
    oldest (None if empty). The setpoint's feedback reads the estimate the vehicle had when the setpoint was due to
    go out, not whichever came last: a SITL running faster than real time can have sent a newer one by then, a real
    autopilot cannot (its clock runs at ours)."""
    rows = tuple(recent)  # one step under the GIL (telemetry appends meanwhile)
    for row in reversed(rows):
        if row[0] is not None and row[0] <= t_max_s + 1e-9:
            return row
    return rows[0] if rows else None


class StreamStalled(MissionError):
    """The setpoint source had nothing for the due time: the stream was stopped."""


@dataclass
class ActiveStream:
    """The stream running: its source, its start t0 on the autopilot's clock, its period and next setpoint."""

    source: Any
    t0_s: float
    period_s: float
    k: int = 0  # index of the next setpoint due at t0 + k * period
    started_wall_s: float = 0.0
    pending: tuple[Any, float] | None = None  # (source, t0): the switch scheduled for a moment of the vehicle's clock


class SetpointStreaming(SessionBase):
    """VehicleSession's stream: the active source, its setpoint grid on the autopilot's clock, the watchdog and the
    fence check as each setpoint goes out (uses the session's link, log, clock, rate_hz and fence_guard)."""

    def start_stream(self, source: Any, t0_s: float | None = None) -> float:
        """Stream ``source`` from autopilot time ``t0_s`` (default: now). Returns t0."""
        now = self.clock.now()
        if now is None:
            raise MissionError("no telemetry timestamps from the autopilot yet: cannot start the setpoint stream")
        period = 1.0 / self.rate_hz
        t0 = _on_estimate_grid(now, period, self.state.pos_t_s) if t0_s is None else _on_ms_grid(float(t0_s))
        self._stream = ActiveStream(source, t0, period, 0, time.perf_counter())
        self.log.record("event", now, text="stream start", source=source.name, t0=t0)
        self._send_due()
        return t0

    def switch_stream(self, source: Any, at_s: float | None = None) -> float:
        """Replace the stream's source without a gap in the setpoint grid: at its next due time, or (``at_s``, vehicle
        time) at the first grid moment from ``at_s`` on, the current source streaming until then, so that the new
        one starts at a moment of the vehicle's clock, not when its client got round to it (a switch asked for too
        late to make it is made at the next due time, logged as late). Returns the new t0."""
        s = self._stream
        if s is None:
            return self.start_stream(source)
        nxt = s.t0_s + s.k * s.period_s
        if at_s is not None and at_s > nxt + 1e-9:
            t0 = _on_ms_grid(s.t0_s + math.ceil((at_s - s.t0_s) / s.period_s - 1e-9) * s.period_s)
            s.pending = (source, t0)
            self.log.record("event", self.clock.now(), text="stream switch scheduled", source=source.name, t0=t0)
            return t0
        t0 = _on_ms_grid(nxt)
        self._stream = ActiveStream(source, t0, s.period_s, 0, s.started_wall_s)
        extra = {} if at_s is None else {"late_s": round(t0 - at_s, 4)}
        self.log.record("event", self.clock.now(), text="stream switch", source=source.name, t0=t0, **extra)
        return t0

    def stop_stream(self, why: str = "stop") -> None:
        if self._stream is not None:
            self.log.record("event", self.clock.now(), text="stream stop", why=why)
        self._stream = None

    @property
    def streaming(self) -> bool:
        return self._stream is not None

    def stream_age_s(self) -> float:
        """Autopilot seconds since the active stream started (0 without one)."""
        s, now = self._stream, self.clock.now()
        return 0.0 if s is None or now is None else now - s.t0_s

    def _send_due(self) -> None:
        s = self._stream
        if s is None:
            return
        now = self.clock.now()
        if now is None:
            return
        due = s.t0_s + s.k * s.period_s
        ahead = self.send_ahead_s  # the setpoint for ``due`` goes out this much before it (flight_options.SEND_AHEAD_S)
        if now + 1e-6 < due - ahead:
            return
        behind = int((now + ahead - due) // s.period_s)  # setpoints we are late for: send only the newest
        if behind > 0:
            self.late_skipped += behind
            s.k += behind
            due = s.t0_s + s.k * s.period_s
        if s.pending is not None and due >= s.pending[1] - 1e-9:  # the scheduled switch is due: on the same grid
            source, t0 = s.pending
            s = self._stream = ActiveStream(source, t0, s.period_s, round((due - t0) / s.period_s), s.started_wall_s)
            self.log.record("event", now, text="stream switch", source=source.name, t0=t0)
        # the setpoint is for the moment its time_boot_ms says, to the millisecond: the SITL (and a reviewer of the
        # log) place it there, and at a 0.4 rad/s camera turn 1 ms is 4e-4 rad of yaw
        stamp_s = _on_ms_grid(due)
        tau = stamp_s - s.t0_s
        if isinstance(s.source, ChainSource):
            seg, local, sp = s.source.segment_at(tau)
        else:
            seg, local, sp = s.source.name, tau, s.source.setpoint_at(tau)
        if sp is None:  # the watchdog: the producer has not advanced to this moment -> stop, do not re-send
            self.stalled_at_s = now
            self._stream = None
            self.log.record("event", now, text="stream stalled", tau=tau, seg=seg)
            return
        st = self.state
        # the estimate the feedback reads: the newest stamped by the moment this setpoint was due to go out
        sent_at_s = stamp_s - ahead
        est = _newest_until(st.recent_pos, sent_at_s)
        est_pos, est_vel = (None, None) if est is None else (est[1], est[2])
        pos_age = stamp_s - est[0] if est is not None else math.inf
        fbp = None
        if self.position_offset_gain > 0.0:  # the position form (ArduPilot): the target moved by G e
            fbp = feedback_offset_ned(
                sp.pos_ned_m,
                est_pos,
                pos_age,
                self.position_offset_gain,
                self.position_offset_limit_m,
                est_vel,
            )
        sent_pos = sp.pos_ned_m if fbp is None else sp.pos_ned_m + fbp
        if self.fence_guard is not None and not self.fence_guard.allows(sent_pos):
            self._stream = None
            n, e, d = (float(x) for x in sent_pos)
            self.fence_refused = (
                f"the setpoint of '{seg}' at {local:.2f} s (local NED {n:.1f}, {e:.1f}, {d:.1f} m) "
                "is outside the vehicle's fence: not sent, stream stopped"
            )
            self.log.record("event", now, text="setpoint outside the fence", tau=local, seg=seg, p=sent_pos)
            return
        fb = bias = None
        if self.position_feedback_gain_per_s > 0.0:  # the velocity form (PX4): K e added to the velocity
            fb = feedback_velocity_ned(
                sp.pos_ned_m,
                est_pos,
                pos_age,
                self.position_feedback_gain_per_s,
                self.position_feedback_limit_m_s,
                est_vel,
            )
            if self.position_feedback_speed_limit_m_s is not None:  # the position's speed: sent - the estimate's bias
                bias = velocity_estimate_bias_ned(*_columns(st.recent_pos, sent_at_s))
                fb = within_speed(sp.vel_ned_m_s - bias, fb, self.position_feedback_speed_limit_m_s)
            if sp.pass_speed_limit_m_s is not None:  # a pass: the speed commanded, the autopilot's own P term too
                if bias is None:
                    bias = velocity_estimate_bias_ned(*_columns(st.recent_pos))
                err = carried_error_ned(sp.pos_ned_m, st.pos_ned_m, pos_age, st.vel_ned_m_s)
                own = np.zeros(3) if err is None else np.asarray(self.autopilot_position_gain_per_s) * err
                fb = within_pass_speed(sp.vel_ned_m_s, sp.vel_ned_m_s - bias + own, fb, sp.pass_speed_limit_m_s)
        sent = sp if fb is None else dataclasses.replace(sp, vel_ned_m_s=sp.vel_ned_m_s + fb)
        # the feedback velocity added to v (v is the planned one)
        extra: dict[str, np.ndarray | float] = {} if fb is None else {"fb": fb}
        if sp.pass_speed_limit_m_s is not None and fb is not None:
            extra["vpass"] = sp.pass_speed_limit_m_s  # a pass: the speed the feedback was held to
        if bias is not None:
            extra["vb"] = bias  # the velocity estimate's lead over its position's rate, taken off for the speed bound
        if fbp is not None:
            sent = dataclasses.replace(sent, pos_ned_m=sent_pos)
            extra["fbp"] = fbp  # the feedback offset added to p (p is the planned one)
        if self.yaw_feedback_gain_per_s > 0.0:
            yaw_ref = sp.yaw_ned_rad if sp.yaw_ref_ned_rad is None else sp.yaw_ref_ned_rad
            att = _newest_until(st.recent_yaw, sent_at_s)
            fbw = feedback_yaw_rate_ned(
                yaw_ref,
                None if att is None else att[1],
                math.inf if att is None else stamp_s - att[0],
                self.yaw_feedback_gain_per_s,
                0.0 if att is None else att[2],
            )
            sent = dataclasses.replace(sent, yaw_rate_ned_rad_s=sent.yaw_rate_ned_rad_s + fbw)
            extra["fbw"] = fbw  # the feedback yaw rate added to the one sent
        if sp.pass_yaw_rate_limit_rad_s is not None and self.autopilot_heading_gain_per_s > 0.0:
            yaw, rate = within_pass_heading(
                sent.yaw_ned_rad,
                sent.yaw_rate_ned_rad_s,
                st.yaw_ned_rad,
                stamp_s - st.yaw_t_s if st.yaw_t_s is not None else math.inf,
                self.autopilot_heading_gain_per_s,
                sp.pass_yaw_rate_limit_rad_s,
                st.yaw_rate_rad_s,
            )
            sent = dataclasses.replace(sent, yaw_ned_rad=yaw, yaw_rate_ned_rad_s=rate)
            extra["yaw_pass"] = yaw  # a pass: the heading sent (its yaw rate bounded)
        self._send_setpoint(stamp_s, sent, TYPE_MASK_FULL)
        if sp.yaw_ref_ned_rad is None:
            self.log.record(
                "sp",
                stamp_s,
                tau=local,
                seg=seg,
                p=sp.pos_ned_m,
                v=sp.vel_ned_m_s,
                a=sp.acc_ned_m_s2,
                yaw=sp.yaw_ned_rad,
                w=time.perf_counter(),
                **extra,
            )
        else:  # heading sent early (HeadingLeadSource): yaw is the planned one for this moment, yaw_tx what went out
            self.log.record(
                "sp",
                stamp_s,
                tau=local,
                seg=seg,
                p=sp.pos_ned_m,
                v=sp.vel_ned_m_s,
                a=sp.acc_ned_m_s2,
                yaw=sp.yaw_ref_ned_rad,
                yaw_tx=sp.yaw_ned_rad,
                w=time.perf_counter(),
                **extra,
            )
        s.k += 1

    def _send_setpoint(self, t_s: float, sp: Setpoint, type_mask: int) -> None:
        p, v, a = sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2
        msg = self.link.mav.set_position_target_local_ned_encode(
            int(round(t_s * 1000)) & 0xFFFFFFFF,
            self.link.target_system,
            self.link.target_component,
            mavlink.MAV_FRAME_LOCAL_NED,
            type_mask,
            float(p[0]),
            float(p[1]),
            float(p[2]),
            float(v[0]),
            float(v[1]),
            float(v[2]),
            float(a[0]),
            float(a[1]),
            float(a[2]),
            float(sp.yaw_ned_rad),
            float(sp.yaw_rate_ned_rad_s),
        )
        self.link.send(msg)
        self.sent += 1

    def _wall_to_next_due(self, wall_s: float) -> float:
        s = self._stream
        if s is None:
            return math.inf
        now = self.clock.now(wall_s)
        if now is None:
            return 0.005
        due = s.t0_s + s.k * s.period_s - self.send_ahead_s
        return max(0.0, (due - now) / max(self.clock.rate, 1e-3))


def _columns(recent, t_max_s: float = math.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_s (N,), pos_ned_m (N, 3), vel_ned_m_s (N, 3)) of VehicleState.recent_pos stamped at or before ``t_max_s``."""
    recent = tuple(recent)  # a snapshot in one step: iterating the deque itself fails if telemetry appends meanwhile
    recent = tuple(r for r in recent if r[0] is not None and r[0] <= t_max_s + 1e-9)
    if not recent:
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    return (
        np.fromiter((r[0] for r in recent), float, len(recent)),
        np.array([r[1] for r in recent]),
        np.array([r[2] for r in recent]),
    )


@contextlib.contextmanager
def no_gc_pauses():
    """No automatic full garbage collections while streaming (a gen-2 pass over a big heap stops every thread for
    tens of ms: a gap in the stream); what the flight allocates is freed by reference counting anyway."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
