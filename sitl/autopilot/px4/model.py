"""The px4 flavour's autopilot-true model: PX4 v1.16 on SIH's default quadrotor (airframe 10040).

What flies an offboard setpoint on the real PX4 SIH, in the same order and with the same parameters:

* ``mc_pos_control`` (src/modules/mc_pos_control/PositionControl/PositionControl.cpp, v1.16): the offboard
  trajectory_setpoint (pos + vel + acc + yaw + yawspeed) held as received, position P (MPC_XY_P, MPC_Z_P) added
  to the velocity feedforward, limited by ``ControlMath::constrainXY`` (MPC_XY_VEL_MAX) and MPC_Z_VEL_MAX_UP/_DN;
  velocity PID in acceleration units (MPC_*_VEL_P/I/D_ACC, the D on the filtered velocity derivative,
  MPC_VELD_LP) plus the acceleration feedforward; ``_accelerationControl`` (tilt from the acceleration with g
  assumed vertical, MPC_TILTMAX_AIR, collective thrust scaled by the hover thrust); thrust limits MPC_THR_MIN /
  MPC_THR_MAX with the MPC_THR_XY_MARG priority and the tracking anti-windup. Runs on each EKF2 output (100 Hz,
  EKF2_PREDICT_US 10 ms).
* ``mc_att_control`` (AttitudeControl.cpp): reduced attitude + yaw weighted by MC_YAW_WEIGHT, P gains MC_ROLL_P,
  MC_PITCH_P, MC_YAW_P, yaw-rate feedforward, MC_*RATE_MAX; ``mc_rate_control`` (RateControl.cpp): rate PID
  (MC_*RATE_P/I/D/K, MC_*_INT_LIM), gyro low-passed at IMU_GYRO_CUTOFF, its derivative at IMU_DGYRO_CUTOFF;
  both at the IMU rate (IMU_INTEG_RATE 250 Hz).
* ``control_allocator`` (ControlAllocationPseudoInverse / SequentialDesaturation, MC_AIRMODE 0): the normalised
  pseudo-inverse of the quad-X effectiveness (10040's CA_ROTOR*: arms at +-1, KM +-0.05): a unit roll torque is
  +-1/sqrt(2) per motor, yaw +-1, thrust 1; yaw gives way first, thrust is never raised to unsaturate.
* SIH (src/modules/simulation/simulator_sih/sih.cpp): thrust linear in the motor command (SIH_T_MAX per rotor),
  first-order motor lag SIH_T_TAU, yaw torque SIH_Q_MAX, isotropic linear drag SIH_KDV, angular damper SIH_KDW:
  ``sih_quadrotor()``.
* EKF2's output: the truth plus a per-axis Gauss-Markov position offset (``Ekf2Estimate``), fitted to the real
  one's LOCAL_POSITION_NED minus SIH's ground truth (HIL_STATE_QUATERNION) during a crane flight.

The gains and limits are read from the autopilot's live parameters (``bind_params``): a PARAM_SET of MPC_XY_P
takes effect at the next position step, as on the real PX4. The paper's geometric controller (fidelity "ideal")
is not used here.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.autopilot.param_table import PX4_PARAMS
from sitl.autopilot.px4.estimate import ESTIMATE_RATE_HZ, Ekf2Estimate
from sitl.autopilot.px4.frame import sih_quadrotor
from sitl.vehicle.attitude_target import AttitudeTarget, as_list, desired_rotation
from sitl.vehicle.dynamics import GRAVITY_M_S2, MOTOR_DIR_X, MOTOR_DIR_Y, MOTOR_SPIN, QuadrotorParams, quat_from_rot9
from sitl.vehicle.simulator import AutopilotModel

#: IMU / rate-controller rate (IMU_INTEG_RATE) and the EKF2 output rate (EKF2_PREDICT_US = 10 ms)
RATE_LOOP_HZ = ESTIMATE_RATE_HZ  # PX4 on SIH: rate loop and estimate at 250 Hz
POSITION_LOOP_HZ = 100.0
_DEG = math.pi / 180.0
_SQRT_HALF = math.sqrt(0.5)
_INV_400_DEG = 1.0 / (400.0 * _DEG)


def _constrain_xy(v0n: float, v0e: float, v1n: float, v1e: float, vmax: float) -> tuple[float, float]:
    """ControlMath::constrainXY: v0 + v1 limited to ``vmax``, keeping v0 (the position loop's share) first."""
    sn, se = v0n + v1n, v0e + v1e
    if sn * sn + se * se <= vmax * vmax:
        return sn, se
    n0 = math.hypot(v0n, v0e)
    if n0 >= vmax:
        return (v0n / n0 * vmax, v0e / n0 * vmax) if n0 > 0.0 else (0.0, 0.0)
    # |v0 + s v1| = vmax, s in [0, 1]
    a = v1n * v1n + v1e * v1e
    b = 2.0 * (v0n * v1n + v0e * v1e)
    c = n0 * n0 - vmax * vmax
    s = (-b + math.sqrt(max(0.0, b * b - 4.0 * a * c))) / (2.0 * a) if a > 0.0 else 0.0
    return v0n + s * v1n, v0e + s * v1e


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


class Px4Controller:
    """mc_pos_control -> mc_att_control -> mc_rate_control -> control_allocator of PX4 v1.16, for any quad-X
    ``vehicle`` (motor commands are thrusts, u * max_thrust_per_rotor_n, as SIH makes them). Call ``update`` at
    ``RATE_LOOP_HZ``; the position loop runs every ``1 / POSITION_LOOP_HZ`` s of it."""

    def __init__(self, vehicle: QuadrotorParams, dt_s: float = 1.0 / RATE_LOOP_HZ):
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self._fmax = float(vehicle.max_thrust_per_rotor_n)
        # hover thrust (normalised): what PX4's hover thrust estimator (MPC_USE_HTE 1) converges to
        self._hover_true = vehicle.weight_n / (4.0 * self._fmax)
        # normalised allocation (ControlAllocationPseudoInverse, normalised): roll/pitch -+1/sqrt(2), yaw +-1
        self._mix = tuple(
            (-math.copysign(_SQRT_HALF, MOTOR_DIR_Y[i]), math.copysign(_SQRT_HALF, MOTOR_DIR_X[i]), MOTOR_SPIN[i])
            for i in range(4)
        )
        self._params: dict[str, float] = {k: float(v[0]) for k, v in PX4_PARAMS.items()}
        self._gyro_alpha = self._gyro_beta = 1.0
        self.reset()

    # ------------------------------------------------------------------------------------------ protocol
    def bind_params(self, params: dict[str, float]) -> None:
        """The autopilot's live parameter table (name -> value): gains and limits are read from it."""
        self._params = params

    def reset(self) -> None:
        self._vel_int = [0.0, 0.0, 0.0]
        self._rate_int = [0.0, 0.0, 0.0]
        self._vel_prev: list[float] | None = None
        self._vel_dot = [0.0, 0.0, 0.0]
        self._rate_f: list[float] | None = None
        self._acc_f = [0.0, 0.0, 0.0]
        self._pos_due_s = 0.0
        self._yaw_hold: float | None = None
        self._q_sp = (1.0, 0.0, 0.0, 0.0)
        self._yawspeed_sp = 0.0
        self._thrust_norm = 0.0
        self._rate_sp = (0.0, 0.0, 0.0)
        self._att_gains: tuple | None = None
        self._passive: AttitudeTarget | None = AttitudeTarget()

    def reset_integrator(self) -> None:
        """Landed: PX4 keeps the velocity and rate integrators at zero (no wind-up against the ground)."""
        self._vel_int = [0.0, 0.0, 0.0]
        self._rate_int = [0.0, 0.0, 0.0]

    @property
    def attitude_target(self) -> AttitudeTarget:
        """The attitude setpoint (vehicle_attitude_setpoint), body-rate setpoint and collective thrust."""
        if self._passive is not None:
            return self._passive
        return AttitudeTarget(
            quat_wxyz=np.array(self._q_sp),
            body_rate_frd_rad_s=np.array(self._rate_sp),
            thrust_n=self._thrust_norm * 4.0 * self._fmax,
            thrust_normalized=self._thrust_norm,
        )

    def set_passive_target(self, yaw_rad: float, thrust_n: float) -> None:
        self._passive = AttitudeTarget(
            quat_wxyz=np.array([math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)]),
            thrust_n=thrust_n,
            thrust_normalized=thrust_n / (4.0 * self._fmax),
        )

    # ------------------------------------------------------------------------------------------ loops
    def update(self, s: list[float], sp) -> list[float]:
        """Four rotor thrusts (N) for setpoint ``sp`` seen from the estimated state ``s``."""
        self._pos_due_s -= self.dt_s
        if self._pos_due_s <= 1e-9:
            dt_pos = 1.0 / POSITION_LOOP_HZ
            self._pos_due_s += dt_pos
            self._position_step(s, sp, dt_pos)
        torque = self._attitude_rate_step(s)
        return self._allocate(torque)

    def _position_step(self, s: list[float], sp, dt: float) -> None:
        """PositionControl::update (+ MulticopterPositionControl's state filtering) and bodyzToAttitude."""
        p = self._params
        g = GRAVITY_M_S2
        vel = s[3:6]
        # velocity derivative: finite difference of the velocity, low-passed at MPC_VELD_LP
        if self._vel_prev is not None:
            fc = p.get("MPC_VELD_LP", 5.0)
            a = 1.0 - math.exp(-2.0 * math.pi * fc * dt) if fc > 0.0 else 1.0
            vd = self._vel_dot
            for i in range(3):
                vd[i] += a * ((vel[i] - self._vel_prev[i]) / dt - vd[i])
        self._vel_prev = list(vel)
        # setpoint, NaN / None fields ignored as trajectory_setpoint's NaNs
        pos_sp = as_list(sp.pos_ned_m)
        vel_ff = as_list(sp.vel_ned_m_s) or [0.0, 0.0, 0.0]
        vel_ff = [0.0 if v != v else v for v in vel_ff]
        acc_ff = as_list(sp.acc_ned_m_s2) or [0.0, 0.0, 0.0]
        acc_ff = [0.0 if v != v else v for v in acc_ff]
        kp = (p["MPC_XY_P"], p["MPC_XY_P"], p["MPC_Z_P"])
        vp = [0.0, 0.0, 0.0]
        if pos_sp is not None:
            for i in range(3):
                if pos_sp[i] == pos_sp[i]:
                    vp[i] = (pos_sp[i] - s[i]) * kp[i]
        # _positionControl: horizontal limit keeping the position share first, vertical limits
        vn, ve = _constrain_xy(vp[0], vp[1], vel_ff[0], vel_ff[1], p["MPC_XY_VEL_MAX"])
        vz = min(max(vp[2] + vel_ff[2], -p["MPC_Z_VEL_MAX_UP"]), p["MPC_Z_VEL_MAX_DN"])
        vel_sp = (vn, ve, vz)
        # _velocityControl
        hover = self._hover_true if p.get("MPC_USE_HTE", 1.0) else p["MPC_THR_HOVER"]
        kv = (p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"])
        ki = (p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"])
        kd = (p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"])
        vi = self._vel_int
        vi[2] = min(max(vi[2], -g), g)
        err = [vel_sp[i] - vel[i] for i in range(3)]
        acc = [acc_ff[i] + err[i] * kv[i] + vi[i] - self._vel_dot[i] * kd[i] for i in range(3)]
        # _accelerationControl: tilt from the horizontal acceleration with g vertical, MPC_TILTMAX_AIR
        bx, by, bz = -acc[0], -acc[1], g
        n = math.sqrt(bx * bx + by * by + bz * bz)
        bx, by, bz = bx / n, by / n, bz / n
        tilt_max = p["MPC_TILTMAX_AIR"] * _DEG
        if bz < math.cos(tilt_max):  # ControlMath::limitTilt
            h = math.hypot(bx, by)
            bx, by, bz = bx / h * math.sin(tilt_max), by / h * math.sin(tilt_max), math.cos(tilt_max)
        thr_min, thr_max = p["MPC_THR_MIN"], p["MPC_THR_MAX"]
        collective = (acc[2] * (hover / g) - hover) / bz
        collective = min(collective, -thr_min)
        thr = [bx * collective, by * collective, bz * collective]  # NED, z negative (up)
        # vertical anti-windup
        if (thr[2] >= -thr_min and err[2] >= 0.0) or (thr[2] <= -thr_max and err[2] <= 0.0):
            err[2] = 0.0
        # vertical priority with a horizontal margin (MPC_THR_XY_MARG), then the horizontal remainder
        thr_xy = math.hypot(thr[0], thr[1])
        alloc_xy = min(thr_xy, p["MPC_THR_XY_MARG"])
        thr[2] = max(thr[2], -math.sqrt(max(0.0, thr_max * thr_max - alloc_xy * alloc_xy)))
        xy_max = math.sqrt(max(0.0, thr_max * thr_max - thr[2] * thr[2]))
        if thr_xy > xy_max:
            thr[0], thr[1] = thr[0] / thr_xy * xy_max, thr[1] / thr_xy * xy_max
        # tracking anti-windup horizontally (Rundqwist): the unproduced acceleration drains the integrator
        acc_prod_n, acc_prod_e = thr[0] * (g / hover), thr[1] * (g / hover)
        if acc[0] * acc[0] + acc[1] * acc[1] > acc_prod_n * acc_prod_n + acc_prod_e * acc_prod_e:
            arw = 2.0 / kv[0] if kv[0] > 0.0 else 0.0
            err[0] -= arw * (acc[0] - acc_prod_n)
            err[1] -= arw * (acc[1] - acc_prod_e)
        for i in range(3):
            vi[i] += err[i] * ki[i] * dt
        # yaw: as received, else held (integrating the yaw rate)
        yaw_rate = (
            sp.yaw_rate_rad_s if sp.yaw_rate_rad_s is not None and sp.yaw_rate_rad_s == sp.yaw_rate_rad_s else 0.0
        )
        if sp.yaw_rad is not None and sp.yaw_rad == sp.yaw_rad:
            yaw_sp = float(sp.yaw_rad)
            self._yaw_hold = None
        else:
            if self._yaw_hold is None:
                qw, qx, qy, qz = s[6:10]
                self._yaw_hold = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
            self._yaw_hold += yaw_rate * dt
            yaw_sp = self._yaw_hold
        # ControlMath::bodyzToAttitude(-thr, yaw): the thrust is the force direction (up)
        r = desired_rotation(thr[0], thr[1], thr[2], yaw_sp)
        self._q_sp = quat_from_rot9(r)
        self._yawspeed_sp = yaw_rate
        self._thrust_norm = math.sqrt(thr[0] * thr[0] + thr[1] * thr[1] + thr[2] * thr[2])
        self._att_gains = self._attitude_gains(p)

    @staticmethod
    def _attitude_gains(p: dict[str, float]) -> tuple:
        """mc_att_control / mc_rate_control gains, snapshot at each position step (a PARAM_SET applies within
        10 ms; the 250 Hz loops then need no dictionary look-ups)."""
        yw = min(max(p["MC_YAW_WEIGHT"], 0.0), 1.0)
        rate_pid = tuple(
            (p[pre + "K"], p[pre + "P"], p[pre + "I"], p[pre + "D"], p[pre + "FF"], p[lim])
            for pre, lim in (
                ("MC_ROLLRATE_", "MC_RR_INT_LIM"),
                ("MC_PITCHRATE_", "MC_PR_INT_LIM"),
                ("MC_YAWRATE_", "MC_YR_INT_LIM"),
            )
        )
        return (
            yw,
            p["MC_ROLL_P"],
            p["MC_PITCH_P"],
            p["MC_YAW_P"] / yw if yw > 1e-4 else p["MC_YAW_P"],
            (p["MC_ROLLRATE_MAX"] * _DEG, p["MC_PITCHRATE_MAX"] * _DEG, p["MC_YAWRATE_MAX"] * _DEG),
            rate_pid,
            p.get("IMU_GYRO_CUTOFF", 40.0),
            p.get("IMU_DGYRO_CUTOFF", 20.0),
        )

    def _attitude_rate_step(self, s: list[float]) -> tuple[float, float, float]:
        """AttitudeControl::update then RateControl::update; returns the normalised torque setpoint."""
        assert self._att_gains is not None  # the position step, due at the first update after reset, sets them
        yw, roll_p, pitch_p, yaw_p, rmax, rate_pid, fc_g, fc_d = self._att_gains
        dt = self.dt_s
        q = (s[6], s[7], s[8], s[9])
        qd = self._q_sp
        qw, qx, qy, qz = q
        # reduced attitude: the shortest rotation taking the current body z to the desired one
        ez = (2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))
        dw, dx, dy, dz = qd
        ezd = (2.0 * (dx * dz + dw * dy), 2.0 * (dy * dz - dw * dx), 1.0 - 2.0 * (dx * dx + dy * dy))
        cr = (ez[1] * ezd[2] - ez[2] * ezd[1], ez[2] * ezd[0] - ez[0] * ezd[2], ez[0] * ezd[1] - ez[1] * ezd[0])
        dot = ez[0] * ezd[0] + ez[1] * ezd[1] + ez[2] * ezd[2]
        qr = (1.0 + dot, cr[0], cr[1], cr[2])
        nr = math.sqrt(sum(v * v for v in qr))
        if nr < 1e-6:
            qd_red = qd
        else:
            qd_red = _qmul((qr[0] / nr, qr[1] / nr, qr[2] / nr, qr[3] / nr), q)
        # mix the yaw in with MC_YAW_WEIGHT
        inv_red = (qd_red[0], -qd_red[1], -qd_red[2], -qd_red[3])
        qm = _qmul(inv_red, qd)
        if qm[0] < 0.0:
            qm = (-qm[0], -qm[1], -qm[2], -qm[3])
        mw, mz = min(max(qm[0], -1.0), 1.0), min(max(qm[3], -1.0), 1.0)
        qd = _qmul(qd_red, (math.cos(yw * math.acos(mw)), 0.0, 0.0, math.sin(yw * math.asin(mz))))
        qe = _qmul((qw, -qx, -qy, -qz), qd)
        sgn = 2.0 if qe[0] >= 0.0 else -2.0
        ex, ey, ez_ = sgn * qe[1], sgn * qe[2], sgn * qe[3]
        # the yaw-rate feedforward, in body axes: q^-1 dcm_z
        wff = self._yawspeed_sp
        zb = (2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))
        rate_sp = (
            min(max(ex * roll_p + zb[0] * wff, -rmax[0]), rmax[0]),
            min(max(ey * pitch_p + zb[1] * wff, -rmax[1]), rmax[1]),
            min(max(ez_ * yaw_p + zb[2] * wff, -rmax[2]), rmax[2]),
        )
        self._rate_sp = rate_sp
        # gyro low-pass (IMU_GYRO_CUTOFF) and its derivative low-passed (IMU_DGYRO_CUTOFF), first order
        rate = s[10:13]
        if self._rate_f is None:
            self._rate_f = list(rate)
            prev = list(rate)
            self._gyro_alpha = 1.0 - math.exp(-2.0 * math.pi * fc_g * dt) if fc_g > 0 else 1.0
            self._gyro_beta = 1.0 - math.exp(-2.0 * math.pi * fc_d * dt) if fc_d > 0 else 1.0
        else:
            prev = list(self._rate_f)
        rf, af = self._rate_f, self._acc_f
        for i in range(3):
            rf[i] += self._gyro_alpha * (rate[i] - rf[i])
            af[i] += self._gyro_beta * ((rf[i] - prev[i]) / dt - af[i])
        torque = [0.0, 0.0, 0.0]
        ri = self._rate_int
        for i in range(3):
            k, kp, ki, kd, kff, lim = rate_pid[i]
            e = rate_sp[i] - rf[i]
            torque[i] = k * (kp * e + ri[i] - kd * af[i] + kff * rate_sp[i])
            f = e * _INV_400_DEG
            f = 1.0 - f * f
            if f > 0.0:  # the integrator slows down for large errors (RateControl::updateIntegral)
                ri[i] = min(max(ri[i] + f * ki * e * dt, -lim), lim)
        return torque[0], torque[1], torque[2]

    def _allocate(self, torque: tuple[float, float, float]) -> list[float]:
        """Sequential desaturation with MC_AIRMODE 0: roll/pitch first (thrust may only be lowered), yaw last."""
        t = self._thrust_norm
        mix = self._mix
        rp = [mix[i][0] * torque[0] + mix[i][1] * torque[1] for i in range(4)]
        hi = max(rp) + t
        if hi > 1.0:  # lower the thrust, never below the roll/pitch need
            t = max(t - (hi - 1.0), 0.0)
        lo, hi = min(rp) + t, max(rp) + t
        if lo < 0.0 or hi > 1.0:  # reduce roll/pitch
            span = max(rp) - min(rp)
            k = min(1.0, 1.0 / span) if span > 0.0 else 1.0
            rp = [v * k for v in rp]
            t = min(max(t, -min(rp)), 1.0 - max(rp))
        u = [t + rp[i] for i in range(4)]
        yz = torque[2]
        ky = 1.0
        for i in range(4):  # yaw gives way
            d = mix[i][2] * yz
            if d > 0.0 and u[i] + d > 1.0:
                ky = min(ky, max(0.0, (1.0 - u[i]) / d))
            elif d < 0.0 and u[i] + d < 0.0:
                ky = min(ky, max(0.0, u[i] / -d))
        fmax = self._fmax
        self._passive = None
        return [min(max(u[i] + ky * mix[i][2] * yz, 0.0), 1.0) * fmax for i in range(4)]


def autopilot_model(vehicle: QuadrotorParams | None = None, *, seed: int = 0) -> AutopilotModel:
    """PX4 v1.16's offboard path flying ``vehicle`` (None: SIH's default quadrotor, ``sih_quadrotor``)."""
    params = vehicle or sih_quadrotor()
    return AutopilotModel(
        params=params,
        controller=Px4Controller(params, dt_s=1.0 / RATE_LOOP_HZ),
        estimator=Ekf2Estimate(seed=seed),
        rate_hz=500.0,
        controller_rate_hz=RATE_LOOP_HZ,
        param_defaults={"SIM_SP_PROPAGATE": 0},
    )
