"""Client-side position and heading feedback: the offboard/GUIDED setpoint corrected by the vehicle's own position
error e = p_setpoint - p_estimate, bounded, from a fresh estimate only, in the form each autopilot's loop takes safely;
and the yaw rate by K_yaw wrap(yaw_setpoint - yaw_estimate). On by default (flight_options.DEFAULT_GAINS).

- PX4, velocity form: v_sent = v_planned + K e (K in 1/s). PX4's offboard position loop (MulticopterPositionControl,
  vel_sp = vel_ff + MPC_XY_P e, MPC_XY_P 0.95 1/s) has no input shaper: K adds to its P gain. It lets its estimate
  wander from the setpoint when EKF2's velocity is off and GPS fusion pulls the position back (docs/sitl.md, "The
  estimate, measured"): hovering on real PX4 SIH 0.29-0.49 m RMS off the setpoint, 0.10-0.15 m with K = 3.
- ArduPilot, position form: p_sent = p_planned + G e (G dimensionless). ArduCopter's GUIDED shapes the target it is
  sent (AC_PosControl input_pos_vel_accel_*: a jerk-limited sqrt controller, linear only within
  WPNAV_ACCEL_Z^3 / PSC_JERK_Z^2 = 4 cm vertically): a velocity that disagrees with the target's position runs its
  desired state past the target, and the velocity form became a limit cycle after one kick. Measured on the real
  ArduCopter, hovering, a 0.3 m step in the held position with K = 3: 1.76 m peak to peak, undamped (the built-in
  flavour 1.93 m). In the position form the loop is ArduCopter's own position step response (4 % overshoot) times G:
  by the small-gain theorem it is stable for any G < 1 whatever the kick (the built-in flavour: G = 0.8 settles
  after 0.3-2 m kicks on every axis, G = 1 cycles 0.18 m vertically). It divides a steady error by 1 + G.
Whole-crane figures per form: docs/flight.md, "Position and heading feedback".
"""

from __future__ import annotations

import numpy as np

from mavshared.frames import wrap_pi
from mission.flight.session.flight_options import DEFAULT_GAINS

#: the position form's offset is at most this (m): a wrong or jumping estimate cannot move the target far
DEFAULT_OFFSET_LIMIT_M = 0.5
#: the feedback's velocity is at most this (m/s): a wrong or jumping estimate cannot command a dash. 1 m/s capped
#: 1,479 setpoints of the crane's fast legs on real PX4 (2.7 m/s, 0.8 m behind: max 0.83 m); 2 m/s gave 0.58 m
DEFAULT_LIMIT_M_S = 2.0
#: the yaw feedback's rate is at most this (rad/s): the crane's turns peak at 0.36 rad/s
DEFAULT_YAW_LIMIT_RAD_S = 0.2
#: an estimate further than this (s of vehicle time) from the setpoint's moment is not fed back: a stalled telemetry
#: stream is no position
MAX_ESTIMATE_AGE_S = 0.1


def default_gains(flavour: str | None) -> tuple[float, float, float]:
    """(velocity-form K 1/s, position-form G, heading K_yaw 1/s) flown on ``flavour`` when the flight does not say:
    none on an autopilot they were not measured on."""
    return DEFAULT_GAINS.get(flavour or "", (0.0, 0.0, 0.0))


