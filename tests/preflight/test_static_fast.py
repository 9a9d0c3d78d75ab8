"""The reference checks' three paths agree: compiled (numba, Verlet lists), numpy (a KD-tree per
sample) and exhaustive (every pair on every interval, the reference).

Same check ids, drones and messages; times, values and figures within 1e-9; on the paper's
shows, every show in shows/, the check corpus of tests/preflight/data and random shows
(hypothesis), including pairs that come close only between samples and fast crossings that
make the Verlet lists rebuild.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from showctl.kernel import KERNEL_ENV, numba_available
from showctl.preflight import _fast
from showctl.preflight.bounds import deriv_bound
from showctl.preflight.report import PreflightReport
from showctl.preflight.static import reference_checks
from showctl.show import load_show, load_show_dict
from showctl.show.model import Show

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
SHOWS = sorted((ROOT / "shows").glob("*.yaml")) + sorted(DATA.glob("*.yaml"))
VOLATILE = {"static_wall_s", "static_path"}

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba is not installed")


@contextmanager
def _kernel(name: str) -> Iterator[None]:
    old = os.environ.get(KERNEL_ENV)
    os.environ[KERNEL_ENV] = name
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(KERNEL_ENV, None)
        else:
            os.environ[KERNEL_ENV] = old


def _run(show: Show, path: str, dt_s: float = 0.25) -> PreflightReport:
    if path == "exhaustive":
        with _kernel("numpy"):
            return reference_checks(show, dt_s=dt_s, exhaustive=True)
    with _kernel(path):
        rep = reference_checks(show, dt_s=dt_s)
    assert rep.figures["static_path"] == ("compiled" if path == "numba" else "numpy")
    return rep


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b or abs(a - b) <= 1e-9
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _assert_same(ref: PreflightReport, other: PreflightReport, what: str) -> None:
    assert ref.checks == other.checks, what
    fa = [(f.check, f.drones, f.unit, f.limit, f.message) for f in ref.findings]
    fb = [(f.check, f.drones, f.unit, f.limit, f.message) for f in other.findings]
    assert fa == fb, (what, ref.findings, other.findings)
    for x, y in zip(ref.findings, other.findings, strict=True):
        assert _close(x.t_s, y.t_s) and _close(x.value, y.value), (what, x, y)
    keys = set(ref.figures) - VOLATILE
    assert keys == set(other.figures) - VOLATILE, what
    for k in sorted(keys):
        assert _close(ref.figures[k], other.figures[k]), (what, k, ref.figures[k],
                                                         other.figures[k])


def _paths() -> list[str]:
    return ["numpy", "numba"] if numba_available() else ["numpy"]


@pytest.mark.timeout(300)
@pytest.mark.parametrize("path", SHOWS, ids=lambda p: p.stem)
def test_every_show_agrees_with_the_exhaustive_reference(path: Path) -> None:
    show = load_show(path)
    ref = _run(show, "exhaustive")
    for p in _paths():
        _assert_same(ref, _run(show, p), f"{path.name} {p}")


def test_the_corpus_has_violations_of_every_reference_check() -> None:
    # the agreement above means something only if the shows trip the checks
    with _kernel("numpy"):
        seen = {f.check for p in SHOWS for f in reference_checks(load_show(p)).findings}
    assert {"min_distance", "horizontal_speed", "vertical_speed", "acceleration", "altitude",
            "ground", "min_nav_altitude", "geofence", "avoidance_room",
            "closing_speed"} <= seen


def _random_show(seed: int) -> tuple[Show, float]:
    """A random show: keyframes with swaps of pairs that pass close half-way (between samples),
    sinusoids (ramped or not), random limits, heights, fence and avoidance."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 13))
    nk = int(rng.integers(2, 5))
    t = 0.0
    pos = rng.uniform(-12, 12, (n, 3))
    pos[:, 2] = rng.uniform(0, 8, n)
    keys: list[dict[str, Any]] = []
    for k in range(nk):
        hold = float(rng.choice([0.0, rng.uniform(0, 3)]))
        keys.append({"t": round(t, 3), "hold_s": round(hold, 3), "offsets": pos.round(3).tolist()})
        nxt = pos + rng.normal(0, 3, (n, 3))
        for _ in range(int(rng.integers(0, 3))):  # swaps: close passes at mid-move
            i, j = rng.choice(n, 2, replace=False)
            lat = rng.uniform(0.0, 1.5) * rng.normal(size=3)
            nxt[i], nxt[j] = pos[j] + lat, pos[i] - lat
        pos = nxt
        t += hold + float(rng.uniform(1.7, 14.0))
        del k
    motions: list[dict[str, Any]] = []
    for _ in range(int(rng.integers(0, 3))):
        ramp = float(rng.choice([0.0, rng.uniform(0.5, 3)]))
        t0 = float(rng.uniform(0, t / 2))
        motions.append({
            "kind": "sinusoid",
            "amplitude_m": rng.uniform(-1.5, 1.5, (n, 3)).round(3).tolist(),
            "period_s": round(float(rng.uniform(1.5, 8)), 3),
            "phase_deg": rng.uniform(0, 360, n).round(2).tolist(),
            "t_start_s": round(t0, 3),
            "t_end_s": round(float(rng.uniform(t0 + 2 * ramp + 0.5, t + 5)), 3),
            "ramp_s": round(ramp, 3),
        })
    safety: dict[str, Any] = {
        "min_distance_m": round(float(rng.uniform(0.4, 3.0)), 3),
        "vehicle_radius_m": 0.1,
        "allowed_horizontal_speed_m_s": round(float(rng.uniform(1.0, 8.0)), 3),
        "allowed_vertical_speed_m_s": round(float(rng.uniform(0.5, 3.0)), 3),
        "allowed_accel_m_s2": round(float(rng.uniform(0.5, 4.0)), 3),
        "max_altitude_m": round(float(rng.uniform(8, 30)), 3),
        "min_nav_altitude_m": round(float(rng.choice([0.0, rng.uniform(0.5, 5)])), 3),
    }
    if rng.random() < 0.5:
        half = float(rng.uniform(8, 20))
        safety["geofence"] = {
            "polygon": [[-half, -half], [half, -half], [half, half], [-half, half * 0.8]],
            "ceiling_m": round(float(rng.uniform(8, 25)), 3), "margin_m": 1.0,
        }
    d = round(float(rng.uniform(0.5, 3.0)), 3)
    show = load_show_dict({
        "version": 1, "drones": n, "altitude_m": round(float(rng.uniform(0, 8)), 3),
        "formations": keys, "motions": motions, "duration_s": round(t + 2.0, 3),
        "safety": safety,
        "controller": {"avoidance": {"enabled": bool(rng.random() < 0.7), "d": d,
                                     "rho_min": round(d / 2, 3)}},
    }, path=f"<random {seed}>")
    return show, float(rng.choice([0.25, 0.25, 0.5, 1.0, 2.0]))


