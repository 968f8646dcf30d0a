"""The tracking figures of a flight, and the definitions every flight report uses (pure functions: arrays in, figures out).

Definitions (docs/flight.md):
- *Tracking error* (the paper's Fig. 12): at every LOCAL_POSITION_NED / ATTITUDE sample of the inspection (the
  trajectory proper, from its first to its last setpoint), the flown position/yaw minus the setpoint we sent for that
  moment of the autopilot's clock (sent setpoints linearly interpolated at the telemetry time). Reported per axis
  in ENU about the site (x east, y north, z up) as max |.|, the Euclidean max and RMS, and the max |yaw error|
  (wrapped). Once raw and once with the best constant time shift removed (the shift in [-1, 1] s minimising the RMS
  Euclidean error: a pure lag, e.g. link latency or a controller's phase lag, is not a path error).
- *Deviation from the A\\* path*: distance of each flown sample to the pruned A* polyline (mean, max), the paper's
  measure of the planned trajectories applied to the flown one.
- *Flown length*: sum of the distances between consecutive position samples of the inspection.
- *Per viewpoint*: reached = the flown track came within the acceptance radius of the viewpoint while hovering
  there (offboard: the planned hover window; AUTO: while its waypoint was the current item); working distance =
  |camera position at CAMERA_IMAGE_CAPTURED (or, from an autopilot that reports its triggers so, CAMERA_FEEDBACK)
  - vulnerable point| (offboard flights without a camera answer: the telemetry position at the capture request,
  ``capture_source`` says which), against ``d_work``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from mavshared.frames import ned_to_enu, wrap_pi
from mavshared.geometry import point_to_polyline_distance

MAX_SHIFT_S = 1.0


@dataclass(frozen=True)
class TrackingErrors:
    max_x_m: float
    max_y_m: float
    max_z_m: float
    max_error_m: float
    rms_error_m: float
    max_yaw_error_rad: float
    time_shift_s: float
    samples: int


@dataclass(frozen=True)
class ViewpointResult:
    name: str
    reached: bool
    min_distance_m: float  # closest approach to the viewpoint during its hover
    working_distance_m: float | None
    d_work_m: float
    capture_source: str  # "image" (CAMERA_IMAGE_CAPTURED), "feedback" (CAMERA_FEEDBACK), "telemetry" or "none"


# ---------------------------------------------------------------------------------------------- pure math
def ned_local_to_enu(pos_ned_m: np.ndarray, home_enu_m: np.ndarray, home_local_ned_m: np.ndarray) -> np.ndarray:
    """Local NED positions of a vehicle whose local point ``home_local_ned_m`` is at ENU ``home_enu_m`` -> site ENU."""
    return np.asarray(home_enu_m, dtype=float) + ned_to_enu(
        np.asarray(pos_ned_m, dtype=float) - np.asarray(home_local_ned_m, dtype=float)
    )


def interp_rows(t: np.ndarray, tp: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Each column of ``rows`` (sampled at ``tp``) interpolated linearly at ``t``: (len(t), columns)."""
    return np.stack([np.interp(t, tp, rows[:, i]) for i in range(rows.shape[1])], axis=1)


