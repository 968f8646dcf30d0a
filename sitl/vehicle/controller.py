"""Geometric SE(3) tracking controller (Lee, Leok, McClamroch 2010; Mellinger & Kumar 2011).

Tang et al. 2022 eqs. 5-6, written in NED/FRD (thrust along -z_frd):

    F_des = m (a_ref - g e3) - kp e_p - kv e_v - F_drag(v_ref)        (eq. 5, force vector)
    T     = -F_des . (R e3)                                            (eq. 5, projected on z_B)
    tau   = -kR e_R - kw e_w + w x J w - J (w^ R^T R_d W_d - R^T R_d dW_d)   (eq. 6 + Lee's feedforward)
    e_R   = 0.5 vee(R_d^T R - R^T R_d),    e_w = w - R^T R_d W_d

R_d follows Mellinger-Kumar: z_B,d = -F_des/|F_des|, y_C = (-sin psi, cos psi, 0),
x_B,d = y_C x z_B,d / |.|, y_B,d = z_B,d x x_B,d, which makes the ZYX-Euler yaw of R_d exactly psi.

Additions needed for a usable autopilot target:
* the PD term is written as a velocity loop, a_fb = -kv (v - v_ref - c), c = -(kp/kv) e_p, which
  equals eq. 5 when unsaturated; c is clipped (max_vel_correction_*), then the commanded
  acceleration is clipped (max_acc_*), then the thrust vector's tilt (max_tilt) -- a 30 m step
  becomes a bounded-speed flight instead of a flip;
* linear drag is compensated in the feedforward with the known model at the reference velocity;
* W_d and dW_d come from the flat reference (acc, jerk, snap, yaw, yaw rate) by central
  differences of R_d(t +- delta) -- exact up to O(delta^2), no feedback terms;
* rotor lag (first-order, known tau) is pre-compensated by a lead f_cmd = f + tau_m df/dt;
* partial setpoints, as in PX4 SET_POSITION_TARGET type_mask: pos None/NaN axis -> no position
  loop on it (velocity control), vel None/NaN -> 0, acc None -> 0, yaw None -> hold (integrating
  yaw_rate if given).

Everything is plain floats: this runs at up to 500 Hz inside a Python SITL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.vehicle.attitude_target import AttitudeTarget, as_list, as_list_zero, desired_rotation, float_or_zero
from sitl.vehicle.dynamics import QuadrotorParams, rot_to_quat

_NAN = float("nan")


@dataclass
class ControllerGains:
    """Gains in acceleration units (multiplied by mass / inertia inside): robust to mass changes."""

    kp_xy_s2: float = 16.0  # horizontal position gain, (m/s^2)/m
    kp_z_s2: float = 20.0
    kv_xy_s: float = 8.0  # velocity gain, (m/s^2)/(m/s)
    kv_z_s: float = 9.0
    ki_xy_s2: float = 4.0  # velocity-error integral gain, (m/s^2)/m (0 = pure eq. 5, no integrator)
    ki_z_s2: float = 4.0
    max_integral_acc_m_s2: float = 2.0  # clip on the integral's acceleration contribution
    kr_xy_s2: float = 300.0  # attitude gain, (rad/s^2)/rad (times J)
    kr_z_s2: float = 120.0
    kw_xy_s: float = 32.0  # rate gain, (rad/s^2)/(rad/s) (times J)
    kw_z_s: float = 22.0
    max_vel_correction_xy_m_s: float = 5.0  # clip on -(kp/kv) e_p (large position errors)
    max_vel_correction_z_m_s: float = 2.5
    max_acc_xy_m_s2: float = 6.0  # clip on the commanded horizontal acceleration
    max_acc_up_m_s2: float = 6.0
    max_acc_down_m_s2: float = 5.0  # commanded downward acceleration (< g: rotors never off)
    feedforward_delta_s: float = 0.01  # central-difference step for W_d, dW_d
    motor_lag_compensation: bool = False  # lead f + tau_m df/dt: amplifies estimate noise by tau_m/dt
    drag_compensation: bool = True


class GeometricController:
    """Stateful wrapper: yaw hold and rotor-lag lead. Call `update` at the controller rate."""

    def __init__(self, params: QuadrotorParams, gains: ControllerGains | None = None, dt_s: float = 0.002):
        self.params = params
        self.gains = gains or ControllerGains()
        self.dt_s = float(dt_s)
        g = self.gains
        p = params
        self._m = float(p.mass_kg)
        self._g = float(p.gravity_m_s2)
        self._j = tuple(float(v) for v in p.inertia_kg_m2)
        self._d = tuple(float(v) for v in p.drag_coeff_frd_n_per_m_s)
        self._fmax = float(p.max_thrust_per_rotor_n)
        self._tan_tilt = math.tan(float(p.max_tilt_rad))
        self._tau_m = float(p.motor_time_constant_s)
        minv = np.linalg.inv(p.mixer_matrix())
        self._minv = tuple(tuple(float(v) for v in row) for row in minv)
        # per rotor: coefficients of tau_x, tau_y, tau_z (the collective share is 1/4 for all)
        self._mix_rows = tuple((row[1], row[2], row[3]) for row in self._minv)
        self._mix_t = self._minv[0][0]
        assert all(abs(row[0] - self._mix_t) < 1e-12 for row in self._minv)
        self._kp = (g.kp_xy_s2, g.kp_xy_s2, g.kp_z_s2)
        self._kv = (g.kv_xy_s, g.kv_xy_s, g.kv_z_s)
        self._kp_over_kv = tuple(a / b for a, b in zip(self._kp, self._kv))
        self._ki = (g.ki_xy_s2, g.ki_xy_s2, g.ki_z_s2)
        self._use_i = any(k > 0.0 for k in self._ki)
        self._i_acc = [0.0, 0.0, 0.0]  # integral term, already in m/s^2
        jx, jy, jz = self._j
        self._kr = (g.kr_xy_s2 * jx, g.kr_xy_s2 * jy, g.kr_z_s2 * jz)
        self._kw = (g.kw_xy_s * jx, g.kw_xy_s * jy, g.kw_z_s * jz)
        self._yaw_hold: float | None = None
        self._f_prev: list[float] | None = None
        self._target = ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 0.0)
        self.motor_cmd_n = [0.0, 0.0, 0.0, 0.0]

    def reset(self) -> None:
        self._yaw_hold = None
        self._f_prev = None
        self._i_acc = [0.0, 0.0, 0.0]

    def set_passive_target(self, yaw_rad: float, thrust_n: float) -> None:
        """Attitude target while the controller is not running (disarmed / idle): level at the
        current yaw, zero rate, the commanded total thrust."""
        c, s_ = math.cos(yaw_rad), math.sin(yaw_rad)
        self._target = ((c, -s_, 0.0, s_, c, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), thrust_n)

    def reset_integrator(self) -> None:
        """Called by the simulator while resting on the ground (no wind-up before take-off)."""
        self._i_acc = [0.0, 0.0, 0.0]

    # -- force -----------------------------------------------------------------------------------
    def _drag_force(self, r, vn, ve, vd):
        """Known body-frame linear drag at world velocity v (N, NED); zero airspeed wind assumed."""
        dx, dy, dz = self._d
        bx = -dx * (r[0] * vn + r[3] * ve + r[6] * vd)
        by = -dy * (r[1] * vn + r[4] * ve + r[7] * vd)
        bz = -dz * (r[2] * vn + r[5] * ve + r[8] * vd)
        return (r[0] * bx + r[1] * by + r[2] * bz, r[3] * bx + r[4] * by + r[5] * bz, r[6] * bx + r[7] * by + r[8] * bz)

    def _limit_force(self, fn, fe, fd):
        """Tilt limit on the thrust vector: keep its vertical part, shrink the horizontal one."""
        up = -fd
        min_up = 0.1 * self._m * self._g
        if up < min_up:
            up = min_up
        h = math.sqrt(fn * fn + fe * fe)
        hmax = up * self._tan_tilt
        if h > hmax:
            k = hmax / h
            fn, fe = fn * k, fe * k
        return fn, fe, -up

    # -- main ------------------------------------------------------------------------------------
    def update(self, s: list[float], sp) -> list[float]:
        """Motor thrust commands (4, N) for the 17-float state `s` and a `Setpoint` `sp`."""
        m, gr = self._m, self._g
        pn, pe, pd, vn, ve, vd = s[0], s[1], s[2], s[3], s[4], s[5]
        qw, qx, qy, qz = s[6], s[7], s[8], s[9]
        wx, wy, wz = s[10], s[11], s[12]
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wxq, wyq, wzq = qw * qx, qw * qy, qw * qz
        r = (
            1.0 - 2.0 * (yy + zz),
            2.0 * (xy - wzq),
            2.0 * (xz + wyq),
            2.0 * (xy + wzq),
            1.0 - 2.0 * (xx + zz),
            2.0 * (yz - wxq),
            2.0 * (xz - wyq),
            2.0 * (yz + wxq),
            1.0 - 2.0 * (xx + yy),
        )
        g = self.gains

        pos = as_list(sp.pos_ned_m)
        vr = as_list_zero(sp.vel_ned_m_s)
        ar = as_list_zero(sp.acc_ned_m_s2)
        jerk = getattr(sp, "jerk_ned_m_s3", None)
        snap = getattr(sp, "snap_ned_m_s4", None)

        # yaw: given, or held (integrating the yaw rate)
        yaw_rate = float_or_zero(sp.yaw_rate_rad_s)
        yaw_acc = float_or_zero(getattr(sp, "yaw_acc_rad_s2", None))
        yaw_sp = sp.yaw_rad
        if yaw_sp is not None and yaw_sp == yaw_sp:
            yaw_d = float(yaw_sp)
            self._yaw_hold = None
        else:
            if self._yaw_hold is None:
                self._yaw_hold = math.atan2(r[3], r[0])
            else:
                self._yaw_hold += yaw_rate * self.dt_s
            yaw_d = self._yaw_hold

        # eq. 5 as a velocity loop: v_target = v_ref - (kp/kv) e_p, clipped
        kv = self._kv
        cn = ce = cd = 0.0
        if pos is not None:
            kpv = self._kp_over_kv
            if pos[0] == pos[0]:
                cn = -kpv[0] * (pn - pos[0])
            if pos[1] == pos[1]:
                ce = -kpv[1] * (pe - pos[1])
            if pos[2] == pos[2]:
                cd = -kpv[2] * (pd - pos[2])
            ch = math.sqrt(cn * cn + ce * ce)
            if ch > g.max_vel_correction_xy_m_s:
                k = g.max_vel_correction_xy_m_s / ch
                cn, ce = cn * k, ce * k
            vz_max = g.max_vel_correction_z_m_s
            cd = -vz_max if cd < -vz_max else (vz_max if cd > vz_max else cd)
        en, ee, ed = vn - vr[0] - cn, ve - vr[1] - ce, vd - vr[2] - cd  # velocity-loop error
        an = ar[0] - kv[0] * en
        ae = ar[1] - kv[1] * ee
        ad = ar[2] - kv[2] * ed
        if self._use_i:
            ia = self._i_acc
            an, ae, ad = an + ia[0], ae + ia[1], ad + ia[2]
        ah = math.sqrt(an * an + ae * ae)
        sat_h = ah > g.max_acc_xy_m_s2
        if sat_h:
            k = g.max_acc_xy_m_s2 / ah
            an, ae = an * k, ae * k
        sat_z = True
        if ad < -g.max_acc_up_m_s2:
            ad = -g.max_acc_up_m_s2
        elif ad > g.max_acc_down_m_s2:
            ad = g.max_acc_down_m_s2
        else:
            sat_z = False
        if self._use_i:
            # conditional integration (anti-windup): frozen on an axis whose command saturates
            ki, lim, dt = self._ki, g.max_integral_acc_m_s2, self.dt_s
            for i, e, sat in ((0, en, sat_h), (1, ee, sat_h), (2, ed, sat_z)):
                if not sat:
                    v = ia[i] - ki[i] * e * dt
                    ia[i] = -lim if v < -lim else (lim if v > lim else v)

        # thrust force vector, drag compensated at the reference velocity (known model)
        drag = g.drag_compensation
        if drag:
            dn, de, dd = self._drag_force(r, vr[0], vr[1], vr[2])
        else:
            dn = de = dd = 0.0
        fn, fe, fd = self._limit_force(m * an - dn, m * ae - de, m * (ad - gr) - dd)
        rd = desired_rotation(fn, fe, fd, yaw_d)
        thrust = -(fn * r[2] + fe * r[5] + fd * r[8])
        if thrust < 0.0:
            thrust = 0.0

        # feedforward body rate / acceleration of the reference R_d (central differences)
        if jerk is None and snap is None and yaw_rate == 0.0 and yaw_acc == 0.0:
            wdx = wdy = wdz = adx = ady = adz = 0.0
        else:
            jr = as_list_zero(jerk)
            sr = as_list_zero(snap)
            h = g.feedforward_delta_s
            hh = 0.5 * h * h
            # drag is linear in v: drag(v_ref + a_ref tau) = drag(v_ref) + tau drag(a_ref)
            if drag:
                da0, da1, da2 = self._drag_force(r, ar[0], ar[1], ar[2])
            else:
                da0 = da1 = da2 = 0.0
            rots = []
            for tau in (-h, 0.0, h):
                t2 = hh if tau != 0.0 else 0.0
                a0 = ar[0] + jr[0] * tau + sr[0] * t2
                a1 = ar[1] + jr[1] * tau + sr[1] * t2
                a2 = ar[2] + jr[2] * tau + sr[2] * t2
                f0, f1, f2 = self._limit_force(
                    m * a0 - dn - tau * da0, m * a1 - de - tau * da1, m * (a2 - gr) - dd - tau * da2
                )
                rots.append(desired_rotation(f0, f1, f2, yaw_d + yaw_rate * tau + yaw_acc * t2))
            rm, r0, rp = rots
            i2h, ih2 = 0.5 / h, 1.0 / (h * h)
            # dR (central) and ddR (second difference), row-major
            d = [(a - b) * i2h for a, b in zip(rp, rm)]
            q = [(a - 2.0 * b + c) * ih2 for a, b, c in zip(rp, r0, rm)]
            # W^ = R0^T dR ; dW = vee(skew(R0^T ddR)); (R0^T X)[i][j] = sum_k R0[k][i] X[k][j]
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = r0
            wdx = 0.5 * ((r02 * d[1] + r12 * d[4] + r22 * d[7]) - (r01 * d[2] + r11 * d[5] + r21 * d[8]))
            wdy = 0.5 * ((r00 * d[2] + r10 * d[5] + r20 * d[8]) - (r02 * d[0] + r12 * d[3] + r22 * d[6]))
            wdz = 0.5 * ((r01 * d[0] + r11 * d[3] + r21 * d[6]) - (r00 * d[1] + r10 * d[4] + r20 * d[7]))
            adx = 0.5 * ((r02 * q[1] + r12 * q[4] + r22 * q[7]) - (r01 * q[2] + r11 * q[5] + r21 * q[8]))
            ady = 0.5 * ((r00 * q[2] + r10 * q[5] + r20 * q[8]) - (r02 * q[0] + r12 * q[3] + r22 * q[6]))
            adz = 0.5 * ((r01 * q[0] + r11 * q[3] + r21 * q[6]) - (r00 * q[1] + r10 * q[4] + r20 * q[7]))

        # eq. 6: attitude errors on SO(3). E = R_d^T R ; e_R = 0.5 vee(E - E^T)
        d00, d01, d02, d10, d11, d12, d20, d21, d22 = rd
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
        e00 = d00 * r00 + d10 * r10 + d20 * r20
        e01 = d00 * r01 + d10 * r11 + d20 * r21
        e02 = d00 * r02 + d10 * r12 + d20 * r22
        e10 = d01 * r00 + d11 * r10 + d21 * r20
        e11 = d01 * r01 + d11 * r11 + d21 * r21
        e12 = d01 * r02 + d11 * r12 + d21 * r22
        e20 = d02 * r00 + d12 * r10 + d22 * r20
        e21 = d02 * r01 + d12 * r11 + d22 * r21
        e22 = d02 * r02 + d12 * r12 + d22 * r22
        erx = 0.5 * (e21 - e12)
        ery = 0.5 * (e02 - e20)
        erz = 0.5 * (e10 - e01)
        # R^T R_d = E^T: W_d and dW_d in the body frame
        wbx = e00 * wdx + e10 * wdy + e20 * wdz
        wby = e01 * wdx + e11 * wdy + e21 * wdz
        wbz = e02 * wdx + e12 * wdy + e22 * wdz
        abx = e00 * adx + e10 * ady + e20 * adz
        aby = e01 * adx + e11 * ady + e21 * adz
        abz = e02 * adx + e12 * ady + e22 * adz
        ewx, ewy, ewz = wx - wbx, wy - wby, wz - wbz
        jx, jy, jz = self._j
        kr, kw = self._kr, self._kw
        # tau = -kR e_R - kw e_w + w x J w - J (w^ Wb - dWb)
        tx = -kr[0] * erx - kw[0] * ewx + (jz - jy) * wy * wz - jx * ((wy * wbz - wz * wby) - abx)
        ty = -kr[1] * ery - kw[1] * ewy + (jx - jz) * wz * wx - jy * ((wz * wbx - wx * wbz) - aby)
        tz = -kr[2] * erz - kw[2] * ewz + (jy - jx) * wx * wy - jz * ((wx * wby - wy * wbx) - abz)

        f = self.mix(thrust, tx, ty, tz)
        fmax = self._fmax
        if g.motor_lag_compensation:
            fp = self._f_prev
            self._f_prev = f
            if fp is not None:
                k = self._tau_m / self.dt_s
                f = [a + k * (a - b) for a, b in zip(f, fp)]
        f = [0.0 if v < 0.0 else (fmax if v > fmax else v) for v in f]
        self.motor_cmd_n = f
        self._target = (rd, (wdx, wdy, wdz), thrust)
        return f

    @property
    def attitude_target(self) -> AttitudeTarget:
        """Last desired attitude R_d, feedforward body rate W_d and thrust (built on demand)."""
        rd, w, thrust = self._target
        return AttitudeTarget(
            quat_wxyz=rot_to_quat(((rd[0], rd[1], rd[2]), (rd[3], rd[4], rd[5]), (rd[6], rd[7], rd[8]))),
            body_rate_frd_rad_s=np.array(w),
            thrust_n=thrust,
            thrust_normalized=min(1.0, thrust / (4.0 * self._fmax)),
        )

    def mix(self, thrust: float, tx: float, ty: float, tz: float) -> list[float]:
        """Motor thrusts from [T, tau_frd], clipped to [0, f_max]; roll/pitch before yaw.

        1. roll/pitch: if their spread exceeds f_max they are scaled down; the collective is
           shifted (within [0, f_max] per rotor) so they fit -- attitude before thrust;
        2. yaw is then scaled by the largest k in [0, 1] that keeps every rotor in range.
        """
        (x1, y1, z1), (x2, y2, z2), (x3, y3, z3), (x4, y4, z4) = self._mix_rows
        fmax = self._fmax
        r1, r2, r3, r4 = x1 * tx + y1 * ty, x2 * tx + y2 * ty, x3 * tx + y3 * ty, x4 * tx + y4 * ty
        lo = min(r1, r2, r3, r4)
        hi = max(r1, r2, r3, r4)
        if hi - lo > fmax:
            k = fmax / (hi - lo)
            r1, r2, r3, r4 = r1 * k, r2 * k, r3 * k, r4 * k
            lo, hi = lo * k, hi * k
        base = thrust * self._mix_t
        if base + lo < 0.0:
            base = -lo
        if base + hi > fmax:
            base = fmax - hi
        f0 = (base + r1, base + r2, base + r3, base + r4)
        fy = (z1 * tz, z2 * tz, z3 * tz, z4 * tz)
        k = 1.0
        for a, b in zip(f0, fy):
            if b > 0.0:
                if a + b > fmax:
                    k = min(k, max(0.0, (fmax - a) / b))
            elif b < 0.0 and a + b < 0.0:
                k = min(k, max(0.0, -a / b))
        return [a + k * b for a, b in zip(f0, fy)]
