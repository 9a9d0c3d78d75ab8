# The paper triangle, short: 3 drones, directed ring, consensus + avoidance, 12 s, at 4 m.
version: 1
name: Triangle short (fly tests)
drones: 3
initial: [[0.0, 0.0], [5.0, 0.0], [2.5, 4.33]]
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
  - {t: 0, offsets: [[0.0, 0.0], [6.0, 0.0], [3.0, 5.2]]}
duration_s: 9
altitude_m: 4
safety:
  min_distance_m: 1.0
lights:
  - {t: 0, rgb: [255, 255, 255]}
  - {t: 4, rgb: [255, 0, 0]}
