"""The ardupilot flavour's autopilot-true model: ArduCopter (4.7-dev, SITL ``+`` frame) as measured on the real
binary.

ArduCopter's GUIDED position-control path, at its 400 Hz main loop (SCHED_LOOP_RATE), in plain floats:

1. GUIDED target (ArduCopter/mode_guided.cpp ``set_destination_posvelaccel`` / ``posvelaccel_control_run``): the
   received pos+vel+accel, held as received and advanced every loop by its own velocity and acceleration
   (``AC_PosControl::input_pos_vel_accel_xy`` moves its ``pos``/``vel`` arguments by reference with
   ``update_pos_vel_accel``); GUID_TIMEOUT is the autopilot's (sitl/autopilot/external_control.py ``_external_step``).
2. Shaping (AP_Math/control.cpp ``shape_pos_vel_accel`` / ``shape_pos_vel_accel_xy``): the controller's desired
   position/velocity/acceleration follow that target with the jerk limit PSC_JERK_XY / PSC_JERK_Z and the correction
   limits WPNAV_SPEED / WPNAV_ACCEL, WPNAV_SPEED_UP / WPNAV_SPEED_DN / WPNAV_ACCEL_Z (ModeGuided::init).
3. Position controller (AC_PosControl ``update_xy_controller`` / ``update_z_controller``): position P (PSC_POSXY_P,
   PSC_POSZ_P, sqrt controller), velocity PID with input/derivative filters (PSC_VELXY_P/I/D/IMAX/FLTE/FLTD,
   PSC_VELZ_P/I), acceleration feedforward, lean-angle limit ANGLE_MAX; vertical acceleration PID
   (PSC_ACCZ_P/I/IMAX/FLTE) to throttle about the hover throttle, angle boost, the motors' throttle filter.
4. Attitude controller (AC_AttitudeControl ``input_euler_angle_roll_pitch_yaw`` / ``input_shaping_angle``,
   ``attitude_controller_run_quat``): the lean-angle target shaped with ATC_INPUT_TC and ATC_ACCEL_*_MAX, the
   heading from the GUIDED yaw and yaw rate (AutoYaw ANGLE_RATE), angle P (ATC_ANG_*_P) plus the target's rate as
   feedforward (ATC_RATE_FF_ENAB).
5. Rate controller (AC_AttitudeControl_Multi ``rate_controller_run``): ATC_RAT_{RLL,PIT,YAW}_{P,I,D,IMAX,FLTT,FLTD,
   FLTE} on the gyro low-passed at INS_GYRO_FILTER; outputs in ArduCopter's normalised units mixed as
   AP_MotorsMatrix does for the ``+`` frame (roll/pitch factors +-0.5, yaw +-0.5) into rotor thrusts.

Every gain and limit is read from the autopilot's live parameters (``bind_params``), with ArduCopter's names and
defaults (sitl/autopilot/param_table.py AP_PARAMS), so a PARAM_SET takes effect at the next loop as on the real one.

The vehicle: sitl/autopilot/ardupilot/frame.py. The estimate is the truth: ArduCopter SITL's EKF3 output
(LOCAL_POSITION_NED) stayed within 0.02 m RMS / 0.06 m max of its SIMSTATE truth on the crane flight (docs/sitl.md).
"""

from __future__ import annotations

import math

import numpy as np

from mavshared.frames import wrap_pi
from sitl.autopilot.ardupilot.frame import plus_frame_params
from sitl.autopilot.ardupilot.loop_state import ArduCopterLoopState
from sitl.autopilot.ardupilot.shaping import (
    LowPass2p,
    RatePid,
    input_shaping_angle,
    jerk_limit_xy,
    lowpass_alpha,
    shape_pos_vel_accel,
    shape_pos_vel_accel_xy,
    sqrt_controller,
)
from sitl.autopilot.param_table import AP_PARAMS
from sitl.vehicle.attitude_target import AttitudeTarget, as_list
from sitl.vehicle.controller import GeometricController
from sitl.vehicle.dynamics import QuadrotorParams, rot_to_quat
from sitl.vehicle.simulator import AutopilotModel

