# Antipodal swap: 12 drones on a circle of radius 10 m each fly to the diametrically opposite
# point. Every reference path crosses the centre at the same instant (t = 12 s), so the
# consensus-only law (showctl simulate --no-avoidance) flies them into each other; the switched
# law (APF repulsion + the paper's tangential term, which makes everyone turn right) has to
# resolve the jam. Anchored to the absolute reference (all pinned, k_p = 1), gains designed.
version: 1
name: Antipodal swap, 12 drones
drones: 12
initial: [[10.0, 0.0, 0.0], [8.66, 5.0, 0.0], [5.0, 8.66, 0.0], [0.0, 10.0, 0.0],
          [-5.0, 8.66, 0.0], [-8.66, 5.0, 0.0], [-10.0, 0.0, 0.0], [-8.66, -5.0, 0.0],
          [-5.0, -8.66, 0.0], [0.0, -10.0, 0.0], [5.0, -8.66, 0.0], [8.66, -5.0, 0.0]]
graph: {kind: ring}
controller:
  gains: auto
  avoidance: {enabled: true, b: 10, rho_min: 1.0, d: 3.0, delta: 1.0}
  anchoring: {enabled: true, k_p: 1.0, pinned: all}
limits: {max_speed_m_s: 4, max_accel_m_s2: 3}
formations:
  - {t: 0, hold_s: 2, shape: {kind: circle, radius_m: 10, phase_deg: 0}}
  - {t: 22, shape: {kind: circle, radius_m: 10, phase_deg: 180}}
duration_s: 40
altitude_m: 10
safety:
  min_distance_m: 1.0
