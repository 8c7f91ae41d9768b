# One 1.5 m door (3 cells) in a wall across a 20 m x 12 m room (40 x 24 cells of 0.5 m). The
# drone (0.6 m wide) fits through the door with 0.45 m to spare each side, but its full safety
# distance D = 0.8 m does not (the door's centre line has 0.75 m clearance, 2 D = 1.6 m would
# be needed): `uniform` inflation closes the door (no path), `obstacle` and `local` keep its
# centre line open while the rest of the room keeps the full margin.
name: narrow_passage
description: A door narrower than 2 D but wider than the drone
map: narrow_passage.map
resolution_m: 0.5
georef:
  origin_lat_deg: 52.5163          # Berlin, Pariser Platz
  origin_lon_deg: 13.3777
  home_alt_amsl_m: 34
drone:
  radius_m: 0.3
  safety_margin_m: 0.5
  cruise_speed_m_s: 1.5
  max_accel_m_s2: 1.5
  altitude_m: 2
inflation:
  mode: local
  edge: open
  compare: [uniform, obstacle]
start: [5, 4]
goals:
  - [34, 19]
firmware: ardupilot
end_action: land
link:
  profile: ardupilot
