"""Blinks and fades through ``.skyc``: exported into Skybrush's LED bytecode and imported back to
the same colours at every 0.25 s sample and at every blink edge."""

from __future__ import annotations

import base64
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from showctl.show import load_show
from showctl.skybrush.lights import FPS, decode, frame_of

from .conftest import SMALL_SHOW, cli, colours

LIGHTS = """\
lights:
  - {t: 0, rgb: [255, 255, 255]}
  - {t: 2, rgb: [[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 200, 0]], fade_s: 1}
  - {t: 3, rgb: [255, 200, 0], blink: {period_s: 1, on_s: 0.5}}
  - {t: 7, rgb: [0, 0, 255], fade_s: 2, blink: {period_s: 0.5, on_s: 0.25}}
  - {t: 10, rgb: [[10, 20, 30], [200, 150, 100], [70, 80, 90], [255, 255, 0]], fade_s: 3}
  - {t: 12.345, rgb: [255, 0, 255], blink: {period_s: 0.3, on_s: 0.13}}
  - {t: 15, rgb: [0, 255, 0], fade_s: 1}
  - {t: 20, rgb: [255, 255, 255], blink: {period_s: 0.5, on_s: 0.25}}
duration_s: 25
"""
"""Blinks over a steady colour (3 s), through a fade to the next key (5-7 s), blinking while
fading per drone (7-10 s), blinking off the 20 ms grid (12.345 s, 0.3 s / 0.13 s: every edge off
the grid, through the fade of 14-15 s), and blinking to the end of the show (20-25 s)."""

BLINKS = [(3.0, 7.0, 1.0, 0.5), (7.0, 10.0, 0.5, 0.25), (12.345, 15.0, 0.3, 0.13),
          (20.0, 25.0, 0.5, 0.25)]
"""(from, until, period, on) of each blink of :data:`LIGHTS`."""


def _edges() -> list[tuple[float, bool]]:
    """Every blink edge (time, off from it on), computed here from :data:`BLINKS`."""
    out = []
    for t0, t1, period, on in BLINKS:
        m = 0
        while t0 + m * period < t1 - 1e-9:
            out.append((t0 + m * period, False))
            if t0 + m * period + on < t1 - 1e-9:
                out.append((t0 + m * period + on, True))
            m += 1
    return out


