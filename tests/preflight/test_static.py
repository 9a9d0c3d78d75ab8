"""Static checks: bounds, the guarantee between samples, the shipped shows, Skybrush defaults."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from showctl.preflight import static_checks
from showctl.preflight.bounds import deriv_bound, eval_items, subset
from showctl.preflight.plan import graph_check
from showctl.preflight.static import DT_S, reference_checks
from showctl.show import SafetySpec, load_show, load_show_dict

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"


def _show(**over: Any) -> dict[str, Any]:
    base: dict[str, Any] = {
        "version": 1,
        "drones": 3,
        "altitude_m": 10,
        "formations": [
            {"t": 0, "hold_s": 1, "offsets": [[0, 0, 0], [10, 0, 0], [0, 10, 0]]},
            {"t": 9, "hold_s": 2, "offsets": [[3, 1, 2], [12, -2, 1], [-4, 9, 3]]},
            {"t": 16, "offsets": [[0, 5, 0], [9, 4, 0], [1, 14, 1]]},
        ],
        "motions": [
            {"kind": "sinusoid", "amplitude_m": [[1, 0.5, 0], [0.5, 1, 0.2], [0, 0.3, 0.5]],
             "period_s": 5, "phase_deg": [0, 90, 200], "t_start_s": 2, "t_end_s": 14,
             "ramp_s": 1.5},
            {"kind": "sinusoid", "amplitude_m": [0.3, 0, 0.1], "period_s": 3, "t_start_s": 4},
        ],
        "duration_s": 20,
    }
    base.update(over)
    return base


@pytest.mark.timeout(30)
def test_eval_items_matches_reference_sample() -> None:
    ref = load_show_dict(_show()).reference
    t = np.linspace(0, 20, 401)
    h, hd, hdd = ref.sample(t)
    for d in range(3):
        a, b, c = eval_items(ref, np.full(len(t), d), t)
        np.testing.assert_allclose(a, h[:, d], atol=1e-12)
        np.testing.assert_allclose(b, hd[:, d], atol=1e-12)
        np.testing.assert_allclose(c, hdd[:, d], atol=1e-12)
    sub = subset(ref, np.array([2, 0]))
    np.testing.assert_allclose(sub.sample(t)[0][:, 0], h[:, 2], atol=1e-12)


@pytest.mark.timeout(30)
@pytest.mark.parametrize("pair", [False, True])
def test_derivative_bounds_hold_on_dense_samples(pair: bool) -> None:
    ref = load_show_dict(_show()).reference
    edges = np.linspace(0, 20, 41)
    dense = np.linspace(0, 20, 40001)
    _, hd, hdd = ref.sample(dense)
    dt = dense[1] - dense[0]
    jerk = np.gradient(hdd, dt, axis=0)
    i, j = (np.array([0]), np.array([2])) if pair else (np.array([1]), None)
    acc = hdd[:, i[0]] - (hdd[:, j[0]] if j is not None else 0.0)
    jer = jerk[:, i[0]] - (jerk[:, j[0]] if j is not None else 0.0)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = (dense >= a) & (dense <= b)
        ba = deriv_bound(ref, 2, np.array([a]), np.array([b]), i, j)[0]
        bj = deriv_bound(ref, 3, np.array([a]), np.array([b]), i, j)[0]
        assert np.all(np.abs(acc[m]).max(axis=0) <= ba + 1e-9)
        # the finite-difference jerk has O(dt) error where the jerk jumps (C2, not C3)
        assert np.all(np.abs(jer[m][2:-2]).max(axis=0) <= bj + 1e-3)


@pytest.mark.timeout(30)
def test_rigid_formation_has_zero_relative_bound() -> None:
    show = load_show_dict(_show(motions=[
        {"kind": "sinusoid", "amplitude_m": [2, 1, 0], "period_s": 4, "ramp_s": 1},
    ], formations=[
        {"t": 0, "offsets": [[0, 0, 0], [3, 0, 0], [0, 3, 0]]},
        {"t": 10, "offsets": [[20, 0, 0], [23, 0, 0], [20, 3, 0]]},
    ]))
    b = deriv_bound(show.reference, 2, np.array([0.0]), np.array([20.0]), np.array([0]),
                    np.array([1]))
    assert np.all(b == 0.0)
    rep = reference_checks(show)  # 3 m apart exactly, min 3 m: passes without refinement
    assert not [f for f in rep.findings if f.check == "min_distance"]
    assert rep.figures["refined_pair_samples"] == 0


@pytest.mark.timeout(60)
def test_close_pass_between_samples_is_found_at_any_step() -> None:
    show = load_show(DATA / "close_pass_between_samples.yaml")
    # a plain 4 fps sampled check sees nothing below 0.98 m
    t = np.arange(0, 30.0001, 0.25)
    h = show.reference.sample(t)[0]
    sampled = np.linalg.norm(h[:, 0] - h[:, 1], axis=1)
    assert sampled.min() > 0.9 > show.safety.min_distance_m
    for dt in (0.25, 2.0, 7.0):
        rep = reference_checks(show, dt_s=dt)
        found = [f for f in rep.findings if f.check == "min_distance"]
        assert len(found) == 1, (dt, rep.findings)
        assert found[0].drones == (1, 2)
        assert found[0].t_s == pytest.approx(15.125, abs=1e-3)
        assert found[0].value == pytest.approx(0.3, abs=1e-3)


@pytest.mark.timeout(90)
def test_random_crossings_agree_with_dense_truth() -> None:
    rng = np.random.default_rng(7)
    for _ in range(12):
        lat = rng.uniform(0.0, 2.0)
        t0 = rng.uniform(1.0, 4.0)
        span = rng.uniform(8.0, 20.0)
        show = load_show_dict(_show(
            drones=2,
            controller={"avoidance": {"enabled": False}},
            safety={"min_distance_m": 1.0, "vehicle_radius_m": 0.1},
            motions=[],
            formations=[
                {"t": 0, "hold_s": t0, "offsets": [[-15, 0, 0], [15, lat, 0]]},
                {"t": t0 + span, "offsets": [[15, 0, 0], [-15, lat, 0]]},
            ],
            duration_s=t0 + span + 1,
        ))
        tt = np.linspace(0, show.duration_s, 200001)
        h = show.reference.sample(tt)[0]
        truth = np.linalg.norm(h[:, 0] - h[:, 1], axis=1).min()
        rep = reference_checks(show, dt_s=1.0)
        found = [f for f in rep.findings if f.check == "min_distance"]
        if truth < 1.0 - 2e-3:
            assert len(found) == 1 and found[0].value == pytest.approx(truth, abs=2e-3)
        elif truth > 1.0 + 2e-3:
            assert not found


@pytest.mark.timeout(30)
def test_exactly_at_the_speed_limit_passes() -> None:
    # 1.875 D / T = 8 m/s exactly: D = 64 m over T = 15 s
    show = load_show_dict(_show(
        drones=1, motions=[], duration_s=20,
        formations=[{"t": 0, "hold_s": 1, "offsets": [[0, 0, 0]]},
                    {"t": 16, "offsets": [[64, 0, 0]]}],
    ))
    rep = reference_checks(show)
    assert not [f for f in rep.findings if f.check == "horizontal_speed"]
    assert rep.figures["max_horizontal_speed_m_s"] == pytest.approx(8.0, abs=1e-3)


@pytest.mark.timeout(60)
def test_shipped_safe_shows_pass() -> None:
    for name in ("paper_triangle.yaml", "showcase_25.yaml"):
        rep = static_checks(load_show(ROOT / "shows" / name))
        assert rep.passed, (name, rep.findings)
        assert rep.figures["min_distance_m"] >= rep.figures.get("min_distance_m", 0)


@pytest.mark.timeout(60)
def test_sinusoid_with_short_ramp_exceeds_the_acceleration_limit(tmp_path: Path) -> None:
    # paper_sinusoid with its former 2 s envelope ramp peaks at 4.203 m/s^2 (limit 4): found
    # exactly (value and time against dense sampling); the shipped 3 s ramps pass.
    text = (ROOT / "shows" / "paper_sinusoid.yaml").read_text()
    assert "ramp_s: 3" in text
    short = tmp_path / "short_ramp.yaml"
    short.write_text(text.replace("ramp_s: 3", "ramp_s: 2"))
    show = load_show(short)
    rep = static_checks(show)
    assert {f.check for f in rep.findings} == {"acceleration"}
    worst = {f.drones: (f.t_s, f.value) for f in rep.findings}
    t = np.linspace(0, 40, 400001)
    a = np.linalg.norm(show.reference.sample(t)[2], axis=2)
    for (d,), (ts, val) in worst.items():
        assert val == pytest.approx(a[:, d - 1].max(), abs=1e-4)
        assert val > 4.0
        assert ts == pytest.approx(t[np.argmax(a[:, d - 1])], abs=2e-3)
    shipped = static_checks(load_show(ROOT / "shows" / "paper_sinusoid.yaml"))
    assert not [f for f in shipped.findings if f.check == "acceleration"]


def test_defaults_are_skybrush_studios() -> None:
    s = SafetySpec()
    assert s.min_distance_m == 3.0
    assert s.max_altitude_m == 150.0
    assert s.allowed_horizontal_speed_m_s == 8.0
    assert s.allowed_vertical_speed_m_s == 2.0
    assert s.allowed_accel_m_s2 == 4.0
    assert s.min_nav_altitude_m == 2.5
    assert DT_S == 0.25  # Skybrush samples at 4 fps (and showctl bounds what lies between)
    show = load_show_dict({"version": 1, "drones": 1, "duration_s": 5,
                           "formations": [{"t": 0, "offsets": [[0, 0, 0]]}]})
    assert show.safety == s


def test_graph_check_names_unreachable_drones() -> None:
    show = load_show_dict(_show(controller={"anchoring": {"enabled": False}}))
    assert graph_check(show) == []
    broken = dataclasses.replace(show, edges0=np.array([[1, 0], [0, 1]]))  # drone 3 isolated
    f = graph_check(broken)
    assert len(f) == 1 and f[0].check == "graph" and f[0].drones == (3,)
    pinned = load_show_dict(_show(controller={"anchoring": {"enabled": True, "pinned": [1]}}))
    cut = dataclasses.replace(pinned, edges0=np.array([[1, 0]]))  # 3 hears nobody
    f = graph_check(cut)
    assert f and f[0].drones == (3,)


@pytest.mark.timeout(30)
def test_latlon_geofence_matches_the_show_frame_polygon() -> None:
    import yaml

    from showctl.frames import GeoOrigin

    raw = yaml.safe_load((DATA / "geofence_polygon.yaml").read_text())
    origin = GeoOrigin(47.397742, 8.545594, 488.0, 30.0)
    sq = np.array([[-30, -30, 0], [30, -30, 0], [30, 30, 0], [-30, 30, 0]], dtype=float)
    lat, lon, _ = origin.show_to_geodetic(sq)
    raw["origin"] = {"lat": origin.lat_deg, "lon": origin.lon_deg, "alt_m": origin.alt_m,
                     "heading_deg": origin.heading_deg}
    raw["safety"]["geofence"] = {"polygon_latlon": np.stack([lat, lon], 1).tolist(),
                                 "margin_m": 2}
    rep = static_checks(load_show_dict(raw))
    assert [(f.check, f.drones) for f in rep.findings] == [("geofence", (1,))]
    assert rep.findings[0].t_s == pytest.approx(25.0, abs=1e-3)
    assert rep.findings[0].value == pytest.approx(-10.0, abs=0.01)


def test_json_is_strict_even_with_infinite_values(tmp_path: Path) -> None:
    import json

    from showctl.outputs import write_json
    from showctl.preflight import Finding, PreflightReport

    rep = PreflightReport(
        findings=[Finding("heartbeat", (2,), None, float("inf"), 3.0, "never heard", "s")],
        checks=["heartbeat"], figures={"x": float("nan"), "arr": np.arange(3)}, show="s.yaml",
    )
    out = tmp_path / "r.json"
    write_json(out, rep.as_dict())
    data = json.loads(out.read_text())
    # one rule for non-finite numbers: null, in the findings as in the figures
    assert data["findings"][0]["value"] is None and data["figures"]["x"] is None
    assert data["findings"][0]["limit"] == 3.0
    assert data["figures"]["arr"] == [0, 1, 2] and data["failed"] == ["heartbeat"]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_3d_shows_agree_with_dense_truth(seed: int) -> None:
    """Random keyframes + sinusoids, coarse 1 s sampling: nothing missed, nothing invented."""
    rng = np.random.default_rng(seed)
    n = 6
    keys = []
    for k, t in enumerate((0.0, 6.0, 13.0, 19.0)):
        keys.append({"t": t, "hold_s": float(rng.uniform(0, 1.5)) if k < 3 else 0.0,
                     "offsets": rng.uniform([-12, -12, 0], [12, 12, 8], size=(n, 3)).tolist()})
    raw = _show(
        drones=n, formations=keys, duration_s=20,
        motions=[{"kind": "sinusoid", "amplitude_m": rng.uniform(0, 1.5, size=(n, 3)).tolist(),
                  "period_s": 4, "phase_deg": rng.uniform(0, 360, n).tolist(), "t_start_s": 2,
                  "t_end_s": 18, "ramp_s": 2}],
        safety={"allowed_horizontal_speed_m_s": 4.0, "allowed_vertical_speed_m_s": 2.0,
                "allowed_accel_m_s2": 3.0},
        controller={"avoidance": {"enabled": False}},
    )
    show = load_show_dict(raw)
    rep = reference_checks(show, dt_s=1.0)
    t = np.linspace(0, 20, 80001)
    h, hd, hdd = show.reference.sample(t)
    tol = 2e-3
    # pairs
    iu = np.triu_indices(n, 1)
    dist = np.linalg.norm(h[:, iu[0]] - h[:, iu[1]], axis=2).min(axis=0)
    found = {f.drones: f.value for f in rep.findings if f.check == "min_distance"}
    for a, b, d in zip(iu[0], iu[1], dist, strict=True):
        key = (int(a) + 1, int(b) + 1)
        if d < 3.0 - tol:
            assert key in found and found[key] == pytest.approx(d, abs=tol)
        elif d > 3.0 + tol:
            assert key not in found
    # per-drone peaks
    for check, q, limit in (
        ("horizontal_speed", np.hypot(hd[..., 0], hd[..., 1]), 4.0),
        ("vertical_speed", np.abs(hd[..., 2]), 2.0),
        ("acceleration", np.linalg.norm(hdd, axis=2), 3.0),
    ):
        flagged = {d for f in rep.findings if f.check == check for d in f.drones}
        peak = q.max(axis=0)
        for i in range(n):
            if peak[i] > limit + tol:
                assert i + 1 in flagged, (check, i, peak[i])
            elif peak[i] < limit - tol:
                assert i + 1 not in flagged, (check, i, peak[i])


def test_findings_have_known_check_ids() -> None:
    from showctl.preflight import Finding

    bad: Any = "speeding"  # not a CheckId: the type checker would refuse the literal
    with pytest.raises(ValueError, match="unknown preflight check id"):
        Finding(bad, (1,), None, None, None, "not a check")
