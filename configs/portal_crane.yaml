# A 40 t level-luffing four-link portal jib crane, boom raised, no load (Tang et al. 2022, Figs. 1-2).
# Crane frame: metres, origin at the portal centre on rail level, x along the boom, y to the boom's left, z up.
# Dimensions and their reasoning: docs/crane_model.md.
name: portal-crane-40t

site:                       # WGS84 origin of the crane frame (the reference recordings' home, Shanghai)
  latitude_deg: 31.2304
  longitude_deg: 121.4737
  ground_altitude_amsl_m: 10.0
  heading_deg: 90.0         # the boom points east

solids:
  # portal frame: four legs on two rails (gauge 10.5 m, wheelbase 10.5 m), top ring girder
  - {kind: cylinder, name: portal leg front-left,  start_m: [5.25, 5.25, 0.0],   end_m: [4.0, 4.0, 9.0],   radius_m: 0.6}
  - {kind: cylinder, name: portal leg front-right, start_m: [5.25, -5.25, 0.0],  end_m: [4.0, -4.0, 9.0],  radius_m: 0.6}
  - {kind: cylinder, name: portal leg rear-left,   start_m: [-5.25, 5.25, 0.0],  end_m: [-4.0, 4.0, 9.0],  radius_m: 0.6}
  - {kind: cylinder, name: portal leg rear-right,  start_m: [-5.25, -5.25, 0.0], end_m: [-4.0, -4.0, 9.0], radius_m: 0.6}
  - {kind: box, name: portal girder, center_m: [0.0, 0.0, 9.5], size_m: [10.0, 10.0, 1.0]}
  # slewing platform (turntable on the slewing ring) and machine house
  - {kind: cylinder, name: slewing platform, start_m: [0.0, 0.0, 10.0], end_m: [0.0, 0.0, 11.5], radius_m: 4.5}
  - {kind: box, name: machine house, center_m: [-3.5, 0.0, 14.0], size_m: [9.0, 7.0, 5.0]}
  # A-frame (tower): two front and two rear legs meeting at the apex that carries the large pull rod and balance beam pins
  - {kind: cylinder, name: A-frame front leg left,  start_m: [2.5, 2.2, 11.5],  end_m: [0.5, 0.9, 31.0],  radius_m: 0.5}
  - {kind: cylinder, name: A-frame front leg right, start_m: [2.5, -2.2, 11.5], end_m: [0.5, -0.9, 31.0], radius_m: 0.5}
  - {kind: cylinder, name: A-frame rear leg left,   start_m: [-4.5, 2.2, 16.5], end_m: [0.0, 0.9, 30.5],  radius_m: 0.4}
  - {kind: cylinder, name: A-frame rear leg right,  start_m: [-4.5, -2.2, 16.5],end_m: [0.0, -0.9, 30.5], radius_m: 0.4}
  - {kind: box, name: A-frame apex, center_m: [0.3, 0.0, 31.0], size_m: [1.6, 2.4, 1.2]}
  # boom: root hinge (3.0, 0, 13.5) to tip (17.0, 0, 40.0): 30.0 m at 62.2 deg, box section 1.8 m wide x 1.4 m deep
  - {kind: box, name: boom, center_m: [10.0, 0.0, 26.75], size_m: [29.97, 1.8, 1.4], pitch_deg: 62.15}
  # nose beam (jib): rear end (11.8, 0, 42.6) - boom tip pin (17.0, 0, 40.0) - nose (25.94, 0, 35.53), 15.8 m
  - {kind: box, name: nose beam, center_m: [18.87, 0.0, 39.07], size_m: [15.81, 1.4, 1.2], pitch_deg: -26.57}
  # large pull rods (twin): apex pin (0.8, +-0.8, 31.6) to the nose beam rear end (11.8, +-0.8, 42.6)
  - {kind: cylinder, name: large pull rod left,  start_m: [0.8, 0.8, 31.6],  end_m: [11.8, 0.8, 42.6],  radius_m: 0.35}
  - {kind: cylinder, name: large pull rod right, start_m: [0.8, -0.8, 31.6], end_m: [11.8, -0.8, 42.6], radius_m: 0.35}
  # balance beam on the apex: front arm end (3.2, 0, 32.2), rear end (-10.5, 0, 28.0), with the counterweight below its rear end
  - {kind: box, name: balance beam, center_m: [-3.65, 0.0, 30.1], size_m: [14.33, 1.2, 1.0], pitch_deg: 17.04}
  - {kind: box, name: counterweight, center_m: [-10.8, 0.0, 26.3], size_m: [3.0, 3.2, 2.6]}
  # small pull rods (twin): balance beam front end (3.2, +-0.6, 32.2) to the boom at 45 % of its length (9.3, +-0.6, 25.4)
  - {kind: cylinder, name: small pull rod left,  start_m: [3.2, 0.6, 32.2],  end_m: [9.3, 0.6, 25.4],  radius_m: 0.25}
  - {kind: cylinder, name: small pull rod right, start_m: [3.2, -0.6, 32.2], end_m: [9.3, -0.6, 25.4], radius_m: 0.25}

