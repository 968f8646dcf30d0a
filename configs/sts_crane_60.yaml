# The STS crane of configs/sts_crane.yaml with 60 vulnerable points (its 20 and 40 more along the legs, girders,
# portal beams, sill beams, A-frame and machinery house), on a 15-minute battery with a 25 % reserve: more than one
# battery's inspection, which `mission plan` splits into sorties (mission/planning/sorties.py).
# A ship-to-shore (STS) container gantry crane, boom down (working position), trolley parked at the portal.
# Not the paper's crane: a second type so the planner is not tuned to one (issue #11). Post-Panamax proportions:
# rail gauge 30 m, legs 18 m apart along the rails, boom girders 42 m up reaching 50 m over the water, a 25 m
# backreach, an A-frame 23 m above the girders with fore- and backstays.
# Crane frame: metres, origin at the portal centre on rail level, x along the boom (waterside), y to its left, z up.
name: sts-crane-60-points

site:                       # a quay in the port of Shanghai (Yangshan), boom pointing to the water (south-east)
  latitude_deg: 30.6190
  longitude_deg: 122.0640
  ground_altitude_amsl_m: 6.0
  heading_deg: 135.0

solids:
  # portal: four legs, two portal beams along the boom (top), two sill beams across (low), diagonal braces
  - {kind: box, name: leg waterside-left,   center_m: [15.0, 9.0, 21.75],   size_m: [1.5, 1.5, 43.5]}
  - {kind: box, name: leg waterside-right,  center_m: [15.0, -9.0, 21.75],  size_m: [1.5, 1.5, 43.5]}
  - {kind: box, name: leg landside-left,    center_m: [-15.0, 9.0, 21.75],  size_m: [1.5, 1.5, 43.5]}
  - {kind: box, name: leg landside-right,   center_m: [-15.0, -9.0, 21.75], size_m: [1.5, 1.5, 43.5]}
  - {kind: box, name: portal beam left,     center_m: [0.0, 9.0, 45.0],     size_m: [31.5, 2.0, 3.0]}
  - {kind: box, name: portal beam right,    center_m: [0.0, -9.0, 45.0],    size_m: [31.5, 2.0, 3.0]}
  - {kind: box, name: sill beam waterside,  center_m: [15.0, 0.0, 12.0],    size_m: [1.5, 16.5, 1.5]}
  - {kind: box, name: sill beam landside,   center_m: [-15.0, 0.0, 12.0],   size_m: [1.5, 16.5, 1.5]}
  - {kind: box, name: top cross beam waterside, center_m: [15.0, 0.0, 45.0], size_m: [2.0, 16.0, 3.0]}
  - {kind: box, name: top cross beam landside,  center_m: [-15.0, 0.0, 45.0], size_m: [2.0, 16.0, 3.0]}
  - {kind: cylinder, name: brace waterside, start_m: [15.0, -8.2, 12.8], end_m: [15.0, 8.2, 43.4], radius_m: 0.3}
  - {kind: cylinder, name: brace landside,  start_m: [-15.0, 8.2, 12.8], end_m: [-15.0, -8.2, 43.4], radius_m: 0.3}
  # boom (waterside, x 16..66) and backreach girders (x -16..-41), two box girders 10 m apart, 48 m up (on the beams)
  - {kind: box, name: boom girder left,       center_m: [41.0, 5.0, 48.0],   size_m: [50.0, 1.5, 3.0]}
  - {kind: box, name: boom girder right,      center_m: [41.0, -5.0, 48.0],  size_m: [50.0, 1.5, 3.0]}
  - {kind: box, name: backreach girder left,  center_m: [-28.5, 5.0, 48.0],  size_m: [25.0, 1.5, 3.0]}
  - {kind: box, name: backreach girder right, center_m: [-28.5, -5.0, 48.0], size_m: [25.0, 1.5, 3.0]}
  - {kind: box, name: girder over the portal left,  center_m: [0.0, 5.0, 48.0],  size_m: [32.0, 1.5, 3.0]}
  - {kind: box, name: girder over the portal right, center_m: [0.0, -5.0, 48.0], size_m: [32.0, 1.5, 3.0]}
  - {kind: box, name: boom tip beam,       center_m: [65.5, 0.0, 48.0],  size_m: [1.5, 8.5, 3.0]}
  - {kind: box, name: backreach end beam,  center_m: [-40.5, 0.0, 48.0], size_m: [1.5, 8.5, 3.0]}
  # A-frame above the waterside legs, its cross head, fore- and backstays
  - {kind: box, name: A-frame post left,  center_m: [12.0, 5.0, 60.0],  size_m: [1.5, 1.5, 21.0]}
  - {kind: box, name: A-frame post right, center_m: [12.0, -5.0, 60.0], size_m: [1.5, 1.5, 21.0]}
  - {kind: box, name: A-frame head,       center_m: [12.0, 0.0, 71.0],  size_m: [1.5, 11.5, 1.5]}
  - {kind: cylinder, name: forestay left,  start_m: [12.8, 5.0, 70.5],  end_m: [52.0, 5.0, 49.6],  radius_m: 0.25}
  - {kind: cylinder, name: forestay right, start_m: [12.8, -5.0, 70.5], end_m: [52.0, -5.0, 49.6], radius_m: 0.25}
  - {kind: cylinder, name: backstay left,  start_m: [11.2, 5.0, 70.5],  end_m: [-36.0, 5.0, 49.6],  radius_m: 0.25}
  - {kind: cylinder, name: backstay right, start_m: [11.2, -5.0, 70.5], end_m: [-36.0, -5.0, 49.6], radius_m: 0.25}
  # machinery house on the backreach, operator cab under the left boom girder, trolley parked at the portal
  - {kind: box, name: machinery house, center_m: [-31.0, 0.0, 52.5], size_m: [12.0, 11.5, 6.0]}
  - {kind: box, name: operator cab,    center_m: [22.0, 7.5, 45.0],  size_m: [3.0, 3.0, 3.0]}
  - {kind: box, name: trolley,         center_m: [0.0, 0.0, 50.5],   size_m: [6.0, 11.5, 2.0]}

