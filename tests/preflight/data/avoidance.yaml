# Unsafe: rho_min 0.4 m is below two vehicle radii (2 x 0.25 m). Trips avoidance.
version: 1
name: rho_min too small
drones: 4
altitude_m: 10
controller:
  avoidance: {rho_min: 0.4, d: 3.0}
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
