# The short triangle inside a geofence (show frame) 4 m beyond the formation: fly tests blow a
# drone out of it with an overpowering wind and expect it to land.
version: 1
name: Triangle geofence (fly tests)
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
  - {t: 0, offsets: [[0.0, 0.0], [5.0, 0.0], [2.5, 4.33]]}
duration_s: 20
altitude_m: 4
safety:
  min_distance_m: 1.0
  geofence: {polygon: [[-4, -4], [9, -4], [9, 8.5], [-4, 8.5]], ceiling_m: 30, margin_m: 1.0}
  geofence_action: land-vehicle
