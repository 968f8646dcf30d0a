"""Autopilot state machine of the built-in SITL: PX4 (default) or ArduCopter behaviour over MAVLink.

Everything here runs on SIMULATED time (``sim.t_s``): time_boot_ms/time_usec in every message,
stream intervals, COM_OF_LOSS_T, GUID_TIMEOUT, auto-disarm, EKF-ready delay. The server
(`sitl/server.py`) owns the loop and the wall-clock pacing; this module never sleeps.

Ground truth for the behaviour is the pair of recordings in /work/shared/reference/
(``px4_sih_mavsdk_session`` and ``ardupilot_copter_pymavlink_session``); docs/sitl.md lists
what was matched and where the SITL deliberately differs.

Frames: local NED about home on the ground (the simulator's world frame), body FRD.

This module is the core: the vehicle's state, the dispatch of incoming messages and the control period. Each concept
is a mixin of its own module: flight_modes, commands, arming, telemetry, param_protocol, external_control (OFFBOARD /
GUIDED), position_reference, return_and_land, mission_mode, autopilot_camera, ardupilot_boot; geodesy holds the
origin's frame. What they share is declared once, for the type checker, in sitl/autopilot/state.py (the base class of
each). The PX4 / ArduCopter differences sit beside each other in each handler, as the recordings show them.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mavshared.frames import LocalTangentPlane
from sitl.autopilot.ardupilot.boot import ArduCopterBoot
from sitl.autopilot.arming import PX4_ESTIMATE_READY_S, Arming
from sitl.autopilot.camera import CAMERA_COMPONENT_ID, AutopilotCamera
from sitl.autopilot.commands import CommandArgs, Commands
from sitl.autopilot.external_control import ExternalControl, ExternalTarget
from sitl.autopilot.fence_failsafe import FenceFailsafe
from sitl.autopilot.flight_modes import BEHAVIOUR, FlightModes
from sitl.autopilot.param_service import ParamProtocol
from sitl.autopilot.param_table import AP_PARAMS, PX4_PARAMS
from sitl.autopilot.position_reference import PositionReference
from sitl.autopilot.return_and_land import ReturnAndLand
from sitl.link.statustext import SEV_CRITICAL, StatusTextSender
from sitl.link.stream_rates import AP_DEFAULT_RATES_HZ, PX4_DEFAULT_RATES_HZ
from sitl.link.telemetry import Stream, Telemetry
from sitl.mission.mode import MissionMode
from sitl.vehicle.reference import FeedforwardEstimator
from sitl.vehicle.simulator import Setpoint

if TYPE_CHECKING:
    from sitl.mission.server import MissionServer
    from sitl.vehicle.dynamics import VehicleState

EVENTS_KEPT = 10000  # the newest events Autopilot.events keeps


@dataclass
class AutopilotConfig:
    """Static configuration. ``ekf_ready_delay_s``: ArduPilot flavour refuses to arm before this SIM time
    (the real ArduCopter took ~41 s of boot in the recording; we default to 2 s to keep tests fast).
    ``offboard_min_stream_s``: extra PX4 requirement of an uninterrupted setpoint stream before OFFBOARD
    may be entered; 0 = PX4's real behaviour (the recording shows OFFBOARD accepted 6 ms after the
    first setpoint, which MAVSDK's ``offboard.start()`` relies on)."""

    flavour: str = "px4"
    home_lat_deg: float = 31.2304
    home_lon_deg: float = 121.4737
    home_alt_m: float = 10.0
    system_id: int = 1
    component_id: int = 1
    ekf_ready_delay_s: float = 2.0
    #: PX4 flavour: arming refused (TEMPORARILY_REJECTED) before this vehicle time, as the real PX4 SIH's estimate
    #: is not ready before it
    px4_estimate_ready_s: float = PX4_ESTIMATE_READY_S
    offboard_min_stream_s: float = 0.0
    rates_hz: dict[str, float] | None = None  # overrides of the flavour's default stream rates
    params: dict[str, float] | None = None  # overrides of parameter defaults


