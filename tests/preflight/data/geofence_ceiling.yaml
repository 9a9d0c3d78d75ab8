# Unsafe: the show flies at 19 m, above the fence ceiling 20 m less its 2 m margin, from t = 0. Trips geofence (1, 2, 3, 4) at t = 0.
version: 1
name: above the fence ceiling
drones: 4
altitude_m: 19
safety:
  geofence: {ceiling_m: 20, margin_m: 2}
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
