"""SIH's default quadrotor (airframe 10040, src/modules/simulation/simulator_sih) as the built-in vehicle's quadrotor
parameters."""

from __future__ import annotations

import math

from sitl.vehicle.dynamics import QuadrotorParams


def sih_quadrotor() -> QuadrotorParams:
    """SIH's default quadrotor (sih_params.yaml defaults, read back from the real binary's PARAM list):
    SIH_MASS 1 kg, SIH_IXX/IYY/IZZ 0.025/0.025/0.03 kg m^2, SIH_T_MAX 5 N per rotor, SIH_Q_MAX 0.1 N m
    (k_m = Q_MAX / T_MAX = 0.02 m), SIH_L_ROLL = SIH_L_PITCH = 0.2 m (the lever of each rotor about each axis:
    an X arm of 0.2 sqrt(2) m), SIH_T_TAU 0.05 s, SIH_KDV 1 N s/m (world frame, isotropic, so any body
    diagonal (1, 1, 1) is the same), SIH_KDW 0.025 N m s/rad; tilt limit MPC_TILTMAX_AIR 45 deg."""
    return QuadrotorParams(
        mass_kg=1.0,
        inertia_kg_m2=(0.025, 0.025, 0.03),
        arm_length_m=0.2 / math.sqrt(0.5),
        max_thrust_per_rotor_n=5.0,
        yaw_torque_coeff_m=0.1 / 5.0,
        motor_time_constant_s=0.05,
        drag_coeff_frd_n_per_m_s=(1.0, 1.0, 1.0),
        max_tilt_rad=math.radians(45.0),
        idle_thrust_fraction=0.05,
        angular_drag_n_m_s_per_rad=0.025,
    )
