# Unsafe: drone 3 flies at 100 + 60 = 160 m (max 150 m) from t = 0. Trips altitude (3) at t = 0.
version: 1
name: too high
drones: 4
altitude_m: 100
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 60], [10, 10, 0]]}
duration_s: 30