def carried_error_ned(
    setpoint_pos_ned_m: np.ndarray,
    estimate_pos_ned_m: np.ndarray | None,
    estimate_age_s: float,
    estimate_vel_ned_m_s: np.ndarray | None = None,
) -> np.ndarray | None:
    """p_setpoint - p_estimate in local NED (m), the estimate carried to the setpoint's moment with its velocity.

    ``estimate_age_s`` is the setpoint's time minus the estimate's (vehicle clock). It is negative when the newest
    LOCAL_POSITION_NED is a few ms younger than the setpoint's grid time (the setpoint goes out up to one period
    after it was due): both signs are used. Carried, p + v age, an estimate 30 ms old at 2.7 m/s does not read as
    8 cm of lag. None without an estimate, or one more than MAX_ESTIMATE_AGE_S from the setpoint's time either way
    (a stalled stream, a clock reset), or a non-finite one."""
    if estimate_pos_ned_m is None or not abs(estimate_age_s) <= MAX_ESTIMATE_AGE_S:
        return None
    estimate = np.asarray(estimate_pos_ned_m, dtype=float)
    if estimate_vel_ned_m_s is not None and np.all(np.isfinite(estimate_vel_ned_m_s)):
        estimate = estimate + np.asarray(estimate_vel_ned_m_s, dtype=float) * estimate_age_s
    err = np.asarray(setpoint_pos_ned_m, dtype=float) - estimate
    return err if np.all(np.isfinite(err)) else None


