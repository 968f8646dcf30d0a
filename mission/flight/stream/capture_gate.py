"""Capture on the move timed to the vehicle (``planning.capture: fly_through``): the image of a pass is asked for at
the first moment, within its last ``CAPTURE_GATE_S`` before the exposure time, that the vehicle's own state says
it is near its viewpoint and quiet enough; at the exposure time otherwise (mission/flight/session/offboard.py).

Why: on the real PX4 SIH the vehicle's speed and heading wander by a few dm/s and cs of rad/s around a pass (EKF2's
velocity error chased by the position loops, yaw disturbances), so a fixed moment lands on a fast one at random;
the fast ones are seen coming. The prediction from the telemetry at the moment of asking: the speed the larger of
LOCAL_POSITION_NED's velocity less its bias (position_feedback.velocity_estimate_bias_ned) and the position's rate
over the last ``TRAIL_S``; the heading rate ATTITUDE's yaw over the last ``YAW_WINDOW_S``; the blur
``CaptureBounds.blur_px`` of the two, at most ``CAPTURE_GATE_BLUR_SHARE`` of the bound (mission/planning/camera.py);
the position estimate within ``max_distance_m`` of the viewpoint.
"""

from __future__ import annotations

import numpy as np

from mission.flight.stream.position_feedback import MAX_ESTIMATE_AGE_S, velocity_estimate_bias_ned

#: how long (s) before a pass's exposure time its capture may go out early: within the report's half second either
#: side of the pass (mission/flight/report/flight_report.py) and the heading held 0.75 s (setpoints.HEADING_HELD_S)
CAPTURE_GATE_S = 0.4
#: the position's rate is taken over this long (s) before the moment of asking
TRAIL_S = 0.25
#: the heading's rate over this long (s)
YAW_WINDOW_S = 0.1


def _span_rate(t: np.ndarray, x: np.ndarray, span_s: float) -> float | None:
    """|x(t_last) - x(t_last - span)| / span over the samples within ``span_s`` of the last; None with fewer than 3
    or less than 80 % of the span."""
    m = t >= t[-1] - span_s
    if m.sum() < 3 or t[-1] - t[m][0] < 0.8 * span_s:
        return None
    d = x[-1] - x[m][0]
    return float(np.linalg.norm(d)) / float(t[-1] - t[m][0])


def predicted_speed_m_s(recent_pos) -> float | None:
    """The vehicle's speed as the gate predicts it from ``VehicleState.recent_pos`` (module docstring); None
    without enough telemetry."""
    recent = tuple(recent_pos)
    if len(recent) < 3:
        return None
    t = np.array([r[0] for r in recent], dtype=float)
    p = np.array([r[1] for r in recent], dtype=float)
    v = np.array([r[2] for r in recent], dtype=float)
    rate = _span_rate(t, p, TRAIL_S)
    if rate is None:
        return None
    return max(float(np.linalg.norm(v[-1] - velocity_estimate_bias_ned(t, p, v))), rate)


def predicted_yaw_rate_rad_s(recent_yaw) -> float | None:
    """|heading rate| over the last ``YAW_WINDOW_S`` of ``VehicleState.recent_yaw`` ((t, yaw, yaw rate) records)."""
    recent = tuple(recent_yaw)
    if len(recent) < 3:
        return None
    t = np.array([r[0] for r in recent], dtype=float)
    yaw = np.unwrap(np.array([r[1] for r in recent], dtype=float))
    return _span_rate(t, yaw[:, None], YAW_WINDOW_S)


def capture_ready(
    now_s: float,
    recent_pos,
    recent_yaw,
    viewpoint_ned_m: np.ndarray,
    bounds,
    max_blur_share: float,
    max_distance_m: float,
) -> bool:
    """Whether the vehicle is near enough (its newest position estimate within ``max_distance_m`` of
    ``viewpoint_ned_m``) and quiet enough (predicted blur at most ``max_blur_share`` of ``bounds.max_blur_px``) for
    the image at ``now_s`` (vehicle time); False without the telemetry to tell, or with none within
    MAX_ESTIMATE_AGE_S of now (a stalled stream says nothing of now)."""
    recent, headings = tuple(recent_pos), tuple(recent_yaw)
    if not recent or not headings or max(now_s - recent[-1][0], now_s - headings[-1][0]) > MAX_ESTIMATE_AGE_S:
        return False
    speed, rate = predicted_speed_m_s(recent), predicted_yaw_rate_rad_s(headings)
    if speed is None or rate is None:
        return False
    if float(np.linalg.norm(np.asarray(recent[-1][1]) - viewpoint_ned_m)) > max_distance_m:
        return False
    return bounds.blur_px(speed, rate) <= max_blur_share * bounds.max_blur_px
