# Unsafe: d = 5 m but drones 1 and 2 stand 4 m apart in formation: avoidance would fight the formation. Trips avoidance_room (1, 2) at t = 0.
version: 1
name: no room for d
drones: 4
altitude_m: 10
controller:
  avoidance: {rho_min: 1.0, d: 5.0}
formations:
  - {t: 0, offsets: [[0, 0, 0], [4, 0, 0], [0, 12, 0], [12, 12, 0]]}
duration_s: 30
