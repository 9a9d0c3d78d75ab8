# The seed paper's simulation scenario, exactly as its Tables 1 and 2 specify.
# Three drones, directed strongly connected ring (Table 1), triangle offsets (Table 2),
# k1 = 0.85, k2 = 2.56, b = 10, rho_min = 1 m, d = 3 m, delta = 1; consensus only (no anchoring).
version: 1
name: Paper triangle (seed Tables 1-3)
drones: 3
initial: [[0.0, 0.0], [5.0, 0.0], [2.5, 4.33]]         # Table 2, show frame, m (planar: z = 0)
graph:
  kind: explicit
  edges: [[1, 3], [2, 1], [3, 2]]                      # Table 1: 1 <- 3, 2 <- 1, 3 <- 2
controller:
  k1: 0.85
  k2: 2.56
  avoidance: {enabled: true, b: 10, rho_min: 1.0, d: 3.0, delta: 1.0}
  anchoring: {enabled: false}                          # the paper has no virtual leader
limits: {max_speed_m_s: 8, max_accel_m_s2: 4}          # vehicle limits (not in the paper)
formations:
  - {t: 0, offsets: [[0.0, 0.0], [10.0, 0.0], [5.0, 8.66]]}   # Table 2, desired h
duration_s: 30
altitude_m: 5                                          # flying height of the plane (fly only)
safety:
  min_distance_m: 1.0                                  # the paper's rho_min (3 drones, 5 m apart)
lights:
  - {t: 0, rgb: [255, 255, 255]}
