# Unsafe: a 1000 s show on a 900 s battery. Trips battery.
version: 1
name: too long
drones: 4
altitude_m: 10
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 1000
