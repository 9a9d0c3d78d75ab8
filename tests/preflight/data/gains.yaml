# Unsafe: consensus gains k1 = 0.001, k2 = 0.05 decay far too slowly. Trips gains.
version: 1
name: sluggish gains
drones: 4
altitude_m: 10
controller:
  k1: 0.001
  k2: 0.05
  anchoring: {enabled: false}
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
