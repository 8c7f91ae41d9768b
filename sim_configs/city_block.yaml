# A 128 m x 128 m crop of the MovingAI Berlin_0_512 street map (rows 200..327, columns
# 120..247; 1 m cells): fly between the buildings from one street corner to another and land.
# (Not RTL: RTL flies a straight line home at the RTL altitude, through the buildings of this
# 2-D map.)
name: city_block
description: Street canyon flight through a Berlin city block (MovingAI crop)
map: maps/city_block.map
resolution_m: 1.0
georef:
  origin_lat_deg: 52.5200
  origin_lon_deg: 13.4050
  rotation_deg: 0
  home_alt_amsl_m: 34
drone:
  radius_m: 0.5
  safety_margin_m: 1.5
  cruise_speed_m_s: 6
  max_accel_m_s2: 3
  altitude_m: 15
inflation:
  mode: local
  edge: wall
start: [2, 2]
goals:
  - [120, 120]
firmware: ardupilot
end_action: land
link:
  profile: ardupilot
