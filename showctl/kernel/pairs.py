"""Pairs of points within a radius, compiled: a uniform cell grid (cells of the radius), so a
rebuild of a Verlet list costs ``O(N)`` inside the kernel instead of a trip to the KD-tree.

The result is the set :func:`showctl.geometry.close_pairs` returns (pairs at most ``radius_m``
apart, ``i < j`` in every row), ordered by ``i`` but not by ``j``: the kernels' sums do not
depend on the order beyond rounding, and the pairs closer than ``rho_min`` found in one frame
are sorted before they are recorded.
"""

from __future__ import annotations

import math

import numpy as np

from showctl.kernel._jit import njit

MAX_CELLS_PER_POINT = 64
"""Grids with more cells than this many per point are left to the KD-tree (sparse domains)."""


@njit
def _scan(xs: np.ndarray, members: np.ndarray, cnt: np.ndarray, cell: np.ndarray,
          n0: int, n1: int, n2: int, r2: float, pi: np.ndarray, pj: np.ndarray) -> int:
    """Write the pairs of the binned points into ``pi``, ``pj`` while they have room; return
    how many there are (more than their length: the caller grows them and scans again).

    The output arrays are never reassigned inside the loop (a reassigned array costs numba an
    atomic reference count per iteration: 90 % of this loop's time), and the test does not
    branch (a mispredicted branch per candidate was a third of the rest).
    """
    n = xs.shape[0]
    cap = pi.shape[0]
    npairs = 0
    for q in range(n):
        c = cell[members[q]]
        c2 = c % n2
        c1 = (c // n2) % n1
        c0 = c // (n1 * n2)
        x0 = xs[q, 0]
        y0 = xs[q, 1]
        z0 = xs[q, 2]
        i = members[q]
        # the forward half of the 3 x 3 x 3 block: each pair is met once
        for a in range(c0, min(c0 + 2, n0)):
            for b in range(max(c1 - 1, 0) if a > c0 else c1, min(c1 + 2, n1)):
                own = a == c0 and b == c1
                row = (a * n1 + b) * n2
                w0 = q + 1 if own else cnt[row + max(c2 - 1, 0)]
                w1 = cnt[row + min(c2 + 2, n2)]
                for w in range(w0, w1):
                    x = x0 - xs[w, 0]
                    y = y0 - xs[w, 1]
                    z = z0 - xs[w, 2]
                    if npairs < cap:  # branchless: written always, kept when close
                        pi[npairs] = i
                        pj[npairs] = members[w]
                    npairs += 1 if x * x + y * y + z * z <= r2 else 0
    for p in range(min(npairs, cap)):
        if pi[p] > pj[p]:
            i = pi[p]
            pi[p] = pj[p]
            pj[p] = i
    return npairs


@njit
def cell_pairs(pos: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(pi, pj, ok)``: the pairs at most ``radius_m`` apart, ``pi < pj``, ordered by ``pi``
    (the ``pj`` of one ``pi`` in cell order, not sorted).

    ``ok`` is False (and the pairs empty) when the grid would be too large (more than
    ``MAX_CELLS_PER_POINT`` cells per point) or the radius is not a positive finite number:
    the caller then uses the KD-tree.
    """
    return cell_pairs_within(pos, radius_m, float(MAX_CELLS_PER_POINT * pos.shape[0] + 64))


MAX_KERNEL_CELLS = 1 << 22
"""Cells (32 MB of counts) a sparse domain may use in :mod:`showctl.kernel.loop`'s rebuilds
beyond ``MAX_CELLS_PER_POINT`` per point: there the alternative is a Python tick, not a
KD-tree query."""


@njit
def cell_pairs_within(pos: np.ndarray, radius_m: float, max_cells: float
                      ) -> tuple[np.ndarray, np.ndarray, bool]:
    """:func:`cell_pairs` with the grid allowed up to ``max_cells`` cells."""
    n = pos.shape[0]
    empty = np.zeros(0, dtype=np.int64)
    if n < 2:
        return empty, empty.copy(), True
    if not (radius_m > 0.0 and math.isfinite(radius_m)):
        return empty, empty.copy(), False
    lo0 = pos[0, 0]
    lo1 = pos[0, 1]
    lo2 = pos[0, 2]
    hi0 = lo0
    hi1 = lo1
    hi2 = lo2
    for r in range(n):
        lo0 = min(lo0, pos[r, 0])
        lo1 = min(lo1, pos[r, 1])
        lo2 = min(lo2, pos[r, 2])
        hi0 = max(hi0, pos[r, 0])
        hi1 = max(hi1, pos[r, 1])
        hi2 = max(hi2, pos[r, 2])
    if not (math.isfinite(hi0 - lo0) and math.isfinite(hi1 - lo1)
            and math.isfinite(hi2 - lo2)):
        return empty, empty.copy(), False
    n0f = math.floor((hi0 - lo0) / radius_m) + 1.0
    n1f = math.floor((hi1 - lo1) / radius_m) + 1.0
    n2f = math.floor((hi2 - lo2) / radius_m) + 1.0
    if n0f * n1f * n2f > max_cells:
        return empty, empty.copy(), False
    n0 = int(n0f)
    n1 = int(n1f)
    n2 = int(n2f)
    ncell = n0 * n1 * n2
    cell = np.empty(n, dtype=np.int64)
    cnt = np.zeros(ncell + 1, dtype=np.int64)
    for r in range(n):
        c0 = min(int((pos[r, 0] - lo0) / radius_m), n0 - 1)
        c1 = min(int((pos[r, 1] - lo1) / radius_m), n1 - 1)
        c2 = min(int((pos[r, 2] - lo2) / radius_m), n2 - 1)
        c = (c0 * n1 + c1) * n2 + c2
        cell[r] = c
        cnt[c + 1] += 1
    for c in range(ncell):
        cnt[c + 1] += cnt[c]
    members = np.empty(n, dtype=np.int64)
    fill = cnt[:-1].copy()
    for r in range(n):  # members of each cell in index order
        c = cell[r]
        members[fill[c]] = r
        fill[c] += 1
    xs = np.empty((n, 3))  # coordinates in cell order: each z-run of cells is contiguous
    for q in range(n):
        r = members[q]
        xs[q, 0] = pos[r, 0]
        xs[q, 1] = pos[r, 1]
        xs[q, 2] = pos[r, 2]
    r2 = radius_m * radius_m
    pi = np.empty(8 * n, dtype=np.int64)
    pj = np.empty(8 * n, dtype=np.int64)
    npairs = _scan(xs, members, cnt, cell, n0, n1, n2, r2, pi, pj)
    if npairs > pi.shape[0]:
        pi = np.empty(npairs, dtype=np.int64)
        pj = np.empty(npairs, dtype=np.int64)
        _scan(xs, members, cnt, cell, n0, n1, n2, r2, pi, pj)
    return _by_first(pi, pj, npairs, n)


@njit
def _by_first(pi: np.ndarray, pj: np.ndarray, npairs: int, n: int
              ) -> tuple[np.ndarray, np.ndarray, bool]:
    """The first ``npairs`` pairs ordered by ``pi`` (a counting sort, ``O(P + N)``; the
    ``pj`` of one ``pi`` stay in cell order): a pass over the list then reads each first
    drone's row once."""
    start = np.zeros(n + 1, dtype=np.int64)
    for p in range(npairs):
        start[pi[p] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    oi = np.empty(npairs, dtype=np.int64)
    oj = np.empty(npairs, dtype=np.int64)
    for p in range(npairs):
        i = pi[p]
        q = start[i]
        oi[q] = i
        oj[q] = pj[p]
        start[i] = q + 1
    return oi, oj, True


def close_pairs_fast(pos_m: np.ndarray, radius_m: float) -> np.ndarray:
    """:func:`showctl.geometry.close_pairs` (the same sorted ``(P, 2)`` array), through
    :func:`cell_pairs` when the kernel is numba and the grid is dense enough."""
    from showctl.geometry import close_pairs
    from showctl.kernel import use_numba

    pos = np.asarray(pos_m, dtype=np.float64)
    if pos.ndim == 2 and pos.shape[1] == 3 and use_numba():
        pi, pj, ok = cell_pairs(np.ascontiguousarray(pos), float(radius_m))
        if ok:
            pairs: np.ndarray = np.stack([pi, pj], axis=1)
            if len(pairs) > 1:
                pairs = pairs[np.lexsort((pj, pi))]
            return pairs
    out: np.ndarray = close_pairs(pos, radius_m)
    return out