@pytest.fixture(scope="module")
def roundtrip(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    tmp = tmp_path_factory.mktemp("blinks")
    src = tmp / "blinks.yaml"
    src.write_text(SMALL_SHOW[: SMALL_SHOW.index("lights:")] + LIGHTS, encoding="utf-8")
    out = tmp / "blinks.skyc"
    code, so, se = cli("export", str(src), "--format", "skyc", "--out", str(out))
    assert code == 0, se
    yml = tmp / "back.yaml"
    code, imported, se = cli("import", str(out), "--out", str(yml))
    assert code == 0, se
    assert cli("validate", str(yml))[0] == 0
    with zipfile.ZipFile(out) as z:
        doc = json.loads(z.read("show.json"))
        programs = []
        for d in doc["swarm"]["drones"]:
            ref = d["settings"]["lights"]["$ref"].removeprefix("./")
            programs.append(base64.b64decode(json.loads(z.read(ref))["data"]))
    return {"a": load_show(src), "b": load_show(yml), "message": so, "programs": programs,
            "yaml": yml, "skyc": out, "tmp": tmp, "import_message": imported}


def _programs(skyc: Path) -> list[bytes]:
    with zipfile.ZipFile(skyc) as z:
        doc = json.loads(z.read("show.json"))
        return [base64.b64decode(json.loads(z.read(
            d["settings"]["lights"]["$ref"].removeprefix("./")))["data"])
            for d in doc["swarm"]["drones"]]


def test_same_colours_at_every_quarter_second(roundtrip):
    a, b = roundtrip["a"], roundtrip["b"]
    t = np.arange(0.0, a.duration_s + 1e-9, 0.25)
    ca, cb = colours(a, t), colours(b, t)
    assert (ca == 0).all(axis=-1).any(), "the samples see the blinks' dark halves"
    bad = np.flatnonzero(np.any(ca != cb, axis=(1, 2)))
    assert len(bad) == 0, [(float(t[k]), ca[k].tolist(), cb[k].tolist()) for k in bad[:5]]
    assert "colours read back equal at" in roundtrip["message"]


def test_same_colours_at_every_blink_edge(roundtrip):
    """At each edge on the 20 ms grid: the colour from the edge on, exactly (the show's colour
    at the edge instant); an edge off the grid is written at a neighbouring frame, so there the
    LEDs are on and off as in the show from 20 ms on either side."""
    a, b = roundtrip["a"], roundtrip["b"]
    edges = _edges()
    assert len(edges) == 8 + 12 + 18 + 20
    for e, off in edges:
        on_grid = abs(e * FPS - round(e * FPS)) < 1e-6
        got = b.lights.rgb(e)
        if on_grid:
            assert np.array_equal(got, a.lights.rgb(e)), (e, got, a.lights.rgb(e))
            assert (got == 0).all() == off or (a.lights.rgb(e) == 0).all(), e
            continue
        assert (a.lights.rgb(e + 0.021) == 0).all() == off, e
        for d in (0.021, -0.021):
            dark = (a.lights.rgb(e + d) == 0).all(axis=-1)
            np.testing.assert_array_equal((b.lights.rgb(e + d) == 0).all(axis=-1), dark)


def test_import_writes_the_blinks_back_as_blinks(roundtrip):
    """The programs' periodic on/off runs come back as the show's own blink keys: the same keys,
    times, fades and blinks as the file exported (8 keys, not one step key per edge); the blink
    off the grid (12.345 s, 0.3 s / 0.13 s) with the times the file plays it at (its edges on
    the 20 ms frames: 12.34 s, lit 0.14 s)."""
    import yaml

    keys = yaml.safe_load(Path(roundtrip["yaml"]).read_text(encoding="utf-8"))["lights"]
    want = yaml.safe_load(LIGHTS)["lights"]
    assert len(keys) == len(want)
    for got, w in zip(keys, want, strict=True):
        if w["t"] == 12.345:
            assert got["blink"]["period_s"] == 0.3 and got["t"] == 12.34
            assert got["blink"]["on_s"] == 0.14
            continue
        assert got["t"] == w["t"] and got.get("fade_s", 0) == w.get("fade_s", 0), (got, w)
        assert got.get("blink") == w.get("blink"), (got, w)
        assert got["rgb"] == w["rgb"], (got, w)
    assert "4 blinking" in roundtrip["import_message"]


def test_export_import_export_is_stable(roundtrip):
    """The imported show exports to the very same light programs, and imports again to the
    very same keys."""
    tmp = roundtrip["tmp"]
    again = tmp / "again.skyc"
    assert cli("export", str(roundtrip["yaml"]), "--format", "skyc", "--out", str(again))[0] == 0
    assert _programs(again) == roundtrip["programs"]
    yml2 = tmp / "again.yaml"
    assert cli("import", str(again), "--out", str(yml2))[0] == 0
    import yaml

    first = yaml.safe_load(Path(roundtrip["yaml"]).read_text(encoding="utf-8"))["lights"]
    assert yaml.safe_load(yml2.read_text(encoding="utf-8"))["lights"] == first


def test_bytecode_blinks_frame_by_frame(roundtrip):
    """The programs themselves: 3-7 s lit 25 frames, dark 25 frames, in the show's colour."""
    p = decode(roundtrip["programs"][0], "drone 1", 25.0)
    frames = np.arange(150, 350) / FPS
    rgb = p.limits(frames)[1]
    dark = np.all(rgb == 0, axis=1)
    want = np.array([math.fmod(t - 3.0, 1.0) >= 0.5 for t in frames])
    np.testing.assert_array_equal(dark, want)
    lit = rgb[(frames < 5.0) & ~dark]  # before the fade to key 7: the key's colour
    np.testing.assert_array_equal(lit, np.tile([255, 200, 0], (len(lit), 1)))


@pytest.mark.parametrize(("t_s", "frame"), [
    (3.0, 150),      # on the grid: exact
    (0.245, 12),     # 12.25 frames: the 0.25 s sample (12.5) after it stays after
    (0.255, 13),     # 12.75 frames: the sample before it stays before
    (0.334, 17),     # no sample within a frame: the nearest
    (0.33, 17),      # 16.5 frames, no sample: half-way goes to the later frame, as all alike
])
def test_frame_rounding_keeps_the_samples(t_s, frame):
    assert frame_of(t_s) == frame


def test_shipped_show_with_planned_times_blinks_and_content_colours(tmp_path: Path):
    """``shows/star_svg_25.yaml``: ``t: auto`` keys (off the 20 ms grid), SVG stroke colours, a
    gradient fade and a gradient blink: the same colours at every 0.25 s sample."""
    from .conftest import ROOT

    src = ROOT / "shows" / "star_svg_25.yaml"
    out = tmp_path / "star.skyc"
    code, so, se = cli("export", str(src), "--format", "skyc", "--out", str(out))
    assert code == 0, se
    assert "colours read back equal at" in so
    yml = tmp_path / "star.yaml"
    assert cli("import", str(out), "--out", str(yml))[0] == 0
    a, b = load_show(src), load_show(yml)
    assert a.lights is not None and a.lights.blink_period_s is not None
    assert any(abs(t * FPS - round(t * FPS)) > 1e-6 for t in a.lights.times_s.tolist())
    t = np.arange(0.0, a.duration_s + 1e-9, 0.25)
    np.testing.assert_array_equal(colours(b, t), colours(a, t))
    # the gradient blink comes back as one blink key (58.02 s, 0.5 s / 0.25 s: its fall at
    # 10 ms times, written at frames, snapped back), ended by the fade to white at 123.07 s
    assert b.lights is not None and b.lights.blink_period_s is not None
    k = int(np.flatnonzero(b.lights.blink_period_s > 0)[0])
    assert np.count_nonzero(b.lights.blink_period_s > 0) == 1
    assert (b.lights.times_s[k], b.lights.blink_period_s[k], b.lights.blink_on_s[k]) == \
        (58.02, 0.5, 0.25)
    assert (b.lights.times_s[k + 1], b.lights.fade_s[k + 1]) == (123.07, 3.0)
    # and the pinned fades (off the 20 ms grid) back as the show's own fades: the keys of the
    # show as planned (showctl plan), times, fades and blinks
    np.testing.assert_array_equal(b.lights.times_s, a.lights.times_s)
    np.testing.assert_array_equal(b.lights.fade_s, a.lights.fade_s)
    np.testing.assert_array_equal(b.lights.blink_period_s, a.lights.blink_period_s)


def test_csv_keeps_every_blink_edge_both_ways(tmp_path: Path):
    """Skybrush CSV rows carry their own times (Skybrush Studio's importer reads each row's
    timestamp and holds its colour until the next row), so the export adds a row at every
    colour edge, with the flown position at that instant: the import gets every edge exactly
    (to the ms; these are on it) and writes the four blinks, and the fades the rows sample as
    steps, back as the show's own keys."""
    import yaml

    from showctl.skybrush.skyc import flown_sampler

    src = tmp_path / "blinks.yaml"
    src.write_text(SMALL_SHOW[: SMALL_SHOW.index("lights:")] + LIGHTS, encoding="utf-8")
    out = tmp_path / "csv"
    assert cli("export", str(src), "--format", "csv", "--out", str(out))[0] == 0
    # the header Skybrush Studio's zipped-CSV importer skips (it reads any other as numbers)
    head = (out / "drone_002.csv").read_text(encoding="utf-8").splitlines()[0]
    assert head.lower().startswith("time_msec")
    rows = np.loadtxt(out / "drone_002.csv", delimiter=",", skiprows=1)
    a = load_show(src)
    t_ms = rows[:, 0]
    for e, _ in _edges():
        assert round(e * 1000) in t_ms, e
    pos, _ = flown_sampler(a)(t_ms / 1000.0)
    np.testing.assert_allclose(rows[:, 1:4], pos[:, 1], atol=6e-5)
    yml = tmp_path / "back.yaml"
    code, so, se = cli("import", str(out), "--out", str(yml))
    assert code == 0, se
    assert "(4 blinking)" in so
    b = load_show(yml)
    keys = yaml.safe_load(yml.read_text(encoding="utf-8"))["lights"]
    blinks = [(k["t"], k["blink"]["period_s"], k["blink"]["on_s"]) for k in keys if "blink" in k]
    assert blinks == [(t0, p, on) for t0, _, p, on in BLINKS]
    # and the fades, sampled as steps by the rows, back as fades: the very keys of the show
    want = yaml.safe_load(LIGHTS)["lights"]
    assert [(k["t"], k.get("fade_s", 0), k.get("blink"), k["rgb"]) for k in keys] == \
        [(w["t"], w.get("fade_s", 0), w.get("blink"), w["rgb"]) for w in want]
    t = np.arange(0.0, a.duration_s + 1e-9, 0.25)
    np.testing.assert_array_equal(colours(b, t), colours(a, t))
    for e, off in _edges():
        for x in (e, e + 0.001, e - 0.001):
            np.testing.assert_array_equal(b.lights.rgb(x), a.lights.rgb(x), err_msg=str(x))
        assert (b.lights.rgb(e) == 0).all() == off or (a.lights.rgb(e) == 0).all()
