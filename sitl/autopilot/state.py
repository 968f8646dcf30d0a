"""The state of `sitl.autopilot.core.Autopilot` that its mixins share, declared once for the type checker: the base
class of every mixin and of the autopilot. ``Autopilot.__init__`` (and ``_init_camera``, ``_init_mission_server``)
set each attribute; the methods one mixin calls on another are declared here under TYPE_CHECKING, with the
signatures of the modules that define them (mypy checks each definition against its declaration). At run time the
class holds nothing: no attribute, no method."""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mavshared.frames import LocalTangentPlane
    from mavshared.mission_item import MissionItem
    from sitl.autopilot.camera import _Px4CameraCommands
    from sitl.autopilot.camera_trigger import CameraTrigger
    from sitl.autopilot.commands import CommandArgs
    from sitl.autopilot.core import AutopilotConfig
    from sitl.autopilot.external_control import ExternalTarget
    from sitl.autopilot.fence_failsafe import FenceFailsafe
    from sitl.link.statustext import StatusTextSender
    from sitl.link.telemetry import Stream
    from sitl.mission.executor import MissionExecutor
    from sitl.mission.mode import _RtlInAuto
    from sitl.mission.server import MissionServer
    from sitl.tools.onboard_camera import OnboardCamera
    from sitl.vehicle.dynamics import VehicleState
    from sitl.vehicle.reference import FeedforwardEstimator
    from sitl.vehicle.simulator import Setpoint, Simulator


