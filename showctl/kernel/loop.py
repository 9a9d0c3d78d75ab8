"""The fused run of ticks that :func:`showctl.sim.simulate` runs with the numba kernel.

One call of :func:`run_ticks` runs up to thousands of ticks without returning to Python. Each
tick is what the reference does in Python, in the same order:

* the reference ``h``, ``hdot``, ``hddot`` at the tick's time, evaluated in place from the
  keyframe segment and the sinusoids (:func:`showctl.kernel.reference.ref_into`, the same
  function preflight's block sampler calls at each time);
* the law (consensus over the CSR graph, APF pairs, tangential term, saturation, conditional
  integration) on the state;
* the monitor's frame: the exact within-step minimum distance (chord closest approach) and
  the pairs closer than ``rho_min``, the formation figures, the control effort;
* the recording of the frame, then the exact double integrator ``q += v dt + a dt^2 / 2``,
  ``v += a dt``.

**One pair list for the law and the monitor.** A Verlet list of the pairs within ``R`` at its
build (``pi``, ``pj`` at ``lpos``), found on a cell grid (:func:`showctl.kernel.pairs.
cell_pairs`). After every drone has moved at most ``delta`` since the build, it holds every pair
now closer than ``R - 2 delta``. One pass over it gives the law's pairs (those closer than
``d``) and the monitor's candidates (those within ``max(min distance, rho_min) + 2 step``), so
the tick is exact whenever ``R - 2 delta`` covers both; when it does not, the list is rebuilt
inside the kernel, wider, and the pass repeated. With at most ``ALL_PAIRS_MAX`` drones the list
is every pair, as the reference monitor's.

Everything rare goes back to Python *before* the tick is touched (so the reference code runs
that tick itself, on the same state): ``STOP_LIST`` (the cell grid would be too sparse),
``STOP_NOT_FINITE`` (a state is not finite), ``STOP_HITS_FULL`` (the buffer of pairs closer
than ``rho_min`` is full). The formation error is exact at every frame where it is due
(:func:`showctl.kernel.metrics.diameter`), so the time to formation is decided inside too.
"""

from __future__ import annotations

import math

import numpy as np

from showctl.kernel._jit import njit
from showctl.kernel.law import consensus_into
from showctl.kernel.metrics import diameter
from showctl.kernel.pairs import MAX_CELLS_PER_POINT, MAX_KERNEL_CELLS, cell_pairs_within
from showctl.kernel.reference import ref_into

DONE = 0
STOP_LIST = 1
STOP_NOT_FINITE = 3
STOP_HITS_FULL = 5

ABOVE_NO = 0
ABOVE_YES = 1

ALL_PAIRS_MAX = 48
"""Up to this many drones the list is every pair (the reference monitor's rule)."""

_GOLDEN = math.pi * (3.0 - math.sqrt(5.0))
_BIG = 1.7976931348623157e308  # the largest float: |x| <= _BIG is False for inf and NaN

# indices of the float state vector ``fs`` handed in and out of :func:`run_ticks`
F_RADIUS = 0  # the list's radius at its build, m (-inf: none yet)
F_BEST = 1  # the monitor's best (smallest) step minimum so far, m
F_LAST = 2  # the last step minimum, m
F_MOVED_LIST = 3  # a bound on max_i |q_i - lpos_i| now (sum of the steps' maxima), m
F_MOVED_STEP = 4  # max_i |q_i - prev_i|^2 now, m^2
F_SIZE = 5


