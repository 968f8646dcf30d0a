"""Feedforward the autopilot's own controller can follow: the drag the vehicle shows, and its acceleration lag.

Neither autopilot compensates aerodynamic drag in its feedforward: PX4's ``PositionControl::_velocityControl``
adds our acceleration to its PID output, ArduCopter's ``AC_PosControl`` turns its target acceleration into lean
angles (``accel_NE_to_lean_angles``); the drag is left to the velocity loop's I term, which lags. On PX4 SIH the drag
is linear (``Sih::generate_force_and_torques``: ``_Fa_E = -_KDV * _v_E``, 1 N s/m on 1 kg by default): 3 m/s^2 at
3 m/s, metres of lag at the inspection's speeds. We identify it from the vehicle's own telemetry and add it to the
acceleration we send: a_sent(t) = a(t + lead) + c v(t + lead).

Identification (``fit_linear_drag``): with the body z axis b (from ATTITUDE: roll, pitch, yaw) and the specific
thrust T along -b, NED: a = -T b + g e_z - c (v - w), w the steady air velocity (wind). The vertical row gives
T = (g - a_z - c v_z) / b_z (no vertical wind); put into the horizontal rows: a_xy + (g - a_z) r = c (v_z r - v_xy)
+ c w_xy with r = b_xy / b_z, linear in c and in the intercept k = c w_xy: least squares over the samples that move
(|v_xy| above a threshold). a is the derivative of LOCAL_POSITION_NED's velocity. The intercept is what the wind
does: without it, in the built-in SITL's 5 m/s wind (configs/wind_5ms.yaml) c came out 4.09 1/s for a true 1.0 and
the crane was flown 2.18 m off; with it 0.93 1/s and w = (-3.6, -4.6) m/s NED against the configured
(-3.5, -3.5) plus gusts. A velocity estimate off by a steady amount over the manoeuvre (EKF2's) lands there too.
Only c v is fed forward: at rest the autopilot's integrator already holds what the steady wind needs (c w).

``lead``: the acceleration is sent early by the time the autopilot needs to realise it (its attitude loop and
input shaping): measured as the delay that best aligns the acceleration the attitude shows (T b, horizontal) with
the acceleration we asked for (``fit_acceleration_lag``).

Only the acceleration changes: the position and velocity we send are the planned trajectory's at the setpoint's
time, so the tracking error (flown vs sent position) is still flown vs planned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class DragFit:
    """c (1/s): drag acceleration = -c (v - w); ``samples`` used; ``rms_residual_m_s2`` of the fit;
    ``speed_max_m_s`` the fastest sample (an identification at low speed says little about high speed);
    ``air_velocity_ned_m_s`` w, horizontal (north, east), the wind plus any steady velocity-estimate error; None
    without a drag to read it through. The fit pins c w well and c less (it comes from the speed's change over the
    manoeuvre): in gusts of 1 m/s a 3 s manoeuvre read c 0.6-0.97 for 1.0, so w = (c w) / c is rough."""

    c_per_s: float
    samples: int
    rms_residual_m_s2: float
    speed_max_m_s: float
    air_velocity_ned_m_s: tuple[float, float] | None = None

    def as_dict(self) -> dict:
        w = None if self.air_velocity_ned_m_s is None else [round(x, 3) for x in self.air_velocity_ned_m_s]
        return {
            "c_per_s": round(self.c_per_s, 4),
            "samples": self.samples,
            "rms_residual_m_s2": round(self.rms_residual_m_s2, 4),
            "speed_max_m_s": round(self.speed_max_m_s, 3),
            "air_velocity_ned_m_s": w,
        }


def body_z_ned(roll_rad, pitch_rad, yaw_rad) -> np.ndarray:
    """(K, 3) body z axis in NED for ZYX Euler angles (ATTITUDE)."""
    r, p, y = (np.asarray(a, dtype=float) for a in (roll_rad, pitch_rad, yaw_rad))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    # third column of Rz(y) Ry(p) Rx(r)
    return np.stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr], axis=-1)


def smoothed_derivative(t_s: np.ndarray, x: np.ndarray, half_window_s: float = 0.1) -> np.ndarray:
    """dx/dt by a centred difference over +-``half_window_s`` (telemetry velocity is noisy at 50 Hz)."""
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    lo = np.searchsorted(t, t - half_window_s, side="left")
    hi = np.clip(np.searchsorted(t, t + half_window_s, side="right") - 1, 0, len(t) - 1)
    dt = t[hi] - t[lo]
    dt = np.where(dt > 0, dt, np.nan)
    return (x[hi] - x[lo]) / dt[:, None]


def thrust_acceleration_ned(t_s, vel_ned_m_s, t_att_s, rpy_rad, c_per_s: float = 0.0) -> np.ndarray:
    """(K, 3) the acceleration the attitude delivers (-T b + g e_z, without drag), T from the vertical balance with
    drag ``c``. The horizontal part is what the controller asked for, as the vehicle realised it."""
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(vel_ned_m_s, dtype=float)
    rpy = np.asarray(rpy_rad, dtype=float)
    ta = np.asarray(t_att_s, dtype=float)
    yaw = np.interp(t, ta, np.unwrap(rpy[:, 2]))
    b = body_z_ned(np.interp(t, ta, rpy[:, 0]), np.interp(t, ta, rpy[:, 1]), yaw)
    a = smoothed_derivative(t, v)
    thrust = (GRAVITY_M_S2 - a[:, 2] - c_per_s * v[:, 2]) / b[:, 2]
    out = -thrust[:, None] * b
    out[:, 2] += GRAVITY_M_S2
    return out


def fit_linear_drag(t_s, vel_ned_m_s, t_att_s, rpy_rad, min_speed_m_s: float = 0.5) -> DragFit | None:
    """Least-squares linear drag coefficient from telemetry (see the module docstring); None if fewer than 20
    samples move faster than ``min_speed_m_s`` horizontally."""
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(vel_ned_m_s, dtype=float)
    rpy = np.asarray(rpy_rad, dtype=float)
    ta = np.asarray(t_att_s, dtype=float)
    if len(t) < 20 or len(ta) < 2:
        return None
    a = smoothed_derivative(t, v)
    b = body_z_ned(np.interp(t, ta, rpy[:, 0]), np.interp(t, ta, rpy[:, 1]), np.interp(t, ta, np.unwrap(rpy[:, 2])))
    r = b[:, :2] / b[:, 2:3]
    y = a[:, :2] + (GRAVITY_M_S2 - a[:, 2:3]) * r
    x = v[:, 2:3] * r - v[:, :2]
    m = (np.linalg.norm(v[:, :2], axis=1) > min_speed_m_s) & np.all(np.isfinite(y), axis=1) & np.all(np.isfinite(x), 1)
    if m.sum() < 20:
        return None
    n = int(m.sum())
    design = np.zeros((2 * n, 3))  # rows: north then east; columns: c, k_north, k_east
    design[:n, 0], design[n:, 0] = x[m, 0], x[m, 1]
    design[:n, 1] = design[n:, 2] = 1.0
    ys = np.concatenate([y[m, 0], y[m, 1]])
    coef, *_ = np.linalg.lstsq(design, ys, rcond=None)
    c = float(coef[0])
    res = ys - design @ coef
    w = (float(coef[1] / c), float(coef[2] / c)) if c > 1e-3 else None
    return DragFit(max(c, 0.0), n, float(np.sqrt(np.mean(res**2))), float(np.linalg.norm(v[m], axis=1).max()), w)


def fit_acceleration_lag(
    t_s, acc_cmd_ned_m_s2, acc_real_ned_m_s2, max_lag_s: float = 0.4, step_s: float = 0.005
) -> tuple[float, float]:
    """(lag_s, correlation): the delay d in [0, max_lag_s] for which the realised horizontal acceleration at t best
    matches the commanded one at t - d (least squares over the common span)."""
    t = np.asarray(t_s, dtype=float)
    cmd = np.asarray(acc_cmd_ned_m_s2, dtype=float)[:, :2]
    real = np.asarray(acc_real_ned_m_s2, dtype=float)[:, :2]
    ok = np.all(np.isfinite(real), axis=1) & np.all(np.isfinite(cmd), axis=1)
    t, cmd, real = t[ok], cmd[ok], real[ok]
    best = (0.0, -np.inf, np.inf)
    for d in np.arange(0.0, max_lag_s + 1e-9, step_s):
        m = t - d >= t[0]
        shifted = np.stack([np.interp(t[m] - d, t, cmd[:, i]) for i in range(2)], 1)
        err = float(np.mean(np.sum((real[m] - shifted) ** 2, axis=1)))
        if err < best[2]:
            num = float(np.sum(real[m] * shifted))
            den = float(np.sqrt(np.sum(real[m] ** 2) * np.sum(shifted**2))) or 1.0
            best = (float(d), num / den, err)
    return best[0], best[1]


@dataclass(frozen=True)
class LagFit:
    """vel_flown - vel_ref = -lag_s a_ref - deficit v_ref + bias, least squares per horizontal axis pooled."""

    lag_s: float
    deficit: float
    samples: int
    rms_residual_m_s: float

    def as_dict(self) -> dict:
        return {
            "lag_s": round(self.lag_s, 4),
            "deficit": round(self.deficit, 4),
            "samples": self.samples,
            "rms_residual_m_s": round(self.rms_residual_m_s, 4),
        }


def fit_velocity_lag(t_s, vel_ned_m_s, ref_t_s, ref_vel_ned_m_s, ref_acc_ned_m_s2) -> LagFit | None:
    """How late the vehicle's velocity follows the reference: the velocity error regressed on the reference
    acceleration (a lag of ``lag_s`` leaves -lag_s a) and velocity (a steady deficit, e.g. drag the controller's
    integrator has not caught up with), horizontal axes pooled. None with fewer than 20 samples."""
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(vel_ned_m_s, dtype=float)
    rt = np.asarray(ref_t_s, dtype=float)
    m = (t >= rt[0]) & (t <= rt[-1])
    if m.sum() < 20:
        return None
    vr = np.stack([np.interp(t[m], rt, np.asarray(ref_vel_ned_m_s)[:, i]) for i in range(2)], 1)
    ar = np.stack([np.interp(t[m], rt, np.asarray(ref_acc_ned_m_s2)[:, i]) for i in range(2)], 1)
    err = v[m, :2] - vr
    rows = []
    for i in range(2):
        rows.append(np.column_stack([-ar[:, i], -vr[:, i], np.eye(2)[i][None, :].repeat(len(ar), 0)]))
    X, y = np.vstack(rows), np.concatenate([err[:, 0], err[:, 1]])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    return LagFit(float(coef[0]), float(coef[1]), int(m.sum()), float(np.sqrt(np.mean(res**2))))


def feedforward_acceleration(
    t_s: np.ndarray, vel_ned_m_s: np.ndarray, acc_ned_m_s2: np.ndarray, c_per_s: float, lead_s: float
) -> np.ndarray:
    """a(t + lead) + c v(t + lead) on the table's times (held at the ends: the trajectory is at rest there)."""
    t = np.asarray(t_s, dtype=float)
    tq = np.clip(t + lead_s, t[0], t[-1])
    acc = np.stack([np.interp(tq, t, acc_ned_m_s2[:, i]) for i in range(3)], 1)
    vel = np.stack([np.interp(tq, t, vel_ned_m_s[:, i]) for i in range(3)], 1)
    return acc + c_per_s * vel


