"""The vehicle session: one flight's single-threaded conversation with the autopilot, where receiving
(telemetry.py), the setpoint stream (setpoint_stream.py), commands (vehicle_commands.py) and the hold (hold.py) meet;
``poll`` does everything and every wait goes through it, so the stream never pauses while we command."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from mavshared.errors import MissionError
from mavshared.statustext import StatusTextJoiner
from mission.flight.items.fence import FenceRefused
from mission.flight.report.flightlog import FlightLog
from mission.flight.session.autopilot_clock import AutopilotClock
from mission.flight.session.flight_options import SEND_AHEAD_S, FlightOptions
from mission.flight.session.hold import Holding
from mission.flight.session.link import FLAVOUR_ARDUPILOT, Link, mavlink
from mission.flight.session.telemetry import LinkLost, TelemetryReceiver, VehicleState
from mission.flight.session.vehicle_commands import MISSION_STREAMS_HZ, VehicleCommands
from mission.flight.stream.position_feedback import DEFAULT_LIMIT_M_S, DEFAULT_OFFSET_LIMIT_M, default_gains
from mission.flight.stream.setpoint_stream import SetpointStreaming, StreamStalled


class VehicleSession(TelemetryReceiver, SetpointStreaming, VehicleCommands, Holding):
    """One flight's conversation with the autopilot: receives and logs telemetry, keeps the clock and the state,
    sends the due setpoints of the active stream, and sends commands and waits on their results. Single-threaded:
    ``poll`` does everything, every wait goes through it, so the stream never pauses while we command. Its parts are
    mixins, one module each: TelemetryReceiver, SetpointStreaming, VehicleCommands, Holding; the attributes they share
    are declared with their types in SessionBase (session_base.py) and set here."""

    def __init__(
        self,
        link: Link,
        log: FlightLog,
        *,
        rate_hz: float = 50.0,
        speedup_hint: float = 1.0,
        link_timeout_s: float = 3.0,
        status: Callable[[str], None] | None = None,
    ):
        if not (1.0 <= rate_hz <= 200.0):
            raise MissionError(f"--rate: {rate_hz:g} Hz is outside 1..200 Hz")
        self.link = link
        self.log = log
        self.flavour = link.flavour
        self.rate_hz = float(rate_hz)
        self.clock = AutopilotClock(speedup_hint)
        self.state = VehicleState()
        self.link_timeout_s = link_timeout_s
        self.status = status or (lambda text: None)
        self._stream = None
        self.stalled_at_s = None
        self.camera_component = None
        self._acks = []
        self._last_rx_wall = time.perf_counter()
        self._listeners = []
        self._fd = getattr(link.conn, "fd", None)
        self.sent = 0
        self.late_skipped = 0
        self.params = {}
        self.capture = None
        self._n_text = 0
        self._texts = StatusTextJoiner()
        self._n_heartbeats = 0
        self._images_seen = set()
        self._images_asked = set()
        self._first_image_index = None
        self._camera_clock_offsets_s = {}
        self._clk_logged_wall_s = -math.inf
        self.fence_guard = None
        self.fence_refused = None
        self.position_feedback_gain_per_s = 0.0
        self.position_feedback_limit_m_s = DEFAULT_LIMIT_M_S
        self.position_offset_gain = 0.0
        self.position_offset_limit_m = DEFAULT_OFFSET_LIMIT_M
        self.position_feedback_speed_limit_m_s = None
        self.yaw_feedback_gain_per_s = 0.0
        self.autopilot_position_gain_per_s = (0.0, 0.0, 0.0)
        self.autopilot_heading_gain_per_s = 0.0
        self.send_ahead_s = SEND_AHEAD_S.get(self.flavour, 0.0)

    # ------------------------------------------------------------------------------------------ time
    def now(self) -> float | None:
        return self.clock.now()

    def _t(self) -> float | None:
        return self.clock.now()

    # ------------------------------------------------------------------------------------------ the loop
    def poll(self, max_wall_s: float = 0.02) -> None:
        """Receive for up to ``max_wall_s``, sending every setpoint when it is due; raise LinkLost if silent."""
        end = time.perf_counter() + max_wall_s
        while True:
            self._send_due()
            wall = time.perf_counter()
            if wall - self._last_rx_wall > self.link_timeout_s:
                raise LinkLost(
                    f"{self.link.connection_string}: no message from the autopilot for "
                    f"{self.link_timeout_s:g} s: link lost"
                )
            remaining = end - wall
            if remaining <= 0:
                return
            self._receive(min(remaining, self._wall_to_next_due(wall)))

    def wait(self, pred: Callable[[], Any], timeout_s: float, what: str, *, raise_on_stall: bool = True) -> Any:
        """Poll until ``pred()`` is truthy; ``timeout_s`` is AUTOPILOT time (wall time too, before the clock runs,
        and a wall safety net of 3x at the measured rate)."""
        wall0 = time.perf_counter()
        t0 = self.clock.now()
        while True:
            v = pred()
            if v:
                return v
            if self.fence_refused is not None:
                raise FenceRefused(self.fence_refused)
            if raise_on_stall and self.stalled_at_s is not None:
                raise StreamStalled(
                    f"the setpoint source stalled at autopilot time {self.stalled_at_s:.2f} s: stream stopped"
                )
            now = self.clock.now()
            wall = time.perf_counter() - wall0
            if t0 is None and now is not None:
                t0 = now - wall * self.clock.rate
            ap_elapsed = (now - t0) if (now is not None and t0 is not None) else wall * self.clock.rate
            if ap_elapsed > timeout_s or wall > 3.0 * timeout_s / max(self.clock.rate, 0.05) + 5.0:
                extra = f" (last autopilot message: {self.state.last_text!r})" if self.state.last_text else ""
                raise MissionError(f"timed out after {timeout_s:g} s (autopilot time) waiting for {what}{extra}")
            self.poll(0.02)

    def wait_for_s(self, duration_s: float, *, raise_on_stall: bool = True) -> None:
        """Let ``duration_s`` of autopilot time pass (streaming and logging meanwhile)."""
        t_end = None

        def done() -> bool:
            nonlocal t_end
            now = self.clock.now()
            if now is None:
                return False
            if t_end is None:
                t_end = now + duration_s
            return now >= t_end

        self.wait(done, duration_s + 5.0, f"{duration_s:g} s of autopilot time", raise_on_stall=raise_on_stall)


def start_session(link: Link, log: FlightLog, opts: FlightOptions, status, what: str) -> VehicleSession:
    """A session on ``link`` for a flight (``what``: offboard, mission...): the telemetry streams requested (and
    ``opts.quiet_streams`` switched off), returned once timestamped telemetry and a HEARTBEAT came."""
    s = VehicleSession(
        link,
        log,
        rate_hz=opts.rate_hz,
        speedup_hint=opts.speedup_hint,
        link_timeout_s=opts.link_timeout_s,
        status=status,
    )
    if link.flavour == FLAVOUR_ARDUPILOT and (opts.position_feedback_gain_per_s or 0.0) > 0.0:
        raise MissionError(
            "--position-feedback: ArduPilot's GUIDED shapes the target it is sent and the velocity "
            "form cycles there (1.8 m peak to peak after a 0.3 m kick on the real ArduCopter); use "
            "--position-offset G"
        )
    defaults = default_gains(link.flavour)  # what the flight does not choose: the autopilot's defaults
    asked = opts.position_feedback_gain_per_s, opts.position_offset_gain, opts.yaw_feedback_gain_per_s
    k_pos, g_pos, k_yaw = (d if a is None else a for d, a in zip(defaults, asked))
    s.position_feedback_gain_per_s, s.position_offset_gain, s.yaw_feedback_gain_per_s = k_pos, g_pos, k_yaw
    if opts.send_ahead_s is not None:
        s.send_ahead_s = opts.send_ahead_s
    log.record(
        "meta",
        None,
        flavour=link.flavour,
        connection=link.connection_string,
        what=what,
        rate_hz=opts.rate_hz,
        position_feedback_per_s=k_pos,
        position_offset_gain=g_pos,
        yaw_feedback_per_s=k_yaw,
        send_ahead_s=s.send_ahead_s,
    )
    s.request_streams()
    for msg_id in opts.quiet_streams:
        s.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), -1.0)
    if what == "mission":  # after the quiet ones: a mission flight's own streams are not switched off
        s.request_streams(MISSION_STREAMS_HZ)
    s.wait(lambda: s.clock.started and s.state.mode is not None, 10.0, "telemetry with timestamps and a HEARTBEAT")
    return s
