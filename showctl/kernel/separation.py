"""The closest pair of a frame and the pairs within a zone, on the compiled cell grid.

What :func:`showctl.sim.metrics.step_separation` (preflight's closed-loop monitor) needs at
every tick: the closest pair (the reference: a KD-tree built and queried for every drone,
about 1 ms at N = 1000) and the pairs at most ``zone_m`` apart. Both come from
:func:`showctl.kernel.pairs.cell_pairs_within`, the grid preflight's static checks and
``simulate``'s lists are built on: the pairs within the zone first; when there are none, the
radius doubles until some pair is found, and the closest of those is the closest of all (a
pair farther than the radius cannot be closer than one inside it). Positions ``(N, 3)``
float64, show frame ENU, m.
"""

from __future__ import annotations

import math

import numpy as np

from showctl.kernel._jit import njit
from showctl.kernel.pairs import MAX_CELLS_PER_POINT, cell_pairs_within

_DOUBLINGS = 64
"""Radius doublings before giving up (a finite spread is covered long before)."""


@njit
def closest_and_zone(pos: np.ndarray, zone_m: float
                     ) -> tuple[float, int, int, np.ndarray, np.ndarray, bool]:
    """``(distance, i, j, zi, zj, ok)``: the closest pair ``i < j`` and its distance (m), the
    pairs at most ``zone_m`` apart (``zi < zj``, ordered by ``zi``, not by ``zj``).

    Of equally close pairs the one with the lowest ``i``, then ``j``. ``ok`` is False when a
    grid would have more than ``MAX_CELLS_PER_POINT`` cells per drone (a sparse domain: the
    caller uses the KD-tree), or ``zone_m`` is not a positive finite number.
    """
    n = pos.shape[0]
    empty = np.zeros(0, dtype=np.int64)
    max_cells = float(MAX_CELLS_PER_POINT * n + 64)
    zi, zj, ok = cell_pairs_within(pos, zone_m, max_cells)
    if not ok or n < 2:
        return math.inf, -1, -1, empty, empty.copy(), False
    pi = zi
    pj = zj
    radius = zone_m
    for _ in range(_DOUBLINGS):
        if pi.shape[0] > 0:
            break
        radius *= 2.0
        pi, pj, ok = cell_pairs_within(pos, radius, max_cells)
        if not ok:
            return math.inf, -1, -1, empty, empty.copy(), False
    if pi.shape[0] == 0:
        return math.inf, -1, -1, empty, empty.copy(), False
    best = math.inf
    bi = -1
    bj = -1
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        x = pos[i, 0] - pos[j, 0]
        y = pos[i, 1] - pos[j, 1]
        z = pos[i, 2] - pos[j, 2]
        q = x * x + y * y + z * z
        if q < best or (q == best and (i < bi or (i == bi and j < bj))):
            best = q
            bi = i
            bj = j
    return math.sqrt(best), bi, bj, zi, zj, True
