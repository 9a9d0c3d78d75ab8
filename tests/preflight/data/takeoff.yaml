# Unsafe: start slots of drones 1 and 2 are 2 m apart side by side (min 3 m). Trips takeoff (1, 2) at t = 0.
version: 1
name: slots too close
drones: 4
altitude_m: 10
initial: [[0, 0, 0], [2, 0, 0], [0, 10, 0], [10, 10, 0]]
formations:
  - {t: 0, offsets: [[0, 0, 0], [3.5, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
