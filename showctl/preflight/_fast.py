"""Compiled loops of preflight's reference checks (numba, ``cache=True``).

The numpy code of :mod:`showctl.preflight.static` and :mod:`showctl.preflight.bounds` is the
reference; these kernels compute the same numbers, element by element in the same order, for a
chunk of samples at a time:

* :func:`chunk_bounds`: the per-axis acceleration and jerk bounds of every drone on every
  interval (:func:`showctl.preflight.bounds.deriv_bound` with ``j`` None);
* :func:`drone_checks`: the sampled values, violations and undecided intervals of the per-drone
  checks that have a code (speeds, accelerations, heights, minimum navigation altitude), and the
  peak figures;
* :func:`valid_until` and :func:`pair_run`: the pair checks over a Verlet list (pairs within
  ``R + skin`` of a build sample, valid while no drone has moved more than half the skin), which
  replaces a neighbour search per sample.

Show frame ENU; m, s, m/s, m/s^2.
"""

from __future__ import annotations

import math

import numpy as np

from showctl.kernel._jit import njit

# check codes of drone_checks (static._DroneCheck.code)
HSPEED, VSPEED, ACCEL, HACCEL, VACCEL, HEIGHT, MIN_NAV = range(7)

MJ1, MJ2, MJ3 = 15.0 / 8.0, 10.0 / math.sqrt(3.0), 60.0
"""``max |s^(m)|`` of the minimum-jerk blend on [0, 1], m = 1..3 (bounds.MJ_DERIV_MAX)."""


@njit
def _mj_max(order: int) -> float:
    if order == 1:
        return MJ1
    if order == 2:
        return MJ2
    return MJ3


@njit
def _sin_fac(order: int, w: float, ramp: float, ts0: float, ts1: float, a: float,
             b: float) -> float:
    """The factor of ``|A|`` in :func:`showctl.preflight.bounds._sinusoid_bound` (0 outside)."""
    if not (a <= ts1 and b >= ts0):
        return 0.0
    plain = w**order
    if ramp > 0.0 and (a < ts0 + ramp or b > ts1 - ramp):
        tot = 0.0
        for q in range(order + 1):
            e = 1.0 if q == 0 else _mj_max(q) / ramp**q
            tot += _comb(order, q) * e * w ** (order - q)
        return tot
    return plain


@njit
def _comb(n: int, k: int) -> float:
    out = 1.0
    for q in range(k):
        out = out * (n - q) / (q + 1)
    return out


@njit
def chunk_bounds(tc: np.ndarray, kt: np.ndarray, hold: np.ndarray, off: np.ndarray,
                 mot: np.ndarray, amp: np.ndarray, acc: np.ndarray, jerk: np.ndarray) -> None:
    """Fill ``acc`` and ``jerk`` ``(M, N, 3)``: per-axis bounds of ``|h''|`` and ``|h'''|`` of
    every drone on the intervals ``[tc[k], tc[k + 1]]`` (the arrays of
    :class:`showctl.kernel.reference.CompiledSampler`)."""
    m = tc.shape[0] - 1
    n = off.shape[1]
    nk = kt.shape[0]
    t1s = kt[1:].copy()
    t0s = kt[:-1] + hold[:-1]
    for k in range(m):
        a = tc[k]
        b = tc[k + 1]
        for r in range(n):
            for ax in range(3):
                acc[k, r, ax] = 0.0
                jerk[k, r, ax] = 0.0
        if nk > 1:
            # segments s: from kt[s] + hold[s] to kt[s + 1]
            lo = np.searchsorted(t1s, a, side="right")
            hi = np.searchsorted(t0s, b, side="left")
            for s in range(lo, hi):
                span = t1s[s] - t0s[s]
                s2 = span**2
                s3 = span**3
                for r in range(n):
                    for ax in range(3):
                        d = abs(off[s + 1, r, ax] - off[s, r, ax])
                        va = MJ2 * d / s2
                        vj = MJ3 * d / s3
                        if va > acc[k, r, ax]:
                            acc[k, r, ax] = va
                        if vj > jerk[k, r, ax]:
                            jerk[k, r, ax] = vj
        for mi in range(mot.shape[0]):
            period, ts0, ts1, ramp = mot[mi, 0], mot[mi, 1], mot[mi, 2], mot[mi, 3]
            w = 2.0 * np.pi / period
            f2 = _sin_fac(2, w, ramp, ts0, ts1, a, b)
            f3 = _sin_fac(3, w, ramp, ts0, ts1, a, b)
            for r in range(n):
                for ax in range(3):
                    am = abs(amp[mi, r, ax])
                    acc[k, r, ax] += am * f2
                    jerk[k, r, ax] += am * f3


