"""Graphs: adjacency conventions, connectivity and spectra against closed forms and dense."""

from __future__ import annotations

import numpy as np
import pytest

from showctl.control.graph import (
    _spectrum_arpack,
    adjacency,
    algebraic_alpha,
    has_spanning_tree,
    is_strongly_connected,
    laplacian,
    pinned_matrix,
    reachable_from_pinned,
    spectrum,
)


def test_paper_ring_laplacian_and_alpha() -> None:
    # Table 1: 1 <- 3, 2 <- 1, 3 <- 2 (0-based receiver, sender).
    a = adjacency(3, "explicit", edges0=np.array([[0, 2], [1, 0], [2, 1]]))
    lap = laplacian(a).toarray()
    assert np.array_equal(lap, [[1, 0, -1], [-1, 1, 0], [0, -1, 1]])
    # -(L x)_0 = x_2 - x_0: drone 1 moves towards drone 3.
    x = np.array([0.0, 1.0, 5.0])
    assert -(lap @ x)[0] == pytest.approx(5.0)
    assert algebraic_alpha(laplacian(a)) == pytest.approx(1.5)
    assert is_strongly_connected(a)
    # the same graph by kind, with the closed form
    b = adjacency(3, "directed-ring")
    assert np.array_equal(b.toarray(), a.toarray())
    s = spectrum(laplacian(b), kind="directed-ring")
    assert s.method == "closed-form"
    assert s.alpha == pytest.approx(1.5)


@pytest.mark.parametrize("kind", ["directed-ring", "ring", "complete"])
@pytest.mark.parametrize("n", [2, 5, 12])
def test_closed_forms_match_dense(kind: str, n: int) -> None:
    lap = laplacian(adjacency(n, kind))
    closed = spectrum(lap, kind=kind)
    dense = spectrum(lap)
    assert closed.method == "closed-form" and dense.method == "dense"
    assert closed.eigenvalues is not None and dense.eigenvalues is not None
    assert closed.alpha == pytest.approx(dense.alpha, abs=1e-9)
    assert sorted(np.round(closed.eigenvalues.real, 9)) == pytest.approx(
        sorted(np.round(dense.eigenvalues.real, 9)), abs=1e-8
    )
    pin = np.full(n, 0.7)
    pc = spectrum(pinned_matrix(lap, pin), pinned=True, kind=kind, pin=pin)
    pd = spectrum(pinned_matrix(lap, pin), pinned=True)
    assert pc.alpha == pytest.approx(pd.alpha, abs=1e-9)


def test_directed_ring_alpha_shrinks_like_one_minus_cos() -> None:
    for n in (10, 100, 1000):
        a = algebraic_alpha(laplacian(adjacency(n, "directed-ring")), kind="directed-ring")
        assert a == pytest.approx(1 - np.cos(2 * np.pi / n), rel=1e-9)


def test_knn_is_undirected_and_sparse() -> None:
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 50, (300, 3))
    a = adjacency(300, "knn", k=6, formation_enu_m=pts)
    assert (a != a.T).nnz == 0
    assert a.diagonal().sum() == 0
    assert a.nnz <= 2 * 6 * 300
    assert np.asarray(a.sum(axis=1)).min() >= 6


def test_connectivity_predicates() -> None:
    # 0 -> 1 -> 2 chain (1 receives from 0, 2 from 1): spanning tree rooted at 0, not strong.
    chain = adjacency(3, "explicit", edges0=np.array([[1, 0], [2, 1]]))
    assert has_spanning_tree(chain)
    assert not is_strongly_connected(chain)
    assert reachable_from_pinned(chain, np.array([True, False, False]))
    assert not reachable_from_pinned(chain, np.array([False, False, True]))
    two_roots = adjacency(3, "explicit", edges0=np.array([[2, 0], [2, 1]]))
    assert not has_spanning_tree(two_roots)
    s = spectrum(laplacian(two_roots))
    assert s.alpha == pytest.approx(0.0, abs=1e-9)  # second zero eigenvalue: no consensus


def test_arpack_matches_dense_on_knn() -> None:
    rng = np.random.default_rng(2)
    pts = rng.uniform(0, 40, (400, 3))
    lap = laplacian(adjacency(400, "knn", k=6, formation_enu_m=pts))
    dense = spectrum(lap)
    sparse = _spectrum_arpack(lap, pinned=False, scale=20.0)
    assert sparse.method == "arpack-symmetric"
    assert sparse.alpha == pytest.approx(dense.alpha, rel=1e-6)
    assert sparse.lambda_max_abs == pytest.approx(dense.lambda_max_abs, rel=1e-6)
    pin = np.ones(400)
    m = pinned_matrix(lap, pin)
    assert _spectrum_arpack(m, pinned=True, scale=20.0).alpha == pytest.approx(
        spectrum(m, pinned=True).alpha, rel=1e-6
    )


def test_arpack_gives_the_same_bits_on_every_call() -> None:
    """ARPACK starts from a fixed vector, not a random one: gains planned twice are equal."""
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 40, (300, 3))
    lap = laplacian(adjacency(300, "knn", k=6, formation_enu_m=pts))
    runs = [_spectrum_arpack(lap, pinned=False, scale=20.0) for _ in range(4)]
    assert len({(r.alpha, r.lambda_max_abs) for r in runs}) == 1
    pin = pinned_matrix(lap, np.ones(300))
    pinned = [_spectrum_arpack(pin, pinned=True, scale=20.0).alpha for _ in range(4)]
    assert len(set(pinned)) == 1


@pytest.mark.timeout(60)
def test_large_knn_spectrum_is_sparse() -> None:
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(*[np.arange(18)] * 3, indexing="ij"), -1).reshape(-1, 3) * 3.0
    g = g + rng.normal(0, 0.1, g.shape)
    lap = laplacian(adjacency(len(g), "knn", k=6, formation_enu_m=g))
    s = spectrum(pinned_matrix(lap, np.ones(len(g))), pinned=True)
    assert s.method == "arpack-symmetric"
    # uniform pinning shifts every eigenvalue of L by k_p = 1: the smallest is 0 + 1
    assert s.alpha == pytest.approx(1.0, abs=1e-8)
    assert s.lambda_max_abs > 1.0
