"""`simulate` with the numba kernels against the numpy reference: positions, commands, every
series and every metric to 1e-9, on the shipped shows and on random ones (hypothesis)."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from showctl.cli import app
from showctl.geometry import close_pairs
from showctl.show import Show, load_show, load_show_dict
from showctl.sim import SimResult, simulate
from showctl.sim.metrics import max_pairwise_distance

pytest.importorskip("numba")

SHOWS = Path(__file__).resolve().parents[2] / "shows"
TOL = 1e-9
SERIES = ("t_s", "pos_enu_m", "vel_enu_m_s", "accel_enu_m_s2", "h_enu_m", "avoid_accel_m_s2",
          "step_t_s", "step_min_distance_m", "formation_t_s", "formation_error_m",
          "mean_u_m_s2", "max_u_m_s2")


def assert_same(a: SimResult, b: SimResult) -> None:
    """Every array and every metric (wall time aside) of two runs agree to ``TOL``."""
    for name in SERIES:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        fin = np.isfinite(x)
        assert np.array_equal(fin, np.isfinite(y)), name
        assert np.array_equal(x[~fin], y[~fin], equal_nan=True), name
        if fin.any():
            scale = 1.0 + float(np.abs(x[fin]).max())
            assert float(np.abs(x[fin] - y[fin]).max()) <= TOL * scale, name
    for key in a.metrics:
        if key == "wall_s":
            continue
        va, vb = a.metrics[key], b.metrics[key]
        if isinstance(va, float) and isinstance(vb, float):
            assert abs(va - vb) <= TOL * (1.0 + abs(va)), key
        elif key == "collision_pairs":
            assert len(va) == len(vb)
            for ca, cb in zip(va, vb, strict=True):
                assert (ca["i"], ca["j"]) == (cb["i"], cb["j"])
                assert ca["t_s"] == pytest.approx(cb["t_s"], abs=TOL)
                assert ca["min_distance_m"] == pytest.approx(cb["min_distance_m"], abs=TOL)
        else:
            assert va == vb, key
    assert a.params == pytest.approx(b.params) if a.params else a.params == b.params


def both(show: Show, **kw: Any) -> tuple[SimResult, SimResult]:
    return simulate(show, kernel="numpy", **kw), simulate(show, kernel="numba", **kw)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("name, duration_s", [
    ("paper_triangle", None), ("paper_sinusoid", None), ("antipodal_12", None),
    ("antipodal_12_barrier", None), ("crossing_100_barrier", 8.0)])
def test_shipped_shows_agree(name: str, duration_s: float | None) -> None:
    a, b = both(load_show(SHOWS / f"{name}.yaml"), duration_s=duration_s)
    assert_same(a, b)
    if name == "antipodal_12":  # the case where avoidance acts and pairs collide (apf)
        assert a.metrics.peak_avoidance_accel_m_s2 > 0


def grid_raw(n: int, seed: int, spacing: float, graph: dict[str, Any], duration_s: float,
             k3: bool = False, anchored: bool = True) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    side = math.ceil(n ** (1.0 / 3.0))
    g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    g = g.astype(float) - (side - 1) / 2.0
    start = g * spacing + rng.normal(0, 0.2, g.shape) + [0, 0, 20.0]
    ctrl: dict[str, Any] = {
        "gains": "auto",
        "avoidance": {"enabled": True, "b": 10, "rho_min": 1.0, "d": 3.0, "delta": 1.0},
        "anchoring": {"enabled": anchored, "k_p": 1.0, "pinned": "all"},
    }
    raw: dict[str, Any] = {
        "version": 1, "name": f"random grid {n}", "drones": n,
        "initial": start.round(4).tolist(), "graph": graph, "controller": ctrl,
        "limits": {"max_speed_m_s": 8, "max_accel_m_s2": 4},
        "formations": [
            {"t": 0, "offsets": (g * spacing + [0, 0, 20.0]).round(4).tolist()},
            {"t": duration_s / 2, "offsets": (g[rng.permutation(n)] * spacing * 1.3
                                              + [0, 0, 20.0]).round(4).tolist()},
        ],
        "duration_s": duration_s,
        "safety": {"min_distance_m": 1.0},
    }
    return raw


@pytest.mark.timeout(300)
@pytest.mark.parametrize("n", [60, 300])
def test_grids_with_verlet_lists_agree(n: int) -> None:
    # > 48 drones: the monitor's Verlet list; > 256: the large-set formation error
    show = load_show_dict(grid_raw(n, 1, 2.5, {"kind": "knn", "k": 6}, 6.0), path="<grid>")
    a, b = both(show)
    assert_same(a, b)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(2, 70), seed=st.integers(0, 10_000), spacing=st.sampled_from([1.2, 2.5]),
       graph=st.sampled_from(["ring", "knn", "complete"]), anchored=st.booleans(),
       k3=st.booleans())
def test_random_shows_agree(n: int, seed: int, spacing: float, graph: str, anchored: bool,
                            k3: bool) -> None:
    g: dict[str, Any] = {"kind": graph} | ({"k": min(4, n - 1)} if graph == "knn" else {})
    raw = grid_raw(n, seed, spacing, g, 3.0, anchored=anchored)
    if k3:
        raw["controller"] = {k: v for k, v in raw["controller"].items() if k != "gains"} | {
            "k1": 1.0, "k2": 2.0, "k3": 0.1}
    show = load_show_dict(raw, path="<random>")
    try:
        a = simulate(show, kernel="numpy", dt_s=0.05)
    except Exception as exc:  # gains that do not stabilise: both paths refuse alike
        with pytest.raises(type(exc)):
            simulate(show, kernel="numba", dt_s=0.05)
        return
    assert_same(a, simulate(show, kernel="numba", dt_s=0.05))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 600), seed=st.integers(0, 10_000),
       kind=st.sampled_from(["ball", "shell", "flat", "line", "same"]))
def test_diameter_is_exact(n: int, seed: int, kind: str) -> None:
    from showctl.kernel.metrics import diameter

    rng = np.random.default_rng(seed)
    e = rng.normal(size=(n, 3))
    if kind == "shell":
        e /= np.linalg.norm(e, axis=1)[:, None]
    elif kind == "flat":
        e[:, 2] = 0.0
    elif kind == "line":
        e[:, 1:] = 0.0
    elif kind == "same":
        e[:] = e[0]
    assert diameter(e) == pytest.approx(max_pairwise_distance(e), abs=1e-12, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 400), seed=st.integers(0, 10_000),
       box=st.sampled_from([0.0, 5.0, 30.0, 1e4]), radius=st.sampled_from([0.5, 3.0, 7.0]))
def test_cell_pairs_are_the_kdtree_pairs(n: int, seed: int, box: float, radius: float) -> None:
    from showctl.kernel.pairs import cell_pairs

    pos = np.random.default_rng(seed).uniform(0.0, box, (n, 3))
    pi, pj, ok = cell_pairs(pos, radius)
    if not ok:  # a grid too sparse for cells: the caller uses the KD-tree
        assert (box / radius + 1.0) ** 3 > 64 * n + 64
        return
    got = np.stack([pi, pj], axis=1)
    got = got[np.lexsort((got[:, 1], got[:, 0]))] if len(got) else got.reshape(0, 2)
    assert np.array_equal(got, close_pairs(pos, radius))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", ["paper_triangle", "paper_sinusoid"])
def test_cli_output_identical(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    runner = CliRunner()
    out = {}
    for kernel in ("numpy", "numba"):
        monkeypatch.setenv("SHOWCTL_KERNEL", kernel)
        res = runner.invoke(app, ["simulate", str(SHOWS / f"{name}.yaml")])
        assert res.exit_code == 0, res.output
        out[kernel] = re.sub(r"[0-9.]+ s wall", "", res.output)
    assert out["numpy"] == out["numba"]
    assert "min inter-drone distance" in out["numba"]


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(["paper_triangle", "paper_sinusoid", "showcase_25",
                             "antipodal_12"]),
       t0=st.floats(-5.0, 200.0), dt=st.sampled_from([0.02, 0.05, 0.37]))
def test_compiled_reference_sampler(name: str, t0: float, dt: float) -> None:
    from showctl.kernel.reference import CompiledSampler

    ref = _SHOWN.setdefault(name, load_show(SHOWS / f"{name}.yaml")).reference
    sampler = CompiledSampler.of(ref)
    assert sampler is not None
    ts = t0 + dt * np.arange(64)
    for a, b in zip(ref.sample(ts), sampler.sample(ts), strict=True):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


_SHOWN: dict[str, Show] = {}


def _scatter_raw(n: int, seed: int, box_m: float, close_m: float, duration_s: float
                 ) -> dict[str, Any]:
    """``n`` drones at random in a ``box_m`` cube, two of them ``close_m`` apart."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(0.0, box_m, (n, 3)) + [0, 0, 20.0]
    start[1] = start[0] + [close_m, 0.0, 0.0]
    raw = grid_raw(n, seed, 2.5, {"kind": "ring"}, duration_s)
    raw["initial"] = start.round(4).tolist()
    raw["formations"] = [{"t": 0, "offsets": start.round(4).tolist()}]
    return raw


