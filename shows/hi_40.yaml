# 40 drones: a ground grid, a vertical circle, the text "HI!" and a landing grid.
# Every transition is planned (t: auto) and every assignment optimal (assign: auto); no
# coordinate is written by hand. See docs/authoring.md, which builds this show step by step.
version: 1
name: HI! (40 drones)
drones: 40
graph: {kind: knn, k: 6}
controller:
  gains: auto
  anchoring: {enabled: true, k_p: 1.0}
# limits: what the vehicles can do. Both autopilots descend at 1.5 m/s by default (PX4
# MPC_Z_VEL_MAX_DN, ArduCopter WPNAV_SPEED_DN), below safety.allowed_vertical_speed_m_s (2 m/s): t: auto
# plans within it, so the vehicles are never asked for more than they fly.
limits: {max_speed_m_s: 8, max_vertical_speed_m_s: 1.5, max_accel_m_s2: 4}
altitude_m: 5
formations:
  # the ground slots: the first formation at z = 0 is where the drones stand
  - {t: 0, shape: {kind: grid, spacing_m: 5, columns: 8}, hold_s: 2}
  # pass_margin_m: room for the flown vehicles' tracking error where drones pass mid-move, the
  # largest measured in full-state flight on the emulator (ArduCopter 0.43-0.44 m, PX4 0.31-0.34 m;
  # docs/flying.md); the formations are spaced for it too (circle 5.0 m, text 3.95 m apart).
  - t: auto
    assign: auto
    pass_margin_m: 0.45
    shape: {kind: circle, radius_m: 32, plane: xz, center: [0, 0, 33]}
    hold_s: 5
  - t: auto
    assign: auto
    pass_margin_m: 0.45
    shape: {kind: text, text: "HI!", weight: bold, height_m: 26, plane: xz, center: [0, 0, 33]}
    hold_s: 8
  - t: auto
    assign: auto
    pass_margin_m: 0.45
    shape: {kind: grid, spacing_m: 5, columns: 8}
    hold_s: 2
lights:
  - {t: 0, rgb: [255, 255, 255]}
  - {formation: 1, t: 0, gradient: {axis: z, low: [0, 80, 255], high: [255, 0, 160]}, fade_s: 3}
  - {formation: 2, t: 0, rgb: [255, 200, 0], fade_s: 2}
  - {formation: 2, t: 4, rgb: [255, 200, 0], blink: {period_s: 1, on_s: 0.5}}
  - {formation: 3, t: 0, rgb: [255, 255, 255], fade_s: 3}
duration_s: auto
origin: {lat: 47.397742, lon: 8.545594, alt_m: 488, heading_deg: 0}
safety:
  geofence: {polygon: [[-60, -40], [60, -40], [60, 40], [-60, 40]], ceiling_m: 80, margin_m: 2}
