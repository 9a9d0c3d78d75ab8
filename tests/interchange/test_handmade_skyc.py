"""A .skyc file written byte by byte from Skybrush's documented format (not by showctl's writer),
imported: positions from the Bezier formula, colours from the bytecode, frames from the location.
"""

from __future__ import annotations

import base64
import json
import zipfile
from pathlib import Path

import numpy as np

from showctl.show import load_show

from .conftest import cli

# drone A: inline trajectory, takeoffTime 2 s: holds (1, 2, 0) until t = 2, then a cubic segment
# to (1, 2, 6) at t = 2 + 4 with control points (1, 2, 0) and (1, 2, 6) (a smooth vertical climb),
# then a linear segment to (5, 2, 6) at t = 2 + 10.
TRAJ_A = {
    "version": 1,
    "takeoffTime": 2,
    "points": [[0, [1, 2, 0], []], [4, [1, 2, 6], [[1, 2, 0], [1, 2, 6]]], [10, [5, 2, 6]]],
}
# drone B (by $ref): quadratic segment from (-3, 0, 0) to (-3, 4, 5) over [0, 8] via (-3, 0, 5)
TRAJ_B = {"version": 1, "points": [[0, [-3, 0, 0]], [8, [-3, 4, 5], [[-3, 0, 5]]]]}

# lights A: SET_COLOR red for 50 frames (1 s), FADE_TO_COLOR blue over 100 frames (2 s),
# SLEEP 150 frames (3 s: blue holds; 150 = 0x96 0x01 as a varint), SET_GRAY 128 for 1 frame, END
LIGHTS_A = bytes([0x04, 255, 0, 0, 50, 0x08, 0, 0, 255, 100, 0x02, 0x96, 0x01, 0x05, 128, 1, 0x00])
# lights B: LOOP_BEGIN 3 { SET_WHITE 25 frames, SET_BLACK 25 frames } LOOP_END, then
# FADE_TO_COLOR (0, 200, 0) over 300 frames (6 s; duration 300 = 0xAC 0x02 as a varint), END
LIGHTS_B = bytes([0x0C, 3, 0x07, 25, 0x06, 25, 0x0D, 0x08, 0, 200, 0, 0xAC, 0x02, 0x00])

SHOW_JSON = {
    "version": 1,
    "environment": {
        "type": "outdoor",
        # Skybrush Studio writes the origin as 1e-7 degrees and mm; the show's +X axis points
        # 90 degrees clockwise from north (east)
        "location": {"origin": [473977420, 85455940, 488000], "orientation": 90},
    },
    "settings": {"validation": {"minDistance": 2.5, "maxAltitude": 80, "maxVelocityXY": 6,
                                "maxVelocityZ": 2}},
    "swarm": {"drones": [
        {"type": "generic", "settings": {
            "name": "A", "home": [1, 2, 0], "trajectory": TRAJ_A,
            "lights": {"version": 1, "data": base64.b64encode(LIGHTS_A).decode()}}},
        {"type": "generic", "settings": {
            "name": "B", "home": [-3, 0, 0],
            "trajectory": {"$ref": "./drones/B/trajectory.json"},
            "lights": {"$ref": "./drones/B/lights.json"}}},
    ]},
    "meta": {"title": "Hand-made"},
}


def _bezier(p: list[list[float]], u: np.ndarray) -> np.ndarray:
    """Bezier curve of control points ``p`` at ``u`` (Bernstein form, any degree)."""
    from math import comb

    d = len(p) - 1
    pts = np.asarray(p, dtype=float)
    return sum(comb(d, k) * (1 - u)[:, None] ** (d - k) * u[:, None] ** k * pts[k]
               for k in range(d + 1))


def _write(path: Path) -> None:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("show.json", json.dumps(SHOW_JSON))
        z.writestr("drones/B/trajectory.json", json.dumps(TRAJ_B))
        z.writestr("drones/B/lights.json", json.dumps(
            {"version": 1, "data": base64.b64encode(LIGHTS_B).decode()}))


