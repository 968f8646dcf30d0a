# The paper's 40 t level-luffing four-link portal jib crane (Tang et al. 2022, Figs. 1-2) built from its dimensions
# (mission/cranes/portal_jib.py, docs/crane_model.md) in the pose of the day: slewed 120 deg, boom luffed to 45 deg.
# Crane frame: metres, origin at the portal centre on rail level, x along the boom, y to the boom's left, z up.
# The site frame stays: the portal stands, the upper works slew about the slewing axis (z).
name: portal-jib-parametric

crane:
  type: portal_jib
  dimensions:               # the defaults, written out: the data sheet's numbers
    rail_gauge_m: 10.5
    wheelbase_m: 10.5
    portal_height_m: 9.0
    boom_length_m: 30.0
    boom_hinge_m: [3.0, 13.5]
    apex_pin_m: [0.8, 31.6]
    nose_front_arm_m: 10.0
    nose_height_m: 35.53
    luff_min_deg: 40.0
    luff_max_deg: 75.0
  pose:
    slew_deg: 120.0
    luff_deg: 45.0

site:                       # WGS84 origin of the crane frame (the reference recordings' home, Shanghai)
  latitude_deg: 31.2304
  longitude_deg: 121.4737
  ground_altitude_amsl_m: 10.0
  heading_deg: 90.0         # the crane frame's +x (the boom at slew 0) points east

camera:                     # 1-inch CCD (13.2 x 8.8 mm), 24 mm lens, each image covers 3.2 m of structure
  chip_width_mm: 13.2
  chip_height_mm: 8.8
  focal_length_mm: 24.0
  required_fov_width_m: 3.2

vehicle:                    # inspection quadrotor limits used for time allocation
  max_speed_m_s: 3.0
  max_acceleration_m_s2: 2.0

planning:
  safety_margin_m: 2.0      # UAV centre to any crane surface: 0.5 m airframe + 1.5 m for GNSS/tracking error
  voxel_m: 0.5
  corridor_half_width_m: 0.5
  min_altitude_m: 2.0
  map_padding_m: 12.0
  hold_s: 3.0               # hover at each viewpoint for the capture
  standoff_cone_deg: 45.0
  max_corner_cut_m: 3.0

route:
  start_m: [-5.0, 16.0, 0.0]
  takeoff_altitude_m: 5.0
  optimise_order: true      # fly the tour on A* flight times instead (mission/planning/tour.py)
