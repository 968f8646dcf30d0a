"""The autopilot parameters the SITL knows: one table per flavour, with each autopilot's own names, units and
defaults, served over the PARAM protocol (sitl/autopilot/param_service.py) and read by the mission executor (sitl/mission/executor.py),
so a PARAM_SET reaches missions too.

name -> (default, is_int). PX4 defaults from the PX4 parameter reference; ArduCopter in its units (cm, cm/s,
centidegrees).
"""

from __future__ import annotations

import math

PX4_PARAMS: dict[str, tuple[float, bool]] = {
    "COM_OF_LOSS_T": (1.0, False),  # s, offboard setpoint stream timeout
    "COM_OBL_RC_ACT": (0, True),  # offboard loss: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold
    "COM_FAIL_ACT_T": (5.0, False),  # s in Hold before a Return/Land offboard-loss action (not measured)
    "COM_DISARM_LAND": (2.0, False),  # s, auto-disarm after landing
    "COM_DISARM_PRFLT": (10.0, False),  # s, auto-disarm if no takeoff after arming
    "MIS_TAKEOFF_ALT": (2.5, False),  # m above home
    "MPC_YAW_MODE": (0, True),  # 0: heading towards the next waypoint (v1.16's name for MIS_YAWMODE)
    "MPC_XY_CRUISE": (5.0, False),  # m/s
    "MPC_Z_V_AUTO_UP": (3.0, False),  # m/s
    "MPC_Z_V_AUTO_DN": (1.5, False),  # m/s
    "MPC_TKO_SPEED": (1.5, False),  # m/s
    "MPC_LAND_SPEED": (0.7, False),  # m/s
    "MPC_ACC_HOR": (3.0, False),  # m/s^2
    "MPC_ACC_UP_MAX": (4.0, False),  # m/s^2
    "MPC_ACC_DOWN_MAX": (3.0, False),  # m/s^2
    "MPC_YAWRAUTO_MAX": (60.0, False),  # deg/s, yaw rate in missions
    "MPC_JERK_AUTO": (4.0, False),  # m/s^3, jerk of the auto modes' trajectory (PositionSmoothing)
    "MPC_XY_ERR_MAX": (2.0, False),  # m, horizontal lag at which the auto trajectory's time stops
    "MPC_XY_TRAJ_P": (0.5, False),  # share of MPC_ACC_HOR in a turn through a waypoint
    "RTL_CONE_ANG": (45, True),  # deg, half-angle of the cone that lowers RTL's climb near home (0: none)
    "RTL_MIN_DIST": (10.0, False),  # m, within this of home RTL's climb follows the cone
    "RTL_RETURN_ALT": (30.0, False),  # m above home (rc.mc_defaults; the parameter's own default is 60)
    "NAV_ACC_RAD": (2.0, False),  # m, horizontal acceptance radius (rc.mc_defaults; the parameter's own: 10)
    "NAV_MC_ALT_RAD": (0.8, False),  # m, vertical acceptance radius
    # geofence (navigator/geofence_params.yaml), the real SIH binary's values (bench/fence_breach.py)
    "GF_ACTION": (2, True),  # breach: 0 none, 1 warning, 2 Hold, 3 Return, 4 Terminate, 5 Land
    "GF_PREDICT": (0, True),  # 1: predict the breach from the velocity (not modelled)
    "GF_SOURCE": (0, True),  # 0: the position estimate (1 GPS: not modelled)
    "GF_MAX_HOR_DIST": (0.0, False),  # m from home, 0: off
    "GF_MAX_VER_DIST": (0.0, False),  # m above home, 0: off
    # the offboard position-control path (sitl/autopilot/px4/model.py), defaults as the real PX4 SIH binary (v1.16,
    # airframe 10040) lists them over PARAM_REQUEST_LIST; mc_pos_control/module.yaml, mc_att_control,
    # mc_rate_control params
    "MPC_XY_P": (0.95, False),  # 1/s, horizontal position gain
    "MPC_Z_P": (1.0, False),  # 1/s
    "MPC_XY_VEL_P_ACC": (1.8, False),  # (m/s^2)/(m/s)
    "MPC_XY_VEL_I_ACC": (0.4, False),  # (m/s^2)/m
    "MPC_XY_VEL_D_ACC": (0.2, False),  # (m/s^2)/(m/s^2)
    "MPC_Z_VEL_P_ACC": (4.0, False),
    "MPC_Z_VEL_I_ACC": (2.0, False),
    "MPC_Z_VEL_D_ACC": (0.0, False),
    "MPC_XY_VEL_MAX": (12.0, False),  # m/s, limit on the velocity setpoint (offboard too)
    "MPC_Z_VEL_MAX_UP": (3.0, False),  # m/s
    "MPC_Z_VEL_MAX_DN": (1.5, False),  # m/s
    "MPC_ACC_HOR_MAX": (5.0, False),  # m/s^2 (smoothed modes; read by our client as a plan limit)
    "MPC_TILTMAX_AIR": (45.0, False),  # deg
    "MPC_THR_HOVER": (0.5, False),  # normalised; with MPC_USE_HTE the estimator's value is used
    "MPC_USE_HTE": (1, True),  # hover thrust estimator on
    "MPC_THR_MIN": (0.12, False),  # normalised collective thrust limits
    "MPC_THR_MAX": (1.0, False),
    "MPC_THR_XY_MARG": (0.3, False),  # horizontal thrust margin kept at full collective
    "MPC_VELD_LP": (5.0, False),  # Hz, velocity-derivative low-pass (the velocity D term)
    "MC_ROLL_P": (4.0, False),  # 1/s (the SIH airframe's value; rc.mc_defaults)
    "MC_PITCH_P": (4.0, False),
    "MC_YAW_P": (2.8, False),
    "MC_YAW_WEIGHT": (0.4, False),
    "MC_ROLLRATE_P": (0.15, False),
    "MC_ROLLRATE_I": (0.2, False),
    "MC_ROLLRATE_D": (0.003, False),
    "MC_ROLLRATE_FF": (0.0, False),
    "MC_ROLLRATE_K": (1.0, False),
    "MC_RR_INT_LIM": (0.3, False),
    "MC_PITCHRATE_P": (0.15, False),
    "MC_PITCHRATE_I": (0.2, False),
    "MC_PITCHRATE_D": (0.003, False),
    "MC_PITCHRATE_FF": (0.0, False),
    "MC_PITCHRATE_K": (1.0, False),
    "MC_PR_INT_LIM": (0.3, False),
    "MC_YAWRATE_P": (0.2, False),
    "MC_YAWRATE_I": (0.1, False),
    "MC_YAWRATE_D": (0.0, False),
    "MC_YAWRATE_FF": (0.0, False),
    "MC_YAWRATE_K": (1.0, False),
    "MC_YR_INT_LIM": (0.3, False),
    "MC_ROLLRATE_MAX": (220.0, False),  # deg/s
    "MC_PITCHRATE_MAX": (220.0, False),
    "MC_YAWRATE_MAX": (200.0, False),
    "IMU_GYRO_CUTOFF": (40.0, False),  # Hz
    "IMU_DGYRO_CUTOFF": (20.0, False),  # Hz, the rate D term's derivative
    # SIH's vehicle (read-only here: the built-in's vehicle comes from the flavour's model or --config)
    "SIH_MASS": (1.0, False),  # kg
    "SIH_T_MAX": (5.0, False),  # N per rotor
    "SIH_KDV": (1.0, False),  # N s/m, linear drag
}
AP_PARAMS: dict[str, tuple[float, bool]] = {
    "GUID_TIMEOUT": (3.0, False),  # s, velocity/accel target timeout in GUIDED
    "WPNAV_SPEED": (1000.0, False),  # cm/s
    "WPNAV_SPEED_UP": (250.0, False),  # cm/s
    "WPNAV_SPEED_DN": (150.0, False),  # cm/s
    "WPNAV_ACCEL": (250.0, False),  # cm/s^2
    "WPNAV_ACCEL_Z": (100.0, False),  # cm/s^2
    "WPNAV_RADIUS": (200.0, False),  # cm
    "WP_YAW_BEHAVIOR": (2, True),  # 2: face the next waypoint except on RTL
    "ATC_SLEW_YAW": (6000.0, False),  # centideg/s, yaw rate in missions
    "LAND_SPEED": (50.0, False),  # cm/s
    "RTL_ALT": (1500.0, False),  # cm
    "RTL_CONE_SLOPE": (3.0, False),  # RTL's climb near home: at most distance x slope (below 0.5: none)
    "RTL_CLIMB_MIN": (0.0, False),  # cm, RTL's least climb
    "DISARM_DELAY": (10, True),  # s, auto-disarm when landed and idle
    "CAM1_TYPE": (0, True),  # camera driver, read at boot: 0 none (SITL default), 1 servo, 5 MAVLink v2
    # geofence (AC_Fence), the real SITL's values (bench/fence_breach.py; copter.parm sets FENCE_RADIUS 150)
    "FENCE_ENABLE": (0, True),  # 0: no fence enforced (the default: an uploaded fence does nothing)
    "FENCE_TYPE": (7, True),  # bits: 1 max altitude, 2 circle about home, 4 polygons/circles, 8 min alt
    "FENCE_ACTION": (1, True),  # 0 report, 1 RTL or Land, 2 Land, 3 SmartRTL/RTL, 4 Brake/Land, 5 SmartRTL/Land
    "FENCE_MARGIN": (2.0, False),  # m (avoidance; a breach is the boundary itself)
    "FENCE_RADIUS": (150.0, False),  # m about home
    "FENCE_ALT_MAX": (100.0, False),  # m above home
    "FENCE_AUTOENABLE": (0, True),  # 0: off (not modelled otherwise)
    "FENCE_OPTIONS": (0, True),  # bit 1: union of inclusion areas (not modelled)
    # ArduCopter's position controller (AC_PosControl, PSC_*: gains in its cm units, which cancel; IMAX cm/s^2 or
    # throttle per mille; FLT* Hz), the real binary's values (PARAM_REQUEST_LIST, 4.7-dev 90700977c5)
    "PSC_POSXY_P": (1.0, False),
    "PSC_VELXY_P": (2.0, False),
    "PSC_VELXY_I": (1.0, False),
    "PSC_VELXY_D": (0.25, False),
    "PSC_VELXY_IMAX": (1000.0, False),
    "PSC_VELXY_FF": (0.0, False),
    "PSC_VELXY_FLTE": (5.0, False),
    "PSC_VELXY_FLTD": (5.0, False),
    "PSC_POSZ_P": (1.0, False),
    "PSC_VELZ_P": (5.0, False),
    "PSC_VELZ_I": (0.0, False),
    "PSC_VELZ_D": (0.0, False),
    "PSC_VELZ_IMAX": (1000.0, False),
    "PSC_VELZ_FF": (0.0, False),
    "PSC_VELZ_FLTE": (5.0, False),
    "PSC_VELZ_FLTD": (5.0, False),
    "PSC_ACCZ_P": (0.5, False),
    "PSC_ACCZ_I": (1.0, False),
    "PSC_ACCZ_D": (0.0, False),
    "PSC_ACCZ_IMAX": (800.0, False),
    "PSC_ACCZ_FF": (0.0, False),
    "PSC_ACCZ_FLTT": (0.0, False),
    "PSC_ACCZ_FLTE": (20.0, False),
    "PSC_ACCZ_FLTD": (0.0, False),
    "PSC_JERK_XY": (5.0, False),
    "PSC_JERK_Z": (5.0, False),
    "PSC_ANGLE_MAX": (0.0, False),
    # waypoint navigation extras and the lean-angle limit (cdeg)
    "WPNAV_JERK": (1.0, False),
    "WPNAV_ACCEL_C": (0.0, False),
    "ANGLE_MAX": (3000.0, False),
    # attitude controller (AC_AttitudeControl_Multi): ATC_ACCEL_* cdeg/s^2, ATC_RATE_*_MAX deg/s (0 none), ATC_INPUT_TC s;
    # rate PIDs in normalised motor output per rad/s (copter.parm sets ATC_RAT_YAW_P 0.3, _I 0.02)
    "ATC_INPUT_TC": (0.15, False),
    "ATC_RATE_FF_ENAB": (1, True),
    "ATC_ACCEL_R_MAX": (110000.0, False),
    "ATC_ACCEL_P_MAX": (110000.0, False),
    "ATC_ACCEL_Y_MAX": (27000.0, False),
    "ATC_ANG_RLL_P": (4.5, False),
    "ATC_ANG_PIT_P": (4.5, False),
    "ATC_ANG_YAW_P": (4.5, False),
    "ATC_ANGLE_BOOST": (1, True),
    "ATC_RATE_R_MAX": (0.0, False),
    "ATC_RATE_P_MAX": (0.0, False),
    "ATC_RATE_Y_MAX": (0.0, False),
    "ATC_RAT_RLL_P": (0.135, False),
    "ATC_RAT_RLL_I": (0.135, False),
    "ATC_RAT_RLL_D": (0.0036, False),
    "ATC_RAT_RLL_FF": (0.0, False),
    "ATC_RAT_RLL_IMAX": (0.5, False),
    "ATC_RAT_RLL_FLTT": (20.0, False),
    "ATC_RAT_RLL_FLTE": (0.0, False),
    "ATC_RAT_RLL_FLTD": (20.0, False),
    "ATC_RAT_PIT_P": (0.135, False),
    "ATC_RAT_PIT_I": (0.135, False),
    "ATC_RAT_PIT_D": (0.0036, False),
    "ATC_RAT_PIT_FF": (0.0, False),
    "ATC_RAT_PIT_IMAX": (0.5, False),
    "ATC_RAT_PIT_FLTT": (20.0, False),
    "ATC_RAT_PIT_FLTE": (0.0, False),
    "ATC_RAT_PIT_FLTD": (20.0, False),
    "ATC_RAT_YAW_P": (0.3, False),
    "ATC_RAT_YAW_I": (0.02, False),
    "ATC_RAT_YAW_D": (0.0, False),
    "ATC_RAT_YAW_FF": (0.0, False),
    "ATC_RAT_YAW_IMAX": (0.5, False),
    "ATC_RAT_YAW_FLTT": (20.0, False),
    "ATC_RAT_YAW_FLTE": (2.5, False),
    "ATC_RAT_YAW_FLTD": (20.0, False),
    # sensors, motors, scheduler
    "INS_GYRO_FILTER": (20, True),
    "INS_ACCEL_FILTER": (20, True),
    "MOT_THST_HOVER": (0.39, False),
    "MOT_HOVER_LEARN": (2, True),
    "MOT_THST_EXPO": (0.65, False),
    "MOT_SPIN_MIN": (0.15, False),
    "MOT_SPIN_MAX": (0.95, False),
    "SCHED_LOOP_RATE": (400, True),
}

