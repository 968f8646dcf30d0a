"""What went outside the plan's promises in a flight, one line each: closer to the crane than the margin, out of the
corridor, over the speed limit, a viewpoint missed or without its image (pure functions on the flown track)."""

from __future__ import annotations

import numpy as np

from mission.flight.report.tracking import TrackingErrors, ViewpointResult

#: a flown speed counts as over the limit above this factor of ``vehicle.max_speed_m_s`` (estimate noise)
SPEED_TOLERANCE = 1.10


#: the flown speed is measured over this window (s), not between single estimates
SPEED_WINDOW_S = 0.5


def flown_speeds_m_s(t_s: np.ndarray, pos_enu_m: np.ndarray) -> np.ndarray:
    """Speed (m/s) over ``SPEED_WINDOW_S`` windows of a track (a position estimate differentiated sample by sample
    is noise); pass ``pos_enu_m[:, :2]`` for the ground speed."""
    if len(t_s) < 2:
        return np.zeros(0)
    j = np.searchsorted(t_s, t_s + SPEED_WINDOW_S)
    ok = j < len(t_s)
    i, j = np.flatnonzero(ok), j[ok]
    dt = t_s[j] - t_s[i]
    good = dt > 0
    return np.linalg.norm(pos_enu_m[j[good]] - pos_enu_m[i[good]], axis=1) / dt[good]


def closest_approach(
    plan, t_pos_s: np.ndarray, pos_enu_m: np.ndarray, airborne: np.ndarray
) -> tuple[float, float] | None:
    """(distance m, time s) of the airborne track's closest point to the crane's surfaces; None on the ground."""
    from mission.planning.scene import CraneScene

    if not airborne.any():
        return None
    d = CraneScene.from_config(plan.config).signed_distance(pos_enu_m[airborne])
    k = int(np.argmin(d))
    return float(d[k]), float(t_pos_s[airborne][k])


def violations(
    plan,
    t_pos_s: np.ndarray,
    pos_enu_m: np.ndarray,
    tracking: TrackingErrors | None,
    viewpoints: list[ViewpointResult],
    airborne: np.ndarray,
    closest: tuple[float, float] | None,
    images_asked: bool = True,
) -> list[str]:
    """What went outside the plan's promises, one line each: the flown track closer to the crane than the safety
    margin less the corridor's half-width, a tracking error beyond that half-width, a speed over the vehicle's limit
    (the ground speed in AUTO, ``tracking`` None), a viewpoint missed or without its image (unless no image was asked
    for: ``images_asked`` False, a flight with --no-camera).

    The safety margin is the clearance the plan keeps its trajectory at (``planning.safety_margin_m``: airframe plus
    an allowance for GNSS and tracking error, configs/portal_crane.yaml), and the vehicle may fly up to the
    corridor's half-width off that trajectory (the tracking promise, checked beside it). So the flown track breaks
    the plan's promise only closer than margin - half-width; between the two it is the allowance in use (real PX4
    SIH: 1.97 m by its estimate where the plan passes 2.21 m, 0.24 m of tracking error). The closest
    approach is reported in any case (``FlightReport.closest_to_crane_m``); ``closest`` is that approach,
    ``closest_approach`` of the same track, computed once by the report. ``mission fly`` exits with
    ``EXIT_VIOLATIONS`` when there are any."""
    cfg = plan.config
    out = []
    w = cfg.planning.corridor_half_width_m
    if closest is not None and closest[0] < cfg.planning.safety_margin_m - w:
        out.append(
            f"came within {closest[0]:.2f} m of the crane at t = {closest[1]:.1f} s (safety margin "
            f"{cfg.planning.safety_margin_m:g} m less the corridor's {w:g} m tracking allowance)"
        )
    if tracking is not None and tracking.max_error_m > w:
        out.append(
            f"left the corridor: tracking error up to {tracking.max_error_m:.2f} m (corridor half-width {w:g} m)"
        )
    # offboard: we command every component, so the 3D speed is ours to keep; AUTO: the mission sets the ground speed
    # (DO_CHANGE_SPEED) and the autopilot climbs and descends at its own limits (MPC_Z_V_AUTO_*, WPNAV_SPEED_UP/DN)
    ground_only = tracking is None
    track = pos_enu_m[airborne][:, :2] if ground_only else pos_enu_m[airborne]
    v = flown_speeds_m_s(t_pos_s[airborne], track)
    if len(v) and v.max() > SPEED_TOLERANCE * cfg.vehicle.max_speed_m_s:
        out.append(
            f"over the speed limit: {v.max():.2f} m/s {'ground speed ' if ground_only else ''}flown "
            f"(vehicle.max_speed_m_s {cfg.vehicle.max_speed_m_s:g})"
        )
    missed = [vp.name for vp in viewpoints if not vp.reached]
    if missed:
        out.append(f"viewpoint(s) missed: {', '.join(missed)}")
    no_image = [vp.name for vp in viewpoints if vp.capture_source in ("none", "telemetry")]
    if no_image and images_asked:
        out.append(f"no confirmed image at: {', '.join(no_image)}")
    return out
