# The default scenario of `missionctl demo`: the warehouse of warehouse.yaml read at 1 m cells
# (a 60 m x 40 m hall, 4 m aisles, 2 m racks), one flight from the loading dock into aisle 2,
# landing there.
# Why not warehouse.yaml: its route turns back at each goal (174-180 degrees, a stop), and its
# 2 m aisles leave no room for what PX4 1.15.2 flies: the measured envelope bounds PX4's
# deviation from the planned legs at about 1.0-1.4 m at a corner and 0.76 m on a straight leg
# (99 % bounds over repeated SIH flights: missions/envelopes/px4-1.15.2.json, README "Tracking
# envelope on PX4 SITL"). The safety margin covers it: 1 m on a 0.25 m drone keeps the route
# in the middle of the 4 m aisles, where the builder's worst case under the envelope is 0.43 m.
name: warehouse_wide
description: From the loading dock into aisle 2 of a warehouse with 4 m aisles, landing there
map: maps/warehouse.map
resolution_m: 1.0
georef:
  origin_lat_deg: 47.397654320   # the start cell is PX4 SITL's default home, as in warehouse.yaml
  origin_lon_deg: 8.545564193
  rotation_deg: 0
  home_alt_amsl_m: 488.0
drone:
  radius_m: 0.25                 # 250-size quad, props included
  safety_margin_m: 1.0              # covers PX4's measured tracking error (header)
  cruise_speed_m_s: 2.0
  max_accel_m_s2: 2.0
  altitude_m: 2.5                # below the rack tops: the map is the obstacle layer at this height
inflation:
  mode: local
  edge: open
start: [4, 20]                   # loading dock
goals:
  - [45, 13]                     # aisle 2, east block
firmware: px4
end_action: land
hold_s: 1
link:
  connect: udpout:127.0.0.1:14550
  profile: px4