class Autopilot(
    Commands,
    FlightModes,
    Arming,
    Telemetry,
    ParamProtocol,
    ExternalControl,
    PositionReference,
    ReturnAndLand,
    MissionMode,
    AutopilotCamera,
    ArduCopterBoot,
):
    """PX4 / ArduCopter-like autopilot on top of a `Simulator`.

    ``send(msg)`` transmits a pymavlink message built with ``mav`` (the endpoint's MAVLink encoder).
    Call ``handle(msg)`` for every received message and ``update()`` once per control period
    (before stepping the simulator with ``setpoint``), then ``send_telemetry()``.
    """

    def __init__(self, sim: Any, config: AutopilotConfig, send: Callable[[Any], None], mav: Any):
        if config.flavour not in ("px4", "ardupilot"):
            raise ValueError(f"autopilot: '{config.flavour}' is not px4 or ardupilot")
        self.sim = sim
        self.cfg = config
        self.flavour = config.flavour
        self.px4 = config.flavour == "px4"
        self.mav = mav
        self._send_raw = send
        self.home_lat_deg = config.home_lat_deg
        self.home_lon_deg = config.home_lon_deg
        self.home_alt_m = config.home_alt_m
        self.home_ned_m = np.zeros(3)
        self.tangent_plane = LocalTangentPlane(config.home_lat_deg, config.home_lon_deg, config.home_alt_m)
        self._unix_epoch_offset_s = time.time()
        # parameters
        self.param_table = PX4_PARAMS if self.px4 else AP_PARAMS
        self.params: dict[str, float] = {k: float(v[0]) for k, v in self.param_table.items()}
        for k, v in (config.params or {}).items():
            if k not in self.params:
                raise ValueError(f"params: unknown parameter '{k}' for {self.flavour}")
            self.params[k] = float(v)
        # streams
        rates = dict(PX4_DEFAULT_RATES_HZ if self.px4 else AP_DEFAULT_RATES_HZ)
        rates.update(config.rates_hz or {})
        self._default_rates_hz = dict(rates)
        self.streams: dict[str, Stream] = {}
        for name, hz in rates.items():
            self._set_stream(name, hz)
        # state machine
        self.mode = "AUTO.LOITER" if self.px4 else "STABILIZE"
        self.landed = True
        self._took_off_since_arm = False
        self._armed_at_s = 0.0
        self._on_ground_since_s: float | None = 0.0
        self._setpoint: Setpoint | None = None
        self._ref_pos = np.zeros(3)
        self._ref_vel = np.zeros(3)
        self._goal = np.zeros(3)
        self._yaw_hold = 0.0
        self._rtl_phase = "climb"
        self._takeoff_alt_m = 0.0
        self._ext: ExternalTarget | None = None
        self._ext_stream_start_s: float | None = None
        self._ext_timed_out = False
        self._ff = FeedforwardEstimator()
        self._ap_guided_takeoff = False
        self._executor = None
        self._executor_items_key = None
        self._init_camera()
        self._mission_started = False
        self._mission_land = False
        self._ekf_announced = False
        self._ap_boot_done: set[str] = set()  # ArduCopter boot phases passed (AP_BOOT_REAL_S)
        self._next_rtl_estimate_s = 0.0  # PX4: the navigator's next RTL destination computation
        self._descend_no_rc = False  # PX4 offboard-loss action 0..2 without RC: descending in POSCTL
        self._failsafe_left_mode = None  # PX4: the mode a failsafe left, shown again once disarmed
        self._mission_finished_announced = False
        # (sim time, text) of notable events, for tests and logs; bounded: a sender of malformed frames adds one per
        # frame, and an hour's soak must not grow
        self.events: deque[tuple[float, str]] = deque(maxlen=EVENTS_KEPT)
        self.handler_errors: Counter[str] = Counter()  # "MSG: ExcType" -> count of exceptions a message raised
        # one STATUSTEXT sender for the autopilot, its mission server and executor: (t_s, severity, text) in .sent
        self._statustext = StatusTextSender(self.send, self.mav, self.flavour, lambda: self.t_s)
        self.statustexts = self._statustext.sent
        self._fence_failsafe = FenceFailsafe(self.px4)  # GF_* / FENCE_* on the uploaded fence
        self.gcs_heartbeat_s: float | None = None
        self.xy_speed_override_m_s: float | None = None
        self._control_dt_s = 0.01
        self._pending_failsafe: tuple[str, float] | None = None
        self._est_cache = None
        self._est_cache_t = None
        self._mission_server = None
        self._init_mission_server()
        self._hold_here()

    @property
    def t_s(self) -> float:
        return float(self.sim.t_s)

    @property
    def time_boot_ms(self) -> int:
        return int(round(self.t_s * 1000.0)) & 0xFFFFFFFF

    @property
    def time_usec(self) -> int:
        return int(round(self.t_s * 1e6))

    @property
    def armed(self) -> bool:
        return bool(self.sim.armed)

    @property
    def setpoint(self) -> Setpoint | None:
        """The setpoint to fly until the next ``update()``."""
        return self._setpoint

    @property
    def mission_server(self) -> MissionServer | None:
        return self._mission_server

    def send(self, msg: Any) -> None:
        self._send_raw(msg)

    def _event(self, text: str) -> None:
        self.events.append((self.t_s, text))

    def _ack(self, cmd: CommandArgs, result: int) -> None:
        self.send(self.mav.command_ack_encode(cmd.command, result, 0, 0, cmd.src_system, cmd.src_component))

    def p(self, name: str) -> float:
        return self.params[name]

    def _estimate(self) -> VehicleState:
        """State estimate, cached per simulated instant (many messages per tick read it)."""
        t = self.sim.t_s
        if self._est_cache is None or self._est_cache_t != t:
            self._est_cache = self.sim.estimate()
            self._est_cache_t = t
        return self._est_cache

    def handle(self, msg: Any) -> None:
        """Dispatch one received message (never raises: a bad message is dropped)."""
        try:
            self._handle(msg)
        except Exception as exc:  # a malformed field must not stop the vehicle
            self.handler_errors[f"{msg.get_type()}: {type(exc).__name__}"] += 1
            self._event(f"error handling {msg.get_type()}: {exc!r}")

    def _addressed_to_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.cfg.system_id) and tc in (0, self.cfg.component_id)

    def _handle(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "MISSION_COUNT" and self.booting and self._addressed_to_us(msg):
            # AP_Mission::init has not sized the store yet: "Only 0 items are supported" (real, MISSION_COUNT 3)
            self.send(
                self.mav.mission_ack_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), 4, int(getattr(msg, "mission_type", 0))
                )
            )  # MAV_MISSION_NO_SPACE
            self._statustext("Only 0 items are supported", SEV_CRITICAL)
            return
        if self._mission_server is not None and t.startswith("MISSION_"):
            if self._mission_server.handle(msg):
                return
        if (
            t in ("COMMAND_LONG", "COMMAND_INT")
            and self.onboard_camera is not None
            and getattr(msg, "target_system", 0) in (0, self.cfg.system_id)
            and getattr(msg, "target_component", 0) in (0, CAMERA_COMPONENT_ID)
        ):
            # PX4 forwards commands for its camera (and broadcasts) to the camera's link
            self.to_camera(msg)
            if msg.target_component == CAMERA_COMPONENT_ID:
                return
        if t == "HEARTBEAT":
            if msg.get_srcSystem() != self.cfg.system_id:
                self.gcs_heartbeat_s = self.t_s
            return
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._addressed_to_us(msg):
                return
            self._on_command(msg)
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            if self._addressed_to_us(msg):
                self._on_position_target_local(msg)
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            if self._addressed_to_us(msg):
                self._on_position_target_global(msg)
        elif t == "SET_MODE":
            if self._addressed_to_us(msg) or getattr(msg, "target_system", 0) == self.cfg.system_id:
                self._on_set_mode_msg(msg)
        elif t == "PARAM_REQUEST_LIST":
            if self._addressed_to_us(msg):
                self._on_param_request_list()
        elif t == "PARAM_REQUEST_READ":
            if self._addressed_to_us(msg):
                self._on_param_read(msg)
        elif t == "PARAM_SET":
            if self._addressed_to_us(msg):
                self._on_param_set(msg)
        elif t == "REQUEST_DATA_STREAM":
            if not self.px4 and self._addressed_to_us(msg):
                self._on_request_data_stream(msg)
        elif t == "TIMESYNC":
            if msg.tc1 == 0:
                self.send(self.mav.timesync_encode(int(self.t_s * 1e9), msg.ts1))

    def update(self, dt_s: float) -> Setpoint | None:
        """Advance the state machine by one control period (``dt_s`` of sim time) and return the setpoint."""
        self._control_dt_s = dt_s
        if self._mission_server is not None:
            try:
                self._mission_server.tick()
            except Exception as exc:
                self.handler_errors[f"mission server tick: {type(exc).__name__}"] += 1
                self._event(f"mission server tick error: {exc!r}")
        if not self.px4 and len(self._ap_boot_done) < 3:
            self._ap_boot_step()
        if self.px4:
            self._px4_rtl_estimate()
        if not self.px4:
            self._announce_ekf_ready()
        self._update_landed()
        self._check_auto_disarm()
        self._run_pending_failsafe()
        self._fence_failsafe.step(self)
        if self.camera.capturing:
            s = self._estimate()
            self.camera.tick(self.t_s, s.pos_ned_m, self._camera_quat_wxyz(s))
        self._tick_camera()
        if not self.armed:
            self._setpoint = None
            return None
        beh = BEHAVIOUR[self.mode]
        if self._descend_no_rc:
            beh = "land"
        sp: Setpoint | None
        if beh == "hold":
            sp = None if self.landed else self._cruise_step(dt_s)
        elif beh == "takeoff":
            sp = self._ref_step(
                dt_s, self._xy_cruise_m_s(), self.p("MPC_TKO_SPEED") if self.px4 else self._v_up_m_s(), self._v_dn_m_s()
            )
            if self._ref_reached():
                goal = self._goal.copy()
                self._set_mode("AUTO.LOITER")
                self._goal = goal  # hold at the takeoff point, not where the vehicle was when it got there
        elif beh == "land":
            sp = self._land_step(dt_s)
        elif beh == "rtl":
            sp = self._rtl_step(dt_s)
        elif beh == "mission":
            sp = self._mission_step(dt_s)
        else:
            sp = self._external_step(dt_s)
        self._setpoint = sp
        return sp
