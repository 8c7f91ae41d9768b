# The default scenario of `missionctl demo`: the warehouse of warehouse.yaml with 1.5x wider
# aisles (the same map read at 0.75 m cells: a 45 m x 30 m hall, 3 m aisles, 1.5 m racks), one
# flight from the loading dock into aisle 2, landing there.
# Why not warehouse.yaml: its route turns back at each goal (174-180 degrees, a stop), and
# PX4 1.15.2's stops are not measured at a load that measures the firmware yet
# (missions/envelopes/px4-1.15.2.json, README "Tracking envelope on PX4 SITL"), so
# `missionctl plan warehouse` refuses it (exit 3). One goal has no stop; the wider aisles leave
# a 0.25 m drone room for the measured corner deviations (README "Safety guarantees").
name: warehouse_wide
description: From the loading dock into aisle 2 of a warehouse with 3 m aisles, landing there
map: maps/warehouse.map
resolution_m: 0.75
georef:
  origin_lat_deg: 47.397698165   # the start cell is PX4 SITL's default home, as in warehouse.yaml
  origin_lon_deg: 8.545579095
  rotation_deg: 0
  home_alt_amsl_m: 488.0
drone:
  radius_m: 0.25                 # 250-size quad, props included
  safety_margin_m: 0.35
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