class AutopilotState:
    """What every mixin of `sitl.autopilot.core.Autopilot` may read and write (the module docstring)."""

    # the vehicle, the configuration, the link
    sim: Simulator
    cfg: AutopilotConfig
    flavour: str  # "px4" or "ardupilot"
    px4: bool
    mav: Any  # the endpoint's pymavlink MAVLink encoder (pymavlink is untyped)
    _send_raw: Callable[[Any], None]
    # home and the local frame
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float  # AMSL
    home_ned_m: np.ndarray
    tangent_plane: LocalTangentPlane  # about the EKF origin (the configured home)
    _unix_epoch_offset_s: float
    # parameters and streams
    param_table: dict[str, tuple[float, bool]]  # name -> (default, is an integer)
    params: dict[str, float]
    _default_rates_hz: dict[str, float]
    streams: dict[str, Stream]
    # the state machine
    mode: str  # a name of flight_modes.PX4_MODES or AP_MODES
    landed: bool
    _took_off_since_arm: bool
    _armed_at_s: float
    _on_ground_since_s: float | None
    _setpoint: Setpoint | None
    _control_dt_s: float
    _pending_failsafe: tuple[str, float] | None  # (mode, sim time of the action)
    _failsafe_left_mode: str | None
    _descend_no_rc: bool
    # the position reference and the return
    _ref_pos: np.ndarray
    _ref_vel: np.ndarray
    _goal: np.ndarray
    _yaw_hold: float
    _rtl_phase: str  # "climb", "return" or "land"
    _takeoff_alt_m: float
    _next_rtl_estimate_s: float
    xy_speed_override_m_s: float | None
    # external control
    _ext: ExternalTarget | None
    _ext_stream_start_s: float | None
    _ext_timed_out: bool
    _ff: FeedforwardEstimator
    _ap_guided_takeoff: bool
    # missions
    _mission_server: MissionServer | None
    _executor: MissionExecutor | _RtlInAuto | None
    _executor_items_key: tuple[tuple[int, int, int, int, float], ...] | None  # (seq, command, x, y, z) per item
    _mission_started: bool
    _mission_land: bool
    _mission_finished_announced: bool
    # the camera
    camera: CameraTrigger | _Px4CameraCommands
    onboard_camera: OnboardCamera | None
    ap_camera_type: int
    _camera_fed_s: float
    # ArduCopter's boot
    _ekf_announced: bool
    _ap_boot_done: set[str]
    # what happened, what was sent
    events: deque[tuple[float, str]]
    handler_errors: Counter[str]
    _statustext: StatusTextSender
    statustexts: list[tuple[float, int, str]]
    _fence_failsafe: FenceFailsafe
    gcs_heartbeat_s: float | None
    _est_cache: VehicleState | None
    _est_cache_t: float | None

    if TYPE_CHECKING:
        # sitl/autopilot/core.py
        @property
        def t_s(self) -> float: ...
        @property
        def time_boot_ms(self) -> int: ...
        @property
        def time_usec(self) -> int: ...
        @property
        def armed(self) -> bool: ...
        def send(self, msg: Any) -> None: ...
        def _event(self, text: str) -> None: ...
        def _ack(self, cmd: CommandArgs, result: int) -> None: ...
        def p(self, name: str) -> float: ...
        def _estimate(self) -> VehicleState: ...

        # sitl/autopilot/flight_modes.py
        def custom_mode(self) -> int: ...
        def base_mode(self) -> int: ...
        def system_status(self) -> int: ...
        def landed_state(self) -> int: ...
        def _cmd_set_mode(self, cmd: CommandArgs) -> None: ...
        def _set_mode(self, name: str) -> None: ...

        # sitl/autopilot/commands.py
        def _set_home_ned(self, ned: np.ndarray) -> None: ...

        # sitl/autopilot/arming.py
        def _cmd_arm_disarm(self, cmd: CommandArgs) -> None: ...
        def _arming_refusal(self) -> str | None: ...
        def _arm(self, text: str | None = None) -> None: ...
        def _disarm(self, text: str, before_text: Callable[[], None] | None = None) -> None: ...

        # sitl/link/telemetry.py
        def _msg_heartbeat(self) -> Any: ...
        def _msg_attitude_quaternion(self) -> Any: ...
        def _msg_global_position_int(self) -> Any: ...
        def _msg_home_position(self) -> Any: ...
        def _msg_gps_global_origin(self) -> Any: ...
        def _cmd_set_message_interval(self, cmd: CommandArgs) -> None: ...
        def _cmd_get_message_interval(self, cmd: CommandArgs) -> None: ...
        def _cmd_request_message(self, cmd: CommandArgs) -> None: ...
        def _cmd_request_capabilities(self, cmd: CommandArgs) -> None: ...

        # sitl/autopilot/external_control.py
        def _offboard_signal_ok(self) -> bool: ...

        # sitl/autopilot/position_reference.py
        def _xy_cruise_m_s(self) -> float: ...
        def _v_up_m_s(self) -> float: ...
        def _v_dn_m_s(self) -> float: ...
        def _land_speed_m_s(self) -> float: ...
        def _acc_m_s2(self) -> float: ...
        def _start_ref(self, s: VehicleState) -> None: ...
        def _hold_here(self) -> None: ...
        def _ref_step(self, dt: float, v_xy: float, v_up: float, v_dn: float) -> Setpoint: ...
        def _cruise_step(self, dt_s: float) -> Setpoint: ...
        def _ref_reached(self, tol_m: float = 0.3) -> bool: ...

        # sitl/autopilot/return_and_land.py
        def _rtl_climb_z_ned(self, pos_ned_m: np.ndarray) -> float: ...
        def _land_step(self, dt_s: float) -> Setpoint | None: ...
        def _rtl_step(self, dt_s: float) -> Setpoint | None: ...

        # sitl/mission/mode.py
        @property
        def mission_items(self) -> list[MissionItem]: ...
        def _mission_has_nav_items(self) -> bool: ...
        def _enter_mission(self) -> None: ...
        def _cmd_mission_start(self, cmd: CommandArgs) -> None: ...
        def _cmd_set_mission_current(self, cmd: CommandArgs) -> None: ...
        def _cmd_pause_continue(self, cmd: CommandArgs) -> None: ...

        # sitl/autopilot/camera.py
        def _cmd_image_start_capture(self, cmd: CommandArgs) -> None: ...
        def _cmd_image_stop_capture(self, cmd: CommandArgs) -> None: ...

        # sitl/autopilot/arming.py
        @property
        def px4_armable(self) -> bool: ...

        # sitl/autopilot/ardupilot/boot.py
        @property
        def ekf_ready(self) -> bool: ...
        @property
        def booting(self) -> bool: ...
        @property
        def origin_set(self) -> bool: ...
