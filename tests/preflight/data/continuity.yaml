# Unsafe: a sinusoid without ramp and 90 deg phase starts at t = 10 s: every offset jumps by 1 m. Trips continuity (1, 2, 3, 4) at t = 10.
version: 1
name: jump
drones: 4
altitude_m: 10
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
motions:
  - {kind: sinusoid, amplitude_m: [1, 0, 0], period_s: 20, phase_deg: 90, t_start_s: 10}
duration_s: 30
