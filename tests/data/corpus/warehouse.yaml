# The bundled default scenario for `missionctl demo`: a quadrotor inspects two rack aisles of a
# 30 m x 20 m warehouse (60 x 40 cells of 0.5 m) and flies back to the loading dock to land.
# The way back is a planned leg (the last goal), not RTL: RTL flies a straight line at the
# RTL altitude, which indoors would cross the racks.
name: warehouse
description: Two-stop rack inspection in a small warehouse, back to the dock
map: warehouse.map
resolution_m: 0.5
georef:
  origin_lat_deg: 47.397742      # PX4 SITL's default home (Zurich)
  origin_lon_deg: 8.545594
  rotation_deg: 0
  home_alt_amsl_m: 488.0
drone:
  radius_m: 0.25                 # 250-size quad, props included
  safety_margin_m: 0.35          # D = 0.6 m: the aisles (2 m) keep the full margin
  cruise_speed_m_s: 2.0
  max_accel_m_s2: 2.0
  altitude_m: 2.5                # below the rack tops: the map is the obstacle layer at this height
inflation:
  mode: local
  edge: open
start: [4, 20]                   # loading dock
goals:
  - [45, 13]                     # aisle 2, east block
  - [25, 25]                     # aisle 4, west block
  - [5, 20]                      # back to the loading dock
firmware: px4
end_action: land
hold_s: 1
link:
  connect: udpout:127.0.0.1:14550
  profile: px4
