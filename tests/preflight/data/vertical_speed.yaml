# Unsafe: drone 4 climbs 40 m in 20 s (peak 3.75 m/s > 2 m/s) at t = 15. Trips vertical_speed (4) at t = 15.
version: 1
name: too fast up
drones: 4
altitude_m: 10
formations:
  - {t: 0, hold_s: 5, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 25, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 40]]}
duration_s: 30