@njit
def _nxy(x: float, y: float) -> float:
    return math.sqrt(x * x + y * y)


@njit
def _nrm(x: float, y: float, z: float) -> float:
    return math.sqrt(x * x + y * y + z * z)


@njit
def drone_checks(h: np.ndarray, hd: np.ndarray, hdd: np.ndarray, acc: np.ndarray,
                 jerk: np.ndarray, dt: np.ndarray, codes: np.ndarray, par: np.ndarray,
                 thr: np.ndarray, q: np.ndarray, bad: np.ndarray, und: np.ndarray,
                 flags: np.ndarray, peaks: np.ndarray) -> None:
    """The coded per-drone checks of a chunk of ``M + 1`` samples (``M`` may be 0).

    For check ``c`` (code ``codes[c]``, parameters ``par[c]``, threshold ``thr[c]`` = limit +
    TOL): ``q[c]`` ``(M+1, N)`` its values, ``bad[c]`` where they exceed ``thr``, ``und[c]``
    ``(M, N)`` the intervals whose upper bound exceeds ``thr`` with both ends at or below it;
    ``flags[c] = (any bad, any und)``. ``peaks`` (5,): running max horizontal speed, vertical
    speed, acceleration, height and min height.
    """
    mp1 = h.shape[0]
    n = h.shape[1]
    # the sampled quantities (by code: HSPEED .. VACCEL) and their Lipschitz constants
    base = np.empty((5, mp1, n))
    lip = np.empty((5, max(mp1 - 1, 0), n))
    p0_, p1_, p2_, p3_, p4_ = peaks[0], peaks[1], peaks[2], peaks[3], peaks[4]
    for k in range(mp1):
        for r in range(n):
            hs = _nxy(hd[k, r, 0], hd[k, r, 1])
            vs = abs(hd[k, r, 2])
            ac = _nrm(hdd[k, r, 0], hdd[k, r, 1], hdd[k, r, 2])
            z = h[k, r, 2]
            base[HSPEED, k, r] = hs
            base[VSPEED, k, r] = vs
            base[ACCEL, k, r] = ac
            base[HACCEL, k, r] = _nxy(hdd[k, r, 0], hdd[k, r, 1])
            base[VACCEL, k, r] = abs(hdd[k, r, 2])
            p0_ = max(p0_, hs)
            p1_ = max(p1_, vs)
            p2_ = max(p2_, ac)
            p3_ = max(p3_, z)
            p4_ = min(p4_, z)
    peaks[0], peaks[1], peaks[2], peaks[3], peaks[4] = p0_, p1_, p2_, p3_, p4_
    for k in range(mp1 - 1):
        for r in range(n):
            lip[HSPEED, k, r] = _nxy(acc[k, r, 0], acc[k, r, 1])
            lip[VSPEED, k, r] = acc[k, r, 2]
            lip[ACCEL, k, r] = _nrm(jerk[k, r, 0], jerk[k, r, 1], jerk[k, r, 2])
            lip[HACCEL, k, r] = _nxy(jerk[k, r, 0], jerk[k, r, 1])
            lip[VACCEL, k, r] = jerk[k, r, 2]
    for c in range(codes.shape[0]):
        code = codes[c]
        p0 = par[c, 0]
        p1 = par[c, 1]
        th = thr[c]
        qc = q[c]
        if code == HEIGHT:
            for k in range(mp1):
                for r in range(n):
                    qc[k, r] = p0 * h[k, r, 2]
        elif code == MIN_NAV:
            for k in range(mp1):
                for r in range(n):
                    qc[k, r] = min(p0 - h[k, r, 2], base[HSPEED, k, r] - p1)
        else:
            qc[:, :] = base[code]
        anyb = False
        bc = bad[c]
        for k in range(mp1):
            for r in range(n):
                b = qc[k, r] > th
                bc[k, r] = b
                anyb |= b
        anyu = False
        uc = und[c]
        for k in range(mp1 - 1):
            d = dt[k]
            for r in range(n):
                qa = qc[k, r]
                qb = qc[k + 1, r]
                if code == HEIGHT:
                    ub = max(qa, qb) + acc[k, r, 2] * (d * d) / 8.0
                elif code == MIN_NAV:
                    low = max(p0 - h[k, r, 2], p0 - h[k + 1, r, 2]) + acc[k, r, 2] * (d * d) / 8.0
                    fast = (0.5 * (base[HSPEED, k, r] + base[HSPEED, k + 1, r])
                            + 0.5 * lip[HSPEED, k, r] * d - p1)
                    ub = min(low, fast)
                else:
                    ub = 0.5 * (qa + qb) + 0.5 * lip[code, k, r] * d
                u = ub > th and qa <= th and qb <= th
                uc[k, r] = u
                anyu |= u
        flags[c, 0] = anyb
        flags[c, 1] = anyu