def test_handmade_skyc_imports(tmp_path: Path) -> None:
    src = tmp_path / "hand.skyc"
    _write(src)
    out = tmp_path / "hand.yaml"
    code, so, se = cli("import", str(src), "--out", str(out))
    assert code == 0, se
    assert cli("validate", str(out))[0] == 0
    show = load_show(out)
    assert show.n == 2 and show.altitude_m == 0.0 and show.name == "Hand-made"
    # frames: Skybrush (X, Y, Z) -> showctl (-Y, X, Z), heading = orientation
    assert show.origin is not None
    assert show.origin.heading_deg == 90.0
    assert abs(show.origin.lat_deg - 47.397742) < 1e-9 and abs(show.origin.alt_m - 488.0) < 1e-9
    np.testing.assert_allclose(show.initial_enu_m, [[-2, 1, 0], [0, -3, 0]], atol=1e-9)
    assert show.safety.min_distance_m == 2.5 and show.safety.max_altitude_m == 80
    # positions: drone A from the Bernstein form of its segments, with the takeoff offset
    t = np.arange(0.0, 12.0 + 1e-9, 0.05)
    want_a = np.empty((len(t), 3))
    for k, tk in enumerate(t):
        if tk <= 2:
            want_a[k] = [1, 2, 0]
        elif tk <= 6:
            want_a[k] = _bezier([[1, 2, 0], [1, 2, 0], [1, 2, 6], [1, 2, 6]],
                                np.array([(tk - 2) / 4]))[0]
        else:
            want_a[k] = _bezier([[1, 2, 6], [5, 2, 6]], np.array([(tk - 6) / 6]))[0]
    u = np.clip(t / 8.0, 0, 1)
    want_b = _bezier([[-3, 0, 0], [-3, 0, 5], [-3, 4, 5]], u)
    want = np.stack([want_a, want_b], axis=1)
    want_enu = np.stack([-want[..., 1], want[..., 0], want[..., 2]], axis=-1)
    h, _, _ = show.reference.sample(t)
    err = float(np.max(np.linalg.norm(h - want_enu, axis=-1)))
    assert err < 0.01, err
    assert "largest position deviation" in so
    # colours: A red, fading to blue over [1, 3], blue until 6, gray 128 after
    assert show.lights is not None
    np.testing.assert_array_equal(show.lights.rgb(0.5)[0], [255, 0, 0])
    np.testing.assert_array_equal(show.lights.rgb(2.0)[0], [128, 0, 128])
    np.testing.assert_array_equal(show.lights.rgb(4.0)[0], [0, 0, 255])
    np.testing.assert_array_equal(show.lights.rgb(6.5)[0], [128, 128, 128])
    # B: white/black every 0.5 s three times, then a fade to green over [3, 9]
    for tk, rgb in [(0.25, 255), (0.75, 0), (1.25, 255), (2.75, 0)]:
        np.testing.assert_array_equal(show.lights.rgb(tk)[1], [rgb] * 3)
    np.testing.assert_array_equal(show.lights.rgb(6.0)[1], [0, 100, 0])
    np.testing.assert_array_equal(show.lights.rgb(11.0)[1], [0, 200, 0])


def test_handmade_loop_blink_comes_back_as_a_blink(tmp_path: Path) -> None:
    """Both drones blink through a bytecode loop (LOOP_BEGIN 4 { SET_COLOR 10 frames, SET_BLACK
    15 frames } LOOP_END), each in its own colour, then white: one blink key (0.5 s, lit 0.2 s,
    a colour per drone), ended by the white key at 2 s."""
    import copy

    import yaml

    def prog(r: int, g: int, b: int) -> str:
        code = bytes([0x0C, 4, 0x04, r, g, b, 10, 0x06, 15, 0x0D, 0x07, 50, 0x00])
        return base64.b64encode(code).decode()

    doc = copy.deepcopy(SHOW_JSON)
    for d, rgb in zip(doc["swarm"]["drones"], [(255, 0, 0), (0, 0, 255)], strict=True):
        d["settings"]["lights"] = {"version": 1, "data": prog(*rgb)}
    src = tmp_path / "loop.skyc"
    with zipfile.ZipFile(src, "w") as z:
        z.writestr("show.json", json.dumps(doc))
        z.writestr("drones/B/trajectory.json", json.dumps(TRAJ_B))
    out = tmp_path / "loop.yaml"
    code, so, se = cli("import", str(src), "--out", str(out))
    assert code == 0, se
    assert "(1 blinking)" in so
    keys = yaml.safe_load(out.read_text(encoding="utf-8"))["lights"]
    assert keys[0] == {"t": 0.0, "rgb": [[255, 0, 0], [0, 0, 255]],
                       "blink": {"period_s": 0.5, "on_s": 0.2}}
    assert keys[1] == {"t": 2.0, "rgb": [255, 255, 255]}
