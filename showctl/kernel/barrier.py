"""The decision of the barrier safety filter of :mod:`showctl.control.safety` compiled: its
predicted paths, pair test and escalation.

:func:`decide` is ``BarrierFilter._decide`` of :mod:`showctl.control.safety`: on the same
inputs (``BarrierInputs``: the states predicted to now, the commands in flight, the horizon, the
distance needed, all computed by the reference's ``_inputs``) it builds the three candidate
paths of every drone (nominal then brake, turned then brake, brake now), their bounding boxes
and the chord minimum of each candidate pair in loops compiled by numba, with numpy's operation
order for each element (no fastmath, so no fused multiply-adds), because the filter's choices
sit on the safety boundary and a rounding difference there would change a decision:

* what numpy computes with its own vector routines stays numpy's, called on the same values:
  the dense product of the linear part (``base``, BLAS) and every ``expm1`` of the ramp
  responses (numpy's AVX-512 ``expm1`` and the C library's, which numba calls, differ in the
  last bit for about 2 % of arguments). A plan's ramp responses ``r(theta - t1)`` depend on
  the drone only through its number of full braking ticks, so they are evaluated once per
  number (``(K, S)`` tables, ``K`` up to 100 at 8 m/s, 4 m/s^2, 50 Hz), not per drone
  (``(S, N)``);
* the per-element arithmetic (the plans' sums, the paths, the boxes, the chords) is written in
  the reference's order; the sums of three squares (numpy's ``@ ones(3)``) left to right;
* the candidate pairs are the reference's set, the pairs whose boxes are closer than ``need``:
  found on a cell grid among the box centres within the radius of the reference's KD-tree
  query (:func:`box_pairs`; the KD-tree itself when the grid would be too sparse);
* the escalation to the fixed point (:func:`escalate`) makes the reference's tests, pair by
  pair, with the reference's thresholds.

``showctl.control.safety.CompiledBarrierFilter`` overrides only ``_decide`` with it (the inputs
and the commit, the lag's state, the ghost and the statistics, are the reference's own code),
and ``showctl.control.safety.barrier_filter`` picks it when the compiled kernels are in use.
This module imports nothing of :mod:`showctl.control` (the dependency runs control -> kernel).
Layout: the paths are ``(3, N, S, 3)`` (a drone's samples contiguous for the pair test), not
the reference's ``(3, S, N, 3)``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from showctl.geometry import close_pairs
from showctl.kernel._jit import njit
from showctl.kernel.pairs import cell_pairs
from showctl.sim.plant import free_response, ramp_response

if TYPE_CHECKING:
    from showctl.control.safety import BarrierInputs


@njit
def plan_coeffs_into(v: np.ndarray, dt: float, max_a: float, max_h: float, max_v: float,
                     d: np.ndarray, ab: np.ndarray, nfull: np.ndarray, remdt: np.ndarray,
                     first: np.ndarray) -> None:
    """The per-drone part of the reference's ``_plan`` (and ``_brake_accel_limit``) for the
    velocities to cancel ``v`` ``(N, 3)``: the brake direction ``d``, its acceleration ``ab``,
    the full braking ticks ``nfull``, the last partial tick ``rem / dt`` and the first
    command ``first``."""
    for q in range(v.shape[0]):
        vx = v[q, 0]
        vy = v[q, 1]
        vz = v[q, 2]
        vm = math.sqrt(vx * vx + vy * vy + vz * vz)
        if vm > 1e-12:
            dx = -vx / vm
            dy = -vy / vm
            dz = -vz / vm
            h = math.hypot(dx, dy)
            lim = min(max_a, min(max_h / h, max_v / abs(dz))) * (1.0 - 1e-9)
        else:
            dx = 0.0
            dy = 0.0
            dz = 0.0
            lim = 1.0
        d[q, 0] = dx
        d[q, 1] = dy
        d[q, 2] = dz
        ab[q] = lim
        nf = math.floor(vm / (lim * dt))
        nfull[q] = nf
        remdt[q] = (vm - nf * lim * dt) / dt
        f = min(lim, vm / dt)
        first[q, 0] = dx * f
        first[q, 1] = dy * f
        first[q, 2] = dz * f


@njit
def paths_into(base: np.ndarray, cand: np.ndarray, u_nom: np.ndarray, u_alt: np.ndarray,
               r0: np.ndarray, tab1: np.ndarray, tab2: np.ndarray, inv: np.ndarray,
               ab: np.ndarray, remdt: np.ndarray, d: np.ndarray, stale: np.ndarray,
               traj: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """The three candidate paths ``traj`` ``(3, N, S, 3)`` and each drone's box over them.

    ``base`` ``(S, N, 3)`` the linear part; ``cand`` ``(S,)`` the held command's pulse;
    ``u_nom``, ``u_alt`` ``(N, 3)``; per plan ``c`` (0 nominal, 1 turned, 2 brake now):
    ``r0[c]`` ``(S,)``, ``tab1[c]``, ``tab2[c]`` ``(K, S)`` ramp responses at ``t1`` and
    ``t1 + dt`` for the drone's row ``inv[c, n]``, ``ab[c]``, ``remdt[c]`` (``rem / dt``)
    ``(N,)``, ``d[c]`` ``(N, 3)``. Stale drones' three paths are ``base + own``. ``lo``,
    ``hi`` ``(N, 3)``: the boxes (over all three paths, every sample; NaN if one is)."""
    ns = base.shape[0]
    n = base.shape[1]
    for q in range(n):
        l0 = math.inf
        l1 = math.inf
        l2 = math.inf
        h0 = -math.inf
        h1 = -math.inf
        h2 = -math.inf
        bad = False
        for c in range(3):
            own = u_alt if c == 1 else u_nom
            o0 = own[q, 0]
            o1 = own[q, 1]
            o2 = own[q, 2]
            row = inv[c, q]
            a_ = ab[c, q]
            rd = remdt[c, q]
            d0 = d[c, q, 0]
            d1 = d[c, q, 1]
            d2 = d[c, q, 2]
            for s in range(ns):
                cs = cand[s]
                if stale[q]:
                    x0 = base[s, q, 0] + cs * u_nom[q, 0]
                    x1 = base[s, q, 1] + cs * u_nom[q, 1]
                    x2 = base[s, q, 2] + cs * u_nom[q, 2]
                else:
                    r1 = tab1[c, row, s]
                    g = a_ * (r0[c, s] - r1) + rd * (r1 - tab2[c, row, s])
                    if c == 2:
                        x0 = base[s, q, 0] + d0 * g
                        x1 = base[s, q, 1] + d1 * g
                        x2 = base[s, q, 2] + d2 * g
                    else:
                        x0 = (base[s, q, 0] + cs * o0) + d0 * g
                        x1 = (base[s, q, 1] + cs * o1) + d1 * g
                        x2 = (base[s, q, 2] + cs * o2) + d2 * g
                traj[c, q, s, 0] = x0
                traj[c, q, s, 1] = x1
                traj[c, q, s, 2] = x2
                l0 = x0 if x0 < l0 else l0
                l1 = x1 if x1 < l1 else l1
                l2 = x2 if x2 < l2 else l2
                h0 = x0 if x0 > h0 else h0
                h1 = x1 if x1 > h1 else h1
                h2 = x2 if x2 > h2 else h2
                bad = bad | (x0 != x0) | (x1 != x1) | (x2 != x2)
        if bad:  # numpy's min and max propagate NaN
            l0 = l1 = l2 = h0 = h1 = h2 = math.nan
        lo[q, 0] = l0
        lo[q, 1] = l1
        lo[q, 2] = l2
        hi[q, 0] = h0
        hi[q, 1] = h1
        hi[q, 2] = h2


@njit
def box_pairs(lo: np.ndarray, hi: np.ndarray, finite: np.ndarray, need: float
              ) -> tuple[np.ndarray, np.ndarray, bool]:
    """The reference's candidate pairs: drones whose boxes ``lo``, ``hi`` are closer than
    ``need`` (searched on a cell grid among the boxes' centres within ``need + 2 r_max``, the
    radius of the reference's KD-tree query), finite drones only, ``i < j``. ``ok`` False:
    the grid would be too sparse (the caller uses the KD-tree)."""
    n = lo.shape[0]
    ctr = np.empty((n, 3))
    r_max = 0.0
    nf = 0
    for q in range(n):
        for k in range(3):
            ctr[q, k] = 0.5 * (lo[q, k] + hi[q, k])
        if finite[q]:
            nf += 1
            w0 = hi[q, 0] - lo[q, 0]
            w1 = hi[q, 1] - lo[q, 1]
            w2 = hi[q, 2] - lo[q, 2]
            rad = 0.5 * math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            if rad > r_max or rad != rad:
                r_max = rad
        else:
            ctr[q, 0] = 0.0
            ctr[q, 1] = 0.0
            ctr[q, 2] = 0.0
    empty = np.zeros(0, dtype=np.int64)
    if nf < 2:
        return empty, empty.copy(), True
    pi, pj, ok = cell_pairs(ctr, need + 2.0 * r_max)
    if not ok:
        return empty, empty.copy(), False
    keep = np.zeros(pi.shape[0], dtype=np.bool_)
    nk = 0
    need2 = need * need
    for p in range(pi.shape[0]):
        a = pi[p]
        b = pj[p]
        if not (finite[a] and finite[b]):
            continue
        s0 = max(max(lo[b, 0] - hi[a, 0], lo[a, 0] - hi[b, 0]), 0.0)
        s1 = max(max(lo[b, 1] - hi[a, 1], lo[a, 1] - hi[b, 1]), 0.0)
        s2 = max(max(lo[b, 2] - hi[a, 2], lo[a, 2] - hi[b, 2]), 0.0)
        if s0 * s0 + s1 * s1 + s2 * s2 < need2:
            keep[p] = True
            nk += 1
    oi = np.empty(nk, dtype=np.int64)
    oj = np.empty(nk, dtype=np.int64)
    w = 0
    for p in range(pi.shape[0]):
        if keep[p]:
            oi[w] = pi[p]
            oj[w] = pj[p]
            w += 1
    return oi, oj, True


@njit
def dmin_into(traj: np.ndarray, i: np.ndarray, j: np.ndarray, sel: np.ndarray,
              li: np.ndarray, lj: np.ndarray, out: np.ndarray) -> None:
    """Chord minimum over the horizon of pairs ``sel`` (drones ``i[sel]``, ``j[sel]`` on their
    paths ``li``, ``lj``), as :func:`showctl.geometry.chord_closest_approach` then ``min``."""
    ns = traj.shape[2]
    for q in range(sel.shape[0]):
        p = sel[q]
        a = i[p]
        b = j[p]
        la = li[q]
        lb = lj[q]
        m = math.inf
        x0 = traj[la, a, 0, 0] - traj[lb, b, 0, 0]
        y0 = traj[la, a, 0, 1] - traj[lb, b, 0, 1]
        z0 = traj[la, a, 0, 2] - traj[lb, b, 0, 2]
        for s in range(1, ns):
            x1 = traj[la, a, s, 0] - traj[lb, b, s, 0]
            y1 = traj[la, a, s, 1] - traj[lb, b, s, 1]
            z1 = traj[la, a, s, 2] - traj[lb, b, s, 2]
            dx = x1 - x0
            dy = y1 - y0
            dz = z1 - z0
            dd = dx * dx + dy * dy + dz * dz
            dot = x0 * dx + y0 * dy + z0 * dz
            t = -dot / (dd if dd > 0 else 1.0)
            t = min(max(t, 0.0), 1.0)
            rx = x0 + t * dx
            ry = y0 + t * dy
            rz = z0 + t * dz
            dist = math.sqrt(rx * rx + ry * ry + rz * rz)
            if dist < m or dist != dist:
                if m == m:
                    m = dist
            x0 = x1
            y0 = y1
            z0 = z1
        out[q] = m


@njit
def _fallback_into(traj: np.ndarray, i: np.ndarray, j: np.ndarray, p: int, d_bb: np.ndarray,
                   one: np.ndarray, two: np.ndarray, out: np.ndarray) -> float:
    """The both-brake chord minimum of pair ``p``, computed once (``d_bb``, NaN: not yet)."""
    if d_bb[p] != d_bb[p]:
        one[0] = p
        dmin_into(traj, i, j, one, two, two, out)
        d_bb[p] = out[0]
    return float(d_bb[p])


@njit
def escalate(traj: np.ndarray, i: np.ndarray, j: np.ndarray, level: np.ndarray,
             fr: np.ndarray, stale: np.ndarray, need: float, tol: float, first_tick: bool
             ) -> tuple[float, int, int]:
    """The reference's escalation to the fixed point (nominal -> turned right -> brake), pair
    by pair in the reference's order of tests: ``level`` ``(N,)`` is set in place; returns
    ``(smallest predicted distance of the commands sent, unresolved pairs, initial unsafe
    pairs (first tick only, else 0))``."""
    n = level.shape[0]
    npairs = i.shape[0]
    d_bb = np.full(npairs, np.nan)
    d_sent = np.full(npairs, np.inf)
    one = np.zeros(1, dtype=np.int64)
    two = np.full(1, 2, dtype=np.int64)
    tmp = np.zeros(1)
    initial = 0
    if first_tick:
        for p in range(npairs):
            if _fallback_into(traj, i, j, p, d_bb, one, two, tmp) < need:
                initial += 1
    for q in range(n):
        if stale[q]:
            level[q] = 2
    todo = np.empty(npairs, dtype=np.int64)
    nt = 0
    for p in range(npairs):
        if not (stale[i[p]] and stale[j[p]]):
            todo[nt] = p
            nt += 1
    li = np.empty(npairs, dtype=np.int64)
    lj = np.empty(npairs, dtype=np.int64)
    dd = np.empty(npairs)
    new = np.zeros(n, dtype=np.bool_)
    for _ in range(2 * n + 2):
        if nt == 0:
            break
        for q in range(nt):
            li[q] = level[i[todo[q]]]
            lj[q] = level[j[todo[q]]]
        dmin_into(traj, i, j, todo[:nt], li[:nt], lj[:nt], dd[:nt])
        new[:] = False
        for q in range(nt):
            p = todo[q]
            d_sent[p] = dd[q]
            if dd[q] < need - 1e-9:
                fb = _fallback_into(traj, i, j, p, d_bb, one, two, tmp)
                thr = fb if fb < need - tol else need
                if dd[q] < thr - 1e-9:
                    new[i[p]] = True
                    new[j[p]] = True
        anynew = False
        for q in range(n):
            new[q] = new[q] and fr[q] and level[q] < 2
            anynew = anynew or new[q]
        if not anynew:
            break
        for q in range(n):
            if new[q]:
                level[q] += 1
        nt = 0
        for p in range(npairs):
            if (new[i[p]] or new[j[p]]) and not (level[i[p]] == 2 and level[j[p]] == 2):
                todo[nt] = p
                nt += 1
    low = math.inf
    for p in range(npairs):
        if level[i[p]] == 2 and level[j[p]] == 2:
            d_sent[p] = _fallback_into(traj, i, j, p, d_bb, one, two, tmp)
        x = d_sent[p]
        if x < low or x != x:
            low = x
    unresolved = 0
    for p in range(npairs):
        if d_bb[p] == d_bb[p] and d_bb[p] < need - tol:
            unresolved += 1
    return low, unresolved, initial


def plans(v3: np.ndarray, starts: tuple[float, float, float], theta: np.ndarray, dt: float,
          tau: float, max_a: float, max_h: float, max_v: float,
          pulses: list[tuple[float, float]]) -> tuple[np.ndarray, ...]:
    """The reference's ``_plan`` for the three candidates (velocities to cancel ``v3``
    ``(3, N, 3)`` from ``starts``, lag ``tau``, the acceleration limits ``max_a``, ``max_h``,
    ``max_v``) up to its paths: ``(r0, tab1, tab2, inv, ab, rem / dt, d, first, pulse)``. Its
    ``(S, N)`` ramp responses ``r(theta - t1)``, ``r(theta - t1 - dt)`` depend on the drone
    only through its number of full braking ticks: they come as ``(3, K, S)`` tables (numpy's
    ``ramp_response`` on the same arguments, once per number that occurs, shared by plans with
    the same start) and ``inv`` ``(3, N)`` the drones' rows. Last, ``pulse``
    ``(len(pulses), S)``: the reference's ``_pulse`` of each ``(start, length)``; every ramp
    response of the tick in one numpy call."""
    n = v3.shape[1]
    d = np.empty((3, n, 3))
    ab = np.empty((3, n))
    nfull = np.empty((3, n))
    remdt = np.empty((3, n))
    first = np.empty((3, n, 3))
    for c in range(3):
        plan_coeffs_into(v3[c], dt, max_a, max_h, max_v, d[c], ab[c], nfull[c], remdt[c],
                         first[c])
    ns = theta.shape[0]
    inv = np.empty((3, n), dtype=np.int64)
    groups = [[c for c in range(3) if starts[c] == st] for st in dict.fromkeys(starts)]
    ks = []
    for g in groups:  # plans with the same start share their tables
        nf = nfull[g].reshape(-1)
        lo_k = float(nf.min(initial=0.0))
        span = float(nf.max(initial=0.0)) - lo_k + 1.0
        if math.isfinite(span) and span <= 1e6:  # the numbers that occur, in order
            at = (nf - lo_k).astype(np.int64)
            used = np.zeros(int(span), dtype=bool)
            used[at] = True
            row = np.cumsum(used) - 1
            k = lo_k + np.flatnonzero(used).astype(float)
            rows = row[at]
        else:
            k, rows = np.unique(nf, return_inverse=True)
        inv[g] = np.asarray(rows, dtype=np.int64).reshape(len(g), n)
        ks.append(k)
    th = theta[None, :]
    args = [theta - st for st in starts]
    for g, k in zip(groups, ks, strict=True):
        x1 = th - (starts[g[0]] + k * dt)[:, None]  # th - t1, as the reference
        args += [x1, x1 - dt]  # and (th - t1) - dt
    extra = []
    for st0, ln in pulses:  # _pulse's two ramp responses
        extra += [theta - st0, theta - st0 - ln]
    val = ramp_response(np.concatenate([x.reshape(-1) for x in args + extra]), tau)
    kmax = max(len(k) for k in ks)
    r0 = val[:3 * ns].reshape(3, ns)
    tab1 = np.zeros((3, kmax, ns))
    tab2 = np.zeros((3, kmax, ns))
    at0 = 3 * ns
    for g, k in zip(groups, ks, strict=True):
        m = len(k) * ns
        t1v = val[at0:at0 + m].reshape(-1, ns)
        t2v = val[at0 + m:at0 + 2 * m].reshape(-1, ns)
        for c in g:
            tab1[c, :len(k)] = t1v
            tab2[c, :len(k)] = t2v
        at0 += 2 * m
    pv = val[at0:].reshape(-1, ns)
    pulse = pv[0::2] - pv[1::2]
    return r0, tab1, tab2, inv, ab, remdt, d, first, pulse


def decide(x: BarrierInputs, max_a: float, max_h: float, max_v: float
           ) -> tuple[np.ndarray, np.ndarray, int, int, float, int]:
    """The reference's decision (``BarrierFilter._decide``) compiled, on the same inputs ``x``
    (:class:`showctl.control.safety.BarrierInputs`) with the acceleration limits ``max_a``
    (total), ``max_h`` (horizontal), ``max_v`` (vertical), m/s^2: returns ``(level, u_brk,
    pairs checked, unresolved pairs, smallest predicted distance sent, initial unsafe pairs)``,
    the fields of its ``BarrierDecision``."""
    dt, tau, lat, hold = x.dt, x.tau, x.lat, x.hold
    theta = x.theta
    ns = len(theta)
    u_nom, u_alt = x.u_nom, x.u_alt
    n = u_nom.shape[0]
    v3 = np.stack([x.v_eff + u_nom * hold, x.v_eff + u_alt * hold, x.v_eff])
    live = [m for m, (s, e) in enumerate(zip(x.starts, x.ends, strict=True)) if e > s]
    r0, tab1, tab2, inv, ab, remdt, d, first, pulse = plans(
        v3, (lat + hold, lat + hold, lat), theta, dt, tau, max_a, max_h, max_v,
        [(x.starts[m], x.ends[m] - x.starts[m]) for m in live] + [(lat, hold)])
    cols = [np.ones(ns), theta, free_response(theta, tau)]
    xs = [x.pos, x.vel, x.a0]
    for q, m in enumerate(live):
        cols.append(pulse[q])
        xs.append(x.pend[-1 - m])
    base_c = np.stack(cols, axis=1)
    base = (base_c @ np.stack(xs).reshape(len(xs), -1)).reshape(ns, n, 3)
    cand = pulse[-1]
    traj = np.empty((3, n, ns, 3))
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    paths_into(np.ascontiguousarray(base), np.ascontiguousarray(cand),
               np.ascontiguousarray(u_nom), np.ascontiguousarray(u_alt), r0, tab1, tab2,
               inv, ab, remdt, d, x.stale, traj, lo, hi)
    need, finite = x.need, x.finite
    pi_, pj_, ok = box_pairs(lo, hi, finite, need)
    if ok:
        pairs = np.stack([pi_, pj_], axis=1)
    else:  # a domain too sparse for a cell grid: the reference's KD-tree
        ctr = 0.5 * (lo + hi)
        rad = 0.5 * np.sqrt(np.square(hi - lo) @ np.ones(3))
        r_max = float(rad[finite].max(initial=0.0))
        pairs = close_pairs(ctr, need + 2.0 * r_max, mask=finite)
        if len(pairs):
            a_, b_ = pairs[:, 0], pairs[:, 1]
            sep = np.maximum(np.maximum(lo[b_] - hi[a_], lo[a_] - hi[b_]), 0.0)
            pairs = pairs[np.square(sep) @ np.ones(3) < need * need]
    level = np.zeros(n, dtype=np.intp)
    i, j = ((np.ascontiguousarray(pairs[:, 0], dtype=np.int64),
             np.ascontiguousarray(pairs[:, 1], dtype=np.int64)) if len(pairs)
            else (np.zeros(0, np.int64), np.zeros(0, np.int64)))
    low, unresolved, initial = escalate(traj, i, j, level, x.fr, x.stale, need, x.tol,
                                        x.first_tick)
    return level, first[2], len(pairs), unresolved, low, initial
