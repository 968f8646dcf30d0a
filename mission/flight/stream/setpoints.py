"""The planned trajectory sampled into setpoints: position, velocity, acceleration and yaw, at a fixed rate.

One source for everything that needs setpoints (the offboard streamer, the CSV export, the flight report).
Positions are ENU about the crane site as planned; ``SetpointTable.local_ned(home_enu_m)`` gives the MAVLink
local NED frame of a vehicle whose local origin is ``home_enu_m`` (its HOME_POSITION / EKF origin).

Yaw: the camera faces each vulnerable point while hovering at its viewpoint (flown through: for
``HEADING_HELD_S`` either side of the pass); on the way from one stop to the next
the heading turns from one viewpoint's yaw to the next with a quintic smoothstep (zero yaw rate and yaw
acceleration at both ends), along the shorter way round. The turn also uses the edges of the hovers
(``YAW_TURN_INTO_HOVER_S`` after arriving and before leaving, at most a third of the hover each): the camera faces
the point through the middle of every hover, where the image is taken, and a longer turn halves the peak yaw
acceleration on short legs, which both autopilots follow late (the yaw error measured on real PX4 and ArduCopter
was 0.16-0.20 s^2 x yaw acceleration + 0.03-0.07 s x yaw rate; the offboard flight sends the heading ahead by
both on PX4, by the yaw-rate term only on ArduPilot: HeadingLeadSource, docs/flight.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavshared.frames import enu_to_geodetic, enu_to_ned, geodetic_to_enu, wrap_pi, yaw_enu_to_ned
from mission.planning.pipeline import Plan


@dataclass(frozen=True)
class SetpointTable:
    t_s: np.ndarray  # (M,) time since the trajectory start
    pos_enu_m: np.ndarray  # (M, 3)
    vel_enu_m_s: np.ndarray
    acc_enu_m_s2: np.ndarray
    yaw_enu_rad: np.ndarray  # (M,) counter-clockwise from east
    yaw_rate_enu_rad_s: np.ndarray

    def local_ned(self, home_enu_m: np.ndarray, home_local_ned_m: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The same setpoints in MAVLink's local NED frame whose point ``home_local_ned_m`` (default the origin)
        is at ENU ``home_enu_m``. Yaw is NED (clockwise from north); yaw rate flips sign with the handedness."""
        offset = np.zeros(3) if home_local_ned_m is None else np.asarray(home_local_ned_m, dtype=float)
        return {
            "pos_ned_m": enu_to_ned(self.pos_enu_m - np.asarray(home_enu_m, dtype=float)) + offset,
            "vel_ned_m_s": enu_to_ned(self.vel_enu_m_s),
            "acc_ned_m_s2": enu_to_ned(self.acc_enu_m_s2),
            "yaw_ned_rad": np.asarray(yaw_enu_to_ned(self.yaw_enu_rad)),
            "yaw_rate_ned_rad_s": -self.yaw_rate_enu_rad_s,
        }


