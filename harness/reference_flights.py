"""Reference flights for the simulator's tests and benches: a figure eight at a given peak speed and the vehicle's
state on a reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sitl.vehicle.controller import ControllerGains, GeometricController
from sitl.vehicle.dynamics import (
    QuadrotorParams,
    VehicleState,
)
from sitl.vehicle.simulator import Setpoint


def figure_eight_reference(
    t_s: float,
    *,
    amplitude_m: float = 6.0,
    peak_speed_m_s: float = 3.5,
    altitude_m: float = 10.0,
    yaw_amplitude_rad: float = 0.5,
    center_ned_m=(0.0, 0.0),
) -> Setpoint:
    """Lemniscate-of-Gerono figure-eight with analytic derivatives (for tests and the bench).

    n = A sin(w t), e = (A/2) sin(2 w t), d = -altitude; peak speed |v(0)| = A w sqrt(2).
    Yaw is a slow sinusoid psi = yaw_amp sin(w t) (not tangent to the path).
    """
    a = amplitude_m
    w = peak_speed_m_s / (a * math.sqrt(2.0))
    st, ct = math.sin(w * t_s), math.cos(w * t_s)
    s2, c2 = math.sin(2 * w * t_s), math.cos(2 * w * t_s)
    b = 0.5 * a
    return Setpoint(
        pos_ned_m=np.array([center_ned_m[0] + a * st, center_ned_m[1] + b * s2, -altitude_m]),
        vel_ned_m_s=np.array([a * w * ct, 2 * b * w * c2, 0.0]),
        acc_ned_m_s2=np.array([-a * w * w * st, -4 * b * w * w * s2, 0.0]),
        jerk_ned_m_s3=np.array([-a * w**3 * ct, -8 * b * w**3 * c2, 0.0]),
        snap_ned_m_s4=np.array([a * w**4 * st, 16 * b * w**4 * s2, 0.0]),
        yaw_rad=yaw_amplitude_rad * st,
        yaw_rate_rad_s=yaw_amplitude_rad * w * ct,
        yaw_acc_rad_s2=-yaw_amplitude_rad * w * w * st,
    )


def figure_eight_period_s(amplitude_m: float = 6.0, peak_speed_m_s: float = 3.5) -> float:
    return 2.0 * math.pi * amplitude_m * math.sqrt(2.0) / peak_speed_m_s


def state_on_reference(
    params: QuadrotorParams, setpoint: Setpoint, gains: ControllerGains | None = None, t_s: float = 0.0
) -> VehicleState:
    """A state sitting exactly on a (full) reference: position, velocity, the controller's R_d,
    feedforward body rate and the matching rotor thrusts -- to start tracking tests without a
    take-off transient."""
    ctrl = GeometricController(params, dataclasses.replace(gains or ControllerGains(), motor_lag_compensation=False))
    st = VehicleState(
        t_s=t_s,
        pos_ned_m=np.array(setpoint.pos_ned_m, float),
        vel_ned_m_s=np.array(setpoint.vel_ned_m_s if setpoint.vel_ned_m_s is not None else np.zeros(3), float),
    )
    f = [params.weight_n / 4.0] * 4
    for _ in range(4):
        s = st.to_list()
        s[13:17] = f
        f = ctrl.update(s, setpoint)
        at = ctrl.attitude_target
        st.quat_wxyz = at.quat_wxyz
        st.omega_frd_rad_s = at.body_rate_frd_rad_s
        ctrl.reset()
    st.motor_thrust_n = np.array(f)
    return st
