# Two drones stacked in one column swap their vertical order between formations: B above A,
# side by side, then A above B. One set of return heights cannot serve both stacks (whichever
# drone returns higher climbs through the other somewhere), so the layered return is designed
# per formation and fly switches the heights in flight (docs/flying.md, the layered return).
version: 1
name: vertical swap (2 drones)
drones: 2
initial: [[0, 0, 0], [5, 0, 0]]
graph: {kind: complete}
controller:
  gains: auto
  anchoring: {enabled: true, k_p: 1.0}
limits: {max_speed_m_s: 4, max_vertical_speed_m_s: 1.5, max_accel_m_s2: 2}
altitude_m: 5
formations:
  - {t: 0, offsets: [[0, 0, 0], [5, 0, 0]], hold_s: 1}
  - {t: 12, offsets: [[5, 0, 2], [5, 0, 8]], hold_s: 3}     # B (2) over A (1), over B's spot
  - {t: 22, offsets: [[-5, 0, 5], [10, 0, 5]], hold_s: 2}   # side by side, 15 m apart
  - {t: 32, offsets: [[0, 0, 8], [0, 0, 2]], hold_s: 6}     # A over B, over A's spot
  - {t: 46, offsets: [[0, 0, 2], [5, 0, 2]], hold_s: 1}     # apart again, to land
duration_s: 47
origin: {lat: 47.397742, lon: 8.545594, alt_m: 488, heading_deg: 0}