@njit
def valid_until(h: np.ndarray, p0: np.ndarray, radius: np.ndarray, rv: float, k0: int) -> int:
    """The first sample ``k >= k0`` at which a Verlet list built at positions ``p0`` with radius
    ``rv`` may miss a pair within ``radius[k]``: ``2 max_i |h_i(k) - p0_i| + radius[k]`` above
    ``rv`` less a rounding margin (``h.shape[0]`` if none)."""
    mp1 = h.shape[0]
    n = h.shape[1]
    for k in range(k0, mp1):
        worst = 0.0
        for r in range(n):
            x = h[k, r, 0] - p0[r, 0]
            y = h[k, r, 1] - p0[r, 1]
            z = h[k, r, 2] - p0[r, 2]
            worst = max(worst, x * x + y * y + z * z)
        if 2.0 * math.sqrt(worst) + radius[k] > rv * (1.0 - 1e-12) - 1e-9:
            return k
    return mp1


@njit
def _before(v: float, t: float, i: int, j: int, bv: float, bt: float, bi: int, bj: int,
            tie: float) -> bool:
    """``(v, t, i, j)`` beats ``(bv, ...)`` for a maximum: more than ``tie`` larger, or within
    ``tie`` and earlier, then the lower pair (the rule of ``static._better``)."""
    tol = tie * max(1.0, abs(bv)) if math.isfinite(bv) else 0.0
    if v > bv + tol:
        return True
    if v < bv - tol:
        return False
    if t != bt:
        return t < bt
    if i != bi:
        return i < bi
    return j < bj


@njit
def _row(f: np.ndarray, ij: np.ndarray, count: int, a: float, b: float, c: float, i: int,
         j: int) -> int:
    """Write the row ``(a, b, c)``, ``(i, j)`` at ``count`` if there is room; ``count + 1``."""
    if count < f.shape[0]:
        f[count, 0] = a
        f[count, 1] = b
        f[count, 2] = c
        ij[count, 0] = i
        ij[count, 1] = j
    return count + 1