def _capped(v: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    return v * (limit / norm) if norm > limit else v


def feedback_velocity_ned(
    setpoint_pos_ned_m: np.ndarray,
    estimate_pos_ned_m: np.ndarray | None,
    estimate_age_s: float,
    gain_per_s: float,
    limit_m_s: float = DEFAULT_LIMIT_M_S,
    estimate_vel_ned_m_s: np.ndarray | None = None,
) -> np.ndarray:
    """The velocity form (PX4): K (p_setpoint - p_estimate) in local NED (m/s), its norm capped at ``limit_m_s``;
    zero when the gain is 0 or there is no usable estimate (``carried_error_ned``)."""
    err = carried_error_ned(setpoint_pos_ned_m, estimate_pos_ned_m, estimate_age_s, estimate_vel_ned_m_s)
    if gain_per_s <= 0.0 or err is None:
        return np.zeros(3)
    return _capped(gain_per_s * err, limit_m_s)


def feedback_offset_ned(
    setpoint_pos_ned_m: np.ndarray,
    estimate_pos_ned_m: np.ndarray | None,
    estimate_age_s: float,
    gain: float,
    limit_m: float = DEFAULT_OFFSET_LIMIT_M,
    estimate_vel_ned_m_s: np.ndarray | None = None,
) -> np.ndarray:
    """The position form (ArduPilot): G (p_setpoint - p_estimate) in local NED (m), added to the position sent, its
    norm capped at ``limit_m``; zero when G is 0 or there is no usable estimate (``carried_error_ned``)."""
    err = carried_error_ned(setpoint_pos_ned_m, estimate_pos_ned_m, estimate_age_s, estimate_vel_ned_m_s)
    if gain <= 0.0 or err is None:
        return np.zeros(3)
    return _capped(gain * err, limit_m)


def within_speed(planned_vel_ned_m_s: np.ndarray, feedback_ned_m_s: np.ndarray, speed_limit_m_s: float) -> np.ndarray:
    """The feedback shortened so that planned + feedback is at most ``speed_limit_m_s`` fast: the plan keeps the
    vehicle's configured speed (vehicle.max_speed_m_s) and the feedback must not raise it. On real PX4 the crane
    flown with K = 3 and no such bound went 3.48 m/s on a 3 m/s vehicle.

    Across the planned velocity a correction costs speed only to second order (0.3 m/s sideways at 2.97 m/s adds
    0.015 m/s), along it to first order: so the part across (sideways, vertical) is kept and only the part along the
    planned velocity that speeds the vehicle up is shortened, to what is left of the limit. Scaling the whole vector
    instead cut the vertical correction with the along-track one on every leg flown at the limit (real PX4: 0.28 m
    vertical at 2.97 m/s, R7 -> R6). Slowing down is never shortened; without a planned velocity the norm is capped.
    The setpoint stream passes the planned velocity minus the estimate's bias (``velocity_estimate_bias_ned``):
    what the vehicle's position will do with it."""
    v, fb = np.asarray(planned_vel_ned_m_s, dtype=float), np.asarray(feedback_ned_m_s, dtype=float)
    if float(np.dot(v + fb, v + fb)) <= speed_limit_m_s**2:
        return fb
    speed = float(np.linalg.norm(v))
    if speed < 1e-6:
        return _capped(fb, speed_limit_m_s)
    u = v / speed
    along = float(np.dot(fb, u))
    across = fb - along * u
    slower = speed + min(along, 0.0)  # the speed along the plan before any speeding up
    q = float(np.linalg.norm(across))
    room_across = float(np.sqrt(max(speed_limit_m_s**2 - slower**2, 0.0)))
    if q > room_across:
        across, q = across * (room_across / q), room_across
    if along > 0.0:
        along = float(np.clip(np.sqrt(max(speed_limit_m_s**2 - q * q, 0.0)) - speed, 0.0, along))
    return along * u + across


def within_pass_speed(
    planned_vel_ned_m_s: np.ndarray, base_ned_m_s: np.ndarray, feedback_ned_m_s: np.ndarray, speed_limit_m_s: float
) -> np.ndarray:
    """The feedback changed so that ``base + feedback`` is at most ``speed_limit_m_s`` fast, where ``base`` is what
    the vehicle's position moves at without it: the planned velocity, plus the autopilot's own position P term on
    the same error (PX4: vel_sp = v_sent + MPC_XY_P e), minus the velocity estimate's bias. Through an exposure
    the speed is the blur (mission/planning/camera.py), so unlike ``within_speed`` the feedback may slow the vehicle
    below base, cancelling the autopilot's P term and the bias: along the planned velocity the total is at most the
    limit either way (the pass's timing kept first), across it keeps what room the limit leaves. Without a planned
    velocity the total's norm is capped."""
    v = np.asarray(planned_vel_ned_m_s, dtype=float)
    base, fb = np.asarray(base_ned_m_s, dtype=float), np.asarray(feedback_ned_m_s, dtype=float)
    total = base + fb
    if float(np.dot(total, total)) <= speed_limit_m_s**2:
        return fb
    speed = float(np.linalg.norm(v))
    if speed < 1e-6:
        return _capped(total, speed_limit_m_s) - base
    u = v / speed
    along = float(np.clip(np.dot(total, u), -speed_limit_m_s, speed_limit_m_s))
    across = total - float(np.dot(total, u)) * u
    q = float(np.linalg.norm(across))
    room = float(np.sqrt(max(speed_limit_m_s**2 - along * along, 0.0)))
    if q > room:
        across = across * (room / q)
    return along * u + across - base


#: the window (s of vehicle time) over which the velocity estimate is compared with its own position's rate
VELOCITY_BIAS_WINDOW_S = 0.5
#: the velocity estimate's bias is taken as at most this (m/s): more is a position reset, not a drift
VELOCITY_BIAS_LIMIT_M_S = 0.5


def velocity_estimate_bias_ned(
    t_s: np.ndarray, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray, window_s: float = VELOCITY_BIAS_WINDOW_S
) -> np.ndarray:
    """How far the autopilot's velocity estimate runs ahead of its own position estimate (m/s, local NED): the
    mean estimated velocity over the last ``window_s`` minus the position's displacement over it / its span (both
    means over the same window, so a lag cancels), its norm capped at ``VELOCITY_BIAS_LIMIT_M_S``; zero with less
    than 80 % of the window.

    Why: the autopilot's loop regulates its velocity estimate to what we send, so the vehicle's position moves at
    the sent velocity minus this bias. On real PX4 SIH the EKF's velocity is 0.24-0.31 m/s RMS off its simulator's
    truth on the crane's fast legs (0.5-0.7 m/s ahead through L1 -> L2 in the flights over 0.5 m of error); this bias
    follows that error (correlation 0.88-0.92 against the SIH ground truth, HIL_STATE_QUATERNION, 0.5 s window), the
    residual 0.10-0.14 m/s RMS (docs/flight.md, "The speed bound")."""
    t, p, v = np.asarray(t_s, dtype=float), np.asarray(pos_ned_m, dtype=float), np.asarray(vel_ned_m_s, dtype=float)
    if len(t) < 3:
        return np.zeros(3)
    m = t >= t[-1] - window_s
    t, p, v = t[m], p[m], v[m]
    span = float(t[-1] - t[0])
    if len(t) < 3 or span < 0.8 * window_s or not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
        return np.zeros(3)
    mean_vel = np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0) / span
    return _capped(mean_vel - (p[-1] - p[0]) / span, VELOCITY_BIAS_LIMIT_M_S)