#: ArduCopter's main loop (SCHED_LOOP_RATE 400): guided run, position, attitude and rate controllers all run here
LOOP_RATE_HZ = 400.0


class ArduCopterController(ArduCopterLoopState):
    """ArduCopter's GUIDED position-control path (module docstring), a `sitl.vehicle.simulator.VehicleController`.

    Internally NED metres like the rest of the SITL; ArduCopter's parameters are read in its own units (cm, cm/s,
    centidegrees) and converted at use."""

    def __init__(self, params: QuadrotorParams, dt_s: float = 1.0 / LOOP_RATE_HZ):
        self.params = params
        self.dt_s = float(dt_s)
        self._p: dict[str, float] = {k: float(v[0]) for k, v in AP_PARAMS.items()}
        self._m = float(params.mass_kg)
        self._g = float(params.gravity_m_s2)
        self._fmax = float(params.max_thrust_per_rotor_n)
        self._hover_thr = self._m * self._g / (4.0 * self._fmax)  # MOT_THST_HOVER as MOT_HOVER_LEARN learns it
        arm = float(params.arm_length_m)
        # + frame: AP_MotorsMatrix roll/pitch factors +-0.5 on the two motors of an axis -> torque per unit output
        self._tau_rp = self._fmax * arm
        self._tau_y = 2.0 * self._fmax * float(params.yaw_torque_coeff_m)
        # allocation of [T, tau] to our rotors, roll/pitch before yaw as AP_MotorsMatrix prioritises them
        self._mixer = GeometricController(params, dt_s=dt_s)
        self._gyro_f = [LowPass2p(1.0 / self.dt_s, 20.0) for _ in range(3)]
        self._gyro_cut = 20.0
        self._rate = (RatePid("ATC_RAT_RLL_"), RatePid("ATC_RAT_PIT_"), RatePid("ATC_RAT_YAW_"))
        self.reset()

    def bind_params(self, params: dict) -> None:
        """The autopilot's live parameter table (name -> value, ArduCopter units); read at every loop."""
        self._p = params

    def reset_integrator(self) -> None:
        """On the ground: ArduCopter relaxes its integrators while landed (``relax_*_controllers``)."""
        self._vel_i = [0.0, 0.0]
        self._velz_i = 0.0
        self._accz_i = 0.0
        for pid in self._rate:
            pid.integ = 0.0

    def set_passive_target(self, yaw_rad: float, thrust_n: float) -> None:
        c, s_ = math.cos(yaw_rad), math.sin(yaw_rad)
        self._target = ((c, -s_, 0.0, s_, c, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), thrust_n)

    @property
    def attitude_target(self) -> AttitudeTarget:
        rd, w, thrust = self._target
        return AttitudeTarget(
            quat_wxyz=rot_to_quat(((rd[0], rd[1], rd[2]), (rd[3], rd[4], rd[5]), (rd[6], rd[7], rd[8]))),
            body_rate_frd_rad_s=np.array(w),
            thrust_n=thrust,
            thrust_normalized=min(1.0, thrust / (4.0 * self._fmax)),
        )

    # -- the loop --------------------------------------------------------------------------------
    def _take_setpoint(self, s: list[float], sp) -> None:
        """A new GUIDED target (set_destination_posvelaccel); None/NaN parts: current position / zero."""
        pos = as_list(sp.pos_ned_m)
        vel = as_list(sp.vel_ned_m_s)
        acc = as_list(sp.acc_ned_m_s2)
        old = self._tgt
        tgt = [0.0] * 9
        for i in range(3):
            p_i = pos[i] if pos is not None else math.nan
            if p_i != p_i:  # velocity control on this axis: the target moves from the shaped position
                p_i = old[i] if old is not None else (self._des[i] if self._des is not None else s[i])
            tgt[i] = p_i
            v_i = vel[i] if vel is not None else 0.0
            tgt[3 + i] = v_i if v_i == v_i else 0.0
            a_i = acc[i] if acc is not None else 0.0
            tgt[6 + i] = a_i if a_i == a_i else 0.0
        self._tgt = tgt
        if sp.yaw_rad is not None and sp.yaw_rad == sp.yaw_rad:
            self._yaw_tgt = float(sp.yaw_rad)
        yr = sp.yaw_rate_rad_s
        self._yaw_rate_tgt = float(yr) if yr is not None and yr == yr else 0.0

    def update(self, s: list[float], sp) -> list[float]:
        p = self._p
        dt = self.dt_s
        g = self._g
        pn, pe, pd, vn, ve, vd = s[0], s[1], s[2], s[3], s[4], s[5]
        qw, qx, qy, qz = s[6], s[7], s[8], s[9]
        # body FRD -> NED rotation rows
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qw * qz)
        r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        roll = math.atan2(r21, r22)
        pitch = -math.asin(max(-1.0, min(1.0, r20)))
        yaw = math.atan2(r10, r00)
        if self._des is None:  # first loop in GUIDED: desired = where we are (init_xy_controller / init_z)
            self._des = [pn, pe, pd, vn, ve, vd, 0.0, 0.0, 0.0]
            self._att = [roll, pitch, yaw]
            self._att_rate = [0.0, 0.0, 0.0]
            self._vd_prev = vd
            if self._yaw_tgt is None:
                self._yaw_tgt = yaw
        if sp is not self._sp_obj:
            self._sp_obj = sp
            self._take_setpoint(s, sp)
        # the first loop in GUIDED (above) set the desired trajectory, the attitude target, the previous down velocity
        # and the yaw target; the first setpoint, the target
        assert self._tgt is not None and self._att is not None and self._vd_prev is not None
        assert self._yaw_tgt is not None
        tgt = self._tgt
        des = self._des
        # 1. the target moves on by its own velocity and acceleration (input_pos_vel_accel_*: update_pos_vel_accel)
        for i in range(3):
            tgt[i] += tgt[3 + i] * dt + 0.5 * tgt[6 + i] * dt * dt
            tgt[3 + i] += tgt[6 + i] * dt
        self._yaw_tgt = float(wrap_pi(self._yaw_tgt + self._yaw_rate_tgt * dt))  # AutoYaw ANGLE_RATE
        # 2. the desired trajectory: advance, then shape toward the target (input_pos_vel_accel_xy / _z)
        for i in range(3):
            des[i] += des[3 + i] * dt + 0.5 * des[6 + i] * dt * dt
            des[3 + i] += des[6 + i] * dt
        des[6], des[7] = shape_pos_vel_accel_xy(
            tgt[0],
            tgt[1],
            tgt[3],
            tgt[4],
            tgt[6],
            tgt[7],
            des[0],
            des[1],
            des[3],
            des[4],
            des[6],
            des[7],
            p["WPNAV_SPEED"] * 0.01,
            p["WPNAV_ACCEL"] * 0.01,
            self._jerk_xy(),
            dt,
        )
        # z in ArduCopter's up-positive frame
        acc_z = p["WPNAV_ACCEL_Z"] * 0.01
        des[8] = -shape_pos_vel_accel(
            -tgt[2],
            -tgt[5],
            -tgt[8],
            -des[2],
            -des[5],
            -des[8],
            -p["WPNAV_SPEED_DN"] * 0.01,
            p["WPNAV_SPEED_UP"] * 0.01,
            -acc_z,
            acc_z,
            p["PSC_JERK_Z"],
            dt,
        )
        # 3a. horizontal position and velocity controllers (update_xy_controller)
        kp = p["PSC_POSXY_P"]
        en, ee = des[0] - pn, des[1] - pe
        el = math.hypot(en, ee)
        if el > 0.0:
            cl = sqrt_controller(el, kp, p["WPNAV_ACCEL"] * 0.01, dt)
            vtn, vte = en * cl / el + des[3], ee * cl / el + des[4]
        else:
            vtn, vte = des[3], des[4]
        a_flte = lowpass_alpha(p["PSC_VELXY_FLTE"], dt)
        a_fltd = lowpass_alpha(p["PSC_VELXY_FLTD"], dt)
        err_n, err_e = vtn - vn, vte - ve
        if self._vel_err is None:
            self._vel_err = [err_n, err_e]
            self._vel_d = [0.0, 0.0]
        else:
            prev_n, prev_e = self._vel_err
            fn = prev_n + (err_n - prev_n) * a_flte
            fe = prev_e + (err_e - prev_e) * a_flte
            self._vel_err = [fn, fe]
            self._vel_d[0] += ((fn - prev_n) / dt - self._vel_d[0]) * a_fltd
            self._vel_d[1] += ((fe - prev_e) / dt - self._vel_d[1]) * a_fltd
        fn, fe = self._vel_err
        ki = p["PSC_VELXY_I"]
        imax = p["PSC_VELXY_IMAX"] * 0.01
        i_n = self._vel_i[0] + fn * ki * dt
        i_e = self._vel_i[1] + fe * ki * dt
        il = math.hypot(i_n, i_e)
        if il > imax:
            i_n, i_e = i_n * imax / il, i_e * imax / il
        self._vel_i = [i_n, i_e]
        kvp, kvd = p["PSC_VELXY_P"], p["PSC_VELXY_D"]
        atn = kvp * fn + i_n + kvd * self._vel_d[0] + des[6]
        ate = kvp * fe + i_e + kvd * self._vel_d[1] + des[7]
        angle_max = math.radians(p["ANGLE_MAX"] * 0.01)
        if p["PSC_ANGLE_MAX"] > 0.0:
            angle_max = min(angle_max, math.radians(p["PSC_ANGLE_MAX"]))
        amax = g * math.tan(angle_max)
        al = math.hypot(atn, ate)
        if al > amax:
            atn, ate = atn * amax / al, ate * amax / al
        # accel_to_lean_angles: forward/right in the heading frame
        cy, sy = math.cos(yaw), math.sin(yaw)
        a_fwd = atn * cy + ate * sy
        a_rgt = -atn * sy + ate * cy
        pitch_cmd = math.atan(-a_fwd / g)
        roll_cmd = math.atan(a_rgt * math.cos(pitch_cmd) / g)
        # 3b. vertical: position P, velocity PID, acceleration PID -> throttle (update_z_controller)
        ez = -(des[2] - pd)  # up
        vtz = sqrt_controller(ez, p["PSC_POSZ_P"], acc_z, dt) - des[5]
        e_vz = vtz - (-vd)
        if self._velz_err is None:
            self._velz_err = e_vz
        else:
            self._velz_err += (e_vz - self._velz_err) * lowpass_alpha(p["PSC_VELZ_FLTE"], dt)
        self._velz_i = min(
            max(self._velz_i + self._velz_err * p["PSC_VELZ_I"] * dt, -p["PSC_VELZ_IMAX"] * 0.01),
            p["PSC_VELZ_IMAX"] * 0.01,
        )
        atz = p["PSC_VELZ_P"] * self._velz_err + self._velz_i - des[8]
        # measured vertical acceleration (up): the IMU's earth-frame z, filtered at INS_ACCEL_FILTER
        a_up = -(vd - self._vd_prev) / dt
        self._vd_prev = vd
        self._acc_meas_up += (a_up - self._acc_meas_up) * lowpass_alpha(p["INS_ACCEL_FILTER"], dt)
        e_az = (atz - self._acc_meas_up) * 100.0  # cm/s^2, as PSC_ACCZ works
        if self._accz_err is None:
            self._accz_err = e_az
        else:
            self._accz_err += (e_az - self._accz_err) * lowpass_alpha(p["PSC_ACCZ_FLTE"], dt)
        accz_imax = p["PSC_ACCZ_IMAX"]
        self._accz_i = min(max(self._accz_i + self._accz_err * p["PSC_ACCZ_I"] * dt, -accz_imax), accz_imax)
        thr = (p["PSC_ACCZ_P"] * self._accz_err + self._accz_i) * 0.001 + self._hover_thr
        # 4. attitude target shaping (input_euler_angle_roll_pitch_yaw with ATC_INPUT_TC and ATC_ACCEL_*_MAX)
        tc = max(p["ATC_INPUT_TC"], 0.01)
        att, att_rate = self._att, self._att_rate
        acc_rp = (math.radians(p["ATC_ACCEL_R_MAX"] * 0.01), math.radians(p["ATC_ACCEL_P_MAX"] * 0.01))
        acc_y = math.radians(p["ATC_ACCEL_Y_MAX"] * 0.01)
        for i, cmd in ((0, roll_cmd), (1, pitch_cmd)):
            att_rate[i] = input_shaping_angle(float(wrap_pi(cmd - att[i])), tc, acc_rp[i], att_rate[i], 0.0, 0.0, dt)
        slew_y = math.radians(p["ATC_SLEW_YAW"] * 0.01)
        yr_ff = min(max(self._yaw_rate_tgt, -slew_y), slew_y)
        yaw_err_rad = float(wrap_pi(self._yaw_tgt - att[2]))
        att_rate[2] = input_shaping_angle(yaw_err_rad, tc, acc_y, att_rate[2], yr_ff, 0.0, dt)
        for i in range(3):
            att[i] += att_rate[i] * dt
        att[2] = float(wrap_pi(att[2]))
        # angle boost (get_throttle_boosted) and the motors' throttle filter (POSCONTROL_THROTTLE_CUTOFF_FREQ_HZ)
        cos_tilt_tgt = math.cos(att[0]) * math.cos(att[1])
        if p["ATC_ANGLE_BOOST"] > 0.0:
            thr = thr * min(max(10.0 * r22, 0.0), 1.0) / min(max(cos_tilt_tgt, 0.1), 1.0)
        thr = min(max(thr, 0.0), 1.0)
        if self._thr_filt is None:
            self._thr_filt = thr
        self._thr_filt += (thr - self._thr_filt) * lowpass_alpha(2.0, dt)
        thr = self._thr_filt
        # attitude error (body frame rotation vector, R^T R_t) -> body rate target + the target's rate feedforward
        tr, tp, ty = att
        cr, sr, cp, sp_, cyt, syt = math.cos(tr), math.sin(tr), math.cos(tp), math.sin(tp), math.cos(ty), math.sin(ty)
        # the target attitude as the guided modes build it (input_thrust_vector_heading ->
        # AC_AttitudeControl::attitude_from_thrust_vector): the shortest-arc tilt from level to the thrust direction
        # (the Euler target's body z), then the heading about the vertical. Its Euler yaw is not the heading when
        # roll and pitch are both non-zero (second order, about roll x pitch / 2): real ArduCopter's reported
        # heading error on a constant-heading figure-eight correlates 0.82 with roll x pitch (docs/sitl.md)
        zx, zy, zz = cr * sp_ * cyt + sr * syt, cr * sp_ * syt - sr * cyt, cr * cp
        sa = math.sqrt(zx * zx + zy * zy)
        if sa > 1e-9:
            kx, ky, c1 = -zy / sa, zx / sa, 1.0 - zz
            a00, a01, a02 = 1.0 - c1 * (1.0 - kx * kx), c1 * kx * ky, zx
            a10, a11, a12 = c1 * kx * ky, 1.0 - c1 * (1.0 - ky * ky), zy
            a20, a21 = -zx, -zy
        else:
            a00, a01, a02, a10, a11, a12, a20, a21 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0
        t00, t01, t02 = a00 * cyt + a01 * syt, a01 * cyt - a00 * syt, a02
        t10, t11, t12 = a10 * cyt + a11 * syt, a11 * cyt - a10 * syt, a12
        t20, t21, t22 = a20 * cyt + a21 * syt, a21 * cyt - a20 * syt, zz
        # E = R^T Rt
        e01 = r00 * t01 + r10 * t11 + r20 * t21
        e02 = r00 * t02 + r10 * t12 + r20 * t22
        e10 = r01 * t00 + r11 * t10 + r21 * t20
        e12 = r01 * t02 + r11 * t12 + r21 * t22
        e20 = r02 * t00 + r12 * t10 + r22 * t20
        e21 = r02 * t01 + r12 * t11 + r22 * t21
        ex, ey, ez_ = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
        # euler-rate -> body-rate of the target
        rr, pr, yr = att_rate
        ffx = rr - sp_ * yr
        ffy = cr * pr + sr * cp * yr
        ffz = -sr * pr + cr * cp * yr
        wx_t = sqrt_controller(ex, p["ATC_ANG_RLL_P"], acc_rp[0], dt) + ffx
        wy_t = sqrt_controller(ey, p["ATC_ANG_PIT_P"], acc_rp[1], dt) + ffy
        wz_t = sqrt_controller(ez_, p["ATC_ANG_YAW_P"], acc_y, dt) + ffz
        # 5. rate loop on the filtered gyro
        cut = p["INS_GYRO_FILTER"]
        if cut != self._gyro_cut:
            self._gyro_cut = cut
            self._gyro_f = [LowPass2p(1.0 / dt, cut) for _ in range(3)]
        gx = self._gyro_f[0].apply(s[10])
        gy = self._gyro_f[1].apply(s[11])
        gz = self._gyro_f[2].apply(s[12])
        sat = thr >= 1.0 or thr <= 0.0
        out_r = self._rate[0].update(p, wx_t, gx, dt, sat)
        out_p = self._rate[1].update(p, wy_t, gy, dt, sat)
        out_y = self._rate[2].update(p, wz_t, gz, dt, sat)
        out_r = min(max(out_r, -1.0), 1.0)
        out_p = min(max(out_p, -1.0), 1.0)
        out_y = min(max(out_y, -1.0), 1.0)
        thrust = 4.0 * self._fmax * thr
        self._target = ((t00, t01, t02, t10, t11, t12, t20, t21, t22), (wx_t, wy_t, wz_t), thrust)
        return self._mixer.mix(thrust, out_r * self._tau_rp, out_p * self._tau_rp, out_y * self._tau_y)

    @property
    def desired_ned(self) -> tuple[list[float], list[float], list[float]] | None:
        """The shaped desired position (m), velocity (m/s) and acceleration (m/s^2), NED (AC_PosControl's
        _pos_desired/_vel_desired/_accel_desired); None before the first loop in GUIDED."""
        d = self._des
        return None if d is None else (d[0:3], d[3:6], d[6:9])

    @property
    def jerk_xy_m_s3(self) -> float:
        """The horizontal jerk limit in force (m/s^3)."""
        return self._jerk_xy()

    def _jerk_xy(self) -> float:
        return jerk_limit_xy(self._p, self._g)


def autopilot_model(vehicle: QuadrotorParams | None = None, *, seed: int = 0) -> AutopilotModel:
    """The model flying ``vehicle`` (None: the SITL + frame, ``plus_frame_params``) at ArduCopter's 400 Hz loop."""
    params = vehicle or plus_frame_params()
    return AutopilotModel(
        params=params,
        controller=ArduCopterController(params, dt_s=1.0 / LOOP_RATE_HZ),
        rate_hz=LOOP_RATE_HZ,
        controller_rate_hz=LOOP_RATE_HZ,
        param_defaults={"SIM_SP_PROPAGATE": 0},
    )