@pytest.mark.timeout(600)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_random_shows_agree_with_the_exhaustive_reference(seed: int) -> None:
    show, dt = _random_show(seed)
    ref = _run(show, "exhaustive", dt)
    for p in _paths():
        _assert_same(ref, _run(show, p, dt), f"seed {seed} {p} dt {dt}")


@pytest.mark.timeout(120)
def test_a_pass_between_samples_is_found_by_every_path() -> None:
    # the pair is 0.98 m apart at both samples around the pass and 0.3 m at it
    show = load_show(DATA / "close_pass_between_samples.yaml")
    for p in ["exhaustive", *_paths()]:
        for dt in (0.25, 2.0):
            found = [f for f in _run(show, p, dt).findings if f.check == "min_distance"]
            assert [f.drones for f in found] == [(1, 2)], (p, dt)
            assert found[0].value == pytest.approx(0.3, abs=1e-3)


@needs_numba
@pytest.mark.timeout(300)
def test_fast_crossings_rebuild_the_verlet_lists_without_missing_a_pair() -> None:
    # a 6 x 6 grid whose rows sweep through each other at 8-12 m/s, sampled every 1 s: the
    # lists are rebuilt many times per chunk, pairs meet between samples
    n = 36
    ax = (np.arange(6) - 2.5) * 4.0
    x, y = np.meshgrid(ax, ax, indexing="ij")
    a = np.stack([x.ravel(), y.ravel(), np.full(n, 10.0)], axis=1)
    b = a.copy()
    b[:, 0] = -a[:, 0] + 0.4 * (np.arange(n) % 3)
    show = load_show_dict({
        "version": 1, "drones": n, "altitude_m": 0,
        "formations": [{"t": 0, "offsets": a.tolist()}, {"t": 6, "offsets": b.tolist()},
                       {"t": 12, "offsets": a.tolist()}],
        "duration_s": 13,
        "safety": {"min_distance_m": 1.5, "vehicle_radius_m": 0.1},
    })
    ref = _run(show, "exhaustive", 1.0)
    assert [f for f in ref.findings if f.check == "min_distance"]
    _assert_same(ref, _run(show, "numba", 1.0), "crossing grid")


