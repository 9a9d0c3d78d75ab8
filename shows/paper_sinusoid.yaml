# Time-varying formation with sinusoidal motion (the seed paper's Table 4).
# The paper does not give Table 4's scenario; this keeps everything of Tables 1-2 (graph, gains,
# avoidance, initial positions, triangle offsets) and adds to every offset a sinusoid of 2 m
# amplitude along x and 1 m along y, period 10 s, with phases 0/120/240 degrees, so the triangle
# both translates and deforms while the drones must track it (our choice, documented).
version: 1
name: Paper sinusoid (seed Table 4)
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
  - {t: 0, offsets: [[0.0, 0.0], [10.0, 0.0], [5.0, 8.66]]}
motions:
  - kind: sinusoid
    amplitude_m: [2.0, 1.0, 0.0]
    period_s: 10
    phase_deg: [0, 120, 240]
    t_start_s: 10
    ramp_s: 3                # 3 s envelope ramps keep the peak reference accel < 4 m/s^2
duration_s: 40
altitude_m: 5
safety:
  min_distance_m: 1.0