# The paper's vulnerable parts (Sec. 2.2.1) on the left (L, +y) and right (R, -y) faces; L8/L9 are our two additions.
vulnerable_points:
  - {name: L1, part: balance beam-counterweight joint, position_m: [-10.5, 1.6, 27.6],  outward: [0.0, 1.0, 0.0]}
  - {name: L2, part: middle of the small pull rod,     position_m: [6.25, 0.85, 28.8],  outward: [0.0, 1.0, 0.0]}
  - {name: L3, part: lower end of the large pull rod,  position_m: [1.3, 1.15, 32.1],   outward: [0.0, 1.0, 0.0]}
  - {name: L4, part: upper end of the large pull rod,  position_m: [11.1, 1.15, 41.9],  outward: [0.0, 1.0, 0.0]}
  - {name: L5, part: nose beam rear end,               position_m: [12.3, 0.7, 42.35],  outward: [0.0, 1.0, 0.0]}
  - {name: L6, part: upper end of the boom,            position_m: [16.5, 0.9, 39.0],   outward: [0.0, 1.0, 0.0]}
  - {name: L7, part: nose beam front end,              position_m: [25.5, 0.7, 35.75],  outward: [0.0, 1.0, 0.0]}
  - {name: L8, part: boom-small pull rod joint,        position_m: [9.3, 0.9, 25.4],    outward: [0.0, 1.0, 0.0]}
  - {name: L9, part: boom root hinge,                  position_m: [3.4, 0.9, 14.3],    outward: [0.0, 1.0, 0.0]}
  - {name: R1, part: balance beam-counterweight joint, position_m: [-10.5, -1.6, 27.6], outward: [0.0, -1.0, 0.0]}
  - {name: R2, part: middle of the small pull rod,     position_m: [6.25, -0.85, 28.8], outward: [0.0, -1.0, 0.0]}
  - {name: R3, part: lower end of the large pull rod,  position_m: [1.3, -1.15, 32.1],  outward: [0.0, -1.0, 0.0]}
  - {name: R4, part: upper end of the large pull rod,  position_m: [11.1, -1.15, 41.9], outward: [0.0, -1.0, 0.0]}
  - {name: R5, part: nose beam rear end,               position_m: [12.3, -0.7, 42.35], outward: [0.0, -1.0, 0.0]}
  - {name: R6, part: upper end of the boom,            position_m: [16.5, -0.9, 39.0],  outward: [0.0, -1.0, 0.0]}
  - {name: R7, part: nose beam front end,              position_m: [25.5, -0.7, 35.75], outward: [0.0, -1.0, 0.0]}
  - {name: R8, part: boom-small pull rod joint,        position_m: [9.3, -0.9, 25.4],   outward: [0.0, -1.0, 0.0]}
  - {name: R9, part: boom root hinge,                  position_m: [3.4, -0.9, 14.3],   outward: [0.0, -1.0, 0.0]}

camera:                     # 1-inch CCD (13.2 x 8.8 mm), 24 mm lens, each image covers 3.2 m of structure
  chip_width_mm: 13.2
  chip_height_mm: 8.8
  focal_length_mm: 24.0
  required_fov_width_m: 3.2
  # capture on the move (planning.capture: fly_through) also reads resolution_px [5472, 3648], exposure_s 0.001,
  # max_blur_px 1.0 and capture_latency_s 0.0: the defaults, this 1-inch camera's (mission/config.py Camera)

vehicle:                    # inspection quadrotor limits used for time allocation
  max_speed_m_s: 3.0
  max_acceleration_m_s2: 2.0
  battery:                  # 15 minutes of hover, 25 % kept at landing (mission/planning/energy.py)
    endurance_s: 900
    reserve: 0.25

planning:
  safety_margin_m: 2.0      # UAV centre to any crane surface: 0.5 m airframe + 1.5 m for GNSS/tracking error
  voxel_m: 0.5
  corridor_half_width_m: 0.5
  min_altitude_m: 2.0
  map_padding_m: 12.0
  hold_s: 3.0               # hover at each viewpoint for the capture
  capture: hover            # or fly_through: pass each viewpoint within the camera's blur bound (docs/flight.md)
  standoff_cone_deg: 45.0
  max_corner_cut_m: 3.0

route:
  start_m: [-5.0, 16.0, 0.0]
  takeoff_altitude_m: 5.0
  order: [L1, L2, L3, L4, L5, L6, L7, L8, L9, R9, R8, R7, R6, R5, R4, R3, R2, R1]   # --experiments' config order
  optimise_order: true      # fly the tour on A* flight times instead (mission/planning/tour.py)
