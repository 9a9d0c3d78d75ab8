# defect: an alias without its anchor
version: 1
name: broken example
drones: 3
initial: *rows
graph:
  kind: explicit
  edges: [[1, 3], [2, 1], [3, 2]]
controller:
  k1: 0.85
  k2: 2.56
  avoidance: {enabled: true, b: 10, rho_min: 1.0, d: 3.0, delta: 1.0}
  anchoring: {enabled: false}
limits: {max_speed_m_s: 8, max_accel_m_s2: 4}
formations:
  - {t: 0, offsets: [[0, 0], [10, 0], [5, 8.66]]}
  - {t: 10, offsets: [[0, 0], [8, 0], [4, 7]]}
duration_s: 30
