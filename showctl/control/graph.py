"""Communication graphs of a swarm: adjacency, Laplacian, connectivity and spectra.

Conventions (the show file's ``graph`` block): the adjacency matrix ``A`` has ``A[i, j] = 1`` when
drone ``i`` *receives* from drone ``j`` (0-based here). The Laplacian is ``L = diag(A 1) - A``, so
``-(L x)_i = sum_j a_ij (x_j - x_i)``, the consensus term of the seed paper. Every matrix is a
``scipy.sparse.csr_matrix``: nothing here builds an ``N x N`` dense array unless ``N`` is small
(``DENSE_MAX``).

With anchoring (pinning), drone ``i`` also follows a virtual leader (the show's absolute
reference) with gain ``pin_i``; the error dynamics are then governed by ``M = L + diag(pin)``,
whose eigenvalues all have positive real part when every drone is reachable from a pinned one.

Spectra
-------
``alpha`` is the smallest real part of the non-zero eigenvalues of ``L`` (or of all eigenvalues of
``M`` when pinned). How it is obtained depends on size and symmetry, and :class:`Spectrum` says
which method was used:

* closed forms for the directed ring (``1 - exp(2 pi i k / N)``), the undirected ring
  (``2 - 2 cos(2 pi k / N)``) and the complete graph (``N``), unpinned or uniformly pinned;
* a dense eigendecomposition when ``N <= DENSE_SYMMETRIC_MAX`` (symmetric) or ``DENSE_MAX``;
* for larger symmetric matrices (undirected graphs, e.g. ``knn``), the extreme eigenvalues by
  ARPACK (``eigsh``, shift-invert about 0 for the smallest), exact to solver tolerance;
* for larger non-symmetric matrices, ARPACK ``eigs`` for the eigenvalues of smallest real part
  (``method="arpack-nonsymmetric"``) plus Gershgorin's bound on the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from showctl.show import graph as show_graph

DENSE_MAX = 1200
"""Largest N for which non-symmetric spectra are computed with a dense eigendecomposition."""

DENSE_SYMMETRIC_MAX = 300
"""Largest N for which symmetric spectra are computed densely (beyond: ARPACK extremes, which
suffice for the interval proof in :mod:`showctl.control.gains`)."""

GRAPH_KINDS = ("explicit", "directed-ring", "ring", "complete", "knn")

# An eigenvalue whose modulus is below this (relative to the largest degree) is the consensus
# (zero) eigenvalue of a Laplacian.
_ZERO_TOL = 1e-9


def adjacency(
    n: int,
    kind: str,
    *,
    edges0: np.ndarray | None = None,
    k: int = 6,
    formation_enu_m: np.ndarray | None = None,
) -> sp.csr_matrix:
    """Build the sparse adjacency matrix of a show's communication graph.

    Parameters
    ----------
    n
        Number of drones N.
    kind
        ``"explicit"`` (``edges0`` given), ``"directed-ring"`` (drone i receives from i-1, cyclic,
        as the seed paper's Table 1), ``"ring"`` (undirected, i <-> i +- 1), ``"complete"`` or
        ``"knn"`` (undirected: i ~ j when j is among the k nearest of i in formation space or
        vice versa).
    edges0
        ``(E, 2)`` int array of 0-based ``(receiver, sender)`` pairs, for ``"explicit"``.
    k
        Neighbours per drone for ``"knn"``.
    formation_enu_m
        ``(N, 3)`` formation offsets h_i, show frame ENU, m, for ``"knn"``.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(N, N)`` float adjacency with unit weights and an empty diagonal.
    """
    if n < 1:
        raise ValueError(f"expected at least 1 drone, got {n}")
    if kind not in GRAPH_KINDS:
        raise ValueError(f"expected graph kind in {GRAPH_KINDS}, got {kind!r}")
    pts = None
    if kind == "explicit":
        if edges0 is None:
            raise ValueError("graph kind 'explicit' needs edges")
        e = np.asarray(edges0, dtype=np.int64).reshape(-1, 2)
        if e.size and (e.min() < 0 or e.max() >= n):
            raise ValueError(f"expected edge indices in 0..{n - 1}, got {e.min()}..{e.max()}")
    elif kind == "knn":
        if formation_enu_m is None:
            raise ValueError("graph kind 'knn' needs the formation offsets")
        pts = np.asarray(formation_enu_m, dtype=float).reshape(n, -1)
    # the edges of every kind come from the show topology (the one copy), as a matrix here
    e = show_graph.build_edges(kind, n, k=int(k), points_m=pts, explicit=edges0)
    rows, cols = e[:, 0], e[:, 1]
    a = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    a.data[:] = 1.0  # duplicates summed by the constructor collapse to weight 1
    a.eliminate_zeros()
    return a


def laplacian(adj: sp.spmatrix) -> sp.csr_matrix:
    """Return the (in-degree) Laplacian ``L = diag(A 1) - A`` of a sparse adjacency ``A``.

    ``-(L x)_i = sum_j a_ij (x_j - x_i)``: the consensus term without its gain.
    """
    a = sp.csr_matrix(adj, dtype=float)
    deg = np.asarray(a.sum(axis=1)).ravel()
    return sp.csr_matrix(sp.diags(deg) - a)


def pinned_matrix(lap: sp.spmatrix, pin: np.ndarray) -> sp.csr_matrix:
    """Return ``M = L + diag(pin)``, the matrix of the anchored (pinned) error dynamics."""
    return sp.csr_matrix(lap + sp.diags(np.asarray(pin, dtype=float)))


def is_symmetric(mat: sp.spmatrix) -> bool:
    """True when a sparse matrix equals its transpose exactly (undirected graphs)."""
    diff = sp.csr_matrix(mat) - sp.csr_matrix(mat).T
    return bool(diff.nnz == 0 or np.abs(diff.data).max() == 0.0)


def edges_of(adj: sp.spmatrix) -> np.ndarray:
    """``(E, 2)`` int, 0-based ``(receiver, sender)`` pairs of the non-zero entries of ``A``."""
    a = sp.coo_matrix(adj)
    nz = a.data != 0
    return np.stack([a.row[nz], a.col[nz]], axis=1).astype(np.int64)


def is_strongly_connected(adj: sp.spmatrix) -> bool:
    """True when every drone can reach every other one along the graph's edges.

    The matrix form of :func:`showctl.show.graph.is_strongly_connected`.
    """
    return show_graph.is_strongly_connected(edges_of(adj), int(adj.shape[0]))


def has_spanning_tree(adj: sp.spmatrix) -> bool:
    """True when some drone's information reaches every drone (a directed spanning tree).

    This is necessary and sufficient for the zero eigenvalue of ``L`` to be simple; strong
    connectivity (the seed paper's assumption) implies it.
    """
    n = adj.shape[0]
    if n <= 1:
        return True
    # Information flows sender j -> receiver i where A[i, j] = 1: the flow graph is A^T.
    # Condensation: a spanning tree exists iff exactly one strong component has no incoming flow.
    ncomp, labels = csgraph.connected_components(adj, directed=True, connection="strong")
    if ncomp == 1:
        return True
    a = sp.coo_matrix(adj)
    recv, send = labels[a.row], labels[a.col]
    cross = recv != send
    has_in = np.zeros(ncomp, dtype=bool)
    has_in[recv[cross]] = True
    return bool(np.count_nonzero(~has_in) == 1)


def reachable_from_pinned(adj: sp.spmatrix, pinned: np.ndarray) -> bool:
    """True when every drone is reachable, along information flow, from a pinned drone.

    This makes every eigenvalue of ``L + diag(pin)`` have a positive real part. The matrix form of
    :func:`showctl.show.graph.unreached_from`.
    """
    pinned = np.asarray(pinned, dtype=bool)
    if not pinned.any():
        return False
    lost = show_graph.unreached_from(edges_of(adj), int(adj.shape[0]), np.flatnonzero(pinned))
    return lost.size == 0


@dataclass(frozen=True)
class Spectrum:
    """What is known of the spectrum of ``L`` or ``L + diag(pin)``.

    Attributes
    ----------
    alpha
        Smallest real part of the non-zero eigenvalues (pinned: of all eigenvalues), 1/s-free.
    lambda_max_abs
        Largest modulus of the eigenvalues (exact or an upper bound, see ``exact``).
    eigenvalues
        The non-zero eigenvalues (complex), when all of them are known; else ``None`` and only
        the extremes are known (``lambda_min_re`` = alpha, ``lambda_max_abs``).
    symmetric
        True when the matrix is symmetric (undirected graph, uniform or any pinning): then all
        eigenvalues are real and lie in ``[alpha, lambda_max_abs]``.
    pinned
        True for ``L + diag(pin)``.
    method
        ``"closed-form"``, ``"dense"``, ``"arpack-symmetric"`` or ``"arpack-nonsymmetric"``.
    exact
        False when ``lambda_max_abs`` is a bound or ARPACK did not converge for all requested
        eigenvalues.
    zero_multiplicity
        Number of (numerically) zero eigenvalues (1 for a graph with a spanning tree, unpinned).
    """

    alpha: float
    lambda_max_abs: float
    eigenvalues: np.ndarray | None
    symmetric: bool
    pinned: bool
    method: str
    exact: bool = True
    zero_multiplicity: int = 0


def _gershgorin_bound(mat: sp.spmatrix) -> float:
    m = sp.csr_matrix(mat)
    return float(np.asarray(abs(m).sum(axis=1)).max()) if m.shape[0] else 0.0


def spectrum(
    mat: sp.spmatrix,
    *,
    pinned: bool = False,
    kind: str | None = None,
    pin: np.ndarray | None = None,
) -> Spectrum:
    """Compute the spectrum summary of a Laplacian or pinned matrix.

    Parameters
    ----------
    mat
        ``L`` (``pinned=False``) or ``L + diag(pin)`` (``pinned=True``), sparse ``(N, N)``.
    pinned
        Whether ``mat`` includes pinning; then no eigenvalue is discarded as "zero".
    kind
        The graph kind, to use a closed form for rings and complete graphs (with ``pin``
        uniform or absent).
    pin
        The pinning gains (to check uniformity for closed forms).

    Returns
    -------
    Spectrum
    """
    n = mat.shape[0]
    scale = max(_gershgorin_bound(mat), 1.0)
    closed = _closed_form(n, kind, pinned, pin)
    if closed is not None:
        eig = closed
        method = "closed-form"
        sym = kind in ("ring", "complete")
    elif n <= DENSE_SYMMETRIC_MAX or (n <= DENSE_MAX and not is_symmetric(mat)):
        dense = sp.csr_matrix(mat).toarray()
        sym = bool(np.array_equal(dense, dense.T))
        eig = np.linalg.eigvalsh(dense).astype(complex) if sym else np.linalg.eigvals(dense)
        method = "dense"
    else:
        return _spectrum_arpack(mat, pinned=pinned, scale=scale)
    if pinned:
        nz = eig
        zero_mult = int(np.count_nonzero(np.abs(eig) < _ZERO_TOL * scale))
    else:
        is_zero = np.abs(eig) < 1e-7 * scale
        zero_mult = int(np.count_nonzero(is_zero))
        # The consensus eigenvalue is removed once; further zeros (no spanning tree) stay, so
        # alpha = 0 reports a graph that cannot reach consensus.
        if zero_mult:
            drop = int(np.argmin(np.abs(eig)))
            nz = np.delete(eig, drop)
        else:
            nz = eig
    alpha = float(nz.real.min()) if nz.size else float("inf")
    lam_max = float(np.abs(eig).max()) if eig.size else 0.0
    return Spectrum(
        alpha=alpha,
        lambda_max_abs=lam_max,
        eigenvalues=nz,
        symmetric=sym,
        pinned=pinned,
        method=method,
        exact=True,
        zero_multiplicity=zero_mult,
    )


def _closed_form(
    n: int, kind: str | None, pinned: bool, pin: np.ndarray | None
) -> np.ndarray | None:
    if kind not in ("directed-ring", "ring", "complete") or n < 2:
        return None
    shift = 0.0
    if pinned:
        if pin is None:
            return None
        p = np.asarray(pin, dtype=float)
        if not np.all(p == p[0]):
            return None
        shift = float(p[0])
    kk = np.arange(n)
    if kind == "directed-ring":
        eig = 1.0 - np.exp(2j * np.pi * kk / n)
    elif kind == "ring":
        eig = (2.0 - 2.0 * np.cos(2.0 * np.pi * kk / n)).astype(complex)
        if n == 2:  # the two edges i-1 and i+1 coincide: a single edge of weight 1
            eig = np.array([0.0, 2.0], dtype=complex)
    else:
        eig = np.full(n, float(n), dtype=complex)
        eig[0] = 0.0
    out: np.ndarray = eig + shift
    return out


def _spectrum_arpack(mat: sp.spmatrix, *, pinned: bool, scale: float) -> Spectrum:
    m = sp.csc_matrix(mat, dtype=float)
    n = m.shape[0]
    sym = is_symmetric(m)
    exact = True
    # ARPACK's default start vector is random: a fixed one makes the gains (and so every flight
    # planned from them) the same bits on every run. Not the all-ones vector, which spans the
    # Laplacian's null space.
    v0 = np.random.default_rng(0).uniform(0.5, 1.5, n)
    if sym:
        lam_max = float(spla.eigsh(m, k=1, which="LA", return_eigenvectors=False, v0=v0)[0])
        # Shift-invert about a small negative sigma: L - sigma I is positive definite.
        sigma = -1e-6 * scale
        nev = 1 if pinned else 2
        vals = spla.eigsh(m, k=nev, sigma=sigma, which="LM", return_eigenvectors=False,
                          v0=v0)
        vals = np.sort(vals.real)
        zero_mult = 0 if pinned else int(np.count_nonzero(np.abs(vals) < 1e-7 * scale))
        alpha = float(vals[-1]) if not pinned else float(vals[0])
        if not pinned and zero_mult > 1:
            alpha = 0.0
        return Spectrum(
            alpha=alpha,
            lambda_max_abs=lam_max,
            eigenvalues=None,
            symmetric=True,
            pinned=pinned,
            method="arpack-symmetric",
            exact=True,
            zero_multiplicity=zero_mult,
        )
    nev = min(8, n - 2)
    try:
        vals = spla.eigs(m, k=nev, which="SR", return_eigenvectors=False, maxiter=20 * n,
                         v0=v0)
    except spla.ArpackNoConvergence as exc:  # keep what converged
        vals = exc.eigenvalues
        exact = False
    vals = np.asarray(vals, dtype=complex)
    if pinned:
        nz = vals
        zero_mult = 0
    else:
        is_zero = np.abs(vals) < 1e-7 * scale
        zero_mult = int(np.count_nonzero(is_zero))
        nz = vals[~is_zero]
        if zero_mult > 1:
            nz = np.concatenate([nz, np.zeros(zero_mult - 1, dtype=complex)])
    alpha = float(nz.real.min()) if nz.size else float("nan")
    return Spectrum(
        alpha=alpha,
        lambda_max_abs=_gershgorin_bound(m),
        eigenvalues=None,
        symmetric=False,
        pinned=pinned,
        method="arpack-nonsymmetric",
        exact=exact,
        zero_multiplicity=zero_mult,
    )


def algebraic_alpha(
    lap: sp.spmatrix, pin: np.ndarray | None = None, *, kind: str | None = None
) -> float:
    """Smallest real part of the non-zero eigenvalues of ``L`` (or of ``L + diag(pin)``).

    Parameters
    ----------
    lap
        Sparse Laplacian ``(N, N)``.
    pin
        Optional ``(N,)`` pinning gains; when given, the spectrum of ``L + diag(pin)`` is used.
    kind
        Graph kind, for closed forms.
    """
    if pin is not None and np.any(np.asarray(pin) > 0):
        return spectrum(pinned_matrix(lap, pin), pinned=True, kind=kind, pin=pin).alpha
    return spectrum(lap, pinned=False, kind=kind).alpha