vulnerable_points:          # welded joints and pins; each on its member's surface, outward into free air
  - {name: S1,  part: waterside-left leg - sill beam joint (outer face),  position_m: [15.75, 9.0, 12.0],   outward: [1, 0, 0]}
  - {name: S2,  part: waterside-left leg - portal beam joint (outer face), position_m: [15.75, 9.0, 42.5],  outward: [1, 0, 0]}
  - {name: S3,  part: boom girder left - boom hinge (outer face),        position_m: [18.0, 5.75, 48.0],   outward: [0, 1, 0]}
  - {name: S4,  part: boom girder left - forestay pin (outer face),      position_m: [52.0, 5.75, 48.5],   outward: [0, 1, 0]}
  - {name: S5,  part: boom girder left near the tip (outer face),        position_m: [62.0, 5.75, 48.0],   outward: [0, 1, 0]}
  - {name: S6,  part: boom tip beam (waterside face),                    position_m: [66.25, 0.0, 48.0],   outward: [1, 0, 0]}
  - {name: S7,  part: boom girder right near the tip (outer face),       position_m: [62.0, -5.75, 48.0],  outward: [0, -1, 0]}
  - {name: S8,  part: boom girder right - forestay pin (outer face),     position_m: [52.0, -5.75, 48.5],  outward: [0, -1, 0]}
  - {name: S9,  part: boom girder right - boom hinge (outer face),       position_m: [18.0, -5.75, 48.0],  outward: [0, -1, 0]}
  - {name: S10, part: waterside-right leg - portal beam joint (outer face), position_m: [15.75, -9.0, 42.5], outward: [1, 0, 0]}
  - {name: S11, part: waterside-right leg - sill beam joint (outer face), position_m: [15.75, -9.0, 12.0],  outward: [1, 0, 0]}
  - {name: S12, part: A-frame post right - head joint (outer face),      position_m: [12.0, -5.75, 69.0],  outward: [0, -1, 0]}
  - {name: S13, part: A-frame post left - head joint (outer face),       position_m: [12.0, 5.75, 69.0],   outward: [0, 1, 0]}
  - {name: S14, part: backreach girder left - backstay pin (outer face),  position_m: [-36.0, 5.75, 48.5], outward: [0, 1, 0]}
  - {name: S15, part: backreach end beam (landside face),                position_m: [-41.25, 0.0, 48.0],  outward: [-1, 0, 0]}
  - {name: S16, part: backreach girder right - backstay pin (outer face), position_m: [-36.0, -5.75, 48.5], outward: [0, -1, 0]}
  - {name: S17, part: landside-right leg - portal beam joint (outer face), position_m: [-15.75, -9.0, 42.5], outward: [-1, 0, 0]}
  - {name: S18, part: landside-right leg - sill beam joint (outer face),  position_m: [-15.75, -9.0, 12.0],  outward: [-1, 0, 0]}
  - {name: S19, part: landside-left leg - sill beam joint (outer face),   position_m: [-15.75, 9.0, 12.0],   outward: [-1, 0, 0]}
  - {name: S20, part: landside-left leg - portal beam joint (outer face),  position_m: [-15.75, 9.0, 42.5],  outward: [-1, 0, 0]}
  - {name: S21, part: waterside-left leg at 6 m (side face), position_m: [15, 9.75, 6], outward: [0, 1, 0]}
  - {name: S22, part: waterside-left leg at 20 m (side face), position_m: [15, 9.75, 20], outward: [0, 1, 0]}
  - {name: S23, part: waterside-left leg at 32 m (side face), position_m: [15, 9.75, 32], outward: [0, 1, 0]}
  - {name: S24, part: waterside-right leg at 6 m (side face), position_m: [15, -9.75, 6], outward: [0, -1, 0]}
  - {name: S25, part: waterside-right leg at 20 m (side face), position_m: [15, -9.75, 20], outward: [0, -1, 0]}
  - {name: S26, part: waterside-right leg at 32 m (side face), position_m: [15, -9.75, 32], outward: [0, -1, 0]}
  - {name: S27, part: landside-left leg at 6 m (side face), position_m: [-15, 9.75, 6], outward: [0, 1, 0]}
  - {name: S28, part: landside-left leg at 20 m (side face), position_m: [-15, 9.75, 20], outward: [0, 1, 0]}
  - {name: S29, part: landside-left leg at 32 m (side face), position_m: [-15, 9.75, 32], outward: [0, 1, 0]}
  - {name: S30, part: landside-right leg at 6 m (side face), position_m: [-15, -9.75, 6], outward: [0, -1, 0]}
  - {name: S31, part: landside-right leg at 20 m (side face), position_m: [-15, -9.75, 20], outward: [0, -1, 0]}
  - {name: S32, part: landside-right leg at 32 m (side face), position_m: [-15, -9.75, 32], outward: [0, -1, 0]}
  - {name: S33, part: boom girder left at x 26 m (outer face), position_m: [26, 5.75, 48], outward: [0, 1, 0]}
  - {name: S34, part: boom girder right at x 26 m (outer face), position_m: [26, -5.75, 48], outward: [0, -1, 0]}
  - {name: S35, part: boom girder left at x 34 m (outer face), position_m: [34, 5.75, 48], outward: [0, 1, 0]}
  - {name: S36, part: boom girder right at x 34 m (outer face), position_m: [34, -5.75, 48], outward: [0, -1, 0]}
  - {name: S37, part: boom girder left at x 44 m (outer face), position_m: [44, 5.75, 48], outward: [0, 1, 0]}
  - {name: S38, part: boom girder right at x 44 m (outer face), position_m: [44, -5.75, 48], outward: [0, -1, 0]}
  - {name: S39, part: backreach girder left at x -22 m (outer face), position_m: [-22, 5.75, 48], outward: [0, 1, 0]}
  - {name: S40, part: backreach girder right at x -22 m (outer face), position_m: [-22, -5.75, 48], outward: [0, -1, 0]}
  - {name: S41, part: backreach girder left at x -29 m (outer face), position_m: [-29, 5.75, 48], outward: [0, 1, 0]}
  - {name: S42, part: backreach girder right at x -29 m (outer face), position_m: [-29, -5.75, 48], outward: [0, -1, 0]}
  - {name: S43, part: portal beam left at x -8 m (outer face), position_m: [-8, 10, 45], outward: [0, 1, 0]}
  - {name: S44, part: portal beam right at x -8 m (outer face), position_m: [-8, -10, 45], outward: [0, -1, 0]}
  - {name: S45, part: portal beam left at x 0 m (outer face), position_m: [0, 10, 45], outward: [0, 1, 0]}
  - {name: S46, part: portal beam right at x 0 m (outer face), position_m: [0, -10, 45], outward: [0, -1, 0]}
  - {name: S47, part: portal beam left at x 8 m (outer face), position_m: [8, 10, 45], outward: [0, 1, 0]}
  - {name: S48, part: portal beam right at x 8 m (outer face), position_m: [8, -10, 45], outward: [0, -1, 0]}
  - {name: S49, part: A-frame post left at 55 m (outer face), position_m: [12, 5.75, 55], outward: [0, 1, 0]}
  - {name: S50, part: A-frame post right at 55 m (outer face), position_m: [12, -5.75, 55], outward: [0, -1, 0]}
  - {name: S51, part: A-frame post left at 62 m (outer face), position_m: [12, 5.75, 62], outward: [0, 1, 0]}
  - {name: S52, part: A-frame post right at 62 m (outer face), position_m: [12, -5.75, 62], outward: [0, -1, 0]}
  - {name: S53, part: machinery house left wall (outer face), position_m: [-31, 5.75, 52.5], outward: [0, 1, 0]}
  - {name: S54, part: machinery house right wall (outer face), position_m: [-31, -5.75, 52.5], outward: [0, -1, 0]}
  - {name: S55, part: sill beam waterside at y -4 m (outer face), position_m: [15.75, -4, 12], outward: [1, 0, 0]}
  - {name: S56, part: sill beam landside at y -4 m (outer face), position_m: [-15.75, -4, 12], outward: [-1, 0, 0]}
  - {name: S57, part: sill beam waterside at y 4 m (outer face), position_m: [15.75, 4, 12], outward: [1, 0, 0]}
  - {name: S58, part: sill beam landside at y 4 m (outer face), position_m: [-15.75, 4, 12], outward: [-1, 0, 0]}
  - {name: S59, part: sill beam waterside at y 0 m (outer face), position_m: [15.75, 0, 12], outward: [1, 0, 0]}
  - {name: S60, part: sill beam landside at y 0 m (outer face), position_m: [-15.75, 0, 12], outward: [-1, 0, 0]}

camera:                     # the same 1-inch camera as the portal crane's
  chip_width_mm: 13.2
  chip_height_mm: 8.8
  focal_length_mm: 24.0
  required_fov_width_m: 3.2

vehicle:
  max_speed_m_s: 3.0
  max_acceleration_m_s2: 2.0
  battery:                  # 15 minutes of hover, 25 % kept at landing; the power model's defaults
    endurance_s: 900
    reserve: 0.25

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
  optimise_order: true      # the tour on A* flight times (mission/planning/tour.py)
