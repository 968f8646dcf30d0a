"""What the mixins of VehicleSession share, with its types: the session's attributes (set in
VehicleSession.__init__, mission/flight/session/session.py) and the methods one mixin calls on another."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mavshared.statustext import StatusTextJoiner
    from mission.flight.items.fence import FenceGuard
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.autopilot_clock import AutopilotClock
    from mission.flight.session.link import Link
    from mission.flight.session.telemetry import VehicleState
    from mission.flight.stream.setpoint_sources import Setpoint
    from mission.flight.stream.setpoint_stream import ActiveStream


class SessionBase:
    """The base of VehicleSession's mixins (TelemetryReceiver, SetpointStreaming, VehicleCommands, Holding): the
    attributes they read and write, declared here and set by VehicleSession.__init__."""

    link: Link
    log: FlightLog
    flavour: str  # the autopilot's (link.py FLAVOUR_*)
    rate_hz: float  # setpoints per second of autopilot time
    clock: AutopilotClock
    state: VehicleState
    link_timeout_s: float  # wall time without a message from the autopilot that is a lost link
    status: Callable[[str], None]  # one line for the operator
    _stream: ActiveStream | None  # the setpoint stream running, if any
    stalled_at_s: float | None  # autopilot time the setpoint source had nothing for (the stream stopped there)
    camera_component: int | None  # a MAVLink camera of the vehicle (its HEARTBEAT), else the autopilot
    _acks: list[tuple[int, int, float | None]]  # COMMAND_ACKs received: (command, result, t)
    _last_rx_wall: float  # wall time (perf_counter) of the autopilot's last message
    _listeners: list[Callable[[Any], None]]  # TelemetryReceiver.add_listener
    _fd: int | None  # the connection's file descriptor, if it has one (select on it)
    sent: int  # setpoints sent
    late_skipped: int  # setpoints skipped because their moment had passed
    params: dict[str, float]  # PARAM_VALUE answers by name (read_params)
    capture: dict[str, list] | None  # {"pos": [(t, vx, vy, vz)], "att": [(t, r, p, y)]} while set
    _n_text: int  # STATUSTEXTs received (to tell a fresh reason from an old one)
    _texts: StatusTextJoiner  # their chunks joined (mavshared/statustext.py)
    _n_heartbeats: int  # the autopilot's HEARTBEATs received (a fresh mode after the link came back)
    _images_seen: set[tuple[int, int]]  # (component, image_index) of CAMERA_IMAGE_CAPTURED
    _images_asked: set[tuple[int, int]]  # the ones recover_images asked for again
    _first_image_index: int | None  # the camera's image count before the flight's first capture
    #: component -> [receipt time - camera time_boot_ms] (s) of its images as they came: its clock on ours
    _camera_clock_offsets_s: dict[int, list[float]]
    _clk_logged_wall_s: float  # wall time of the last ``clk`` record
    fence_guard: FenceGuard | None  # mission/flight/items/fence.py: a setpoint it does not allow is never sent
    fence_refused: str | None  # why the stream was stopped at the fence
    #: client-side position feedback (position_feedback.py), velocity form: K 1/s, 0 = off; its velocity cap m/s
    position_feedback_gain_per_s: float
    position_feedback_limit_m_s: float
    #: position form: G (dimensionless), 0 = off; its offset cap m
    position_offset_gain: float
    position_offset_limit_m: float
    #: the speed (m/s) that planned velocity + feedback must not pass: the plan's vehicle.max_speed_m_s
    position_feedback_speed_limit_m_s: float | None
    yaw_feedback_gain_per_s: float  # the heading's client-side loop (position_feedback.py), 1/s, 0 = off
    #: the autopilot's own position P gain per NED axis (1/s; PX4 MPC_XY_P, MPC_XY_P, MPC_Z_P): what it adds to the
    #: velocity sent, counted in a pass's speed bound (setpoint_stream.py)
    autopilot_position_gain_per_s: tuple[float, float, float]
    #: and its heading gain (1/s; PX4 MC_YAW_P): the yaw rate its attitude loop adds per radian of heading error
    autopilot_heading_gain_per_s: float
    #: each setpoint goes out this long before the moment it is for (vehicle s; flight_options.SEND_AHEAD_S)
    send_ahead_s: float

    if TYPE_CHECKING:
        # defined by VehicleSession (session.py)
        def _t(self) -> float | None: ...

        def wait(self, pred: Callable[[], Any], timeout_s: float, what: str, *, raise_on_stall: bool = True) -> Any: ...

        def wait_for_s(self, duration_s: float, *, raise_on_stall: bool = True) -> None: ...

        # defined by TelemetryReceiver (telemetry.py)
        def _receive(self, timeout_wall_s: float) -> None: ...

        # defined by SetpointStreaming (mission/flight/stream/setpoint_stream.py)
        def stop_stream(self, why: str = "stop") -> None: ...

        def _send_setpoint(self, t_s: float, sp: Setpoint, type_mask: int) -> None: ...

        # defined by VehicleCommands (vehicle_commands.py)
        def send_command(
            self, command: int, *params: float, confirmation: int = 0, target_component: int | None = None
        ) -> None: ...

        def set_mode(self, name: str, timeout_s: float = 4.0, attempts: int = 3) -> None: ...

        def disarm_on_ground(self) -> None: ...

        def on_ground(self) -> bool: ...