@needs_numba
@pytest.mark.timeout(120)
def test_compiled_bounds_equal_deriv_bound() -> None:
    from showctl.kernel.reference import CompiledSampler

    for seed in range(6):
        show, _ = _random_show(seed)
        ref = show.reference
        s = CompiledSampler(ref)
        tc = np.unique(np.r_[np.linspace(0, show.duration_s, 37), ref.keyframe_times_s])
        m, n = len(tc) - 1, show.n
        A, J = np.empty((m, n, 3)), np.empty((m, n, 3))
        _fast.chunk_bounds(tc, s.kt, s.hold, s.off, s.mot, s.amp, A, J)
        ta, tb = np.repeat(tc[:-1], n), np.repeat(tc[1:], n)
        di = np.tile(np.arange(n), m)
        np.testing.assert_allclose(A.reshape(-1, 3), deriv_bound(ref, 2, ta, tb, di),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(J.reshape(-1, 3), deriv_bound(ref, 3, ta, tb, di),
                                   rtol=1e-12, atol=1e-12)


@needs_numba
@pytest.mark.timeout(120)
def test_a_sparse_show_falls_back_to_the_kd_tree_and_agrees() -> None:
    # drones kilometres apart in 3-D: too many cells for the grid, so the Verlet lists come
    # from the KD-tree; two of them swap places with a 0.4 m pass between samples
    from showctl.kernel.pairs import cell_pairs

    a: list[list[float]] = [[0, 0, 10], [3000, 0, 10], [0, 3000, 900], [3000, 3000, 10],
                            [1500, 1500, 450]]
    b = [list(p) for p in a]
    b[0], b[1] = [3000, 0.4, 10], [0, 0, 10]
    show = load_show_dict({
        "version": 1, "drones": 5, "altitude_m": 0,
        "formations": [{"t": 0, "hold_s": 1.1, "offsets": a},
                       {"t": 400.1, "offsets": b}],
        "duration_s": 401,
        "safety": {"min_distance_m": 1.0, "vehicle_radius_m": 0.1, "max_altitude_m": 1000,
                   "allowed_horizontal_speed_m_s": 20, "battery_flight_time_s": 2000},
    })
    assert not cell_pairs(np.asarray(a, dtype=float), 3.0)[2]
    ref = _run(show, "exhaustive")
    found = [f for f in ref.findings if f.check == "min_distance"]
    assert [f.drones for f in found] == [(1, 2)]
    assert found[0].value == pytest.approx(0.2, abs=1e-3)
    _assert_same(ref, _run(show, "numba"), "sparse")
