# Unsafe: drone 1 flies 120 m in 20 s (peak 11.25 m/s > 8 m/s) at t = 15. Trips horizontal_speed (1) at t = 15.
version: 1
name: too fast sideways
drones: 4
altitude_m: 10
formations:
  - {t: 0, hold_s: 5, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 25, offsets: [[-120, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
