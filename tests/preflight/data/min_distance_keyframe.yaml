# Unsafe: drone 2 parks 2 m from drone 1 (min 3 m) at t = 20 s for 4 s, then moves back out (so
# the show still ends spread out for landing). Trips min_distance (1, 2) at t = 20.
version: 1
name: too close
drones: 4
altitude_m: 10
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 20, hold_s: 4, offsets: [[0, 0, 0], [2, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 30, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