@pytest.mark.timeout(300)
def test_sparse_domain_hands_ticks_to_the_reference() -> None:
    # a close pair in a 2 km cube: a cell grid of the pair's radius would have millions of
    # cells, so the kernel hands those ticks to the numpy reference (STOP_LIST) and resumes
    show = load_show_dict(_scatter_raw(60, 3, 2000.0, 2.0, 1.0), path="<sparse>")
    a, b = both(show)
    assert_same(a, b)
    low = a.metrics.min_inter_drone_distance_m
    assert low is not None and low < 2.5


@pytest.mark.timeout(300)
def test_sparse_domain_on_a_large_grid_agrees() -> None:
    # a close pair in a 150 m cube: some 50,000 cells for 60 drones, over the KD-tree callers'
    # 64 per drone but within the kernel's allowance, so the rebuilds stay compiled
    show = load_show_dict(_scatter_raw(60, 5, 150.0, 2.0, 1.0), path="<sparse 150>")
    a, b = both(show)
    assert_same(a, b)


@pytest.mark.timeout(300)
def test_many_close_pairs_fill_and_flush_the_hits_buffer() -> None:
    # 64 drones 0.5 m apart (rho_min 1 m): hundreds of colliding pairs a tick, so the
    # kernel's buffer of close pairs fills and is flushed many times (STOP_HITS_FULL)
    show = load_show_dict(grid_raw(64, 2, 0.5, {"kind": "knn", "k": 6}, 1.0), path="<dense>")
    a, b = both(show)
    assert_same(a, b)
    assert a.metrics.collisions > 100


