"""The ArduPilot SITL's + frame (libraries/SITL/SIM_Frame.cpp, struct Model defaults) as the built-in vehicle's
quadrotor parameters: 3.0 kg, 0.35 m diagonal, hover at 0.39 throttle, inertia "50 % of the mass on a ring",
momentum + bluff-body drag as an equivalent linear drag at ISA air density."""

from __future__ import annotations

import math

from sitl.vehicle.dynamics import GRAVITY_M_S2, QuadrotorParams

# -- the SITL + frame (libraries/SITL/SIM_Frame.cpp, struct Model defaults) ---------------------------------------
PLUS_MASS_KG = 3.0


PLUS_DIAGONAL_M = 0.35  # motor to opposite motor


PLUS_HOVER_THROTTLE = 0.39  # hoverThrOut: thrust share of each motor at hover (MOT_THST_HOVER)


PLUS_DISC_AREA_M2 = 0.385


PLUS_MDRAG_COEF = 0.2


PLUS_REF_SPEED_M_S = 15.08  # refSpd at refAngle 45 deg: the drag reference


PLUS_REF_ALT_M = 593.0


def _air_density(alt_m: float) -> float:
    """ISA density (SIM_Frame::get_air_density)."""
    t = 288.15 - 0.0065 * alt_m
    return 1.225 * (t / 288.15) ** 4.2559


def plus_frame_params() -> QuadrotorParams:
    """The SITL ``+`` frame as our rigid body (SIM_Frame.cpp ``Frame::init``).

    - max thrust per motor: the hover share is 0.39 (hoverThrOut) of it: m g / (4 * 0.39) = 18.86 N;
    - inertia: "50 % of mass on ring around center": Jxx = Jyy = m/4 (d/2)^2, Jzz = m/2 (d/2)^2;
    - arm: d/2 = 0.175 m (our physics has an X layout; a + frame is the same rotors turned 45 deg in yaw, and its
      per-axis torque authority is reproduced by the controller's mixing, ``ArduCopterController._torques``);
    - drag: momentum drag mdrag_coef sqrt(T rho A_disc) = 0.74 N s/m in the rotor plane at hover, plus the bluff
      body drag 0.5 rho areaCd v^2 (areaCd from the 45 deg / 15.08 m/s reference less the momentum drag, 0.17 m^2)
      linearised at 2.5 m/s, the crane's fast legs: 1.0 N s/m horizontally (fitted: 0.9, 1.0, 1.1 replayed against
      the real flight, 1.0 closest; docs/sitl.md), 0.30 N s/m vertically;
    - rotor response: SIM_Motor's slew limit (150 /s) and ArduCopter's own output path, as a 10 ms first-order lag
      (fitted, docs/sitl.md);
    - yaw torque per newton of thrust 0.009 m: fitted to how late the real one's heading follows (the client's
      identification turn: real 0.13 / 0.12 s out / back; 0.009 m gives 0.11 / 0.06 s, 0.011 m 0.08 / 0.03 s, 0.016 m
      0.05 / 0.005 s, 0.006 m 0.24 / 0.34 s) and the yaw error of the four fidelity plans (docs/sitl.md).
    """
    g = GRAVITY_M_S2
    m = PLUS_MASS_KG
    r = 0.5 * PLUS_DIAGONAL_M
    rho = _air_density(10.0)
    hover_thrust = m * g
    mdrag = PLUS_MDRAG_COEF * math.sqrt(hover_thrust * rho * PLUS_DISC_AREA_M2)
    return QuadrotorParams(
        mass_kg=m,
        inertia_kg_m2=(m * 0.25 * r * r, m * 0.25 * r * r, m * 0.5 * r * r),
        arm_length_m=r,
        max_thrust_per_rotor_n=hover_thrust / (4.0 * PLUS_HOVER_THROTTLE),
        yaw_torque_coeff_m=0.009,  # fitted to the heading lag, see the docstring
        motor_time_constant_s=0.010,
        drag_coeff_frd_n_per_m_s=(round(mdrag + 0.26, 2), round(mdrag + 0.26, 2), 0.30),
        max_tilt_rad=math.radians(30.0),  # ANGLE_MAX 3000 cdeg
        idle_thrust_fraction=0.02,
    )