@njit
def pair_run(h: np.ndarray, hd: np.ndarray, speed: np.ndarray, anrm: np.ndarray,
             tc: np.ndarray, radius: np.ndarray, k0: int, k1: int, pi: np.ndarray,
             pj: np.ndarray, thr_d: float, zone: float, avoid: bool, tie: float,
             best: np.ndarray, best_ij: np.ndarray, closing: np.ndarray,
             closing_ij: np.ndarray, scratch: np.ndarray, log_f: np.ndarray,
             log_i: np.ndarray, cand_f: np.ndarray, cand_i: np.ndarray) -> tuple[int, int]:
    """The pair checks of intervals ``k0 .. k1 - 1`` of a chunk over the listed pairs ``pi <
    pj`` (every pair within ``radius[k]`` at each sample ``k0 .. k1`` must be listed).

    For each pair and interval whose pair is within the radius at either end:

    * sampled distances below ``thr_d`` go to the log: ``log_f`` rows ``(d, t, dt)``,
      ``log_i`` rows ``(i, j)``;
    * the chord's closest approach; when it enters ``zone`` (and ``avoid``), the closing speeds
      at both ends update ``closing`` ``(v, t)`` / ``closing_ij``;
    * items the chord bound (cheap acceleration bound) and the speed bound both fail to prove go
      to ``cand_f`` rows ``(chord, t_a, t_b)``, ``cand_i`` rows ``(i, j)``.

    The sampled minimum distance over the pairs found at each sample updates ``best[k]``
    ``(d)`` and ``best_ij[k]``. Returns ``(log rows, candidate rows)``; rows beyond the arrays'
    length are counted, not written (the caller grows them and runs again).
    """
    nlog = 0
    ncand = 0
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        for k in range(k0, k1 + 1):
            x = h[k, i, 0] - h[k, j, 0]
            y = h[k, i, 1] - h[k, j, 1]
            z = h[k, i, 2] - h[k, j, 2]
            d = math.sqrt(x * x + y * y + z * z)
            scratch[k, 0] = x
            scratch[k, 1] = y
            scratch[k, 2] = z
            scratch[k, 3] = d
            if d <= radius[k] and _before(-d, 0.0, i, j, -best[k], 0.0, best_ij[k, 0],
                                          best_ij[k, 1], tie):
                best[k] = d
                best_ij[k, 0] = i
                best_ij[k, 1] = j
        for k in range(k0, k1):
            da = scratch[k, 3]
            db = scratch[k + 1, 3]
            if not (da <= radius[k] or db <= radius[k + 1]):
                continue
            ta = tc[k]
            tb = tc[k + 1]
            dtk = tb - ta
            if da < thr_d:
                nlog = _row(log_f, log_i, nlog, da, ta, dtk, i, j)
            if db < thr_d:
                nlog = _row(log_f, log_i, nlog, db, tb, dtk, i, j)
            # chord closest approach (geometry.chord_closest_approach)
            ax = scratch[k, 0]
            ay = scratch[k, 1]
            az = scratch[k, 2]
            dx = scratch[k + 1, 0] - ax
            dy = scratch[k + 1, 1] - ay
            dz = scratch[k + 1, 2] - az
            dd = dx * dx + dy * dy + dz * dz
            dot = ax * dx + ay * dy + az * dz
            s = min(max(-dot / (dd if dd > 0 else 1.0), 0.0), 1.0)
            cx = ax + s * dx
            cy = ay + s * dy
            cz = az + s * dz
            chord = math.sqrt(cx * cx + cy * cy + cz * cz)
            if avoid and chord <= zone:
                for e in range(2):
                    ke = k + e
                    rx = scratch[ke, 0]
                    ry = scratch[ke, 1]
                    rz = scratch[ke, 2]
                    vx = hd[ke, i, 0] - hd[ke, j, 0]
                    vy = hd[ke, i, 1] - hd[ke, j, 1]
                    vz = hd[ke, i, 2] - hd[ke, j, 2]
                    dist = math.sqrt(rx * rx + ry * ry + rz * rz)
                    vc = -(rx * vx + ry * vy + rz * vz) / max(dist, 1e-12)
                    te = tc[ke]
                    if _before(vc, te, i, j, closing[0], closing[1], closing_ij[0],
                               closing_ij[1], tie):
                        closing[0] = vc
                        closing[1] = te
                        closing_ij[0] = i
                        closing_ij[1] = j
            cheap = anrm[k, i] + anrm[k, j]
            if chord - cheap * (dtk * dtk) / 8.0 < thr_d:
                vs = (0.5 * (speed[k, i] + speed[k + 1, i]) + 0.5 * anrm[k, i] * dtk
                      + 0.5 * (speed[k, j] + speed[k + 1, j]) + 0.5 * anrm[k, j] * dtk)
                if 0.5 * (da + db) - 0.5 * vs * dtk < thr_d:
                    ncand = _row(cand_f, cand_i, ncand, chord, ta, tb, i, j)
    return nlog, ncand


@njit
def speeds_and_norms(hd: np.ndarray, acc: np.ndarray, speed: np.ndarray,
                     anrm: np.ndarray) -> None:
    """``speed`` ``(M+1, N)``: ``|hd|``; ``anrm`` ``(M, N)``: the norm of the per-axis
    acceleration bounds."""
    for k in range(hd.shape[0]):
        for r in range(hd.shape[1]):
            speed[k, r] = _nrm(hd[k, r, 0], hd[k, r, 1], hd[k, r, 2])
    for k in range(acc.shape[0]):
        for r in range(acc.shape[1]):
            anrm[k, r] = _nrm(acc[k, r, 0], acc[k, r, 1], acc[k, r, 2])
