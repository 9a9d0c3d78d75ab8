"""Export -> import gives the same positions (1 cm) and colours at every 0.25 s sample."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from showctl.show import load_show

from .conftest import SHOWCASE, cli, colours, flown


def _roundtrip(src: Path, fmt: str, out: Path, tmp: Path) -> tuple[float, float, int]:
    """Export ``src`` as ``fmt`` to ``out``, import it; ``(err at 0.25 s samples, err on a 10 ms
    grid, colour mismatches at 0.25 s samples)``; asserts the imported file validates."""
    code, so, se = cli("export", str(src), "--format", fmt, "--out", str(out))
    assert code == 0, se
    assert str(out) in so
    yml = tmp / f"back_{fmt}.yaml"
    code, so, se = cli("import", str(out), "--out", str(yml))
    assert code == 0, se
    code, so, se = cli("validate", str(yml))
    assert code == 0, se
    a, b = load_show(src), load_show(yml)
    assert b.n == a.n and b.altitude_m == a.altitude_m
    t = np.arange(0.0, a.duration_s + 1e-9, 0.25)
    coarse = float(np.max(np.linalg.norm(flown(a, t) - flown(b, t), axis=-1)))
    fine_t = np.arange(0.0, a.duration_s, 0.01)
    fine = float(np.max(np.linalg.norm(flown(a, fine_t) - flown(b, fine_t), axis=-1)))
    bad = int(np.sum(np.any(colours(a, t) != colours(b, t), axis=-1)))
    np.testing.assert_allclose(b.initial_enu_m, a.initial_enu_m, atol=1e-4)
    if a.origin is not None and fmt == "skyc":
        assert b.origin is not None
        assert b.origin.heading_deg == a.origin.heading_deg
        assert abs(b.origin.lat_deg - a.origin.lat_deg) < 1e-7
        assert abs(b.origin.lon_deg - a.origin.lon_deg) < 1e-7
        assert abs(b.origin.alt_m - a.origin.alt_m) < 1e-3
    return coarse, fine, bad


@pytest.mark.parametrize("fmt,name", [("skyc", "show.skyc"), ("csv", "csvdir"),
                                      ("csv", "show.zip")])
def test_showcase_roundtrip(tmp_path: Path, fmt: str, name: str) -> None:
    coarse, fine, bad = _roundtrip(SHOWCASE, fmt, tmp_path / name, tmp_path)
    assert coarse < 0.01
    assert bad == 0
    if fmt == "skyc":  # minimum-jerk keyframes are recovered: exact everywhere
        assert fine < 0.01


def test_showcase_keyframes_recovered(tmp_path: Path) -> None:
    out = tmp_path / "s.skyc"
    assert cli("export", str(SHOWCASE), "--format", "skyc", "--out", str(out))[0] == 0
    yml = tmp_path / "s.yaml"
    assert cli("import", str(out), "--out", str(yml))[0] == 0
    a, b = load_show(SHOWCASE), load_show(yml)
    np.testing.assert_allclose(b.reference.keyframe_times_s, a.reference.keyframe_times_s)
    np.testing.assert_allclose(b.reference.hold_s, a.reference.hold_s)


def test_small_show_roundtrip(small_show: Path, tmp_path: Path) -> None:
    """Heading 90, holds off the sample grid, a ramped sinusoid, per-drone colours, fades."""
    coarse, fine, bad = _roundtrip(small_show, "skyc", tmp_path / "small.skyc", tmp_path)
    assert coarse < 0.01 and fine < 0.01
    assert bad == 0
    coarse, _, bad = _roundtrip(small_show, "csv", tmp_path / "small_csv", tmp_path)
    assert coarse < 0.01
    assert bad == 0


def test_skyc_layout(small_show: Path, tmp_path: Path) -> None:
    out = tmp_path / "small.skyc"
    assert cli("export", str(small_show), "--format", "skyc", "--out", str(out))[0] == 0
    with zipfile.ZipFile(out) as z:
        doc = json.loads(z.read("show.json"))
        assert doc["version"] == 1
        d0 = doc["swarm"]["drones"][0]["settings"]
        ref = d0["trajectory"]["$ref"]
        traj = json.loads(z.read(ref.removeprefix("./")))
        lights = json.loads(z.read(d0["lights"]["$ref"].removeprefix("./")))
    assert traj["version"] == 1 and lights["version"] == 1
    times = [p[0] for p in traj["points"]]
    assert times[0] == 0.0 and times[-1] == 25.0
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    assert all(len(p[2]) in (0, 2) for p in traj["points"])
    loc = doc["environment"]["location"]
    assert loc["orientation"] == 90.0
    assert loc["origin"] == [465000000, 66000000, 372500]
    assert doc["settings"]["validation"]["minDistance"] == 3.0


def test_imported_showcase_passes_preflight(tmp_path: Path) -> None:
    """The import keeps showctl's conventions (ground starts, altitude_m lifting the show, knn
    graph, anchored controller): the imported showcase passes every preflight check."""
    out = tmp_path / "s.skyc"
    assert cli("export", str(SHOWCASE), "--format", "skyc", "--out", str(out))[0] == 0
    yml = tmp_path / "s.yaml"
    assert cli("import", str(out), "--out", str(yml))[0] == 0
    show = load_show(yml)
    assert show.altitude_m == 10.0 and show.graph.kind == "knn"
    assert show.controller.anchoring.enabled and show.controller.gains == "auto"
    code, so, se = cli("preflight", str(yml))
    assert code == 0, so + se
    assert "PASS" in so + se


SLOW_SHOW = """\
version: 1
name: slow small moves
drones: 3
graph: {kind: complete}
altitude_m: 5
formations:
  - {t: 0, hold_s: 3, offsets: [[0, 0, 0], [4, 0, 0], [8, 0, 0]]}
  - {t: 23, hold_s: 4, offsets: [[0.3, 0, 0.2], [4, 0.4, 0], [8, 0, 0.5]]}
  - {t: 40, offsets: [[0, 0, 0], [4, 0, 0], [8, 0, 0]]}