def _smoothstep5(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s(u) = 10u^3 - 15u^4 + 6u^5 and ds/du on [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2), 30 * u**2 * (1 - u) ** 2


#: seconds of each hover's start and end that the heading turn may use (see the module docstring)
YAW_TURN_INTO_HOVER_S = 1.0
#: flown through (``planning.capture: fly_through``): the heading is held this long before and after each pass, so the
#: exposure sees no heading turn (the blur bound's yaw rate, mission/planning/camera.py) despite the vehicle's lag
HEADING_HELD_S = 0.75


def yaw_profile(plan: Plan, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(yaw_enu_rad, yaw_rate_enu_rad_s) at times ``t_s`` on ``plan.after``."""
    t = np.asarray(t_s, dtype=float)
    yaws = np.array([v.yaw_enu_rad for v in plan.viewpoints])
    vt = np.asarray(plan.viewpoint_times_s, dtype=float)
    hold = plan.hold_s
    if hold > 0:  # the facing part of each hover: [arrival + edge, departure - edge]
        edge = min(YAW_TURN_INTO_HOVER_S, hold / 3.0)
        hover_start, hover_end = vt + edge, vt + hold - edge
    else:  # flown through: the heading held on either side of the pass, within a third of each leg
        legs = np.diff(np.concatenate([[0.0], vt, [plan.after.duration_s]]))
        held = np.minimum(HEADING_HELD_S, np.minimum(legs[:-1], legs[1:]) / 3.0)
        hover_start, hover_end = vt - held, vt + held
    # turn k runs from the end of stop k-1's hover (0 for the take-off) to the start of stop k's hover
    turn_start = np.concatenate([[0.0], hover_end])
    turn_end = np.concatenate([hover_start, [plan.after.duration_s]])
    yaw_from = np.concatenate([[yaws[0]], yaws])
    yaw_to = np.concatenate([yaws, [yaws[-1]]])
    delta = np.asarray(wrap_pi(yaw_to - yaw_from))
    k = np.clip(np.searchsorted(turn_start, t, side="right") - 1, 0, len(turn_start) - 1)
    span = np.maximum(turn_end[k] - turn_start[k], 1e-9)
    s, ds = _smoothstep5((t - turn_start[k]) / span)
    yaw = np.asarray(wrap_pi(yaw_from[k] + delta[k] * s))
    rate = delta[k] * ds / span
    return yaw, rate


def sample_setpoints(plan: Plan, rate_hz: float = 50.0) -> SetpointTable:
    """The corridor-constrained trajectory (``plan.after``) sampled at ``rate_hz``, ending exactly at its end (at rest)."""
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    traj = plan.after
    n = int(np.floor(traj.duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    if t[-1] < traj.duration_s:
        t = np.append(t, traj.duration_s)
    yaw, yaw_rate = yaw_profile(plan, t)
    return SetpointTable(t, traj.evaluate(t), traj.evaluate(t, 1), traj.evaluate(t, 2), yaw, yaw_rate)


def takeoff_ground_enu_m(plan: Plan) -> np.ndarray:
    """The take-off point on the ground (ENU): the trajectory starts ``takeoff_altitude_m`` above it."""
    return plan.start_enu_m - np.array([0.0, 0.0, plan.config.route.takeoff_altitude_m])


def takeoff_ground_lla(plan) -> tuple[float, float, float]:
    """WGS84 (lat deg, lon deg, alt m AMSL) of the plan's take-off point on the ground."""
    site = plan.config.site
    lat, lon, alt = enu_to_geodetic(
        takeoff_ground_enu_m(plan), site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m
    )
    return float(lat), float(lon), float(alt)


def home_enu_of(home: dict, plan: Plan) -> np.ndarray:
    """The vehicle's home as the anchor of the plan in the vehicle's frames, ENU about the crane site.

    East/north come from HOME_POSITION's lat/lon (pymap3d via mavshared.frames); the height is the plan's ground at
    the take-off point, not HOME_POSITION's GPS altitude: relative altitudes (mission items) and the local NED frame
    are measured from where the vehicle sits (baro), and a GPS altitude metres off must not shift every altitude
    of the inspection. ``home_altitude_discrepancy_m`` reports that GPS offset."""
    site = plan.config.site
    e, n, _ = geodetic_to_enu(
        np.array([home["lat_deg"], home["lon_deg"], home["alt_m"]]),
        site.latitude_deg,
        site.longitude_deg,
        site.ground_altitude_amsl_m,
    )
    return np.array([e, n, takeoff_ground_enu_m(plan)[2]])


def home_altitude_discrepancy_m(home: dict, plan: Plan) -> float:
    """HOME_POSITION's altitude minus the plan's take-off ground altitude (AMSL): GPS error or a wrong site altitude."""
    return float(home["alt_m"]) - (plan.config.site.ground_altitude_amsl_m + takeoff_ground_enu_m(plan)[2])
