name: signed
map: figure5.map
resolution_m: 2.0
drone: {radius_m: 0.4, safety_margin_m: 0.6, altitude_m: 15, cruise_speed_m_s: 4}
inflation: {mode: obstacle, edge: wall, compare: [uniform, local]}
start: [0, 0]
goals: [[9, 9], [0, 9]]
firmware: ardupilot
end_action: rtl
link:
  connect: udpout:127.0.0.1:14550
  signing_key: 000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f
  loss: 0.1
  seed: 3
