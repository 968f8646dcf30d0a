"""What went outside the plan's promises in a flight, one line each: closer to the crane than the margin, out of the
corridor, over the speed limit, a viewpoint missed or without its image (pure functions on the flown track).

Speed and proximity are judged with the estimate's own uncertainty when the flight reported it
(mission/flight/report/uncertainty.py): a limit counts as broken only beyond ``K_SIGMA`` standard deviations of the
estimate, and the report says which source and k were used (``judging``)."""

from __future__ import annotations

import numpy as np

from mission.flight.report.tracking import TrackingErrors, ViewpointResult
from mission.flight.report.uncertainty import K_SIGMA, Uncertainty, std_along

#: without a reported velocity uncertainty, a flown speed counts as over the limit above this factor of
#: ``vehicle.max_speed_m_s`` (estimate noise)
SPEED_TOLERANCE = 1.10


#: the flown speed is measured over this window (s), not between single estimates
SPEED_WINDOW_S = 0.5


def _windows(t_s: np.ndarray, pos_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(start index, speed m/s, unit direction) of every ``SPEED_WINDOW_S`` window of a track."""
    if len(t_s) < 2:
        return np.zeros(0, int), np.zeros(0), np.zeros((0, pos_enu_m.shape[1] if pos_enu_m.ndim == 2 else 3))
    j = np.searchsorted(t_s, t_s + SPEED_WINDOW_S)
    ok = j < len(t_s)
    i, j = np.flatnonzero(ok), j[ok]
    dt = t_s[j] - t_s[i]
    good = dt > 0
    i, j, dt = i[good], j[good], dt[good]
    d = pos_enu_m[j] - pos_enu_m[i]
    n = np.linalg.norm(d, axis=1)
    unit = d / np.where(n > 0, n, 1.0)[:, None]
    return i, n / dt, unit


def flown_speeds_m_s(t_s: np.ndarray, pos_enu_m: np.ndarray) -> np.ndarray:
    """Speed (m/s) over ``SPEED_WINDOW_S`` windows of a track (a position estimate differentiated sample by sample
    is noise); pass ``pos_enu_m[:, :2]`` for the ground speed."""
    return _windows(t_s, pos_enu_m)[1]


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


def _surface_normal_enu(plan, point_enu_m: np.ndarray, step_m: float = 0.05) -> np.ndarray:
    """The unit gradient of the distance to the crane at a point (central differences; the direction away from
    the nearest steel)."""
    from mission.planning.scene import CraneScene

    scene = CraneScene.from_config(plan.config)
    e = np.eye(3) * step_m
    g = (scene.signed_distance(point_enu_m + e) - scene.signed_distance(point_enu_m - e)) / (2 * step_m)
    n = float(np.linalg.norm(g))
    return g / n if n > 0 else np.array([0.0, 0.0, 1.0])


def _r(x: float, nd: int = 3) -> float:
    return round(float(x), nd)


def _judge_speed(cfg, t_s, track, ground_only: bool, unc: Uncertainty | None) -> tuple[str | None, dict | None]:
    limit = cfg.vehicle.max_speed_m_s
    i, v, unit = _windows(t_s, track)
    if not len(v):
        return None, None
    what = "ground speed" if ground_only else "speed"
    if unc is None or unc.velocity is None:
        allowed = np.full(len(v), SPEED_TOLERANCE * limit)
        sigma = np.zeros(len(v))
        how: dict[str, str | float | None] = {
            "source": f"none reported: {SPEED_TOLERANCE - 1:.0%} of the limit",
            "k": None,
        }
    else:
        std = unc.velocity.at(t_s[i])
        if ground_only:
            std = std[:, :2]
        sigma = std_along(std, unit)
        allowed = limit + K_SIGMA * sigma
        how = {"source": unc.velocity.source, "k": K_SIGMA}
    w = int(np.argmax(v - allowed))  # the window nearest to (or furthest over) its allowance
    judged = {
        **how,
        "measure": f"{what} over {SPEED_WINDOW_S:g} s windows of the position estimate",
        "limit_m_s": limit,
        "flown_max_m_s": _r(v.max()),
        "at_t_s": _r(t_s[i[w]], 2),
        "flown_m_s": _r(v[w]),
        "sigma_m_s": _r(sigma[w], 4),
        "allowed_m_s": _r(allowed[w]),
    }
    if v[w] <= allowed[w]:
        return None, judged
    by = f" beyond {K_SIGMA:g} x its {sigma[w]:.2f} m/s uncertainty" if how["k"] is not None else ""
    line = (
        f"over the speed limit: {v[w]:.2f} m/s {'ground speed ' if ground_only else ''}flown at t = "
        f"{t_s[i[w]]:.1f} s (vehicle.max_speed_m_s {limit:g}{by}; {how['source']})"
    )
    return line, judged


def _judge_proximity(plan, pos_enu_m, t_pos_s, closest, unc: Uncertainty | None) -> tuple[str | None, dict | None]:
    cfg = plan.config
    w = cfg.planning.corridor_half_width_m
    limit = cfg.planning.safety_margin_m - w
    if closest is None:
        return None, None
    d, t = closest
    sigma = 0.0
    how: dict[str, str | float | None] = {"source": "none reported: the estimate as it is", "k": None}
    if unc is not None and unc.position is not None:
        k = int(np.argmin(np.abs(t_pos_s - t)))
        std = unc.position.at(np.array([t]))[0]
        sigma = float(std_along(std, _surface_normal_enu(plan, pos_enu_m[k])))
        how = {"source": unc.position.source, "k": K_SIGMA}
    judged = {
        **how,
        "limit_m": limit,
        "closest_m": _r(d),
        "at_t_s": _r(t, 2),
        "sigma_m": _r(sigma, 4),
        "allowed_m": _r(limit - K_SIGMA * sigma if how["k"] is not None else limit),
    }
    if d >= judged["allowed_m"]:
        return None, judged
    by = f", beyond {K_SIGMA:g} x the estimate's {sigma:.2f} m uncertainty there" if how["k"] is not None else ""
    line = (
        f"came within {d:.2f} m of the crane at t = {t:.1f} s (safety margin "
        f"{cfg.planning.safety_margin_m:g} m less the corridor's {w:g} m tracking allowance{by})"
    )
    return line, judged


def judge(
    plan,
    t_pos_s: np.ndarray,
    pos_enu_m: np.ndarray,
    tracking: TrackingErrors | None,
    viewpoints: list[ViewpointResult],
    airborne: np.ndarray,
    closest: tuple[float, float] | None,
    images_asked: bool = True,
    uncertainty: Uncertainty | None = None,
) -> tuple[list[str], dict]:
    """What went outside the plan's promises, one line each, and how speed and proximity were judged (``judging``:
    per check the uncertainty's source, k, sigma and the allowed value at the decisive point): the flown track closer
    to the crane than the safety margin less the corridor's half-width, a tracking error beyond that half-width, a speed over the vehicle's limit
    (the ground speed in AUTO, ``tracking`` None), a viewpoint missed or without its image (unless no image was asked
    for: ``images_asked`` False, a flight with --no-camera).

    The safety margin is the clearance the plan keeps its trajectory at (``planning.safety_margin_m``: airframe plus
    an allowance for GNSS and tracking error, configs/portal_crane.yaml), and the vehicle may fly up to the
    corridor's half-width off that trajectory (the tracking promise, checked beside it). So the flown track breaks
    the plan's promise only closer than margin - half-width; between the two it is the allowance in use (real PX4
    SIH: 1.97 m by its estimate where the plan passes 2.21 m, 0.24 m of tracking error). The closest
    approach is reported in any case (``FlightReport.closest_to_crane_m``); ``closest`` is that approach,
    ``closest_approach`` of the same track, computed once by the report. ``mission fly`` exits with
    ``EXIT_VIOLATIONS`` when there are any.

    With ``uncertainty`` (``uncertainty_of`` the flight's log) a limit counts as broken only beyond ``K_SIGMA``
    standard deviations of the estimate: the closest approach less than the limit by more than k sigma of the
    position estimate along the nearest steel's normal there; a window's speed over the limit by more than k sigma
    of the velocity estimate along its direction (on the real PX4 SIH a window's speed is off the truth's by
    0.10-0.11 m/s RMS, 99 % within 3 x EKF2's 0.094 m/s: docs/flight.md). Without one, the proximity is judged on
    the estimate as it is and the speed with ``SPEED_TOLERANCE``."""
    cfg = plan.config
    out: list[str] = []
    judging: dict = {}
    w = cfg.planning.corridor_half_width_m
    line, judging["proximity"] = _judge_proximity(plan, pos_enu_m, t_pos_s, closest, uncertainty)
    if line:
        out.append(line)
    if tracking is not None and tracking.max_error_m > w:
        out.append(
            f"left the corridor: tracking error up to {tracking.max_error_m:.2f} m (corridor half-width {w:g} m)"
        )
    # offboard: we command every component, so the 3D speed is ours to keep; AUTO: the mission sets the ground speed
    # (DO_CHANGE_SPEED) and the autopilot climbs and descends at its own limits (MPC_Z_V_AUTO_*, WPNAV_SPEED_UP/DN)
    ground_only = tracking is None
    track = pos_enu_m[airborne][:, :2] if ground_only else pos_enu_m[airborne]
    line, judging["speed"] = _judge_speed(cfg, t_pos_s[airborne], track, ground_only, uncertainty)
    if line:
        out.append(line)
    missed = [vp.name for vp in viewpoints if not vp.reached]
    if missed:
        out.append(f"viewpoint(s) missed: {', '.join(missed)}")
    no_image = [vp.name for vp in viewpoints if vp.capture_source in ("none", "telemetry")]
    if no_image and images_asked:
        out.append(f"no confirmed image at: {', '.join(no_image)}")
    if uncertainty is not None and uncertainty.ekf_test_ratio_max is not None:
        judging["ekf_test_ratio_max"] = uncertainty.ekf_test_ratio_max
    return out, judging


def violations(*args, **kw) -> list[str]:
    """``judge``'s lines alone."""
    return judge(*args, **kw)[0]


def judging_summary(judging: dict) -> str:
    """One line of how speed and proximity were judged (the uncertainty's source and k), for the printed reports."""
    parts = []
    for key, unit, sig in (("speed", "m/s", "sigma_m_s"), ("proximity", "m", "sigma_m")):
        j = judging.get(key)
        if j:
            k = "" if j.get("k") is None else f", k {j['k']:g}, sigma {j[sig]:.2f} {unit}"
            parts.append(f"{key} by {j['source']}{k}")
    ratios = judging.get("ekf_test_ratio_max")
    if ratios:
        parts.append("EKF test ratios max " + ", ".join(f"{k} {v:.2f}" for k, v in ratios.items()))
    return "; ".join(parts)
