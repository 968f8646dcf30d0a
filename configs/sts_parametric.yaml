# A ship-to-shore (STS) container gantry crane built from its dimensions (mission/cranes/sts.py, docs/crane_model.md)
# in the pose of the day: boom raised to 45 deg, the trolley parked over the backreach, the spreader lowered to 30 m.
# Crane frame: metres, origin at the portal centre on rail level, x along the boom (waterside), y to its left, z up.
name: sts-parametric

crane:
  type: sts
  dimensions:               # the defaults, written out (post-Panamax, configs/sts_crane.yaml's proportions)
    rail_gauge_m: 30.0
    leg_spacing_m: 18.0
    lift_height_m: 46.5
    outreach_m: 51.0
    backreach_m: 26.0
    girder_spacing_m: 10.0
    sill_height_m: 12.0
    a_frame_height_m: 23.0
  pose:
    boom_angle_deg: 45.0
    trolley_m: -10.0
    spreader_m: 30.0

site:                       # a quay in the port of Shanghai (Yangshan), boom pointing to the water (south-east)
  latitude_deg: 30.6190
  longitude_deg: 122.0640
  ground_altitude_amsl_m: 6.0
  heading_deg: 135.0

camera:                     # the same 1-inch camera as the portal crane's
  chip_width_mm: 13.2
  chip_height_mm: 8.8
  focal_length_mm: 24.0
  required_fov_width_m: 3.2

vehicle:
  max_speed_m_s: 3.0
  max_acceleration_m_s2: 2.0

planning:
  safety_margin_m: 2.0
  voxel_m: 0.5
  corridor_half_width_m: 0.5
  min_altitude_m: 2.0
  map_padding_m: 10.0
  hold_s: 3.0
  standoff_cone_deg: 45.0
  max_corner_cut_m: 3.0

route:
  start_m: [0.0, 20.0, 0.0]  # on the quay, beside the left rail, clear of the legs
  takeoff_altitude_m: 5.0
