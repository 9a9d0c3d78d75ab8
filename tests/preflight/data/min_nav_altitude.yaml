# Unsafe: the show flies at 1 m and drone 1 moves sideways 10 m (peak at t = 15). Trips min_nav_altitude (1) at t = 15.
version: 1
name: sideways near the ground
drones: 4
altitude_m: 1
formations:
  - {t: 0, hold_s: 5, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 25, offsets: [[-10, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