@njit
def _chord2(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> float:
    """The square of :func:`showctl.kernel.metrics.chord_min` (the same bits before its
    ``sqrt``; the division only when the closest point is inside the chord), m^2."""
    d0 = b0 - a0
    d1 = b1 - a1
    d2 = b2 - a2
    dot = a0 * d0 + a1 * d1 + a2 * d2
    if dot >= 0.0:  # s clamps to 0: the start
        return a0 * a0 + a1 * a1 + a2 * a2
    dd = d0 * d0 + d1 * d1 + d2 * d2
    s = -dot / (dd if dd > 0.0 else 1.0)
    s = min(s, 1.0)
    r0 = a0 + s * d0
    r1 = a1 + s * d1
    r2 = a2 + s * d2
    return r0 * r0 + r1 * r1 + r2 * r2


@njit
def _pair_pass(pos: np.ndarray, vel: np.ndarray, prev: np.ndarray, pi: np.ndarray,
               pj: np.ndarray, avoid_on: bool, av: np.ndarray, rho_min: float, big_d: float,
               rep: np.ndarray, tan: np.ndarray, count: np.ndarray, cand: np.ndarray,
               crho2: np.ndarray, cq2: np.ndarray) -> tuple[int, float]:
    """One pass over the list: the law's APF pairs into ``rep``/``tan`` (when ``avoid_on``)
    and the monitor's candidates (pairs within ``max(min, rho_min) + big_d`` of the running
    minimum: a superset of the final selection) into ``cand``, with their squared distance
    (``crho2``) and squared chord minimum over the step from ``prev`` (``cq2``), so that the
    selection (:func:`_select`) reads no position again.

    Returns ``(number of candidates, min squared distance over the list)``.
    """
    n = pos.shape[0]
    b, d, delta, floor_m = av[0], av[2], av[3], av[4]
    d2 = d * d if avoid_on else -1.0
    base = av[1] + floor_m
    rho_min_law = av[1]
    for r in range(n):
        rep[r, 0] = 0.0
        rep[r, 1] = 0.0
        rep[r, 2] = 0.0
        count[r] = 0
    dmin2 = math.inf
    thr2 = math.inf
    nc = 0
    k_in = 0
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        r0 = pos[i, 0] - pos[j, 0]
        r1 = pos[i, 1] - pos[j, 1]
        r2 = pos[i, 2] - pos[j, 2]
        rho2 = r0 * r0 + r1 * r1 + r2 * r2
        if rho2 <= thr2 or rho2 < dmin2:  # a candidate even if sqrt(rho2)^2 rounds below
            if rho2 < dmin2:
                dmin2 = rho2
                t = max(math.sqrt(rho2), rho_min) + big_d
                thr2 = t * t
            cand[nc] = p
            crho2[nc] = rho2
            cq2[nc] = _chord2(prev[i, 0] - prev[j, 0], prev[i, 1] - prev[j, 1],
                              prev[i, 2] - prev[j, 2], r0, r1, r2)
            nc += 1
        if rho2 < d2:
            k_in += 1
            if rho2 < 1e-18:  # coincident: a fixed, antisymmetric direction
                ang = _GOLDEN * float(i * 7919 + j)
                r0 = math.cos(ang) * 1e-9
                r1 = math.sin(ang) * 1e-9
                r2 = 0.0
                rho2 = 1e-18
            rho = math.sqrt(rho2)
            gap = max(rho, base) - rho_min_law
            s = b / (rho * gap * gap)
            f0 = r0 * s
            f1 = r1 * s
            f2 = r2 * s
            rep[i, 0] += f0
            rep[i, 1] += f1
            rep[i, 2] += f2
            rep[j, 0] -= f0  # (one array: the reference's plus - minus, summed in pair order)
            rep[j, 1] -= f1
            rep[j, 2] -= f2
            count[i] += 1
            count[j] += 1
    if avoid_on and delta != 0.0 and k_in > 0:
        for r in range(n):
            w = delta * float(count[r])
            tan[r, 0] = vel[r, 1] * w
            tan[r, 1] = -vel[r, 0] * w
            tan[r, 2] = 0.0
    else:
        for r in range(n):
            tan[r, 0] = 0.0
            tan[r, 1] = 0.0
            tan[r, 2] = 0.0
    return nc, dmin2


@njit
def _sat_row(x0: float, x1: float, x2: float, h_max: float, v_max: float, tot_max: float
             ) -> tuple[float, float, float, bool]:
    """One row of :func:`showctl.kernel.law.sat_rows`: ``(y0, y1, y2, exceeded)``; a row that
    does not exceed comes back unchanged (its factors are exactly 1)."""
    xy2 = x0 * x0 + x1 * x1
    if not (xy2 > h_max * h_max or abs(x2) > v_max or xy2 + x2 * x2 > tot_max * tot_max):
        return x0, x1, x2, False
    v = h_max / math.sqrt(xy2)
    sh = 1.0 if not math.isfinite(v) else (v if v < 1.0 else 1.0)
    zc = min(max(x2, -v_max), v_max)
    n2c = sh * sh * xy2 + zc * zc
    v = tot_max / math.sqrt(n2c)
    st = 1.0 if not math.isfinite(v) else (v if v < 1.0 else 1.0)
    f = sh * st
    return x0 * f, x1 * f, zc * st, True


@njit
def _tick(tq: float, dt: float, kt: np.ndarray, hold: np.ndarray, off: np.ndarray,
          mot: np.ndarray, amp: np.ndarray, cph: np.ndarray, sph: np.ndarray,
          pos: np.ndarray, vel: np.ndarray, prev: np.ndarray, z: np.ndarray, has_k3: bool,
          indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, gains: np.ndarray,
          feedforward: bool, avoid_on: bool, av: np.ndarray, lim: np.ndarray,
          pi: np.ndarray, pj: np.ndarray, lpos: np.ndarray, fs: np.ndarray, skin: float,
          all_pairs: bool, rho_min: float, first: bool,
          h: np.ndarray, hd: np.ndarray, hdd: np.ndarray, x: np.ndarray, uc: np.ndarray,
          rep: np.ndarray, tan: np.ndarray, acc: np.ndarray, count: np.ndarray,
          cand: np.ndarray, crho2: np.ndarray, cq2: np.ndarray, sel: np.ndarray,
          dist: np.ndarray) -> tuple[int, float, int]:
    """The law and the monitor's pair figures of one tick (the list is valid for it).

    Returns ``(code, step_min, nsel)``: ``code`` 0, or 1 when the list does not cover this
    tick (the caller rebuilds it and calls again; ``step_min`` is then the monitor's
    threshold, ``inf`` when the list had no pair); the step minimum; the pairs whose chord
    is closer than ``rho_min`` (``sel``: list indices, ``dist``: chord minima).
    """
    n = pos.shape[0]
    k1, k2, k3 = gains[0], gains[1], gains[2]
    exact = False
    r_cover = fs[F_RADIUS] - 2.0 * fs[F_MOVED_LIST]
    if not all_pairs and avoid_on and not r_cover >= av[2]:
        # the bound says no: measure the true displacement before rebuilding
        fs[F_MOVED_LIST] = math.sqrt(_moved2(pos, lpos))
        exact = True
        r_cover = fs[F_RADIUS] - 2.0 * fs[F_MOVED_LIST]
        if not r_cover >= av[2]:
            return 1, 0.0, 0
    big_d = 2.0 * math.sqrt(fs[F_MOVED_STEP])
    nc, dmin2 = _pair_pass(pos, vel, prev, pi, pj, avoid_on, av, rho_min, big_d, rep, tan,
                           count, cand, crho2, cq2)
    thr = max(math.sqrt(dmin2), rho_min) + big_d
    if not all_pairs and not thr <= r_cover:
        if not exact:
            fs[F_MOVED_LIST] = math.sqrt(_moved2(pos, lpos))
            r_cover = fs[F_RADIUS] - 2.0 * fs[F_MOVED_LIST]
        if not thr <= r_cover:
            return 1, thr, 0
    ref_into(tq, kt, hold, off, mot, amp, cph, sph, h, hd, hdd)
    pf = pos.reshape(-1)  # flat (3 N,) rows: a loop the compiler vectorises
    vf = vel.reshape(-1)
    hf = h.reshape(-1)
    hdf = hd.reshape(-1)
    xf = x.reshape(-1)
    if has_k3:
        zf = z.reshape(-1)
        for q in range(3 * n):
            xf[q] = k1 * (pf[q] - hf[q]) + k2 * (vf[q] - hdf[q]) + k3 * zf[q]
    else:
        for q in range(3 * n):
            xf[q] = k1 * (pf[q] - hf[q]) + k2 * (vf[q] - hdf[q])
    consensus_into(indptr, indices, data, x, uc)
    # the first frame: every candidate (the reference takes every listed pair then)
    sel_thr = math.inf if first else thr
    m, step_min = _select(nc, sel_thr, rho_min, cand, crho2, cq2, sel, dist)
    return 0, step_min, m


@njit
def _select(nc: int, thr: float, rho_min: float, cand: np.ndarray, crho2: np.ndarray,
            cq2: np.ndarray, sel: np.ndarray, dist: np.ndarray) -> tuple[int, float]:
    """The monitor's selection among the candidates of :func:`_pair_pass` (the reference's
    rule, ``|r| <= thr``): the pairs whose chord over the step may be closer than ``rho_min``
    into ``sel`` (list indices) and ``dist`` (chord minima, m); returns ``(count, step
    minimum)``. The ``sqrt`` is monotone, so the step minimum is the root of the least
    square, and the only roots taken are its and those of the squares near ``rho_min^2``."""
    thr2 = thr * thr
    guard2 = rho_min * rho_min * (1.0 + 1e-9)
    m = 0
    best2 = math.inf
    for q in range(nc):
        if crho2[q] <= thr2:
            c2 = cq2[q]
            if c2 < best2:
                best2 = c2
            if c2 <= guard2:
                c = math.sqrt(c2)
                if c < rho_min:
                    sel[m] = cand[q]
                    dist[m] = c
                    m += 1
    return m, math.sqrt(best2)


@njit
def _finish(dt: float, pos: np.ndarray, vel: np.ndarray, prev: np.ndarray, z: np.ndarray,
            has_k3: bool, feedforward: bool, avoid_on: bool, lim: np.ndarray,
            lpos: np.ndarray, fs: np.ndarray, anchored: bool,
            h: np.ndarray, hdd: np.ndarray, uc: np.ndarray, rep: np.ndarray, tan: np.ndarray,
            acc: np.ndarray, raw: np.ndarray, e: np.ndarray, fig: np.ndarray,
            record: bool, o_pos: np.ndarray, o_vel: np.ndarray, o_acc: np.ndarray,
            o_h: np.ndarray, o_av: np.ndarray) -> bool:
    """Saturation, the formation figures and effort (into ``fig``: ``[rmax, tracking,
    coherence, mean |u|, max |u|, peak avoidance]``), the recording, conditional integration
    and the plant. Returns whether the new state is finite.

    Two passes over the drones (the second needs the first's means), each doing everything
    it can: the memory traffic of more passes costs more than their arithmetic. Maxima of
    norms are taken on the squares (``sqrt`` is monotone).
    """
    n = pos.shape[0]
    half_dt2 = 0.5 * dt * dt
    peak2 = 0.0
    any_v = False
    eb0 = 0.0
    eb1 = 0.0
    eb2 = 0.0
    hb0 = 0.0
    hb1 = 0.0
    hb2 = 0.0
    for r in range(n):  # one pass: command, limits, errors, their sums
        if feedforward:
            a0 = uc[r, 0] + hdd[r, 0] + rep[r, 0] + tan[r, 0]
            a1 = uc[r, 1] + hdd[r, 1] + rep[r, 1] + tan[r, 1]
            a2 = uc[r, 2] + hdd[r, 2] + rep[r, 2] + tan[r, 2]
        else:
            a0 = uc[r, 0] + rep[r, 0] + tan[r, 0]
            a1 = uc[r, 1] + rep[r, 1] + tan[r, 1]
            a2 = uc[r, 2] + rep[r, 2] + tan[r, 2]
        raw[r, 0] = a0
        raw[r, 1] = a1
        raw[r, 2] = a2
        if avoid_on:
            p0 = rep[r, 0] + tan[r, 0]
            p1 = rep[r, 1] + tan[r, 1]
            p2 = rep[r, 2] + tan[r, 2]
            peak2 = max(peak2, p0 * p0 + p1 * p1 + p2 * p2)
        y0, y1, y2, _ = _sat_row(a0, a1, a2, lim[0], lim[1], lim[2])
        acc[r, 0] = y0
        acc[r, 1] = y1
        acc[r, 2] = y2
        _, _, _, ex = _sat_row(vel[r, 0] + y0 * dt, vel[r, 1] + y1 * dt, vel[r, 2] + y2 * dt,
                               lim[3], lim[4], lim[5])
        any_v = any_v or ex
        x0 = pos[r, 0] - h[r, 0]
        x1 = pos[r, 1] - h[r, 1]
        x2 = pos[r, 2] - h[r, 2]
        e[r, 0] = x0
        e[r, 1] = x1
        e[r, 2] = x2
        eb0 += x0
        eb1 += x1
        eb2 += x2
        hb0 += h[r, 0]
        hb1 += h[r, 1]
        hb2 += h[r, 2]
    if any_v:  # the velocity limit bit: every row through it, as the reference
        for r in range(n):
            t0 = vel[r, 0] + acc[r, 0] * dt
            t1 = vel[r, 1] + acc[r, 1] * dt
            t2 = vel[r, 2] + acc[r, 2] * dt
            c0, c1, c2, _ = _sat_row(t0, t1, t2, lim[3], lim[4], lim[5])
            y0, y1, y2, _ = _sat_row((c0 - vel[r, 0]) / dt, (c1 - vel[r, 1]) / dt,
                                     (c2 - vel[r, 2]) / dt, lim[0], lim[1], lim[2])
            acc[r, 0] = y0
            acc[r, 1] = y1
            acc[r, 2] = y2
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
    usum = 0.0
    umax2 = 0.0
    mv_step = 0.0
    finite = True
    for r in range(n):  # one pass: figures, effort, recording, integral, plant
        x0 = e[r, 0] - eb0
        y0 = e[r, 1] - eb1
        z0 = e[r, 2] - eb2
        q = x0 * x0 + y0 * y0 + z0 * z0
        dsum += q
        dmax = max(dmax, q)
        emax = max(emax, e[r, 0] * e[r, 0] + e[r, 1] * e[r, 1] + e[r, 2] * e[r, 2])
        x0 = h[r, 0] - hb0
        y0 = h[r, 1] - hb1
        z0 = h[r, 2] - hb2
        hsum += x0 * x0 + y0 * y0 + z0 * z0
        u2 = acc[r, 0] * acc[r, 0] + acc[r, 1] * acc[r, 1] + acc[r, 2] * acc[r, 2]
        usum += math.sqrt(u2)
        umax2 = max(umax2, u2)
        if record:
            for ax in range(3):
                o_pos[r, ax] = pos[r, ax]
                o_vel[r, ax] = vel[r, ax]
                o_acc[r, ax] = acc[r, ax]
                o_h[r, ax] = h[r, ax]
                if avoid_on:
                    o_av[r, ax] = rep[r, ax] + tan[r, ax]
        if has_k3:  # conditional integration: rows the limits did not change
            grow = True
            for ax in range(3):
                if abs(acc[r, ax] - raw[r, ax]) > 1e-12 * (1.0 + abs(raw[r, ax])):
                    grow = False
            if grow:
                for ax in range(3):
                    z[r, ax] += (pos[r, ax] - h[r, ax]) * dt
        ms = 0.0
        for ax in range(3):
            p = pos[r, ax]
            vv = vel[r, ax]
            aa = acc[r, ax]
            prev[r, ax] = p
            p2 = p + vv * dt + half_dt2 * aa
            v2 = vv + aa * dt
            pos[r, ax] = p2
            vel[r, ax] = v2
            # (a boolean, not a float sum: a float chain across drones is latency bound)
            finite &= abs(p2) <= _BIG and abs(v2) <= _BIG
            ds = p2 - p
            ms += ds * ds
        mv_step = max(mv_step, ms)
    fs[F_MOVED_LIST] += math.sqrt(mv_step)  # the triangle inequality: no pass over lpos
    fs[F_MOVED_STEP] = mv_step
    rmax = math.sqrt(dmax)
    fig[0] = rmax
    fig[1] = math.sqrt(emax) if anchored else rmax
    s = max(math.sqrt(hsum / n), 1.0)
    fig[2] = max(0.0, 1.0 - math.sqrt(dsum / n) / s)
    fig[3] = usum / n
    fig[4] = math.sqrt(umax2)
    fig[5] = math.sqrt(peak2)
    return finite


_ATTEMPTS = 5


@njit
def _max_cells(n: int) -> float:
    """The cells a rebuild's grid may have (:data:`showctl.kernel.pairs.MAX_KERNEL_CELLS` more
    than the KD-tree's callers allow: here the alternative is a tick in Python)."""
    return float(MAX_CELLS_PER_POINT * n + MAX_KERNEL_CELLS)


@njit
def _list_radius(attempt: int, prev_radius: float, thr: float, fs: np.ndarray, skin: float,
                 rho_min: float, d: float) -> float:
    """The radius of a rebuilt list: the law's ``d`` and the monitor's threshold, each with
    the skin of motion to come (``skin / 2`` per drone before the next rebuild); wider on
    each retry (``thr``: the threshold the last pass needed, ``inf`` if it saw no pair)."""
    last = fs[F_LAST]
    need = max(last if math.isfinite(last) else 0.0, rho_min) + skin
    need += 4.0 * math.sqrt(fs[F_MOVED_STEP])
    radius = max(d, need) + skin
    if attempt > 0:
        grow = thr + 2.0 * skin if math.isfinite(thr) else 2.0 * prev_radius
        radius = max(radius, grow, prev_radius)
    return radius


@njit
def monitor_frame(pos: np.ndarray, prev: np.ndarray, pi: np.ndarray, pj: np.ndarray,
                  lpos: np.ndarray, fs: np.ndarray, skin: float, all_pairs: bool,
                  rho_min: float, h: np.ndarray, anchored: bool, e: np.ndarray,
                  hits: np.ndarray, hit_d: np.ndarray, out: np.ndarray) -> int:
    """The monitor's frame at a state with no command (the last one): ``out`` receives
    ``[step_min, rmax, tracking, coherence, exact formation error]``; the pairs closer than
    ``rho_min`` go to ``hits[:, 1:]``, ``hit_d``. Returns their number, or -1 when no list
    covers the frame (the caller uses the reference then)."""
    n = pos.shape[0]
    fs[F_MOVED_STEP] = _moved2(pos, prev)
    fs[F_MOVED_LIST] = math.sqrt(_moved2(pos, lpos)) if lpos.shape[0] == n else math.inf
    rep = np.empty((n, 3))
    tan = np.empty((n, 3))
    count = np.empty(n, dtype=np.int64)
    av = np.zeros(5)
    # False, as a value numba cannot fold: the literal would compile a second _pair_pass
    no_law = n < 0
    nsel = 0
    step_min = math.inf
    need = 0.0
    sel = np.empty(pi.shape[0], dtype=np.int64)
    dist = np.empty(pi.shape[0])
    ok_frame = False
    for attempt in range(_ATTEMPTS):
        cand = np.empty(pi.shape[0], dtype=np.int64)
        crho2 = np.empty(pi.shape[0])
        cq2 = np.empty(pi.shape[0])
        sel = np.empty(pi.shape[0], dtype=np.int64)
        dist = np.empty(pi.shape[0])
        big_d = 2.0 * math.sqrt(fs[F_MOVED_STEP])
        nc, dmin2 = _pair_pass(pos, pos, prev, pi, pj, no_law, av, rho_min, big_d, rep, tan,
                               count, cand, crho2, cq2)
        thr = max(math.sqrt(dmin2), rho_min) + big_d
        if all_pairs or thr <= fs[F_RADIUS] - 2.0 * fs[F_MOVED_LIST]:
            nsel, step_min = _select(nc, thr, rho_min, cand, crho2, cq2, sel, dist)
            ok_frame = True
            break
        need = _list_radius(attempt + 1, need, thr, fs, skin, rho_min, 0.0)
        npi, npj, ok = cell_pairs_within(pos, need, _max_cells(n))
        if not ok:
            return -1
        pi = npi
        pj = npj
        fs[F_RADIUS] = need
        fs[F_MOVED_LIST] = 0.0
    if not ok_frame:
        return -1
    nh = 0
    for q in range(nsel):
        if nh < hits.shape[0]:
            p = sel[q]
            hits[nh, 0] = 0
            hits[nh, 1] = pi[p]
            hits[nh, 2] = pj[p]
            hit_d[nh] = dist[q]
            nh += 1
    eb = np.zeros(3)
    hb = np.zeros(3)
    for r in range(n):
        for ax in range(3):
            e[r, ax] = pos[r, ax] - h[r, ax]
            eb[ax] += e[r, ax]
            hb[ax] += h[r, ax]
    eb /= n
    hb /= n
    dmax = 0.0
    dsum = 0.0
    emax = 0.0
    hsum = 0.0
    for r in range(n):
        qd = 0.0
        qe = 0.0
        qh = 0.0
        for ax in range(3):
            dv = e[r, ax] - eb[ax]
            qd += dv * dv
            qe += e[r, ax] * e[r, ax]
            hv = h[r, ax] - hb[ax]
            qh += hv * hv
        dsum += qd
        dmax = max(dmax, qd)
        emax = max(emax, qe)
        hsum += qh
    rmax = math.sqrt(dmax)
    out[0] = step_min
    out[1] = rmax
    out[2] = math.sqrt(emax) if anchored else rmax
    s = max(math.sqrt(hsum / n), 1.0)
    out[3] = max(0.0, 1.0 - math.sqrt(dsum / n) / s)
    out[4] = diameter(e)
    return nh


@njit
def _moved2(pos: np.ndarray, ref: np.ndarray) -> float:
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
def _all_finite(pos: np.ndarray, vel: np.ndarray) -> bool:
    for r in range(pos.shape[0]):
        for ax in range(3):
            if not (math.isfinite(pos[r, ax]) and math.isfinite(vel[r, ax])):
                return False
    return True


@njit
def all_pairs_list(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair ``i < j`` in row order (the reference monitor's list for few drones)."""
    m = n * (n - 1) // 2
    pi = np.empty(m, dtype=np.int64)
    pj = np.empty(m, dtype=np.int64)
    q = 0
    for i in range(n):
        for j in range(i + 1, n):
            pi[q] = i
            pj[q] = j
            q += 1
    return pi, pj


@njit
def run_ticks(
    k0: int, nsteps: int, t0: float, dt: float,
    kt: np.ndarray, hold: np.ndarray, off: np.ndarray, mot: np.ndarray, amp: np.ndarray,
    cph: np.ndarray, sph: np.ndarray,
    pos: np.ndarray, vel: np.ndarray, prev: np.ndarray, z: np.ndarray, has_k3: bool,
    indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, gains: np.ndarray,
    feedforward: bool, avoid_on: bool, av: np.ndarray, lim: np.ndarray,
    pi: np.ndarray, pj: np.ndarray, lpos: np.ndarray, fs: np.ndarray, skin: float,
    all_pairs: bool, rho_min: float, anchored: bool, tol: float, fe_every: int, frames0: int,
    rec: int, out_pos: np.ndarray, out_vel: np.ndarray, out_acc: np.ndarray,
    out_h: np.ndarray, out_av: np.ndarray,
    s_min: np.ndarray, s_track: np.ndarray, s_coh: np.ndarray, s_meanu: np.ndarray,
    s_maxu: np.ndarray, s_peak: np.ndarray, s_above: np.ndarray, s_fe: np.ndarray,
    hits: np.ndarray, hit_d: np.ndarray, e_out: np.ndarray, first: bool,
) -> tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray, int]:
    """Run ticks ``k0 .. k0 + nsteps - 1`` (time ``t0 + k dt``); local index ``m = k - k0``.

    ``pos``, ``vel``, ``prev`` (the previous frame), ``z`` (integral) and ``fs`` (``F_*``) are
    updated in place; per-step figures go to ``s_*[m]`` (``s_above``: ``ABOVE_*``; ``s_fe``:
    the exact formation error where one is due, else NaN); pairs closer than ``rho_min`` to
    ``hits[h] = (m, i, j)``, ``hit_d[h]``; frames with ``k % rec == 0`` to ``out_*[k // rec]``.
    ``gains`` is ``[k1, k2, k3]``; ``av``, ``lim`` as :func:`showctl.kernel.law.law_tick`.
    ``first``: tick ``k0`` is the flight's first frame (``prev`` is then the frame itself).

    Returns
    -------
    (m, reason, nhits, pi, pj, lpos, rebuilds)
        The first tick not done, why (``DONE`` or a ``STOP_*``), the hits recorded, the list
        after the last tick done and how many times it was rebuilt.
    """
    n = pos.shape[0]
    h = np.empty((n, 3))
    hd = np.empty((n, 3))
    hdd = np.empty((n, 3))
    x = np.empty((n, 3))
    uc = np.empty((n, 3))
    rep = np.empty((n, 3))
    tan = np.empty((n, 3))
    acc = np.empty((n, 3))
    raw = np.empty((n, 3))
    count = np.empty(n, dtype=np.int64)
    fig = np.empty(6)
    cand = np.empty(pi.shape[0], dtype=np.int64)
    crho2 = np.empty(pi.shape[0])
    cq2 = np.empty(pi.shape[0])
    sel = np.empty(pi.shape[0], dtype=np.int64)
    dist = np.empty(pi.shape[0])
    cap = hits.shape[0]
    nh = 0
    rebuilds = 0
    if not _all_finite(pos, vel):
        return 0, STOP_NOT_FINITE, nh, pi, pj, lpos, rebuilds
    fs[F_MOVED_STEP] = _moved2(pos, prev)
    if lpos.shape[0] == n:
        fs[F_MOVED_LIST] = math.sqrt(_moved2(pos, lpos))
    for m in range(nsteps):
        k = k0 + m
        tq = t0 + k * dt
        code = 1
        step_min = math.inf
        nsel = 0
        need = 0.0
        first_m = first and m == 0
        for attempt in range(_ATTEMPTS):
            code, step_min, nsel = _tick(
                tq, dt, kt, hold, off, mot, amp, cph, sph, pos, vel, prev, z, has_k3,
                indptr, indices, data, gains, feedforward, avoid_on, av, lim, pi, pj, lpos,
                fs, skin, all_pairs, rho_min, first_m, h, hd, hdd, x, uc, rep, tan,
                acc, count, cand, crho2, cq2, sel, dist)
            if code == 0 or attempt == _ATTEMPTS - 1:
                break
            need = _list_radius(attempt, need, step_min, fs, skin, rho_min,
                                av[2] if avoid_on else 0.0)
            npi, npj, ok = cell_pairs_within(pos, need, _max_cells(n))
            if not ok:
                return m, STOP_LIST, nh, pi, pj, lpos, rebuilds
            pi = npi
            pj = npj
            lpos = pos.copy()
            fs[F_RADIUS] = need
            fs[F_MOVED_LIST] = 0.0
            rebuilds += 1
            cand = np.empty(pi.shape[0], dtype=np.int64)
            crho2 = np.empty(pi.shape[0])
            cq2 = np.empty(pi.shape[0])
            sel = np.empty(pi.shape[0], dtype=np.int64)
            dist = np.empty(pi.shape[0])
        if code != 0:  # a list wide enough was not found: the reference runs this tick
            return m, STOP_LIST, nh, pi, pj, lpos, rebuilds
        if nh + nsel > cap:
            return m, STOP_HITS_FULL, nh, pi, pj, lpos, rebuilds
        for q in range(nsel):  # (every selected pair is closer than rho_min)
            p = sel[q]
            hits[nh, 0] = m
            hits[nh, 1] = pi[p]
            hits[nh, 2] = pj[p]
            hit_d[nh] = dist[q]
            nh += 1
        s_min[m] = step_min
        fs[F_LAST] = step_min
        fs[F_BEST] = min(fs[F_BEST], step_min)
        record = k % rec == 0
        slot = k // rec if record else 0
        finite = _finish(dt, pos, vel, prev, z, has_k3, feedforward, avoid_on, lim, lpos, fs,
                         anchored, h, hdd, uc, rep, tan, acc, raw, e_out, fig, record,
                         out_pos[slot], out_vel[slot], out_acc[slot], out_h[slot],
                         out_av[slot])
        rmax = fig[0]
        s_track[m] = fig[1]
        s_coh[m] = fig[2]
        s_meanu[m] = fig[3]
        s_maxu[m] = fig[4]
        s_peak[m] = fig[5]
        s_fe[m] = math.nan
        if (frames0 + m) % fe_every == 0:
            ex = diameter(e_out)
            s_fe[m] = ex
            code = ABOVE_YES if ex > tol else ABOVE_NO
        elif rmax > tol:
            code = ABOVE_YES
        elif 2.0 * rmax <= tol:
            code = ABOVE_NO
        else:
            code = ABOVE_YES if diameter(e_out) > tol else ABOVE_NO
        s_above[m] = code
        if not finite:
            return m + 1, STOP_NOT_FINITE, nh, pi, pj, lpos, rebuilds
    return nsteps, DONE, nh, pi, pj, lpos, rebuilds
