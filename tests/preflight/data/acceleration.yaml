# Unsafe: drone 3 moves 3 m in 2 s (peak 4.33 m/s^2 > 4) at t = 5.42 and 6.58 (x = 0.211, 0.789 of the move). Trips acceleration (3).
version: 1
name: too hard
drones: 4
altitude_m: 10
formations:
  - {t: 0, hold_s: 5, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 7, offsets: [[0, 0, 0], [10, 0, 0], [-3, 10, 0], [10, 10, 0]]}
duration_s: 12