@pytest.mark.timeout(300)
def test_spreading_formation_widens_the_list() -> None:
    # a 300-drone grid spreading from 2.5 m to 10 m: the monitor's threshold outgrows the
    # law's radius, so the list is rebuilt wider inside the kernel
    raw = grid_raw(300, 4, 2.5, {"kind": "knn", "k": 6}, 8.0)
    raw["formations"][1]["offsets"] = (np.asarray(raw["formations"][0]["offsets"]) * 4.0
                                       ).round(4).tolist()
    raw["limits"] = {"max_speed_m_s": 15, "max_accel_m_s2": 8}
    show = load_show_dict(raw, path="<spread>")
    a, b = both(show)
    assert_same(a, b)
    assert a.step_min_distance_m[-1] > 4.0


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(["paper_triangle", "paper_sinusoid", "showcase_25",
                             "antipodal_12"]),
       t=st.floats(-5.0, 200.0))
def test_reference_in_place(name: str, t: float) -> None:
    from showctl.kernel.loop import ref_into
    from showctl.kernel.reference import CompiledSampler

    ref = _SHOWN.setdefault(name, load_show(SHOWS / f"{name}.yaml")).reference
    s = CompiledSampler.of(ref)
    assert s is not None
    n = ref.n
    got = [np.empty((n, 3)) for _ in range(3)]
    ref_into(float(t), s.kt, s.hold, s.off, s.mot, s.amp, np.cos(s.phase), np.sin(s.phase),
             *got)
    for a, b in zip(ref.state(float(t)), got, strict=True):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 300), seed=st.integers(0, 10_000),
       box=st.sampled_from([0.0, 4.0, 40.0, 400.0, 1e5]), zone=st.sampled_from([0.5, 3.0]),
       kind=st.sampled_from(["uniform", "grid", "pair"]))
def test_step_separation_compiled_is_the_kdtree(n: int, seed: int, box: float, zone: float,
                                                kind: str) -> None:
    # preflight's closed-loop monitor: the closest pair and the pairs within the zone (with
    # distances and closing speeds) from the compiled cell grid, against the KD-tree's;
    # a rigid grid has many equally close pairs, "pair" puts two drones 1e-3 m apart
    from showctl.sim.metrics import _separation_compiled, step_separation

    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, box, (n, 3))
    if kind == "grid" and n:
        side = math.ceil(n ** (1 / 3))
        g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
        pos = g[:n] * max(box, 1.0) / side
    elif kind == "pair" and n >= 2:
        pos[1] = pos[0] + [1e-3, 0.0, 0.0]
    vel = rng.normal(0.0, 2.0, (n, 3))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SHOWCTL_KERNEL", "numpy")
        ref = step_separation(pos, vel, zone)
        mp.setenv("SHOWCTL_KERNEL", "numba")
        got = step_separation(pos, vel, zone)
        ran = _separation_compiled(pos, zone) is not None
    spread = float(np.ptp(pos, axis=0).max()) if n else 0.0
    # the grid declines only a domain too sparse for it (the KD-tree answers then)
    assert ran or (spread / zone + 1.0) ** 3 > 64 * n + 64
    if ref.closest is None:
        assert got.closest is None
    else:
        assert got.closest is not None
        assert got.closest.distance_m == pytest.approx(ref.closest.distance_m, abs=1e-12)
        a, b = got.closest.i, got.closest.j
        d = float(np.linalg.norm(pos[a] - pos[b]))
        assert a < b and d == pytest.approx(ref.closest.distance_m, abs=1e-12)
    assert np.array_equal(got.pairs, ref.pairs)
    np.testing.assert_allclose(got.distance_m, ref.distance_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.closing_speed_m_s, ref.closing_speed_m_s, rtol=0, atol=1e-12)
