# Unsafe: drones 1 and 2 cross 0.3 m apart at t = 15.125 s, half-way between two 4 fps samples (15.0, 15.25) where they are 0.98 m apart: a sampled check with min 0.5 m misses it. Trips min_distance (1, 2) at t = 15.125.
version: 1
name: close pass between samples
drones: 2
altitude_m: 10
controller:
  avoidance: {enabled: false}
safety: {min_distance_m: 0.5, vehicle_radius_m: 0.1}
formations:
  - {t: 0, hold_s: 5.125, offsets: [[-20, 0, 0], [20, 0.3, 0]]}
  - {t: 25.125, offsets: [[20, 0, 0], [-20, 0.3, 0]]}
duration_s: 30
