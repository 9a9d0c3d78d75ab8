# Unsafe: drone 2 descends to 5 - 8 = -3 m (below the ground) at t = 25. Trips ground (2) at t = 25.
version: 1
name: underground
drones: 4
altitude_m: 5
formations:
  - {t: 0, hold_s: 5, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 25, offsets: [[0, 0, 0], [10, 0, -8], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
