# Unsafe: drone 1 leaves the fence polygon (+-30 m, margin 2 m) and ends 10 m outside at t = 25. Trips geofence (1) at t = 25.
version: 1
name: out of the fence
drones: 4
altitude_m: 10
safety:
  geofence: {polygon: [[-30, -30], [30, -30], [30, 30], [-30, 30]], margin_m: 2}
formations:
  - {t: 0, hold_s: 5, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
  - {t: 25, offsets: [[-40, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
