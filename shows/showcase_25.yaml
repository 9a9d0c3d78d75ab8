# A realistic 3D show: 25 drones, ground grid -> circle -> sphere -> grid, with colours.
# Offsets were generated from showctl's shapes (grid 5 m, circle r 16 m at z 4, Fibonacci sphere
# r 8 m at z 8) and assigned drone-to-slot by optimal assignment (scipy linear_sum_assignment on
# squared distances), so the straight min-jerk transitions keep every pair >= 3.1 m apart.
# Transitions of 16 s keep vertical speed <= 2 m/s (Skybrush defaults).
version: 1
name: Showcase 25 (grid, circle, sphere)
drones: 25                       # start slots: the first formation on the ground (z = 0)
graph: {kind: knn, k: 6}        # undirected 6 nearest in the first formation
controller:
  gains: auto                    # designed on the spectrum of L + diag(pin)
  avoidance: {enabled: true, b: 10, rho_min: 1.5, d: 3.0, delta: 1.0}
  anchoring: {enabled: true, k_p: 1.0, pinned: all}
limits: {max_speed_m_s: 6, max_accel_m_s2: 3, max_vertical_speed_m_s: 2.5}
altitude_m: 10                   # the show plane z = 0 flies at 10 m
origin: {lat: 47.397742, lon: 8.545594, alt_m: 488.0, heading_deg: 30}
formations:
  - t: 0
    hold_s: 4
    offsets:
        - [-10, -10, 0]
        - [-5, -10, 0]
        - [0, -10, 0]
        - [5, -10, 0]
        - [10, -10, 0]
        - [-10, -5, 0]
        - [-5, -5, 0]
        - [0, -5, 0]
        - [5, -5, 0]
        - [10, -5, 0]
        - [-10, 0, 0]
        - [-5, 0, 0]
        - [0, 0, 0]
        - [5, 0, 0]
        - [10, 0, 0]
        - [-10, 5, 0]
        - [-5, 5, 0]
        - [0, 5, 0]
        - [5, 5, 0]
        - [10, 5, 0]
        - [-10, 10, 0]
        - [-5, 10, 0]
        - [0, 10, 0]
        - [5, 10, 0]
        - [10, 10, 0]
  - t: 20
    hold_s: 5
    offsets:
        - [-11.314, -11.314, 4]
        - [-8.145, -13.772, 4]
        - [-0.503, -15.992, 4]
        - [7.264, -14.256, 4]
        - [10.581, -12.002, 4]
        - [-15.365, -4.464, 4]
        - [-13.772, -8.145, 4]
        - [3.49, -15.615, 4]
        - [13.233, -8.993, 4]
        - [15.054, -5.42, 4]
        - [-15.992, -0.503, 4]
        - [-15.615, 3.49, 4]
        - [-4.464, -15.365, 4]
        - [15.803, 2.503, 4]
        - [15.929, -1.506, 4]
        - [-14.256, 7.264, 4]
        - [-8.993, 13.233, 4]
        - [2.503, 15.803, 4]
        - [12.642, 9.807, 4]
        - [14.684, 6.354, 4]
        - [-12.002, 10.581, 4]
        - [-5.42, 15.054, 4]
        - [-1.506, 15.929, 4]
        - [6.354, 14.684, 4]
        - [9.807, 12.642, 4]
  - t: 41
    hold_s: 5
    offsets:
        - [-1.408, -1.742, 0.32]
        - [-2.882, -4.745, 13.76]
        - [0.157, -7.578, 10.56]
        - [0.812, -2.088, 15.68]
        - [4.418, -6.639, 7.36]
        - [-6.282, -2.114, 3.52]
        - [-6.227, -4.982, 8.64]
        - [1.304, -5.397, 2.24]
        - [5.342, -3.923, 12.48]
        - [6.417, -2.843, 4.16]
        - [-6.977, -0.758, 11.84]
        - [-7.667, 1.892, 6.72]
        - [-2.452, -7.172, 5.44]
        - [3.757, 0.566, 0.96]
        - [7.879, -0.528, 9.28]
        - [-3.408, 1.681, 15.04]
        - [-5.363, 5.617, 9.92]
        - [1.23, 7.905, 8]
        - [6.817, 3.721, 6.08]
        - [4.609, 1.342, 14.4]
        - [-3.983, 2.679, 1.6]
        - [-2.937, 6.718, 4.8]
        - [-1.196, 6.03, 13.12]
        - [2.972, 5.381, 2.88]
        - [4.84, 5.508, 11.2]
  - t: 62
    offsets:
        - [0, 0, 0]
        - [-5, -5, 0]
        - [0, -10, 0]
        - [0, -5, 0]
        - [10, -10, 0]
        - [-10, -5, 0]
        - [-10, -10, 0]
        - [5, -10, 0]
        - [5, -5, 0]
        - [10, -5, 0]
        - [-10, 0, 0]
        - [-10, 5, 0]
        - [-5, -10, 0]
        - [5, 0, 0]
        - [10, 0, 0]
        - [-5, 0, 0]
        - [-10, 10, 0]
        - [0, 10, 0]
        - [10, 5, 0]
        - [5, 5, 0]
        - [-5, 5, 0]
        - [-5, 10, 0]
        - [0, 5, 0]
        - [5, 10, 0]
        - [10, 10, 0]
duration_s: 68
lights:
  - {t: 0, rgb: [255, 255, 255]}
  - {t: 20, rgb: [0, 80, 255], fade_s: 8}
  - {t: 41, rgb: [255, 0, 40], fade_s: 8}
  - {t: 62, rgb: [255, 255, 255], fade_s: 6}
safety:
  min_distance_m: 3.0
  geofence: {polygon: [[-40, -40], [40, -40], [40, 40], [-40, 40]], ceiling_m: 60, margin_m: 2}