# the SITL's own (both flavours); SIM_SP_PROPAGATE: 1 = offboard/guided setpoints are evaluated as the Taylor
# polynomial of the trajectory about their time, with jerk/snap/yaw-acceleration feedforward estimated from the
# stream (sitl/vehicle/reference.py); 0 = held as received (PX4) or propagated along their velocity (ArduCopter)
SIM_PARAMS: dict[str, tuple[float, bool]] = {
    "SIM_SP_PROPAGATE": (1, True),
}
PX4_PARAMS.update(SIM_PARAMS)
AP_PARAMS.update(SIM_PARAMS)


def default_values(flavour: str) -> dict[str, float]:
    """name -> default value of ``flavour``'s table ("px4" or "ardupilot")."""
    table = PX4_PARAMS if flavour == "px4" else AP_PARAMS
    return {k: float(v[0]) for k, v in table.items()}


#: PX4's documented range of each parameter above that has one (min, max), from the shipped binary's own metadata
#: (../shared/autopilots/px4-sih/etc/extras/parameters.json.xz, PX4 752ecd3d1b). The SITL refuses a PARAM_SET outside
#: it (answers the current value, as a failed set): PX4 would store it (QGroundControl refuses it), but PX4's modules
#: constrain where they use a value and the models do not: MPC_TKO_SPEED 0 or MPC_THR_HOVER 0 stopped the SITL's loop
#: with a division by zero (bench/fuzz.py --param-names).
PX4_PARAM_RANGES: dict[str, tuple[float, float]] = {
    "COM_FAIL_ACT_T": (0.0, 25.0),
    "COM_OF_LOSS_T": (0.0, 60.0),
    "IMU_DGYRO_CUTOFF": (0.0, 1000.0),
    "IMU_GYRO_CUTOFF": (0.0, 1000.0),
    "MC_PITCHRATE_D": (0.0, math.inf),
    "MC_PITCHRATE_FF": (0.0, math.inf),
    "MC_PITCHRATE_I": (0.0, math.inf),
    "MC_PITCHRATE_K": (0.01, 5.0),
    "MC_PITCHRATE_MAX": (0.0, 1800.0),
    "MC_PITCHRATE_P": (0.01, 0.6),
    "MC_PITCH_P": (0.0, 12.0),
    "MC_PR_INT_LIM": (0.0, math.inf),
    "MC_ROLLRATE_D": (0.0, 0.01),
    "MC_ROLLRATE_FF": (0.0, math.inf),
    "MC_ROLLRATE_I": (0.0, math.inf),
    "MC_ROLLRATE_K": (0.01, 5.0),
    "MC_ROLLRATE_MAX": (0.0, 1800.0),
    "MC_ROLLRATE_P": (0.01, 0.5),
    "MC_ROLL_P": (0.0, 12.0),
    "MC_RR_INT_LIM": (0.0, math.inf),
    "MC_YAWRATE_D": (0.0, math.inf),
    "MC_YAWRATE_FF": (0.0, math.inf),
    "MC_YAWRATE_I": (0.0, math.inf),
    "MC_YAWRATE_K": (0.01, 5.0),
    "MC_YAWRATE_MAX": (0.0, 1800.0),
    "MC_YAWRATE_P": (0.0, 0.6),
    "MC_YAW_P": (0.0, 5.0),
    "MC_YAW_WEIGHT": (0.0, 1.0),
    "MC_YR_INT_LIM": (0.0, math.inf),
    "MIS_TAKEOFF_ALT": (0.0, math.inf),
    "MPC_ACC_DOWN_MAX": (2.0, 15.0),
    "MPC_ACC_HOR": (2.0, 15.0),
    "MPC_ACC_HOR_MAX": (2.0, 15.0),
    "MPC_ACC_UP_MAX": (2.0, 15.0),
    "MPC_LAND_SPEED": (0.6, math.inf),
    "MPC_THR_HOVER": (0.1, 0.8),
    "MPC_THR_MAX": (0.0, 1.0),
    "MPC_THR_MIN": (0.05, 0.5),
    "MPC_THR_XY_MARG": (0.0, 0.5),
    "MPC_TILTMAX_AIR": (20.0, 89.0),
    "MPC_TKO_SPEED": (1.0, 5.0),
    "MPC_VELD_LP": (0.0, 50.0),
    "MPC_XY_CRUISE": (3.0, 20.0),
    "MPC_XY_P": (0.0, 2.0),
    "MPC_XY_VEL_D_ACC": (0.1, 2.0),
    "MPC_XY_VEL_I_ACC": (0.0, 60.0),
    "MPC_XY_VEL_MAX": (0.0, 20.0),
    "MPC_XY_VEL_P_ACC": (1.2, 5.0),
    "MPC_YAWRAUTO_MAX": (5.0, 360.0),
    "MPC_YAW_MODE": (0.0, 4.0),
    "MPC_Z_P": (0.1, 1.5),
    "MPC_Z_VEL_D_ACC": (0.0, 2.0),
    "MPC_Z_VEL_I_ACC": (0.2, 3.0),
    "MPC_Z_VEL_MAX_DN": (0.5, 4.0),
    "MPC_Z_VEL_MAX_UP": (0.5, 8.0),
    "MPC_Z_VEL_P_ACC": (2.0, 15.0),
    "MPC_Z_V_AUTO_DN": (0.5, 4.0),
    "MPC_Z_V_AUTO_UP": (0.5, 8.0),
    "NAV_ACC_RAD": (0.05, 200.0),
    "NAV_MC_ALT_RAD": (0.05, 200.0),
    "RTL_RETURN_ALT": (0.0, math.inf),
    "SIH_KDV": (0.0, math.inf),
    "SIH_MASS": (0.0, math.inf),
    "SIH_T_MAX": (0.0, math.inf),
}

