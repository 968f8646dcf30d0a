"""ArduPilot's kinematic shaping and filters as the position and attitude controllers use them: AP_Math's
sqrt_controller and shape_pos_vel_accel (libraries/AP_Math/control.cpp), the two-pole low-pass (LowPassFilter2p)
and the rate PID (AC_PID)."""

from __future__ import annotations

import math


# -- AP_Math/control.cpp -----------------------------------------------------------------------------------------
def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """AP_Math/control.cpp ``sqrt_controller``: linear (p) near zero, sqrt(2 a e) beyond a / p^2, no overshoot in
    one step."""
    if p > 0.0 and second_ord_lim > 0.0 and p * dt <= 1.0 and abs(error) * p * p <= second_ord_lim:
        return error * p  # the linear region (the common case at 400 Hz): |e p| <= |e| / dt already
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error) if error else 0.0
    else:
        lin = second_ord_lim / (p * p)
        if error > lin:
            rate = math.sqrt(2.0 * second_ord_lim * (error - 0.5 * lin))
        elif error < -lin:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - 0.5 * lin))
        else:
            rate = error * p
    if dt > 0.0:
        lim = abs(error) / dt
        rate = min(max(rate, -lim), lim)
    return rate


def sqrt_controller_accel(error: float, rate_cmd: float, rate_state: float, p: float, second_ord_lim: float) -> float:
    """AP_Math/control.cpp ``sqrt_controller_accel``: the rate of change of the sqrt controller's output along the
    state's motion (0 when moving away from the target)."""
    if rate_cmd * rate_state <= 0.0:
        return 0.0
    if second_ord_lim <= 0.0:
        return -p * rate_state
    if p <= 0.0 or abs(error) > second_ord_lim / (p * p):
        return 0.0 if rate_cmd == 0.0 else -(second_ord_lim / abs(rate_cmd)) * rate_state
    return -p * rate_state


def shape_pos_vel_accel(
    pos_in: float,
    vel_in: float,
    acc_in: float,
    pos: float,
    vel: float,
    acc: float,
    vel_min: float,
    vel_max: float,
    acc_min: float,
    acc_max: float,
    jerk_max: float,
    dt: float,
) -> float:
    """AP_Math/control.cpp ``shape_pos_vel_accel`` (limit_total false, as GUIDED calls it): the jerk-limited
    acceleration that brings (pos, vel) onto the input trajectory; returns the new acceleration."""
    err = pos_in - pos
    if err > 0.0:
        a_lim = -acc_min
    else:
        a_lim = acc_max
    k_v = jerk_max / a_lim
    vel_corr = vel - vel_in
    cmd = sqrt_controller(err, k_v, a_lim, dt)
    cmd += sqrt_controller_accel(err, cmd, vel_corr, k_v, a_lim) / k_v
    if vel_min < 0.0:
        cmd = max(cmd, vel_min)
    if vel_max > 0.0:
        cmd = min(cmd, vel_max)
    a = (vel_in + cmd - vel) * k_v
    a = min(max(a, acc_min), acc_max) + acc_in
    step = jerk_max * dt
    return acc + min(max(a - acc, -step), step)


def shape_pos_vel_accel_xy(
    pn_in: float,
    pe_in: float,
    vn_in: float,
    ve_in: float,
    an_in: float,
    ae_in: float,
    pn: float,
    pe: float,
    vn: float,
    ve: float,
    an: float,
    ae: float,
    vel_max: float,
    acc_max: float,
    jerk_max: float,
    dt: float,
) -> tuple[float, float]:
    """AP_Math/control.cpp ``shape_pos_vel_accel_xy`` (limit_total false): the 2-D version along the position error,
    acceleration limited with ``limit_accel_corner_xy`` (a plain length limit here) and jerk-limited as a vector."""
    k_v = jerk_max / acc_max
    en, ee = pn_in - pn, pe_in - pe
    el = math.hypot(en, ee)
    cn = ce = 0.0
    if el > 0.0:
        proj = ((vn - vn_in) * en + (ve - ve_in) * ee) / el
        cl = sqrt_controller(el, k_v, acc_max, dt)
        cl += sqrt_controller_accel(el, cl, proj, k_v, acc_max) / k_v
        if vel_max > 0.0:
            cl = min(max(cl, -vel_max), vel_max)
        cn, ce = en * cl / el, ee * cl / el
    a_n = (vn_in + cn - vn) * k_v
    a_e = (ve_in + ce - ve) * k_v
    al = math.hypot(a_n, a_e)
    if al > acc_max:
        a_n, a_e = a_n * acc_max / al, a_e * acc_max / al
    a_n += an_in
    a_e += ae_in
    dn, de = a_n - an, a_e - ae
    dl = math.hypot(dn, de)
    step = jerk_max * dt
    if dl > step:
        dn, de = dn * step / dl, de * step / dl
    return an + dn, ae + de


def lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    """First-order low-pass coefficient (AP's calc_lowpass_alpha_dt); 0 Hz = no filter."""
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


class LowPass2p:
    """Butterworth 2-pole low-pass (AP's LowPassFilter2p, the INS gyro filter). As DigitalBiquadFilter does: a cutoff
    of 0 passes the signal through (INS_GYRO_FILTER 0 is "no filter"; it divided by zero here, found by
    bench/fuzz.py), one above 40 % of the sample rate is held there (compute_params)."""

    def __init__(self, sample_hz: float, cutoff_hz: float):
        self.passthrough = not cutoff_hz > 0.0
        fr = sample_hz / min(cutoff_hz, 0.4 * sample_hz) if not self.passthrough else 4.0
        ohm = math.tan(math.pi / fr)
        c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
        self.b0 = ohm * ohm / c
        self.b1 = 2.0 * self.b0
        self.a1 = 2.0 * (ohm * ohm - 1.0) / c
        self.a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
        self.d1 = self.d2 = 0.0
        self.primed = False

    def apply(self, x: float) -> float:
        if self.passthrough:
            return x
        if not self.primed:  # start at steady state on the first sample
            self.d1 = self.d2 = x / (1.0 + self.a1 + self.a2) if (1.0 + self.a1 + self.a2) else 0.0
            self.primed = True
        d0 = x - self.d1 * self.a1 - self.d2 * self.a2
        y = d0 * self.b0 + self.d1 * self.b1 + self.d2 * self.b0
        self.d2, self.d1 = self.d1, d0
        return y


class RatePid:
    """AC_PID as the rate loop uses it: target filter FLTT, error filter FLTE, derivative filter FLTD, I limited to
    IMAX, output P e + I + D de/dt + FF target."""

    __slots__ = ("keys", "target", "error", "deriv", "integ", "primed")

    def __init__(self, prefix: str):
        self.keys = tuple(prefix + k for k in ("FLTT", "FLTE", "FLTD", "I", "IMAX", "P", "D", "FF"))
        self.reset()

    def reset(self) -> None:
        self.target = self.error = self.deriv = self.integ = 0.0
        self.primed = False

    def update(self, p: dict, target: float, meas: float, dt: float, limit: bool) -> float:
        k_fltt, k_flte, k_fltd, k_i, k_imax, k_p, k_d, k_ff = self.keys
        if not self.primed:
            self.target = target
            self.error = target - meas
            self.deriv = 0.0
            self.primed = True
        else:
            self.target += (target - self.target) * lowpass_alpha(p[k_fltt], dt)
            err_prev = self.error
            self.error += (self.target - meas - self.error) * lowpass_alpha(p[k_flte], dt)
            d = (self.error - err_prev) / dt
            self.deriv += (d - self.deriv) * lowpass_alpha(p[k_fltd], dt)
        ki = p[k_i]
        imax = p[k_imax]
        if ki > 0.0 and (not limit or self.integ * self.error < 0.0):
            self.integ = min(max(self.integ + self.error * ki * dt, -imax), imax)
        return p[k_p] * self.error + self.integ + p[k_d] * self.deriv + p[k_ff] * self.target


def input_shaping_angle(
    err: float, tc: float, acc_max: float, rate_tgt: float, rate_ff: float, rate_max: float, dt: float
) -> float:
    """AC_AttitudeControl::input_shaping_angle: first-order approach with time constant tc, decelerating at
    acc_max; the target rate then changes by at most acc_max dt (input_shaping_ang_vel)."""
    want = rate_ff + sqrt_controller(err, 1.0 / tc, acc_max, dt)
    if rate_max > 0.0:
        want = min(max(want, -rate_max), rate_max)
    if acc_max > 0.0:
        d = acc_max * dt
        want = min(max(want, rate_tgt - d), rate_tgt + d)
    return want


def jerk_limit_xy(p: dict, g_m_s2: float) -> float:
    """PSC_JERK_XY, limited as AC_PosControl::set_max_speed_accel_xy does by the attitude controller's angular
    acceleration (average jerk 0.5 sqrt(accel_max snap_max), snap_max = ATC_ACCEL_*_MAX g)."""
    jerk = p["PSC_JERK_XY"]
    snap = min(p["ATC_ACCEL_R_MAX"], p["ATC_ACCEL_P_MAX"]) * 0.01 * math.pi / 180.0 * g_m_s2
    if snap > 0.0:
        jerk = min(jerk, 0.5 * math.sqrt(p["WPNAV_ACCEL"] * 0.01 * snap))
    return jerk
