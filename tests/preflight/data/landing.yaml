# Unsafe: drone 2 ends 4 m above and 2 m beside drone 1 (3D distance 4.5 m, fine in the air), but
# everyone lands straight down at the end: trips landing (1, 2) at t = 30.
version: 1
name: stacked ending
drones: 4
altitude_m: 10
initial: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]
formations:
  - {t: 0, hold_s: 2, offsets: [[0, 0, 0], [10, 0, 4], [0, 10, 0], [10, 10, 0]]}
  - {t: 22, offsets: [[0, 0, 0], [2, 0, 4], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
