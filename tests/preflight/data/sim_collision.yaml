# Unsafe in flight only: the reference is safe, but the drones start on each other's slots' far side and, with avoidance off, fly through each other. Trips sim_collision and sim_min_distance (1, 2).
version: 1
name: collide on the way
drones: 2
altitude_m: 10
initial: [[10, 0.2, 0], [0, 0, 0]]
controller:
  avoidance: {enabled: false}
safety: {slot_tolerance_m: 20}
formations:
  - {t: 0, offsets: [[0, 0, 0], [10, 0, 0]]}
duration_s: 20
