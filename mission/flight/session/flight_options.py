"""What a flight (offboard / GUIDED, or the uploaded mission in AUTO) is asked to do, and what it gives back."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the CLI reads the bounds below before any flight: nothing heavy at import
    import numpy as np

    from mission.flight.report.flightlog import FlightLog

#: the gains flown unless asked otherwise, per autopilot: (velocity form K 1/s, position form G, heading K_yaw 1/s).
#: PX4 (docs/flight.md, "Position and heading feedback"): whole default crane on real PX4 SIH 0.96-1.10 m max without,
#: 0.32-0.60 m with K = 3, K_yaw = 2. ArduPilot, the position form only (position_feedback.py): real ArduCopter 0.22 m
#: without, 0.16 m with G = 0.8 (0.18 m with 0.5), heading 0.021 -> 0.017 rad; 0.12 m with the setpoints also sent
#: 30 ms ahead (SEND_AHEAD_S, the default).
DEFAULT_GAINS = {"px4": (3.0, 0.0, 2.0), "ardupilot": (0.0, 0.8, 2.0)}
#: the largest position-form gain accepted: the small-gain bound is 1 (position_feedback.py)
MAX_OFFSET_GAIN = 0.9
#: the largest gain accepted (1/s): on real PX4 SIH K = 4 was already worse than 3 (noise fed back)
MAX_GAIN_PER_S = 5.0
#: how early each autopilot's setpoint is sent by default (vehicle s; SetpointStreaming.send_ahead_s, `mission fly
#: --send-ahead S`). Both autopilots fly a setpoint from the moment it arrives (PX4 stamps an offboard setpoint on
#: receipt; ArduCopter's set_destination_posvelaccel ignores time_boot_ms and moves the target on at its own
#: velocity), so a setpoint for t that arrives at t + d leaves the vehicle d behind the plan, and the feedback loop
#: on the estimate runs with d more delay; 30 ms covers the link and the client's own latency on both, and the
#: built-in flavours model the same receipt timing (docs/flight.md "Send-ahead" has the measured effect).
SEND_AHEAD_S: dict[str, float] = {"px4": 0.03, "ardupilot": 0.03}
#: the most --send-ahead takes (s): more than a few setpoint periods is no latency
MAX_SEND_AHEAD_S = 0.1


@dataclass
class FlightOptions:
    rate_hz: float = 50.0
    end: str = "land"  # "land" (at the end point, which is the take-off point) or "rtl"
    max_home_offset_m: float = 20.0
    climb_speed_m_s: float = 1.5
    settle_s: float = 1.0  # at rest at the trajectory start before it runs, and at its end
    pre_stream_s: float = 1.2  # PX4: setpoints streamed before OFFBOARD (real PX4 refuses without a stream)
    wait_landed: bool = True
    arm_timeout_s: float = 180.0
    capture: bool = True  # MAV_CMD_IMAGE_START_CAPTURE at the middle of every viewpoint hover
    #: before arming, check that the vehicle will take the images (camera_check.py); False: --no-camera, no image
    #: asked for or judged
    require_camera: bool = True
    speedup_hint: float = 1.0
    link_timeout_s: float = 3.0
    link_back_wait_s: float = 10.0  # after a link loss: how long (wall) to watch for it to come back
    stall_after_tau_s: float | None = None  # testing the watchdog: the source stops producing at this tau
    #: message ids to switch off (SET_MESSAGE_INTERVAL -1) on this link: less to parse when the SITL shares our
    #: process (its GIL); never needed on a real vehicle
    quiet_streams: tuple[int, ...] = ()
    #: client-side position feedback (position_feedback.py), velocity form: K (1/s) times the position error added
    #: to the velocity sent; 0 = off, None = the autopilot's default (DEFAULT_GAINS); PX4 only
    position_feedback_gain_per_s: float | None = None
    #: position form: G (dimensionless, < 1) times the position error added to the position sent; 0 = off, None =
    #: the autopilot's default
    position_offset_gain: float | None = None
    #: each setpoint sent this long (s, vehicle clock) before the moment it is for; None = the autopilot's default
    #: (SEND_AHEAD_S)
    send_ahead_s: float | None = None
    #: the same for the heading: K wrap(yaw_ref - yaw_estimate) added to the yaw rate sent (1/s)
    yaw_feedback_gain_per_s: float | None = None


@dataclass
class FlightResult:
    log: FlightLog
    flavour: str
    home_enu_m: np.ndarray | None  # the plan's anchor (offboard); None for a mission, which needs no plan to fly
    home_local_ned_m: np.ndarray
    inspection_t0_s: float  # autopilot time of trajectory time 0 (a mission: of MISSION_START)
    duration_s: float  # trajectory duration (a mission: MISSION_START to landed and disarmed)
    completed: bool
    images: int
    late_skipped: int
    limits: dict | None = None  # offboard: the vehicle limits read and the re-timing (flight JSON "limits")
    flown_plan: Any = None  # offboard: the plan as flown (re-timed to the vehicle's limits): report against it
