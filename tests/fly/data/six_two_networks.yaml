# Six drones on two MAVLink networks (sysids 1..3 on each), anchored, 8 s: a 5 m grid widening to 6 m.
version: 1
name: Six on two networks (fly tests)
drones: 6
initial: [[0, 0], [5, 0], [10, 0], [0, 5], [5, 5], [10, 5]]
graph: {kind: knn, k: 3}
controller:
  gains: auto
  avoidance: {enabled: true, b: 10, rho_min: 1.5, d: 3.0, delta: 1.0}
  anchoring: {enabled: true, k_p: 1.0, pinned: all}
limits: {max_speed_m_s: 5, max_accel_m_s2: 3, max_vertical_speed_m_s: 2}
altitude_m: 4
formations:
  - {t: 0, hold_s: 1, offsets: [[0, 0], [5, 0], [10, 0], [0, 5], [5, 5], [10, 5]]}
  - {t: 6, offsets: [[-1, -1], [5, -1], [11, -1], [-1, 6], [5, 6], [11, 6]]}
duration_s: 8
safety:
  min_distance_m: 1.5