#: ArduCopter: no metadata ships with the SITL binary. Its @Range of the parameters above is non-negative for all but
#: these (MOT_THST_EXPO -0.5..1, AP_MotorsMulticopter.cpp), so a PARAM_SET below 0 of a parameter whose current value
#: is not negative is refused: a negative WPNAV_ACCEL divided by zero in the SITL's position smoother.
AP_SIGNED_PARAMS = frozenset({"MOT_THST_EXPO"})
#: ... and these ranges, where a value in the non-negative half still breaks the model (@Range of each).
AP_PARAM_RANGES: dict[str, tuple[float, float]] = {
    "MOT_THST_EXPO": (-0.5, 1.0),
    "MOT_THST_HOVER": (0.125, 0.6875),
    # the shapers divide by these (AC_WPNav / AC_PosControl @Range; 0 stopped the loop: k_v = jerk / accel)
    "WPNAV_ACCEL": (50.0, 500.0),
    "WPNAV_ACCEL_Z": (50.0, 500.0),
    "WPNAV_SPEED": (20.0, 2000.0),
    "WPNAV_SPEED_UP": (10.0, 1000.0),
    "WPNAV_SPEED_DN": (10.0, 500.0),
    "PSC_JERK_XY": (1.0, 20.0),
    "PSC_JERK_Z": (5.0, 50.0),
}
