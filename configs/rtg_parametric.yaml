# A rubber-tyred gantry crane (RTG) built from its dimensions (mission/cranes/rtg.py, docs/crane_model.md): 23.47 m
# span (six rows and a truck lane), 18.2 m under the girders (1 over 5 high), the trolley parked off centre with the
# spreader lowered to 10 m. Crane frame: metres, origin at the gantry's centre on the ground, x across the span (the
# trolley's travel), y along the runway, z up.
name: rtg-parametric

crane:
  type: rtg
  dimensions:
    span_m: 23.47
    wheelbase_m: 6.4
    lift_height_m: 18.2
    cantilever_m: 0.0         # an RMG's girders reach past its legs: give the cantilever
  pose:
    trolley_m: 5.0
    spreader_m: 10.0

site:                         # a container yard in the port of Shanghai (Yangshan), the runway north-south
  latitude_deg: 30.6210
  longitude_deg: 122.0600
  ground_altitude_amsl_m: 6.0
  heading_deg: 90.0

camera:                       # the same 1-inch camera as the portal crane's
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
  start_m: [0.0, 12.0, 0.0]   # in the runway, clear of the gantry
  takeoff_altitude_m: 5.0
