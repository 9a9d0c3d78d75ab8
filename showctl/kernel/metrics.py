"""Pieces of :class:`showctl.sim.metrics.FlightMonitor`'s figures, compiled (the per-frame
figures themselves are computed inside :mod:`showctl.kernel.loop`'s ticks).

Same definitions as the reference: one pair's chord closest approach
(:func:`showctl.geometry.chord_closest_approach`) and the exact formation diameter
``max_ij |e_i - e_j|``. Positions are ``(N, 3)`` float64, show frame ENU, m.
"""

from __future__ import annotations

import math

import numpy as np

from showctl.kernel._jit import njit


@njit
def chord_min(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> float:
    """``min |a + s (b - a)|`` over ``s in [0, 1]`` (one pair's chord), m."""
    d0 = b0 - a0
    d1 = b1 - a1
    d2 = b2 - a2
    dd = d0 * d0 + d1 * d1 + d2 * d2
    dot = a0 * d0 + a1 * d1 + a2 * d2
    s = -dot / (dd if dd > 0.0 else 1.0)
    s = min(max(s, 0.0), 1.0)
    r0 = a0 + s * d0
    r1 = a1 + s * d1
    r2 = a2 + s * d2
    return math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)


@njit
def dense_diameter(e: np.ndarray) -> float:
    """``max_ij |e_i - e_j|`` by all pairs (the reference's small-set path), m."""
    best = 0.0
    n = e.shape[0]
    for i in range(n):
        for j in range(n):
            x = e[i, 0] - e[j, 0]
            y = e[i, 1] - e[j, 1]
            z = e[i, 2] - e[j, 2]
            q = x * x + y * y + z * z
            if q > best:
                best = q
    return math.sqrt(best)


@njit
def _sort_by_decreasing(idx: np.ndarray, key: np.ndarray) -> None:
    """Sort the indices ``idx`` in place by decreasing ``key[idx]`` (a heapsort: ``O(P log
    P)``, and a few lines to compile where ``np.argsort`` brought numba's quicksort, about
    5 s of the first run's compilation)."""
    m = idx.shape[0]
    for start in range(m // 2 - 1, -1, -1):
        _sift(idx, key, start, m)
    for end in range(m - 1, 0, -1):
        t = idx[0]
        idx[0] = idx[end]
        idx[end] = t
        _sift(idx, key, 0, end)


@njit
def _sift(idx: np.ndarray, key: np.ndarray, root: int, end: int) -> None:
    """Sift ``idx[root]`` down the min-heap (by ``key``) of ``idx[:end]``."""
    while True:
        child = 2 * root + 1
        if child >= end:
            return
        if child + 1 < end and key[idx[child + 1]] < key[idx[child]]:
            child += 1
        if key[idx[child]] < key[idx[root]]:
            t = idx[root]
            idx[root] = idx[child]
            idx[child] = t
            root = child
        else:
            return


@njit
def diameter(e: np.ndarray) -> float:
    """``max_ij |e_i - e_j|``, exact, for any N without the all-pairs cost in practice.

    Points are taken by decreasing distance ``r_i`` from the centroid; a pair can beat the
    best so far only if ``r_i + r_j`` does (triangle inequality), so the search stops early.
    The start is the pair extreme along the largest-spread axis (a true distance, a lower
    bound), and only the points that can beat it are sorted. Small sets (``N <= 256``) use
    :func:`dense_diameter`, as the reference does.
    """
    n = e.shape[0]
    if n < 2:
        return 0.0
    if n <= 256:
        return dense_diameter(e)
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    for r in range(n):
        c0 += e[r, 0]
        c1 += e[r, 1]
        c2 += e[r, 2]
    c0 /= n
    c1 /= n
    c2 /= n
    rad = np.empty(n)
    for r in range(n):
        x = e[r, 0] - c0
        y = e[r, 1] - c1
        z = e[r, 2] - c2
        rad[r] = math.sqrt(x * x + y * y + z * z)
    best2 = 0.0
    for ax in range(3):  # a true pair: the extremes along each axis
        lo = 0
        hi = 0
        for r in range(n):
            if e[r, ax] < e[lo, ax]:
                lo = r
            if e[r, ax] > e[hi, ax]:
                hi = r
        x = e[lo, 0] - e[hi, 0]
        y = e[lo, 1] - e[hi, 1]
        z = e[lo, 2] - e[hi, 2]
        q = x * x + y * y + z * z
        if q > best2:
            best2 = q
    best = math.sqrt(best2)
    # only points with r_i + max r >= best can be in a better pair: sort those alone
    rtop = 0.0
    for r in range(n):
        rtop = max(rtop, rad[r])
    keep = np.empty(n, dtype=np.int64)
    nk = 0
    for r in range(n):
        if rad[r] + rtop >= best * (1.0 - 1e-12):
            keep[nk] = r
            nk += 1
    order = keep[:nk].copy()
    _sort_by_decreasing(order, rad)
    n = nk
    for a in range(n):
        i = order[a]
        if rad[i] + rad[order[0]] < best * (1.0 - 1e-12):
            break
        for b in range(a + 1, n):
            j = order[b]
            if rad[i] + rad[j] < best * (1.0 - 1e-12):
                break
            x = e[i, 0] - e[j, 0]
            y = e[i, 1] - e[j, 1]
            z = e[i, 2] - e[j, 2]
            q = x * x + y * y + z * z
            if q > best2:
                best2 = q
                best = math.sqrt(q)
    return math.sqrt(best2)