def feedback_yaw_rate_ned(
    yaw_ref_ned_rad: float,
    yaw_estimate_ned_rad: float | None,
    estimate_age_s: float,
    gain_per_s: float,
    yaw_rate_estimate_rad_s: float = 0.0,
    limit_rad_s: float = DEFAULT_YAW_LIMIT_RAD_S,
) -> float:
    """K wrap(yaw_ref - yaw_estimate) (rad/s), added to the yaw rate feedforward: the heading's own client-side loop.

    Both autopilots add the setpoint's yaw rate to their attitude loop's rate command (PX4 AttitudeControl's
    yawspeed feedforward; ArduCopter's ANGLE_RATE auto-yaw), so this raises the heading loop's gain around the
    vehicle's own estimate, which lags the plan by 0.18 s^2 x yaw acceleration on the crane's 180 deg turn
    (docs/flight.md, "Targets not met"). The estimate (ATTITUDE) is carried to the setpoint's moment with its yaw
    rate; none for a gain of 0, no estimate, or one further than MAX_ESTIMATE_AGE_S from the setpoint's time."""
    if gain_per_s <= 0.0 or yaw_estimate_ned_rad is None or not abs(estimate_age_s) <= MAX_ESTIMATE_AGE_S:
        return 0.0
    rate = float(yaw_rate_estimate_rad_s) if np.isfinite(yaw_rate_estimate_rad_s) else 0.0
    err = wrap_pi(float(yaw_ref_ned_rad) - (float(yaw_estimate_ned_rad) + rate * estimate_age_s))
    if not np.isfinite(err):
        return 0.0
    return float(np.clip(gain_per_s * err, -limit_rad_s, limit_rad_s))


def within_pass_heading(
    yaw_ned_rad: float,
    yaw_rate_ned_rad_s: float,
    yaw_estimate_ned_rad: float | None,
    estimate_age_s: float,
    own_gain_per_s: float,
    limit_rad_s: float,
    yaw_rate_estimate_rad_s: float = 0.0,
) -> tuple[float, float]:
    """(heading, yaw rate) to send through a pass so that the yaw rate commanded is at most ``limit_rad_s``: the rate
    sent (the plan's, the heading feedback's) capped, and the heading sent at most the rest of the limit over the
    autopilot's own heading gain from its estimate (PX4's attitude loop turns at MC_YAW_P x the heading error on top
    of the rate sent): a heading error left at the pass (the camera a few cm off its point) waits until after it. The
    estimate is carried to the setpoint's moment with its yaw rate; without a usable one (MAX_ESTIMATE_AGE_S) or an
    own gain the heading goes as planned."""
    rate = float(np.clip(yaw_rate_ned_rad_s, -limit_rad_s, limit_rad_s))
    if own_gain_per_s <= 0.0 or yaw_estimate_ned_rad is None or not abs(estimate_age_s) <= MAX_ESTIMATE_AGE_S:
        return float(yaw_ned_rad), rate
    w = float(yaw_rate_estimate_rad_s) if np.isfinite(yaw_rate_estimate_rad_s) else 0.0
    here = float(yaw_estimate_ned_rad) + w * estimate_age_s
    room = max(limit_rad_s - abs(rate), 0.0) / own_gain_per_s
    step = float(np.clip(wrap_pi(float(yaw_ned_rad) - here), -room, room))
    return float(wrap_pi(here + step)), rate
