"""Quadrotor rigid-body model (Tang et al. 2022, eqs. 3-4) with rotor lag, drag and ground contact.

Frames (team decision): world = local NED (x north, y east, z down, origin = home on the ground),
body = FRD (x forward, y right, z down). ``quat_wxyz`` rotates body FRD -> world NED.
Gravity is +g along world z; the ground is the plane z_ned = 0.

Equations (NED form of the paper's eqs. 3-4, thrust acts along -z_frd):

    m dv/dt  = m g e3 - T R e3 + F_drag            (eq. 3, plus linear drag)
    J dw/dt  = tau - w x J w - k_w w               (eq. 4, plus an optional angular damper, PX4 SIH's KDW)
    dq/dt    = 0.5 q (x) (0, w)
    df_i/dt  = (f_cmd_i - f_i) / tau_motor         (first-order rotor lag)

with T = sum f_i, tau = M f (X mixer: roll/pitch from the lever arms, yaw = k_m f_i times the
rotor spin sign) and F_drag = -R D R^T (v - v_wind) (diagonal body-frame linear drag D).

The derivative and RK4 step use plain Python floats: at 500 Hz, numpy call overhead on (3,)
arrays would dominate. The state is a flat list of 17 floats (``STATE_LEN``):
    [pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, f1, f2, f3, f4].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

GRAVITY_M_S2 = 9.80665
STATE_LEN = 17

# Motor order (PX4 quad-X numbering): 1 front-right, 2 rear-left, 3 front-left, 4 rear-right.
# Unit arm directions in FRD (x forward, y right) and spin sign: +1 = counter-clockwise seen
# from above (reaction torque on the body is +yaw, i.e. clockwise seen from above, NED/FRD +z).
_S2 = math.sqrt(0.5)
MOTOR_DIR_X = (_S2, -_S2, _S2, -_S2)
MOTOR_DIR_Y = (_S2, -_S2, -_S2, _S2)
MOTOR_SPIN = (1.0, 1.0, -1.0, -1.0)


@dataclass
class QuadrotorParams:
    """Vehicle constants. Defaults: a 2.5 kg X500-class inspection quad (see docs/sitl_vehicle.md)."""

    mass_kg: float = 2.5
    inertia_kg_m2: tuple[float, float, float] = (0.030, 0.030, 0.055)  # diag(Jxx, Jyy, Jzz), FRD
    arm_length_m: float = 0.25  # centre to rotor axis; X frame, arms at +-45 deg
    max_thrust_per_rotor_n: float = 15.0  # thrust/weight = 4*15/(2.5*9.81) = 2.45
    yaw_torque_coeff_m: float = 0.016  # k_m: rotor reaction torque [N m] = k_m * thrust [N]
    motor_time_constant_s: float = 0.03  # first-order lag thrust command -> thrust
    drag_coeff_frd_n_per_m_s: tuple[float, float, float] = (0.25, 0.25, 0.30)  # body-frame linear drag
    max_tilt_rad: float = math.radians(35.0)  # controller tilt limit
    idle_thrust_fraction: float = 0.05  # armed + no setpoint: each rotor at this fraction of max
    angular_drag_n_m_s_per_rad: float = 0.0  # body-rate damper M = -k w (PX4 SIH_KDW; 0: none)
    gravity_m_s2: float = GRAVITY_M_S2

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def max_total_thrust_n(self) -> float:
        return 4.0 * self.max_thrust_per_rotor_n

    def mixer_matrix(self) -> np.ndarray:
        """4x4 matrix M with [T, tau_x, tau_y, tau_z]_frd = M @ f (motor thrusts, N)."""
        d = self.arm_length_m
        km = self.yaw_torque_coeff_m
        m = np.empty((4, 4))
        for i in range(4):
            x, y = d * MOTOR_DIR_X[i], d * MOTOR_DIR_Y[i]
            # thrust (0, 0, -f) at (x, y, 0): r x F = (-y f, x f, 0)
            m[:, i] = (1.0, -y, x, MOTOR_SPIN[i] * km)
        return m


@dataclass
class VehicleState:
    """Full vehicle state; world NED, body FRD, quat_wxyz rotates FRD -> NED."""

    t_s: float = 0.0
    pos_ned_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel_ned_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quat_wxyz: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    omega_frd_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    motor_thrust_n: np.ndarray = field(default_factory=lambda: np.zeros(4))

    def to_list(self) -> list[float]:
        """Flat 17-float state used by `derivative` / `rk4_step`."""
        return [
            *map(float, self.pos_ned_m),
            *map(float, self.vel_ned_m_s),
            *map(float, self.quat_wxyz),
            *map(float, self.omega_frd_rad_s),
            *map(float, self.motor_thrust_n),
        ]

    @classmethod
    def from_list(cls, t_s: float, s: list[float]) -> VehicleState:
        return cls(
            t_s=t_s,
            pos_ned_m=np.array(s[0:3]),
            vel_ned_m_s=np.array(s[3:6]),
            quat_wxyz=np.array(s[6:10]),
            omega_frd_rad_s=np.array(s[10:13]),
            motor_thrust_n=np.array(s[13:17]),
        )

    def rotation_frd_to_ned(self) -> np.ndarray:
        return quat_to_rot(self.quat_wxyz)

    @property
    def yaw_ned_rad(self) -> float:
        return yaw_from_quat(self.quat_wxyz)


def quat_to_rot(q_wxyz) -> np.ndarray:
    """Rotation matrix (FRD -> NED) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_to_quat(r) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    qa = np.array(quat_from_rot9(tuple(float(r[i][j]) for i in range(3) for j in range(3))))
    return qa / np.linalg.norm(qa)


