# Built-in SITL vehicle: a 2.5 kg X500-class inspection quadrotor (see docs/sitl_vehicle.md).
# Frames: world local NED (origin = home on the ground), body FRD. Units in the names.
vehicle:
  mass_kg: 2.5
  inertia_kg_m2: [0.030, 0.030, 0.055]   # diag(Jxx, Jyy, Jzz), FRD
  arm_length_m: 0.25                      # centre to rotor axis, X frame (arms at +-45 deg)
  max_thrust_per_rotor_n: 15.0            # thrust/weight 4*15/(2.5*9.81) = 2.45
  yaw_torque_coeff_m: 0.016               # rotor reaction torque [N m] per N of thrust
  motor_time_constant_s: 0.03             # first-order thrust lag
  drag_coeff_frd_n_per_m_s: [0.25, 0.25, 0.30]  # linear drag on the airspeed, body axes
  max_tilt_deg: 35.0
  idle_thrust_fraction: 0.05              # armed, no setpoint: 5 % of max per rotor (< weight)

controller:
  rate_hz: 500                 # physics (RK4) rate
  controller_rate_hz: 500      # SE(3) controller rate (must divide rate_hz; 250 also fine)
  kp_xy_s2: 16.0               # gains in acceleration units (x mass / inertia inside)
  kp_z_s2: 20.0
  kv_xy_s: 8.0
  kv_z_s: 9.0
  ki_xy_s2: 4.0                # velocity-error integrator (steady wind); 0 = pure eq. 5
  ki_z_s2: 4.0
  max_integral_acc_m_s2: 2.0
  kr_xy_s2: 300.0
  kr_z_s2: 120.0
  kw_xy_s: 32.0
  kw_z_s: 22.0
  max_vel_correction_xy_m_s: 5.0   # clip on -(kp/kv) * position error
  max_vel_correction_z_m_s: 2.5
  max_acc_xy_m_s2: 6.0
  max_acc_up_m_s2: 6.0
  max_acc_down_m_s2: 5.0
  motor_lag_compensation: false   # lead on rotor lag; amplifies estimate noise x tau/dt, off
  drag_compensation: true

wind:                          # calm by default; configs/wind_5ms.yaml for the wind tests
  steady_ned_m_s: [0.0, 0.0, 0.0]
  gust_std_ned_m_s: [0.0, 0.0, 0.0]
  gust_length_scale_m: 20.0
