"""Each image of a flight judged as a capture on the move (pure functions): where it was taken against
its viewpoint, its working distance against d_work, the speed and heading rate the vehicle had and the blur they
imply (mission/planning/camera.py ``CaptureBounds``), and how long after its IMAGE_START_CAPTURE it was taken.

- position error: the image's geotag (CAMERA_IMAGE_CAPTURED lat/lon/alt, or ArduPilot's CAMERA_FEEDBACK) to the
  viewpoint, against the corridor half-width (issue #26's target: every exposure within it);
- working distance: the geotag to the vulnerable point, against d_work (within ``WORKING_DISTANCE_TOLERANCE``);
- speed and heading rate: the rate of the vehicle's LOCAL_POSITION_NED position over ``SPEED_HALF_WINDOW_S`` either
  side of the image's time (the track the geotag is on), and its ATTITUDE heading's rate there; blur = (v / GSD +
  f_px |yaw rate|) * exposure, against ``camera.max_blur_px``. Not LOCAL_POSITION_NED's velocity (kept as
  ``velocity_estimate_speed_m_s``): on the real PX4 SIH, against SIH's ground truth over a whole fly-through, EKF2's
  velocity is 0.44 m/s RMS off the true velocity and its speed 0.30 m/s RMS off the true speed (p99 0.73), its
  position's rate over +-0.25 s 0.15 and 0.10 m/s (p99 0.29); at one image it read 1.07 m/s, the truth 0.12, the
  position's rate 0.14 (docs/flight.md, "Capture on the move");
- latency: the image's time_boot_ms stamp less the time the capture was sent (both the autopilot's clock: the
  built-in SITL's camera and ``sitl camera`` stamp with the vehicle's time_boot_ms), else its receipt less it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mavshared.frames import geodetic_to_enu
from mission.planning.camera import capture_bounds

#: issue #26: an exposure's working distance within this share of d_work
WORKING_DISTANCE_TOLERANCE = 0.10
#: the exposure's speed is its track's displacement over this long (s) either side of it: the pass is planned
#: steady (zero acceleration and jerk), and shorter windows see the estimate's noise (0.10 s: 0.16 m/s RMS)
SPEED_HALF_WINDOW_S = 0.25


@dataclass(frozen=True)
class Exposure:
    name: str
    t_s: float  # the image's time on the autopilot's clock
    position_error_m: float  # geotag to the viewpoint
    working_distance_m: float  # geotag to the vulnerable point
    d_work_m: float
    speed_m_s: float | None  # at the image's time, the position's rate (None without telemetry around it)
    yaw_rate_rad_s: float | None
    blur_px: float | None
    latency_s: float | None  # capture sent -> image stamp (None: no request logged)
    within_corridor: bool
    within_working_distance: bool
    within_blur: bool | None
    velocity_estimate_speed_m_s: float | None = None  # LOCAL_POSITION_NED's velocity at the image's time

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def _rate_at(t: np.ndarray, t_yaw: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """The heading's rate (rad/s) at ``t`` from a sampled heading (central differences of the unwrapped yaw)."""
    if len(t_yaw) < 3:
        return np.full(len(t), np.nan)
    rate = np.gradient(np.unwrap(yaw), t_yaw)
    return np.interp(t, t_yaw, rate)


def track_speed_m_s(t_s: float, t_pos: np.ndarray, pos_enu_m: np.ndarray) -> float | None:
    """The track's displacement over ``SPEED_HALF_WINDOW_S`` either side of ``t_s`` over its span (m/s); None when
    the track does not cover both ends."""
    h = SPEED_HALF_WINDOW_S
    if len(t_pos) < 2 or not (t_pos[0] <= t_s - h and t_s + h <= t_pos[-1]):
        return None
    ends = np.array([[np.interp(t, t_pos, pos_enu_m[:, i]) for i in range(3)] for t in (t_s - h, t_s + h)])
    return float(np.linalg.norm(ends[1] - ends[0]) / (2.0 * h))


def exposures(
    plan,
    images: dict[str, dict],
    requests: dict,
    t_pos: np.ndarray,
    pos_enu_m: np.ndarray,
    vel_enu_m_s: np.ndarray,
    t_yaw: np.ndarray,
    yaw_enu_rad: np.ndarray,
) -> list[Exposure]:
    """One ``Exposure`` per viewpoint with an image (``images``: viewpoint name -> its capture record, as
    FlightLog.captures gives them, its ``lla`` in the frame the flight flew; ``requests``: name -> the time its
    capture was sent)."""
    site = plan.config.site
    bounds = capture_bounds(plan.config.camera)
    half_width = plan.config.planning.corridor_half_width_m
    out = []
    for vp in plan.viewpoints:
        c = images.get(vp.name)
        if c is None or c.get("t") is None or not c.get("lla"):
            continue
        p = geodetic_to_enu(
            np.asarray(c["lla"], dtype=float), site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m
        )
        t = float(c["t"])
        speed = rate = blur = vel_speed = None
        if len(t_pos) >= 2 and t_pos[0] <= t <= t_pos[-1]:
            vel_speed = float(np.linalg.norm([np.interp(t, t_pos, vel_enu_m_s[:, i]) for i in range(3)]))
            speed = track_speed_m_s(t, t_pos, pos_enu_m)
            r = float(_rate_at(np.array([t]), t_yaw, yaw_enu_rad)[0])
            rate = None if np.isnan(r) else r
            blur = None if speed is None else bounds.blur_px(speed, rate or 0.0)
        sent = requests.get(vp.name)
        stamp = c.get("tb") if c.get("k") == "cam" and not c.get("recovered") else None
        latency = None if sent is None else (float(stamp) if stamp is not None else t) - float(sent)
        err = float(np.linalg.norm(p - vp.position_enu_m))
        wd = float(np.linalg.norm(p - vp.target_enu_m))
        out.append(
            Exposure(
                vp.name,
                t,
                err,
                wd,
                plan.d_work_m,
                speed,
                rate,
                blur,
                latency,
                err <= half_width,
                abs(wd - plan.d_work_m) <= WORKING_DISTANCE_TOLERANCE * plan.d_work_m,
                None if blur is None else blur <= bounds.max_blur_px,
                vel_speed,
            )
        )
    return out


def summary(items: list[Exposure], plan) -> dict:
    """The figures issue #26 judges a fly-through by: the worst of each, and whether every exposure meets its bound."""
    if not items:
        return {"exposures": 0}

    def worst(key: str) -> float | None:
        vals = [getattr(e, key) for e in items if getattr(e, key) is not None]
        return round(float(max(vals, key=abs)), 4) if vals else None

    return {
        "exposures": len(items),
        "max_position_error_m": worst("position_error_m"),
        "max_working_distance_error_m": round(max(abs(e.working_distance_m - e.d_work_m) for e in items), 4),
        "max_speed_m_s": worst("speed_m_s"),
        "max_blur_px": worst("blur_px"),
        "latency_s": worst("latency_s"),
        "median_latency_s": (
            round(float(np.median([e.latency_s for e in items if e.latency_s is not None])), 4)
            if any(e.latency_s is not None for e in items)
            else None
        ),
        "all_within_corridor": all(e.within_corridor for e in items),
        "all_within_working_distance": all(e.within_working_distance for e in items),
        "all_within_blur": all(bool(e.within_blur) for e in items),
        "corridor_half_width_m": plan.config.planning.corridor_half_width_m,
        "max_blur_px_allowed": plan.config.camera.max_blur_px,
    }
