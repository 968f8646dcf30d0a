"""Client-side position and heading feedback: the offboard/GUIDED velocity feedforward corrected by the vehicle's own
position error, v_sent = v_planned + K (p_setpoint - p_estimate), and its yaw rate by K_yaw (yaw_setpoint -
yaw_estimate), bounded, from a fresh estimate only. On by default (DEFAULT_GAINS_PER_S).

Why: PX4's position loop (MulticopterPositionControl, vel_sp = vel_ff + MPC_XY_P e, MPC_XY_P 0.95 1/s) lets its
estimate wander from the setpoint when EKF2's velocity is off and GPS fusion pulls the position back (docs/sitl.md,
"The estimate, measured"): hovering on real PX4 SIH the estimate sat 0.29-0.49 m RMS off the setpoint, with this
feedback at K = 3 1/s 0.10-0.15 m. The whole crane (docs/flight.md, "Position and heading feedback"): real PX4
0.32-0.60 m max / 0.13-0.15 m RMS / 18 of 18 viewpoints against 0.96-1.10 m / 0.39-0.41 m / 10-16; real
ArduCopter 0.09 m against 0.22 m.
"""

from __future__ import annotations

import numpy as np

from mission.frames import wrap_pi

#: the gains flown unless asked otherwise (1/s), per autopilot: (position, heading). Measured on the real autopilots'
#: whole default crane (docs/flight.md, "Position and heading feedback"): PX4 SIH 0.96-1.10 m max without,
#: 0.32-0.60 m with; ArduCopter 0.22 m without, 0.09 m with K = 3, K_yaw = 2 (heading 0.017 rad against 0.023 with
#: K_yaw = 0). Off on ArduPilot for now: the built-in ArduCopter flavour fell into a 0.8 m vertical limit cycle
#: (period 4.6 s, the feedback saturated at 2 m/s) with it, in 3 of its flights in a parallel suite run, where the
#: real one held 0.06-0.09 m; a crew flies it with --position-feedback 3 --yaw-feedback 2
DEFAULT_GAINS_PER_S = {"px4": (3.0, 2.0), "ardupilot": (0.0, 0.0)}
#: the largest gain accepted (1/s): on real PX4 SIH K = 4 was already worse than 3 (noise fed back)
MAX_GAIN_PER_S = 5.0
#: the feedback's velocity is at most this (m/s): a wrong or jumping estimate cannot command a dash. 1 m/s capped
#: 1,479 setpoints of the crane's fast legs on real PX4 (2.7 m/s, 0.8 m behind: max 0.83 m); 2 m/s gave 0.58 m
DEFAULT_LIMIT_M_S = 2.0
#: the yaw feedback's rate is at most this (rad/s): the crane's turns peak at 0.36 rad/s
DEFAULT_YAW_LIMIT_RAD_S = 0.2
#: an estimate further than this (s of vehicle time) from the setpoint's moment is not fed back: a stalled telemetry
#: stream is no position
MAX_ESTIMATE_AGE_S = 0.1


def default_gains_per_s(flavour: str | None) -> tuple[float, float]:
    """(position, heading) feedback gains (1/s) flown on ``flavour`` when the flight does not say: none on an
    autopilot it was not measured on."""
    return DEFAULT_GAINS_PER_S.get(flavour or "", (0.0, 0.0))


def feedback_velocity_ned(setpoint_pos_ned_m: np.ndarray, estimate_pos_ned_m: np.ndarray | None,
                          estimate_age_s: float, gain_per_s: float,
                          limit_m_s: float = DEFAULT_LIMIT_M_S,
                          estimate_vel_ned_m_s: np.ndarray | None = None) -> np.ndarray:
    """K (p_setpoint - p_estimate) in local NED (m/s), its norm capped at ``limit_m_s``.

    ``estimate_age_s`` is the setpoint's time minus the estimate's (vehicle clock). It is negative when the newest
    LOCAL_POSITION_NED is a few ms younger than the setpoint's grid time (the setpoint goes out up to one period
    after it was due): both signs are fed back. With the estimate's velocity the estimate is carried to the
    setpoint's moment, p + v age, so that an estimate 30 ms old at 2.7 m/s does not read as 8 cm of lag.
    Zero when the gain is 0, there is no estimate, or it is more than MAX_ESTIMATE_AGE_S away from the setpoint's
    time either way (a stalled stream, a clock reset)."""
    if gain_per_s <= 0.0 or estimate_pos_ned_m is None or not abs(estimate_age_s) <= MAX_ESTIMATE_AGE_S:
        return np.zeros(3)
    estimate = np.asarray(estimate_pos_ned_m, dtype=float)
    if estimate_vel_ned_m_s is not None and np.all(np.isfinite(estimate_vel_ned_m_s)):
        estimate = estimate + np.asarray(estimate_vel_ned_m_s, dtype=float) * estimate_age_s
    v = gain_per_s * (np.asarray(setpoint_pos_ned_m, dtype=float) - estimate)
    if not np.all(np.isfinite(v)):
        return np.zeros(3)
    norm = float(np.linalg.norm(v))
    return v * (limit_m_s / norm) if norm > limit_m_s else v


def within_speed(planned_vel_ned_m_s: np.ndarray, feedback_ned_m_s: np.ndarray, speed_limit_m_s: float) -> np.ndarray:
    """The feedback shortened (same direction) so that planned + feedback is at most ``speed_limit_m_s`` fast: the
    plan keeps the vehicle's configured speed (vehicle.max_speed_m_s) and the feedback must not raise it. On real
    PX4 the crane flown with K = 3 and no such bound went 3.48 m/s on a 3 m/s vehicle. Solves
    |v + s fb| = limit for the largest s in [0, 1]; 0 when the plan alone is already at the limit and fb adds."""
    v, fb = np.asarray(planned_vel_ned_m_s, dtype=float), np.asarray(feedback_ned_m_s, dtype=float)
    if float(np.dot(v + fb, v + fb)) <= speed_limit_m_s ** 2:
        return fb
    a, b, c = float(np.dot(fb, fb)), float(np.dot(v, fb)), float(np.dot(v, v)) - speed_limit_m_s ** 2
    disc = b * b - a * c
    if a <= 0.0 or disc < 0.0:
        return np.zeros(3)
    return fb * float(np.clip((-b + np.sqrt(disc)) / a, 0.0, 1.0))


def feedback_yaw_rate_ned(yaw_ref_ned_rad: float, yaw_estimate_ned_rad: float | None, estimate_age_s: float,
                          gain_per_s: float, yaw_rate_estimate_rad_s: float = 0.0,
                          limit_rad_s: float = DEFAULT_YAW_LIMIT_RAD_S) -> float:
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