#: the identification manoeuvre: out and back this far, horizontally, from the trajectory's start
IDENT_LENGTH_M = 4.0
#: and a heading turn out and back over the same time (does the heading lag?)
IDENT_YAW_TURN_RAD = 0.5
#: clearance it keeps from the crane beyond the plan's safety margin (the vehicle lags before it is identified)
IDENT_EXTRA_CLEARANCE_M = 2.0


def identification_direction_enu(plan, length_m: float = IDENT_LENGTH_M, headings: int = 16) -> np.ndarray | None:
    """A horizontal unit vector (ENU) along which an out-and-back of ``length_m`` from ``plan.start_enu_m`` keeps
    the most clearance from the crane, if that is at least the plan's safety margin + ``IDENT_EXTRA_CLEARANCE_M``
    (None otherwise: no identification, feedforward without drag)."""
    from mission.planning.scene import CraneScene

    scene = CraneScene.from_config(plan.config)
    start = np.asarray(plan.start_enu_m, dtype=float)
    need = plan.config.planning.safety_margin_m + IDENT_EXTRA_CLEARANCE_M
    s = np.linspace(0.0, 1.0, 21)
    best, best_d = None, -np.inf
    for k in range(headings):
        ang = 2 * np.pi * k / headings
        d = np.array([np.cos(ang), np.sin(ang), 0.0])
        clearance = float(np.min(scene.signed_distance(start + s[:, None] * d * length_m)))
        if clearance > best_d:
            best, best_d = d, clearance
    return best if best_d >= need else None