def quat_from_rot9(r: tuple) -> tuple[float, float, float, float]:
    """`rot_to_quat` in plain floats for a row-major 9-tuple (hot loops): (w, x, y, z), w >= 0."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def yaw_from_quat(q_wxyz) -> float:
    """ZYX-Euler yaw (NED: 0 = north, positive clockwise seen from above) of a FRD->NED quaternion."""
    w, x, y, z = (float(v) for v in q_wxyz)
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def euler_from_quat(q_wxyz) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, ZYX) of the FRD->NED rotation."""
    w, x, y, z = (float(c) for c in q_wxyz)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch, math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_euler(yaw_rad: float, pitch_rad: float, roll_rad: float = 0.0) -> list[float]:
    """Quaternion (w, x, y, z) of the ZYX (yaw, pitch, roll) rotation, frame -> NED."""
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def quat_from_yaw(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)])


class DynamicsConstants:
    """Per-vehicle constants unpacked to floats once (the hot loop must not touch dataclasses)."""

    __slots__ = (
        "inv_mass",
        "g",
        "jx",
        "jy",
        "jz",
        "inv_jx",
        "inv_jy",
        "inv_jz",
        "dx",
        "dy",
        "dz",
        "inv_tau_m",
        "mix",
        "mix1",
        "mix2",
        "mix3",
        "f_max",
        "mass",
        "weight",
        "kdw",
    )

    def __init__(self, p: QuadrotorParams):
        self.mass = float(p.mass_kg)
        self.inv_mass = 1.0 / self.mass
        self.g = float(p.gravity_m_s2)
        self.weight = self.mass * self.g
        self.jx, self.jy, self.jz = (float(v) for v in p.inertia_kg_m2)
        self.inv_jx, self.inv_jy, self.inv_jz = 1.0 / self.jx, 1.0 / self.jy, 1.0 / self.jz
        self.dx, self.dy, self.dz = (float(v) for v in p.drag_coeff_frd_n_per_m_s)
        self.inv_tau_m = 1.0 / float(p.motor_time_constant_s)
        self.mix = tuple(tuple(float(v) for v in row) for row in p.mixer_matrix())
        self.mix1, self.mix2, self.mix3 = self.mix[1], self.mix[2], self.mix[3]
        self.f_max = float(p.max_thrust_per_rotor_n)
        self.kdw = float(p.angular_drag_n_m_s_per_rad)


def derivative(
    s: list[float], f_cmd: list[float], wind_ned: tuple[float, float, float], c: DynamicsConstants
) -> list[float]:
    """Time derivative of the 17-float state (paper eqs. 3-4 in NED/FRD, plus drag and rotor lag).

    `f_cmd` (4 rotor thrust commands, N) and `wind_ned` (m/s) are held constant over the step
    (zero-order hold), which is what the flight controller and the wind model produce.
    """
    return _derivative_at(s, s, 0.0, f_cmd, wind_ned, c)


