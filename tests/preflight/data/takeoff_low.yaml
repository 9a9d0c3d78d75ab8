# Unsafe: the show flies at 2 m and drone 2's start slot is 5 m from its first show position: it would move sideways at 2 m, below the 2.5 m minimum navigation altitude. Trips takeoff (2) at t = 0.
version: 1
name: sideways at takeoff height
drones: 4
altitude_m: 2
initial: [[0, 0, 0], [15, 0, 0], [0, 10, 0], [10, 10, 0]]
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]]}
duration_s: 30