def fit_yaw_lag(t_s, yaw_rad, ref_t_s, ref_yaw_rad, ref_rate_rad_s, min_rate_rad_s: float = 0.05) -> float | None:
    """Seconds the flown heading follows the reference late: the wrapped yaw error regressed on the reference yaw
    rate (a lag tau leaves -tau rate), its derivative and a constant; the rate's coefficient. None without 20
    samples turning faster than ``min_rate_rad_s``."""
    t = np.asarray(t_s, dtype=float)
    rt = np.asarray(ref_t_s, dtype=float)
    m = (t >= rt[0]) & (t <= rt[-1])
    if m.sum() < 20:
        return None
    ref = np.interp(t[m], rt, np.unwrap(np.asarray(ref_yaw_rad, dtype=float)))
    rate = np.interp(t[m], rt, np.asarray(ref_rate_rad_s, dtype=float))
    if (np.abs(rate) > min_rate_rad_s).sum() < 20:
        return None
    err = (np.asarray(yaw_rad, dtype=float)[m] - ref + np.pi) % (2 * np.pi) - np.pi
    racc = np.gradient(rate, t[m])
    coef, *_ = np.linalg.lstsq(np.column_stack([-rate, -racc, np.ones_like(rate)]), err, rcond=None)
    return float(coef[0])
