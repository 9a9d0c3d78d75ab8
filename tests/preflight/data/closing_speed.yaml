# Unsafe: drones 1 and 2 pass 3.2 m apart at 15 m/s relative speed (t = 15): closing at ~9 m/s inside d + 1 m; d - rho_min = 2 m allows 5.66 m/s. Trips closing_speed (1, 2).
version: 1
name: closing too fast
drones: 2
altitude_m: 10
formations:
  - {t: 0, hold_s: 5, offsets: [[-40, 0, 0], [40, 3.2, 0]]}
  - {t: 25, offsets: [[40, 0, 0], [-40, 3.2, 0]]}
duration_s: 30