duration_s: 45
"""


@pytest.mark.parametrize("fmt,name", [("skyc", "slow.skyc"), ("csv", "slow_csv")])
def test_slow_moves_keep_their_keyframes(tmp_path: Path, fmt: str, name: str) -> None:
    """Moves of a few decimetres over many seconds: their first and last instants are below the
    files' resolution and look still; the keyframes and holds still come back."""
    src = tmp_path / "slow.yaml"
    src.write_text(SLOW_SHOW, encoding="utf-8")
    out = tmp_path / name
    assert cli("export", str(src), "--format", fmt, "--out", str(out))[0] == 0
    yml = tmp_path / "back.yaml"
    assert cli("import", str(out), "--out", str(yml))[0] == 0
    a, b = load_show(src), load_show(yml)
    np.testing.assert_allclose(b.reference.keyframe_times_s, [0, 23, 40])
    np.testing.assert_allclose(b.reference.hold_s, [3, 4, 0])
    t = np.arange(0.0, a.duration_s, 0.01)
    assert float(np.max(np.linalg.norm(flown(a, t) - flown(b, t), axis=-1))) < 0.005


OFF_GRID_SHOW = """\
version: 1
name: keyframes between the CSV samples
drones: 3
graph: {kind: complete}
altitude_m: 5
formations:
  - {t: 0, hold_s: 2.13, offsets: [[0, 0, 0], [4, 0, 0], [8, 0, 0]]}
  - {t: 9.37, hold_s: 1.11, offsets: [[1, 3, 6], [5, 2, 7], [9, 3, 5]]}
  - {t: 17.93, offsets: [[0, 0, 0], [4, 0, 0], [8, 0, 0]]}
duration_s: 19.01
"""


def test_csv_rows_at_keyframes_bring_them_back(tmp_path: Path) -> None:
    """Keyframe arrivals and hold ends between the 0.25 s rows: the CSV export adds a row at
    each, and the import recovers the very keyframes (not stop-and-go ones) to 1 mm."""
    src = tmp_path / "off.yaml"
    src.write_text(OFF_GRID_SHOW, encoding="utf-8")
    out = tmp_path / "off_csv"
    assert cli("export", str(src), "--format", "csv", "--out", str(out))[0] == 0
    yml = tmp_path / "back.yaml"
    assert cli("import", str(out), "--out", str(yml))[0] == 0
    a, b = load_show(src), load_show(yml)
    np.testing.assert_allclose(b.reference.keyframe_times_s, [0, 9.37, 17.93])
    np.testing.assert_allclose(b.reference.hold_s, [2.13, 1.11, 0])
    t = np.arange(0.0, a.duration_s, 0.01)
    assert float(np.max(np.linalg.norm(flown(a, t) - flown(b, t), axis=-1))) < 0.001