def setpoint_error_series(
    t_pos_s: np.ndarray, pos_enu_m: np.ndarray, sp_t_s: np.ndarray, sp_pos_enu_m: np.ndarray, shift_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(times, flown - setpoint (K, 3) ENU) for the flown samples whose (time - ``shift_s``) is within the
    setpoints' span: the tracking error as the flight report defines it (setpoints interpolated linearly)."""
    tq = np.asarray(t_pos_s, dtype=float) - shift_s
    m = (tq >= float(sp_t_s[0])) & (tq <= float(sp_t_s[-1]))
    return np.asarray(t_pos_s, dtype=float)[m], np.asarray(pos_enu_m)[m] - interp_rows(tq[m], sp_t_s, sp_pos_enu_m)


def tracking_errors(
    t_pos_s: np.ndarray,
    pos_enu_m: np.ndarray,
    t_yaw_s: np.ndarray,
    yaw_enu_rad: np.ndarray,
    sp_t_s: np.ndarray,
    sp_pos_enu_m: np.ndarray,
    sp_yaw_enu_rad: np.ndarray,
    shift_s: float = 0.0,
) -> TrackingErrors:
    """Errors of the flown samples against the setpoints at (telemetry time - ``shift_s``), over the setpoints' span."""
    t_lo, t_hi = float(sp_t_s[0]), float(sp_t_s[-1])
    t_err, err = setpoint_error_series(t_pos_s, pos_enu_m, sp_t_s, sp_pos_enu_m, shift_s)
    ty = np.asarray(t_yaw_s) - shift_s
    my = (ty >= t_lo) & (ty <= t_hi)
    yaw_planned = np.interp(ty[my], sp_t_s, np.unwrap(sp_yaw_enu_rad))
    yaw_err = np.abs(np.asarray(wrap_pi(np.asarray(yaw_enu_rad)[my] - yaw_planned)))
    if not len(t_err):
        nan = float("nan")
        return TrackingErrors(nan, nan, nan, nan, nan, nan, shift_s, 0)
    e = np.linalg.norm(err, axis=1)
    ax = np.max(np.abs(err), axis=0)
    return TrackingErrors(
        float(ax[0]),
        float(ax[1]),
        float(ax[2]),
        float(e.max()),
        float(np.sqrt(np.mean(e**2))),
        float(yaw_err.max()) if yaw_err.size else float("nan"),
        float(shift_s),
        len(t_err),
    )


def best_time_shift(
    t_pos_s: np.ndarray,
    pos_enu_m: np.ndarray,
    sp_t_s: np.ndarray,
    sp_pos_enu_m: np.ndarray,
    max_shift_s: float = MAX_SHIFT_S,
) -> float:
    """The constant delay (s, positive = the vehicle lags) minimising the RMS Euclidean tracking error."""
    t_pos_s, pos_enu_m = np.asarray(t_pos_s), np.asarray(pos_enu_m)
    inner = (t_pos_s >= sp_t_s[0] + max_shift_s) & (t_pos_s <= sp_t_s[-1] - max_shift_s)  # same samples for all shifts
    tq, pq = t_pos_s[inner], pos_enu_m[inner]
    if len(tq) < 3:
        return 0.0

    def rms(shift: float) -> float:
        planned = interp_rows(tq - shift, sp_t_s, sp_pos_enu_m)
        return float(np.mean(np.sum((pq - planned) ** 2, axis=1)))

    # coarse grid (the RMS need not be unimodal over a second), then a bounded refinement around the best node
    grid = np.linspace(-max_shift_s, max_shift_s, 81)
    k = int(np.argmin([rms(g) for g in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(rms, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
    return float(res.x)


def passes_within(track_enu_m: np.ndarray, point_enu_m: np.ndarray, radius_h_m: float, band_v_m: float) -> bool:
    """Whether ``track`` comes within ``radius_h_m`` of ``point`` horizontally while within ``band_v_m`` of it
    vertically (PX4's reached rule: acceptance radius and NAV_MC_ALT_RAD), the track taken as the lines between its
    samples: the autopilot judges every control cycle, the telemetry we judge by comes at 10 Hz, and a vehicle
    that touches the radius between two samples has reached it (each line is judged at its closest horizontal
    approach)."""
    p = np.asarray(track_enu_m, dtype=float)
    if len(p) == 0:
        return False
    a, b = (p[:-1], p[1:]) if len(p) > 1 else (p, p)
    u = b - a
    uu = np.einsum("ij,ij->i", u[:, :2], u[:, :2])
    s = np.where(uu > 1e-12, np.einsum("ij,ij->i", point_enu_m[:2] - a[:, :2], u[:, :2]) / np.maximum(uu, 1e-12), 0.0)
    q = a + np.clip(s, 0.0, 1.0)[:, None] * u
    h = np.linalg.norm(q[:, :2] - point_enu_m[:2], axis=1)
    return bool(np.any((h <= radius_h_m) & (np.abs(q[:, 2] - point_enu_m[2]) <= band_v_m)))


def path_deviation(track_enu_m: np.ndarray, polyline_enu_m: np.ndarray) -> tuple[float, float]:
    """(mean, max) distance of the flown samples to a polyline (the A* path)."""
    if len(track_enu_m) == 0:
        return float("nan"), float("nan")
    d = point_to_polyline_distance(track_enu_m, polyline_enu_m)
    return float(d.mean()), float(d.max())


def flown_length(track_enu_m: np.ndarray) -> float:
    track = np.asarray(track_enu_m, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1))) if len(track) > 1 else 0.0
