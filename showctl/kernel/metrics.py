"""The streaming metrics of :class:`showctl.sim.metrics.FlightMonitor` for one frame, compiled.

Same definitions and selection rules as the reference (see that module's docstring): the
chord closest approach (:func:`showctl.geometry.chord_closest_approach`) of the listed pairs
that can matter, the formation figures (largest deviation from the mean error, tracking error,
coherence, the exact diameter for small sets) and the control effort. Positions are ``(N, 3)``
float64, show frame ENU, m.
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
def chord_rows(r0: np.ndarray, r1: np.ndarray, out: np.ndarray) -> None:
    """:func:`showctl.geometry.chord_closest_approach` of ``(P, 3)`` rows into ``out``."""
    for p in range(r0.shape[0]):
        out[p] = chord_min(r0[p, 0], r0[p, 1], r0[p, 2], r1[p, 0], r1[p, 1], r1[p, 2])


@njit
def max_moved2(pos: np.ndarray, ref: np.ndarray) -> float:
    """Largest squared displacement ``max_i |pos_i - ref_i|^2``, m^2."""
    mv = 0.0
    for r in range(pos.shape[0]):
        x = pos[r, 0] - ref[r, 0]
        y = pos[r, 1] - ref[r, 1]
        z = pos[r, 2] - ref[r, 2]
        q = x * x + y * y + z * z
        if q > mv:
            mv = q
    return mv


@njit
def frame_distances(pi: np.ndarray, pj: np.ndarray, pos: np.ndarray, prev: np.ndarray,
                    r_prev: np.ndarray, has_rprev: bool, rho_min: float,
                    r1: np.ndarray, sel: np.ndarray, dist: np.ndarray) -> int:
    """The within-step distances of the listed pairs that can matter (``_pair_distances``).

    ``prev`` is the previous frame (required); ``r_prev`` its ``q_i - q_j`` when
    ``has_rprev``. Writes this frame's ``q_i - q_j`` into ``r1``, the selected pair indices
    into ``sel`` and their chord minima into ``dist``; returns how many were selected.
    """
    npairs = pi.shape[0]
    if npairs == 0:
        return 0
    dmin2 = math.inf
    for p in range(npairs):
        i = pi[p]
        j = pj[p]
        x = pos[i, 0] - pos[j, 0]
        y = pos[i, 1] - pos[j, 1]
        z = pos[i, 2] - pos[j, 2]
        r1[p, 0] = x
        r1[p, 1] = y
        r1[p, 2] = z
        q = x * x + y * y + z * z
        if q < dmin2:
            dmin2 = q
    big_d = 2.0 * math.sqrt(max_moved2(pos, prev))
    thr = max(math.sqrt(dmin2), rho_min) + big_d
    thr2 = thr * thr
    m = 0
    for p in range(npairs):
        x = r1[p, 0]
        y = r1[p, 1]
        z = r1[p, 2]
        if x * x + y * y + z * z <= thr2:
            if has_rprev:
                a0 = r_prev[p, 0]
                a1 = r_prev[p, 1]
                a2 = r_prev[p, 2]
            else:
                i = pi[p]
                j = pj[p]
                a0 = prev[i, 0] - prev[j, 0]
                a1 = prev[i, 1] - prev[j, 1]
                a2 = prev[i, 2] - prev[j, 2]
            sel[m] = p
            dist[m] = chord_min(a0, a1, a2, x, y, z)
            m += 1
    return m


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
def frame_figures(pos: np.ndarray, h: np.ndarray, anchored: bool, e: np.ndarray,
                  out: np.ndarray) -> None:
    """Formation figures of one frame; ``e = pos - h`` is written into ``e``.

    ``out`` receives ``[rmax, tracking, coherence]``: the largest ``|e_i - ebar|`` (m), the
    tracking error (``max |e_i|`` anchored, else ``rmax``; m) and the coherence index.
    """
    n = pos.shape[0]
    eb0 = 0.0
    eb1 = 0.0
    eb2 = 0.0
    hb0 = 0.0
    hb1 = 0.0
    hb2 = 0.0
    for r in range(n):
        e[r, 0] = pos[r, 0] - h[r, 0]
        e[r, 1] = pos[r, 1] - h[r, 1]
        e[r, 2] = pos[r, 2] - h[r, 2]
        eb0 += e[r, 0]
        eb1 += e[r, 1]
        eb2 += e[r, 2]
        hb0 += h[r, 0]
        hb1 += h[r, 1]
        hb2 += h[r, 2]
    eb0 /= n
    eb1 /= n
    eb2 /= n
    hb0 /= n
    hb1 /= n
    hb2 /= n
    dmax = 0.0
    dsum = 0.0
    emax = 0.0
    hsum = 0.0
    for r in range(n):
        x = e[r, 0] - eb0
        y = e[r, 1] - eb1
        z = e[r, 2] - eb2
        q = x * x + y * y + z * z
        dsum += q
        if q > dmax:
            dmax = q
        q = e[r, 0] * e[r, 0] + e[r, 1] * e[r, 1] + e[r, 2] * e[r, 2]
        if q > emax:
            emax = q
        x = h[r, 0] - hb0
        y = h[r, 1] - hb1
        z = h[r, 2] - hb2
        hsum += x * x + y * y + z * z
    rmax = math.sqrt(dmax)
    out[0] = rmax
    out[1] = math.sqrt(emax) if anchored else rmax
    s = max(math.sqrt(hsum / n), 1.0)
    out[2] = max(0.0, 1.0 - math.sqrt(dsum / n) / s)


@njit
def row_norm_stats(x: np.ndarray) -> tuple[float, float]:
    """``(mean, max)`` of the row norms of ``(N, 3)`` ``x``."""
    tot = 0.0
    mx = 0.0
    for r in range(x.shape[0]):
        v = math.sqrt(x[r, 0] * x[r, 0] + x[r, 1] * x[r, 1] + x[r, 2] * x[r, 2])
        tot += v
        if v > mx:
            mx = v
    return tot / x.shape[0], mx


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
    sub = keep[:nk]
    order = sub[np.argsort(-rad[sub])]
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