def _derivative_at(s: list[float], k: list[float], h: float, f_cmd, wind_ned, c: DynamicsConstants) -> list[float]:
    """`derivative` evaluated at the RK4 stage state s + h k (without building that list)."""
    vn = s[3] + h * k[3]
    ve = s[4] + h * k[4]
    vd = s[5] + h * k[5]
    qw = s[6] + h * k[6]
    qx = s[7] + h * k[7]
    qy = s[8] + h * k[8]
    qz = s[9] + h * k[9]
    wx = s[10] + h * k[10]
    wy = s[11] + h * k[11]
    wz = s[12] + h * k[12]
    f1 = s[13] + h * k[13]
    f2 = s[14] + h * k[14]
    f3 = s[15] + h * k[15]
    f4 = s[16] + h * k[16]
    # rotation FRD -> NED
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wxq, wyq, wzq = qw * qx, qw * qy, qw * qz
    r00 = 1.0 - 2.0 * (yy + zz)
    r01 = 2.0 * (xy - wzq)
    r02 = 2.0 * (xz + wyq)
    r10 = 2.0 * (xy + wzq)
    r11 = 1.0 - 2.0 * (xx + zz)
    r12 = 2.0 * (yz - wxq)
    r20 = 2.0 * (xz - wyq)
    r21 = 2.0 * (yz + wxq)
    r22 = 1.0 - 2.0 * (xx + yy)
    # drag on the airspeed, body frame: F_b = -D R^T (v - w)
    an, ae, ad = vn - wind_ned[0], ve - wind_ned[1], vd - wind_ned[2]
    fbx = -c.dx * (r00 * an + r10 * ae + r20 * ad)
    fby = -c.dy * (r01 * an + r11 * ae + r21 * ad)
    fbz = -c.dz * (r02 * an + r12 * ae + r22 * ad) - (f1 + f2 + f3 + f4)  # + thrust along -z_frd
    im = c.inv_mass
    # torques from the mixer
    m1, m2, m3 = c.mix1, c.mix2, c.mix3
    tx = m1[0] * f1 + m1[1] * f2 + m1[2] * f3 + m1[3] * f4
    ty = m2[0] * f1 + m2[1] * f2 + m2[2] * f3 + m2[3] * f4
    tz = m3[0] * f1 + m3[1] * f2 + m3[2] * f3 + m3[3] * f4
    kdw = c.kdw
    if kdw:
        tx -= kdw * wx
        ty -= kdw * wy
        tz -= kdw * wz
    jx, jy, jz = c.jx, c.jy, c.jz
    kt = c.inv_tau_m
    return [
        vn,
        ve,
        vd,
        (r00 * fbx + r01 * fby + r02 * fbz) * im,
        (r10 * fbx + r11 * fby + r12 * fbz) * im,
        (r20 * fbx + r21 * fby + r22 * fbz) * im + c.g,
        # dq = 0.5 q (x) (0, w)
        -0.5 * (qx * wx + qy * wy + qz * wz),
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy + qz * wx - qx * wz),
        0.5 * (qw * wz + qx * wy - qy * wx),
        # eq. 4: J dw = tau - w x (J w)
        (tx - (jz - jy) * wy * wz) * c.inv_jx,
        (ty - (jx - jz) * wz * wx) * c.inv_jy,
        (tz - (jy - jx) * wx * wy) * c.inv_jz,
        (f_cmd[0] - f1) * kt,
        (f_cmd[1] - f2) * kt,
        (f_cmd[2] - f3) * kt,
        (f_cmd[3] - f4) * kt,
    ]


def rk4_step(
    s: list[float], f_cmd: list[float], wind_ned: tuple[float, float, float], dt_s: float, c: DynamicsConstants
) -> list[float]:
    """One classical fixed-step RK4 step with zero-order-hold inputs; quaternion renormalised."""
    h2 = 0.5 * dt_s
    k1 = _derivative_at(s, s, 0.0, f_cmd, wind_ned, c)
    k2 = _derivative_at(s, k1, h2, f_cmd, wind_ned, c)
    k3 = _derivative_at(s, k2, h2, f_cmd, wind_ned, c)
    k4 = _derivative_at(s, k3, dt_s, f_cmd, wind_ned, c)
    h6 = dt_s / 6.0
    out = [a + h6 * (b1 + b4 + 2.0 * (b2 + b3)) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
    qw, qx, qy, qz = out[6], out[7], out[8], out[9]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    out[6], out[7], out[8], out[9] = qw * n, qx * n, qy * n, qz * n
    return out


def apply_ground_contact(s: list[float], c: DynamicsConstants) -> bool:
    """Ground plane z_ned = 0, in place. Returns True if the vehicle is in contact (resting).

    Inelastic contact, no bounce: at or below the ground, the vehicle is put back on it and its
    downward velocity removed. If the rotors' upward thrust cannot lift the weight it rests:
    velocity and rates zeroed, attitude levelled keeping yaw (a quad on its legs on flat ground).
    If thrust exceeds the weight it is free to climb (take-off).
    """
    if s[2] < 0.0:
        return False
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    lift_n = (s[13] + s[14] + s[15] + s[16]) * r22
    s[2] = 0.0
    if lift_n > c.weight:
        if s[5] > 0.0:
            s[5] = 0.0
        return False
    s[3] = s[4] = s[5] = 0.0
    s[10] = s[11] = s[12] = 0.0
    # level, keeping yaw
    yaw = yaw_from_quat((qw, qx, qy, qz))
    s[6], s[7], s[8], s[9] = math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)
    return True
