"""The estimate's own uncertainty over a flight, as the autopilot reported it (the flight log's ``odo``, ``est``,
``gps`` and ``ekf`` records, mission/flight/session/telemetry.py), for judging speed and proximity with it
(mission/flight/report/violations.py): a limit counts as broken only beyond ``K_SIGMA`` standard deviations of the
estimate. Pure functions on the log.

Sources, best first (each flight says which it used):

- position: ODOMETRY ``pose_covariance`` (PX4: EKF2's NED position variances, streamed on its onboard link);
  ESTIMATOR_STATUS ``pos_horiz_accuracy`` / ``pos_vert_accuracy`` (PX4 EKF2: the square root of the sum of the two
  horizontal position variances, and of the vertical one, so one horizontal axis has ``h / sqrt 2``); GPS_RAW_INT
  ``h_acc`` / ``v_acc`` (the receiver's accuracy: ArduPilot, whose EKF3 reports no metres, fuses it);
- velocity: ODOMETRY ``velocity_covariance``; GPS_RAW_INT ``vel_acc`` when reported (non-zero); else, for
  ArduPilot, the GNSS velocity noise its EKF3 assumes when the receiver reports none (``EK3_VELNE_M_NSE``, default
  ``AP_VELNE_NOISE_M_S``: ArduCopter SITL's GPS sends ``vel_acc`` 0).

ArduPilot's EKF_STATUS_REPORT "variances" are not variances: EKF3 sends ``sqrt(test ratio)`` of its velocity,
horizontal position and height innovations (NavEKF3_core::send_status_report from getVariances; test ratio =
innovation^2 / (gate^2 x innovation variance)), so 1 is a measurement at its gate, rejected above it. They are
reported beside the judging (their maxima), never turned into metres."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.flight.report.flightlog import FlightLog

#: a limit is broken only beyond this many standard deviations of the estimate (the usual 3-sigma bound; EKF2 and
#: EKF3 gate their GNSS fusions wider, at 3 to 5)
K_SIGMA = 3.0

#: ArduPilot EKF3's EK3_VELNE_M_NSE default (m/s): the GNSS horizontal velocity noise it fuses with when the receiver
#: reports no speed accuracy (AP_NavEKF3.cpp VELNE_M_NSE_DEFAULT; FuseVelPosNED uses it for R_OBS)
AP_VELNE_NOISE_M_S = 0.3


@dataclass(frozen=True)
class StdSeries:
    """A standard deviation per ENU axis over time (step-held between reports)."""

    source: str
    t_s: np.ndarray  # (N,)
    std_enu: np.ndarray  # (N, 3)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """(M, 3): the last report at or before each time (the first one before it came)."""
        k = np.clip(np.searchsorted(self.t_s, np.asarray(t_s, dtype=float), side="right") - 1, 0, len(self.t_s) - 1)
        out: np.ndarray = self.std_enu[k]
        return out


@dataclass(frozen=True)
class Uncertainty:
    position: StdSeries | None
    velocity: StdSeries | None
    ekf_test_ratio_max: dict | None  # ArduPilot EKF_STATUS_REPORT maxima (vel, pos_horiz, pos_vert), unitless


def _ned_to_enu_std(std_ned: np.ndarray) -> np.ndarray:
    return std_ned[:, [1, 0, 2]]


def _series(recs: list[dict], source: str, std_ned_of) -> StdSeries | None:
    rows = []
    for r in recs:
        if r.get("t") is None:
            continue
        s = std_ned_of(r)
        if s is not None and all(math.isfinite(x) and x > 0.0 for x in s):
            rows.append((float(r["t"]), s))
    if not rows:
        return None
    rows.sort(key=lambda x: x[0])
    return StdSeries(
        source,
        np.array([t for t, _ in rows]),
        _ned_to_enu_std(np.array([s for _, s in rows], dtype=float)),
    )


def _sqrt3(v: list) -> list[float] | None:
    try:
        return [math.sqrt(float(x)) if float(x) >= 0.0 else math.nan for x in v]
    except (TypeError, ValueError):
        return None


def uncertainty_of(log: FlightLog, t_range_s: tuple[float, float] | None = None) -> Uncertainty:
    """The flight's position and velocity uncertainty from the best source it reported (None: none reported);
    ``t_range_s``: the EKF test ratios' maxima over that time only (the flight, not the boot)."""
    odo, est, gps, ekf = log.of("odo"), log.of("est"), log.of("gps"), log.of("ekf")
    r2 = math.sqrt(2.0)
    pos = (
        _series(odo, "ODOMETRY pose_covariance", lambda r: _sqrt3(r.get("pv", [])))
        or _series(
            est,
            "ESTIMATOR_STATUS pos_horiz_accuracy/pos_vert_accuracy",
            lambda r: [r["h"] / r2, r["h"] / r2, r["v"]],
        )
        or _series(
            [r for r in gps if r.get("fix", 0) >= 3],
            "GPS_RAW_INT h_acc/v_acc",
            lambda r: [r["h"] / r2, r["h"] / r2, r["v"]],
        )
    )
    vel = _series(odo, "ODOMETRY velocity_covariance", lambda r: _sqrt3(r.get("vv", []))) or _series(
        [r for r in gps if r.get("fix", 0) >= 3], "GPS_RAW_INT vel_acc", lambda r: [r["vel"]] * 3
    )
    if vel is None and log.meta.get("flavour") == "ardupilot" and gps:
        t = [float(r["t"]) for r in gps if r.get("t") is not None][:1]
        if t:
            vel = StdSeries(
                f"EK3_VELNE_M_NSE default {AP_VELNE_NOISE_M_S:g} m/s (GPS_RAW_INT vel_acc not reported)",
                np.array(t),
                np.full((1, 3), AP_VELNE_NOISE_M_S),
            )
    ratios = None
    if t_range_s is not None:
        ekf = [r for r in ekf if r.get("t") is not None and t_range_s[0] <= r["t"] <= t_range_s[1]]
    if ekf:
        ratios = {k: round(max(float(r[k]) for r in ekf), 4) for k in ("vel", "ph", "pv")}
        ratios = {"vel": ratios["vel"], "pos_horiz": ratios["ph"], "pos_vert": ratios["pv"]}
    return Uncertainty(pos, vel, ratios)


def std_along(std_enu: np.ndarray, unit_enu: np.ndarray) -> np.ndarray:
    """The standard deviation along unit vectors, per-axis stds independent: sqrt(sum u_i^2 s_i^2), rows paired."""
    return np.sqrt(np.sum((np.asarray(unit_enu) * np.asarray(std_enu)) ** 2, axis=-1))
