# The paper's Figure 4/5 example: a 10 x 10 grid with three 1 x 1 obstacles at (0,2), (4,2),
# (6,8) and an irregular obstacle around (2,5..7). With inflation coefficient 1 the band closes
# the channel beside the irregular obstacle; the paper lowers the coefficient to 0.5 to keep a
# one-cell channel open. Cells are 1 m; D = 1 m, r = 0.4 m (k >= 0.4).
name: paper_figure5
description: The paper's Figure 4/5 inflation example (10 x 10 cells)
map: paper_figure5.map
resolution_m: 1.0
drone:
  radius_m: 0.4
  safety_margin_m: 0.6
  cruise_speed_m_s: 1.5
  max_accel_m_s2: 1.5
  altitude_m: 3
inflation:
  mode: obstacle
  edge: open
  compare: [uniform, local]
start: [0, 9]
goals:
  - [3, 0]
firmware: px4
end_action: land
