"""Static checks of a show's reference trajectories, guaranteed between samples.

What is checked
---------------
The **flown** absolute reference ``p_i(t) = h_i(t) + (0, 0, altitude_m)`` (show frame ENU, m) on
``[0, duration_s]``: ``altitude_m`` lifts planar shows when they fly, as ``fly`` does, so the
altitude, ground, minimum-navigation-altitude and geofence checks are about the heights the
vehicles will really fly (a show planned at z = 0 with ``altitude_m = 0`` would move sideways on
the ground and is refused). Distances, speeds and accelerations do not depend on the lift. For a
consensus-only show (no anchoring) the formation may settle translated from ``h``; the closed-loop
check (:mod:`showctl.preflight.closed_loop`) flies the real thing.

Guarantee between samples
-------------------------
The reference is sampled every ``dt_s`` (default 0.25 s, Skybrush's 4 fps) and at every keyframe
time; on each interval the closed-form derivative bounds of :mod:`showctl.preflight.bounds` give a
certain bound on what can happen between the two samples:

* distance of a pair: the chord between the two sampled relative positions, closest approach
  computed exactly, minus ``A dt^2 / 8`` where ``A`` bounds ``|r''|`` on the interval (linear
  interpolation error of a C2 curve; the Green's function of the interpolation is one-signed, so
  the bound holds for the vector norm);
* speeds and accelerations (``|v|`` and ``|a|`` are Lipschitz with constants the acceleration and
  jerk bounds ``L``): ``sup <= (q_a + q_b) / 2 + L dt / 2``;
* heights: ``z <= max(z_a, z_b) + A_z dt^2 / 8``; the signed distance to the geofence polygon is
  1-Lipschitz in position, so it moves at most the horizontal speed bound times the time.

An interval whose bound cannot exclude a violation is split in ``SUBDIV`` parts and re-checked
(up to ``MAX_LEVELS`` times, dt / 8^6): a violation is then found on a sample, or the bound
proves there is none. A tolerance ``TOL`` (1e-3 in the check's unit: 1 mm, 1 mm/s, 1 mm/s^2)
keeps a show designed exactly at a limit from refining for ever; an interval still unresolved at
the deepest level is reported as a violation ("not proven").

A pair interval that the chord bound leaves open is also tried with the speed bound
``(d_a + d_b) / 2 - (v_i + v_j) dt / 2`` (``v`` bounds each drone's speed on the interval); only
an interval that neither proves safe is refined. So a pair farther apart than ``R + V dt`` at
both ends (``V`` bounding every drone's speed) has nothing to report, and the findings do not
depend on which nearby pairs a search returns: ``reference_checks(show, exhaustive=True)``
examines every pair on every interval, and the tests hold the two other paths to it.

Paths
-----
* numpy: a KD-tree per sample (:func:`showctl.geometry.close_pairs` with radius ``R + V dt``),
  about N log N per sample;
* compiled (``SHOWCTL_KERNEL=numba``, :mod:`showctl.preflight._fast`): the reference sampled in
  blocks, the bounds and per-drone checks in loops, and a Verlet list of pairs (pairs within
  ``R + V dt + skin`` of a build sample, kept while no drone has moved more than half the skin)
  walked once per run of intervals.

Memory is O(N x CHUNK) for a chunk of samples at a time; no N x N array is built (except by the
exhaustive reference). Worst cases within ``TIE`` (relative) of each other are reported at the
earliest time, then for the lowest drone or pair, so every path names the same ones. The polygon,
chord and closing-speed geometry is :mod:`showctl.geometry`'s; the limits are
:func:`showctl.show.limits.effective_limits`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from showctl.geometry import (
    chord_closest_approach,
    close_pairs,
    closing_speed,
    min_pair_distance,
    signed_distance_to_polygon,
)
from showctl.kernel import use_numba
from showctl.kernel.pairs import cell_pairs
from showctl.preflight import _fast
from showctl.preflight.bounds import check_supported, deriv_bound, eval_items, jump_times
from showctl.preflight.report import CheckId, Finding, PreflightReport
from showctl.show.limits import binding_key, effective_limits
from showctl.show.model import Show

DT_S = 0.25
"""Default sampling step, s (Skybrush Studio samples at 4 fps)."""
TOL = 1e-3
"""Tolerance in the check's unit (m, m/s, m/s^2) within which a limit counts as met."""
SUBDIV = 8
MAX_LEVELS = 6
CHUNK = 32
NAV_SPEED_EPS_M_S = 0.1
"""Horizontal speed below which a drone counts as not moving sideways, m/s."""
MAX_POLISH = 400
"""At most this many violating pairs get their closest approach polished to 1 ms."""
TIE = 1e-12
"""Relative difference within which two values of a worst case count as equal (the earliest
time, then the lowest drone or pair, is reported)."""
VERLET_SKIN = 0.5
"""Skin of the compiled path's Verlet lists, as a fraction of the search radius."""


# --------------------------------------------------------------------------- per-drone checks


@dataclass(frozen=True)
class _DroneCheck:
    """A scalar quantity per drone that must stay at or below ``limit``.

    ``q(h, hd, hdd)`` maps lifted states ``(..., 3)`` to ``(...)``; ``ub(qa, qb, ea, eb, A, J,
    dt)`` bounds ``q`` from above on an interval given its end values, end states, the per-axis
    acceleration and jerk bounds ``(..., 3)`` and the interval length; ``report(q, h, hd)`` turns
    the worst case into ``(value, limit, sentence)``.
    """

    name: CheckId
    unit: str
    limit: float
    q: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    ub: UpperBound
    report: Callable[[float, np.ndarray, np.ndarray], tuple[float, float, str]]
    code: int = -1
    """The same ``q`` and ``ub`` in :func:`showctl.preflight._fast.drone_checks` (-1: none)."""
    par: tuple[float, float] = (0.0, 0.0)
    """Parameters of ``code``."""


_Ends = tuple[np.ndarray, np.ndarray]
"""``(h, hdot)`` at one end of the intervals."""
UpperBound = Callable[
    [np.ndarray, np.ndarray, _Ends, _Ends, np.ndarray, np.ndarray, np.ndarray], np.ndarray
]
"""``ub(q_a, q_b, ends_a, ends_b, A, J, dt)``: an upper bound of a check's quantity on intervals."""


def _nxy(v: np.ndarray) -> np.ndarray:
    x, y = v[..., 0], v[..., 1]
    return np.asarray(np.sqrt(x * x + y * y))


def _nrm(v: np.ndarray) -> np.ndarray:
    """Row norms, summed x, y, z in that order (as the compiled kernels do)."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.asarray(np.sqrt(x * x + y * y + z * z))


def _better(new: tuple[float, float, int, int], old: tuple[float, float, int, int]) -> bool:
    """Whether ``new = (value, t, i, j)`` replaces ``old`` as a maximum: larger by more than
    ``TIE`` (relative), or within it and earlier, then the lower pair. Near-equal values (a
    rigid formation, a repeated sinusoid) are then reported the same way whatever the order of
    evaluation and the rounding of the sampler."""
    v, t, i, j = new
    bv, bt, bi, bj = old
    tol = TIE * max(1.0, abs(bv)) if math.isfinite(bv) else 0.0
    if v > bv + tol:
        return True
    if v < bv - tol or not t == t:
        return False
    if t != bt:
        return bool(t < bt) or not bt == bt
    return (i, j) < (bi, bj)


def _first_max(v: np.ndarray) -> int:
    """Index of the first value within ``TIE`` of the maximum of ``v``."""
    top = float(np.max(v))
    tol = TIE * max(1.0, abs(top)) if math.isfinite(top) else 0.0
    return int(np.flatnonzero(v >= top - tol)[0])


def _lip(lfun: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> UpperBound:
    """Upper bound of a Lipschitz quantity: ``(q_a + q_b) / 2 + L dt / 2``."""

    def ub(
        qa: np.ndarray, qb: np.ndarray, ea: _Ends, eb: _Ends, A: np.ndarray, J: np.ndarray,
        dt: np.ndarray,
    ) -> np.ndarray:
        return np.asarray(0.5 * (qa + qb) + 0.5 * lfun(A, J) * dt)

    return ub


def _height_ub(sign: float) -> UpperBound:
    """Upper bound of ``sign * z + c``: ``max(q_a, q_b) + A_z dt^2 / 8``."""

    def ub(
        qa: np.ndarray, qb: np.ndarray, ea: _Ends, eb: _Ends, A: np.ndarray, J: np.ndarray,
        dt: np.ndarray,
    ) -> np.ndarray:
        return np.asarray(np.maximum(qa, qb) + A[..., 2] * dt**2 / 8.0)

    return ub


def _drone_checks(show: Show) -> list[_DroneCheck]:
    s = show.safety
    eff = effective_limits(show)
    out: list[_DroneCheck] = []
    lh = eff.max_horizontal_speed_m_s
    lv = eff.max_vertical_speed_m_s
    la = eff.max_accel_m_s2

    def limited(
        name: CheckId, unit: str, what: str, limit: float,
        q: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
        lipschitz: Callable[[np.ndarray, np.ndarray], np.ndarray], code: int,
    ) -> _DroneCheck:
        """A speed or acceleration check: ``q`` at most ``limit``, Lipschitz with ``lipschitz``."""

        key = binding_key(show, name)

        def rep(qv: float, h: np.ndarray, hd: np.ndarray) -> tuple[float, float, str]:
            return qv, limit, (f"{what} {qv:.3g} {unit} above the limit {limit:g} {unit} of "
                               f"{key}: raise it or lengthen the transition (a later t, or "
                               "t: auto)")

        return _DroneCheck(name, unit, limit, q, _lip(lipschitz), rep, code)

    out.append(limited("horizontal_speed", "m/s", "horizontal speed", lh,
                       lambda h, hd, hdd: _nxy(hd), lambda A, J: _nxy(A), _fast.HSPEED))
    out.append(limited("vertical_speed", "m/s", "vertical speed", lv,
                       lambda h, hd, hdd: np.abs(hd[..., 2]), lambda A, J: A[..., 2],
                       _fast.VSPEED))
    out.append(limited("acceleration", "m/s^2", "acceleration", la,
                       lambda h, hd, hdd: _nrm(hdd), lambda A, J: _nrm(J), _fast.ACCEL))
    if eff.horizontal_accel_binds:
        out.append(limited("horizontal_accel", "m/s^2", "horizontal acceleration",
                           eff.max_horizontal_accel_m_s2,
                           lambda h, hd, hdd: _nxy(hdd), lambda A, J: _nxy(J),
                           _fast.HACCEL))
    if eff.vertical_accel_binds:
        out.append(limited("vertical_accel", "m/s^2", "vertical acceleration",
                           eff.max_vertical_accel_m_s2,
                           lambda h, hd, hdd: np.abs(hdd[..., 2]), lambda A, J: J[..., 2],
                           _fast.VACCEL))
    amax = s.max_altitude_m
    out.append(
        _DroneCheck(
            "altitude", "m", amax,
            lambda h, hd, hdd: h[..., 2],
            _height_ub(1.0),
            lambda q, h, hd: (q, amax, f"flies at {q:.4g} m, above the maximum {amax:g} m: "
                              "raise safety.max_altitude_m or lower the formation (or "
                              "altitude_m)"),
            _fast.HEIGHT, (1.0, 0.0),
        )
    )
    out.append(
        _DroneCheck(
            "ground", "m", 0.0,
            lambda h, hd, hdd: -h[..., 2],
            _height_ub(-1.0),
            lambda q, h, hd: (-q, 0.0, f"goes {q:.3g} m below the ground (z = 0): raise "
                              "altitude_m or the formation"),
            _fast.HEIGHT, (-1.0, 0.0),
        )
    )
    if s.min_nav_altitude_m > 0:
        zmin = s.min_nav_altitude_m
        eps = NAV_SPEED_EPS_M_S

        def nav_q(h: np.ndarray, hd: np.ndarray, hdd: np.ndarray) -> np.ndarray:
            return np.minimum(zmin - h[..., 2], _nxy(hd) - eps)

        def nav_ub(
        qa: np.ndarray, qb: np.ndarray, ea: _Ends, eb: _Ends, A: np.ndarray, J: np.ndarray,
        dt: np.ndarray,
    ) -> np.ndarray:
            za = zmin - ea[0][..., 2]
            zb = zmin - eb[0][..., 2]
            low = np.maximum(za, zb) + A[..., 2] * dt**2 / 8.0
            va, vb = _nxy(ea[1]), _nxy(eb[1])
            fast = 0.5 * (va + vb) + 0.5 * _nxy(A) * dt - eps
            return np.asarray(np.minimum(low, fast))

        def nav_rep(q: float, h: np.ndarray, hd: np.ndarray) -> tuple[float, float, str]:
            z = float(h[2])
            return (
                z,
                zmin,
                f"moves sideways at {float(_nxy(hd)):.3g} m/s at {z:.3g} m, below the "
                f"minimum navigation altitude {zmin:g} m: raise altitude_m or the formation "
                "(or lower safety.min_nav_altitude_m)",
            )

        out.append(_DroneCheck("min_nav_altitude", "m", 0.0, nav_q, nav_ub, nav_rep,
                               _fast.MIN_NAV, (zmin, eps)))
    gf = s.geofence
    if gf is not None and gf.ceiling_m is not None:
        cl = gf.ceiling_m - gf.margin_m
        ceil, marg = gf.ceiling_m, gf.margin_m
        out.append(
            _DroneCheck(
                "geofence", "m", cl,
                lambda h, hd, hdd: h[..., 2],
                _height_ub(1.0),
                lambda q, h, hd: (
                    q, cl,
                    f"flies at {q:.4g} m, above the fence ceiling {ceil:g} m less its margin "
                    f"{marg:g} m: raise safety.geofence.ceiling_m or lower the formation",
                ),
                _fast.HEIGHT, (1.0, 0.0),
            )
        )
    if gf is not None and gf.polygon_enu_m is not None:
        poly = np.asarray(gf.polygon_enu_m, dtype=float)
        marg = gf.margin_m

        def fence_ub(
        qa: np.ndarray, qb: np.ndarray, ea: _Ends, eb: _Ends, A: np.ndarray, J: np.ndarray,
        dt: np.ndarray,
    ) -> np.ndarray:
            vmax = np.maximum(_nxy(ea[1]), _nxy(eb[1])) + 0.5 * _nxy(A) * dt
            return np.asarray(0.5 * (qa + qb) + 0.5 * vmax * dt)

        def fence_rep(q: float, h: np.ndarray, hd: np.ndarray) -> tuple[float, float, str]:
            where = "outside" if q > 0 else "inside"
            return (
                -q, marg, f"is {abs(q):.3g} m {where} the fence polygon (margin {marg:g} m): "
                "widen safety.geofence.polygon or move the formation inside"
            )

        out.append(
            _DroneCheck(
                "geofence", "m", -marg,
                lambda h, hd, hdd: -signed_distance_to_polygon(h[..., :2], poly),
                fence_ub,
                fence_rep,
            )
        )
    return out


# --------------------------------------------------------------------------- helpers


def _time_grid(show: Show, dt_s: float) -> np.ndarray:
    dur = float(show.duration_s)
    n = max(1, int(math.ceil(dur / dt_s - 1e-9)))
    grid = [np.linspace(0.0, dur, n + 1)]
    kt = show.reference.keyframe_times_s
    grid.append(kt[(kt >= 0) & (kt <= dur)])
    hold_end = kt + show.reference.hold_s
    grid.append(hold_end[(hold_end >= 0) & (hold_end <= dur)])
    for tj in jump_times(show.reference, dur):
        grid.append(np.array([np.nextafter(tj, -np.inf), tj, np.nextafter(tj, np.inf)]))
    t = np.unique(np.concatenate(grid))
    return t[(t >= 0.0) & (t <= dur)]


@dataclass
class _Worst:
    """Per-drone worst value of one check: ``q`` (N,), ``t`` (N,), first and last violation."""

    q: np.ndarray
    t: np.ndarray
    first: np.ndarray
    last: np.ndarray
    unproven: np.ndarray

    @classmethod
    def empty(cls, n: int) -> _Worst:
        return cls(
            np.full(n, -np.inf), np.full(n, np.nan), np.full(n, np.inf), np.full(n, -np.inf),
            np.zeros(n, dtype=bool),
        )

    def add(self, drone: np.ndarray, q: np.ndarray, t: np.ndarray) -> None:
        """Record values ``q`` of drones ``drone`` at times ``t``: per drone the largest, within
        ``TIE`` the earliest (see :func:`_better`)."""
        if not len(drone):
            return
        top = np.full(len(self.q), -np.inf)
        np.maximum.at(top, drone, q)
        tol = TIE * np.maximum(1.0, np.abs(top[drone]))
        near = q >= top[drone] - tol
        d, qq, tt = drone[near], q[near], t[near]
        order = np.lexsort((tt, d))
        d, qq, tt = d[order], qq[order], tt[order]
        first = np.r_[True, d[1:] != d[:-1]]
        dd, qb, tb = d[first], qq[first], tt[first]
        old, told = self.q[dd], self.t[dd]
        otol = np.where(np.isfinite(old), TIE * np.maximum(1.0, np.abs(old)), 0.0)
        better = (qb > old + otol) | ((qb >= old - otol) & (tb < told))
        self.q[dd[better]] = qb[better]
        self.t[dd[better]] = tb[better]
        np.minimum.at(self.first, drone, t)
        np.maximum.at(self.last, drone, t)


def _refine_drone(
    show: Show,
    chk: _DroneCheck,
    lift: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    drone: np.ndarray,
    A: np.ndarray,
    J: np.ndarray,
    worst: _Worst,
) -> int:
    """Split undecided (interval, drone) items until decided; returns how many were evaluated."""
    ref = show.reference
    thr = chk.limit + TOL
    evaluated = 0
    u = np.linspace(0.0, 1.0, SUBDIV + 1)
    for _level in range(MAX_LEVELS):
        if not len(a):
            return evaluated
        tt = a[:, None] + (b - a)[:, None] * u[None, :]  # (P, S+1)
        h, hd, hdd = eval_items(ref, np.repeat(drone, SUBDIV + 1), tt.ravel())
        shape = (len(a), SUBDIV + 1, 3)
        h = h.reshape(shape) + lift
        hd, hdd = hd.reshape(shape), hdd.reshape(shape)
        evaluated += h.shape[0] * h.shape[1]
        q = chk.q(h, hd, hdd)  # (P, S+1)
        bad = q > thr
        hit = np.asarray(bad.any(axis=1))
        if hit.any():
            rows, cols = np.nonzero(bad)
            worst.add(drone[rows], q[rows, cols], tt[rows, cols])
        dt = ((b - a) / SUBDIV)[:, None]
        ub = chk.ub(
            q[:, :-1], q[:, 1:], (h[:, :-1], hd[:, :-1]), (h[:, 1:], hd[:, 1:]),
            A[:, None, :], J[:, None, :], dt,
        )
        undecided = (ub > thr) & ~hit[:, None]
        rows, cols = np.nonzero(undecided)
        a, b = tt[rows, cols], tt[rows, cols + 1]
        drone, A, J = drone[rows], A[rows], J[rows]
    if len(a):
        mid = 0.5 * (a + b)
        worst.add(drone, np.full(len(a), thr), mid)
        worst.unproven[drone] = True
    return evaluated


# --------------------------------------------------------------------------- pairs


@dataclass
class _PairLog:
    """Violating samples of pairs: ``key = i * N + j`` (i < j), distance, time, sample spacing."""

    keys: list[np.ndarray]
    dist: list[np.ndarray]
    t: list[np.ndarray]
    h: list[np.ndarray]

    def add(self, key: np.ndarray, dist: np.ndarray, t: np.ndarray, h: np.ndarray) -> None:
        if len(key):
            self.keys.append(key)
            self.dist.append(dist)
            self.t.append(t)
            self.h.append(np.broadcast_to(h, key.shape).astype(float))


def _pair_dist(
    ref: Any, i: np.ndarray, j: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Relative position and velocity ``h_i - h_j`` of pairs of drones at times ``t``."""
    hi, hdi, _ = eval_items(ref, i, t)
    hj, hdj, _ = eval_items(ref, j, t)
    return hi - hj, hdi - hdj


def _refine_pairs(
    show: Show, a: np.ndarray, b: np.ndarray, i: np.ndarray, j: np.ndarray, arel: np.ndarray,
    thr: float, log: _PairLog,
) -> tuple[int, int]:
    """Split undecided pair intervals; returns (pair-samples evaluated, unproven items)."""
    ref = show.reference
    n = show.n
    u = np.linspace(0.0, 1.0, SUBDIV + 1)
    evaluated = 0
    for _level in range(MAX_LEVELS):
        if not len(a):
            return evaluated, 0
        tt = a[:, None] + (b - a)[:, None] * u[None, :]
        r, _ = _pair_dist(ref, np.repeat(i, SUBDIV + 1), np.repeat(j, SUBDIV + 1), tt.ravel())
        r = r.reshape(len(a), SUBDIV + 1, 3)
        evaluated += r.shape[0] * r.shape[1]
        dist = _nrm(r)
        bad = dist < thr
        hit = np.asarray(bad.any(axis=1))
        if hit.any():
            rows, cols = np.nonzero(bad)
            log.add(i[rows] * n + j[rows], dist[rows, cols], tt[rows, cols],
                    ((b - a) / SUBDIV)[rows])
        hsub = ((b - a) / SUBDIV)[:, None]
        lb = chord_closest_approach(r[:, :-1], r[:, 1:]) - arel[:, None] * hsub**2 / 8.0
        undecided = (lb < thr) & ~hit[:, None]
        rows, cols = np.nonzero(undecided)
        a, b = tt[rows, cols], tt[rows, cols + 1]
        i, j, arel = i[rows], j[rows], arel[rows]
    if len(a):
        mid = 0.5 * (a + b)
        log.add(i * n + j, np.full(len(a), thr), mid, (b - a))
    return evaluated, len(a)


def _closing(
    best: tuple[float, float, int, int], chord: np.ndarray, zone: float, ra: np.ndarray,
    rb: np.ndarray, rda: np.ndarray, rdb: np.ndarray, pi: np.ndarray, pj: np.ndarray,
    ta: np.ndarray, tb: np.ndarray,
) -> tuple[float, float, int, int]:
    """Largest closing speed ``-d|r|/dt`` at the ends of each interval, over the pairs whose
    chord enters the zone during it (the speed at which they approach the avoidance disc).
    Inputs are per (interval, pair) item: relative positions and velocities at both ends; ties
    within ``TIE`` go to the earliest time, then the lowest pair."""
    inz = chord <= zone
    if not inz.any():
        return best
    vc = np.concatenate([closing_speed(ra[inz], rda[inz]), closing_speed(rb[inz], rdb[inz])])
    tt = np.concatenate([ta[inz], tb[inz]])
    ii = np.concatenate([pi[inz], pi[inz]])
    jj = np.concatenate([pj[inz], pj[inz]])
    top = float(vc.max())
    near = np.flatnonzero(vc >= top - TIE * max(1.0, abs(top)))
    k = near[np.lexsort((jj[near], ii[near], tt[near]))[0]]
    new = (float(vc[k]), float(tt[k]), int(ii[k]), int(jj[k]))
    return new if _better(new, best) else best


def _sample_min(pos: np.ndarray, pairs: np.ndarray | None = None) -> tuple[float, int, int]:
    """The closest pair of one sample ``(d, i, j)``: among ``pairs`` (sorted; None: found with
    the nearest-neighbour query), the first within ``TIE`` of the smallest distance."""
    if pairs is None:
        closest = min_pair_distance(pos)
        if closest is None:
            return math.inf, -1, -1
        d0 = closest.distance_m
        pairs = close_pairs(pos, d0 * (1.0 + 1e-9) + 1e-9)
    dd = _nrm(pos[pairs[:, 0]] - pos[pairs[:, 1]])
    k = _first_max(-dd)
    return float(dd[k]), int(pairs[k, 0]), int(pairs[k, 1])


@dataclass
class _Acc:
    """What the chunks accumulate: per-drone worst values, the pair log, the sampled minimum
    distance and the largest closing speed (``(value, t, i, j)``), peaks and counters."""

    worst: list[_Worst]
    log: _PairLog
    gmin: tuple[float, float, int, int] = (math.inf, math.nan, -1, -1)
    closing: tuple[float, float, int, int] = (0.0, math.nan, -1, -1)
    peaks: np.ndarray = dataclasses.field(
        default_factory=lambda: np.array([0.0, 0.0, 0.0, -np.inf, np.inf]))
    refined: int = 0
    unproven_pairs: int = 0
    pair_evals: int = 0

    def sample_min(self, d: float, t: float, i: int, j: int) -> None:
        """Offer a sample's closest pair to the running minimum."""
        if i >= 0 and _better((-d, t, i, j), (-self.gmin[0], *self.gmin[1:])):
            self.gmin = (d, t, i, j)


@dataclass
class _Ctx:
    """The fixed inputs of a run of the reference checks."""

    show: Show
    checks: list[_DroneCheck]
    lift: np.ndarray
    thr_d: float
    zone: float
    r_search: float


def _drone_chunk(
    ctx: _Ctx, acc: _Acc, tc: np.ndarray, h: np.ndarray, hd: np.ndarray, hdd: np.ndarray,
    A: np.ndarray, J: np.ndarray, checks: list[int],
) -> None:
    """The numpy per-drone checks ``checks`` (indices) of a chunk: sampled violations, and
    intervals whose bound cannot exclude one refined."""
    m = len(tc) - 1
    dt = np.diff(tc)
    ea = (h[:-1], hd[:-1])
    eb = (h[1:], hd[1:])
    for c in checks:
        chk, w = ctx.checks[c], acc.worst[c]
        q = chk.q(h, hd, hdd)
        thr = chk.limit + TOL
        bad = q > thr
        if bad.any():
            rows, cols = np.nonzero(bad)
            w.add(cols, q[rows, cols], tc[rows])
        if m == 0:
            continue
        ub = chk.ub(q[:-1], q[1:], ea, eb, A, J, dt[:, None])
        und = (ub > thr) & (q[:-1] <= thr) & (q[1:] <= thr)
        if und.any():
            rows, cols = np.nonzero(und)
            acc.refined += _refine_drone(
                ctx.show, chk, ctx.lift, tc[rows], tc[rows + 1], cols, A[rows, cols],
                J[rows, cols], w,
            )


def _radii(ctx: _Ctx, tc: np.ndarray, speed: np.ndarray, anrm: np.ndarray) -> np.ndarray:
    """Search radius at each sample of a chunk: ``R + V dt`` with ``V`` bounding every drone's
    speed on the adjacent intervals (a pair farther apart at both ends of an interval cannot
    come within ``R`` inside it)."""
    dt = np.diff(tc)
    vsup = (np.maximum(speed[:-1], speed[1:]) + 0.5 * anrm * dt[:, None]).max(axis=1)
    reach = vsup * dt
    reach_at = np.zeros(len(tc))
    reach_at[:-1] = reach
    reach_at[1:] = np.maximum(reach_at[1:], reach)
    return np.asarray(ctx.r_search + reach_at)


def _pair_items(
    ctx: _Ctx, acc: _Acc, tc: np.ndarray, h: np.ndarray, hd: np.ndarray, speed: np.ndarray,
    anrm: np.ndarray, kk_: np.ndarray, pi: np.ndarray, pj: np.ndarray,
) -> None:
    """The pair checks of (interval ``kk_``, pair ``pi < pj``) items, numpy: sampled distances,
    closing speeds, and the items no bound proves refined."""
    av = ctx.show.controller.avoidance
    thr_d = ctx.thr_d
    dt = np.diff(tc)
    n = ctx.show.n
    keys = pi * n + pj
    ra = h[kk_, pi] - h[kk_, pj]
    rb = h[kk_ + 1, pi] - h[kk_ + 1, pj]
    da, db = _nrm(ra), _nrm(rb)
    ta, tb, dtk = tc[kk_], tc[kk_ + 1], dt[kk_]
    for dd, tk in ((da, ta), (db, tb)):
        bad = dd < thr_d
        if bad.any():
            acc.log.add(keys[bad], dd[bad], tk[bad], dtk[bad])
    chord = chord_closest_approach(ra, rb)
    if av.enabled:
        acc.closing = _closing(
            acc.closing, chord, ctx.zone, ra, rb, hd[kk_, pi] - hd[kk_, pj],
            hd[kk_ + 1, pi] - hd[kk_ + 1, pj], pi, pj, ta, tb,
        )
    acheap = anrm[kk_, pi] + anrm[kk_, pj]
    vs = (0.5 * (speed[kk_, pi] + speed[kk_ + 1, pi]) + 0.5 * anrm[kk_, pi] * dtk
          + 0.5 * (speed[kk_, pj] + speed[kk_ + 1, pj]) + 0.5 * anrm[kk_, pj] * dtk)
    cand = np.flatnonzero((chord - acheap * (dtk * dtk) / 8.0 < thr_d)
                          & (0.5 * (da + db) - 0.5 * vs * dtk < thr_d))
    if len(cand):
        _refine_candidates(ctx, acc, chord[cand], ta[cand], tb[cand], pi[cand], pj[cand])


def _refine_candidates(
    ctx: _Ctx, acc: _Acc, chord: np.ndarray, ta: np.ndarray, tb: np.ndarray, ui: np.ndarray,
    uj: np.ndarray,
) -> None:
    """Items the cheap bounds left open: the pair's own acceleration bound, then refinement."""
    arel = _nrm(deriv_bound(ctx.show.reference, 2, ta, tb, ui, uj))
    dtk = tb - ta
    und2 = chord - arel * (dtk * dtk) / 8.0 < ctx.thr_d
    if und2.any():
        ev, unp = _refine_pairs(
            ctx.show, ta[und2], tb[und2], ui[und2], uj[und2], arel[und2], ctx.thr_d, acc.log,
        )
        acc.pair_evals += ev
        acc.unproven_pairs += unp


def _pairs_numpy(
    ctx: _Ctx, acc: _Acc, tc: np.ndarray, h: np.ndarray, hd: np.ndarray, A: np.ndarray,
    exhaustive: bool,
) -> None:
    """The pair checks of a chunk with a KD-tree per sample (or every pair: ``exhaustive``)."""
    n = ctx.show.n
    m = len(tc) - 1
    speed = _nrm(hd)
    anrm = _nrm(A) if m else np.zeros((0, n))
    if exhaustive:
        iu, ju = np.triu_indices(n, 1)
        allp = np.stack([iu, ju], axis=1).astype(np.int64)
        for k in range(m + 1):
            acc.sample_min(*_split(_sample_min(h[k], allp), float(tc[k])))
        if m:
            kk_ = np.repeat(np.arange(m), len(iu))
            _pair_items(ctx, acc, tc, h, hd, speed, anrm, kk_, np.tile(iu, m).astype(np.int64),
                        np.tile(ju, m).astype(np.int64))
        return
    radius = _radii(ctx, tc, speed, anrm) if m else np.full(1, ctx.r_search)
    pairs_at: list[np.ndarray] = []
    for k in range(m + 1):
        pr = close_pairs(h[k], float(radius[k]))
        pairs_at.append(pr[:, 0] * n + pr[:, 1])
        if len(pr):
            acc.sample_min(*_split(_sample_min(h[k], pr), float(tc[k])))
        elif acc.gmin[0] > ctx.r_search:
            acc.sample_min(*_split(_sample_min(h[k]), float(tc[k])))
    if not m:
        return
    nn2 = np.int64(n) * np.int64(n)
    tagged = [np.int64(k) * nn2 + pairs_at[k + e] for k in range(m) for e in (0, 1)]
    allk = np.unique(np.concatenate(tagged))
    if len(allk):
        kk_, keys = np.divmod(allk, nn2)
        _pair_items(ctx, acc, tc, h, hd, speed, anrm, kk_, keys // n, keys % n)


def _split(best: tuple[float, int, int], t: float) -> tuple[float, float, int, int]:
    return best[0], t, best[1], best[2]


def _verlet_pairs(pos: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``pi < pj`` within ``radius_m``, in any order: the compiled cell grid, else (a
    sparse domain) the KD-tree."""
    pi, pj, ok = cell_pairs(np.ascontiguousarray(pos), float(radius_m))
    if not ok:
        pr = close_pairs(pos, radius_m)
        pi, pj = np.ascontiguousarray(pr[:, 0]), np.ascontiguousarray(pr[:, 1])
    return pi, pj


class _Compiled:
    """The compiled path's state: the reference's arrays, and the Verlet list of pairs (built
    at positions ``p0`` with radius ``rv``) carried from chunk to chunk."""

    def __init__(self, ctx: _Ctx) -> None:
        from showctl.kernel.reference import CompiledSampler

        sampler = CompiledSampler.of(ctx.show.reference)
        if sampler is None:  # check_supported has refused anything else
            raise TypeError("the compiled reference checks need keyframes and sinusoids")
        self.sampler = sampler
        self.ctx = ctx
        coded = [c for c, chk in enumerate(ctx.checks) if chk.code >= 0]
        self.coded = coded
        self.other = [c for c, chk in enumerate(ctx.checks) if chk.code < 0]
        self.codes = np.array([ctx.checks[c].code for c in coded], dtype=np.int64)
        self.par = np.array([ctx.checks[c].par for c in coded], dtype=float).reshape(-1, 2)
        self.thr = np.array([ctx.checks[c].limit + TOL for c in coded], dtype=float)
        self.p0: np.ndarray | None = None
        self.rv = 0.0
        self.pi = np.zeros(0, np.int64)
        self.pj = np.zeros(0, np.int64)
        self.log_f = np.zeros((256, 3))
        self.log_i = np.zeros((256, 2), np.int64)
        self.cand_f = np.zeros((256, 3))
        self.cand_i = np.zeros((256, 2), np.int64)
        self.closing = np.array([0.0, np.nan])
        self.closing_ij = np.array([-1, -1], np.int64)

    def bounds(self, tc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, n = len(tc) - 1, self.ctx.show.n
        A, J = np.empty((m, n, 3)), np.empty((m, n, 3))
        s = self.sampler
        _fast.chunk_bounds(tc, s.kt, s.hold, s.off, s.mot, s.amp, A, J)
        return A, J

    def drones(self, acc: _Acc, tc: np.ndarray, h: np.ndarray, hd: np.ndarray,
               hdd: np.ndarray, A: np.ndarray, J: np.ndarray) -> None:
        ctx = self.ctx
        c, (mp1, n) = len(self.coded), h.shape[:2]
        q = np.empty((c, mp1, n))
        bad = np.empty((c, mp1, n), dtype=bool)
        und = np.empty((c, mp1 - 1, n), dtype=bool)
        flags = np.zeros((c, 2), dtype=bool)
        _fast.drone_checks(h, hd, hdd, A, J, np.diff(tc), self.codes, self.par, self.thr, q,
                           bad, und, flags, acc.peaks)
        for k, ci in enumerate(self.coded):
            chk, w = ctx.checks[ci], acc.worst[ci]
            if flags[k, 0]:
                rows, cols = np.nonzero(bad[k])
                w.add(cols, q[k][rows, cols], tc[rows])
            if flags[k, 1]:
                rows, cols = np.nonzero(und[k])
                acc.refined += _refine_drone(
                    ctx.show, chk, ctx.lift, tc[rows], tc[rows + 1], cols, A[rows, cols],
                    J[rows, cols], w,
                )
        if self.other:
            _drone_chunk(ctx, acc, tc, h, hd, hdd, A, J, self.other)

    def pairs(self, acc: _Acc, tc: np.ndarray, h: np.ndarray, hd: np.ndarray,
              A: np.ndarray) -> None:
        ctx = self.ctx
        m, n = len(tc) - 1, ctx.show.n
        speed, anrm = np.empty((m + 1, n)), np.empty((m, n))
        _fast.speeds_and_norms(hd, A, speed, anrm)
        radius = _radii(ctx, tc, speed, anrm)
        best = np.full(m + 1, np.inf)
        best_ij = np.full((m + 1, 2), -1, np.int64)
        scratch = np.empty((m + 1, 4))
        skin = max(VERLET_SKIN * ctx.r_search, 1e-3)
        k = 0
        while k < m:
            s = (_fast.valid_until(h, self.p0, radius, self.rv, k) if self.p0 is not None
                 else k)
            if s < k + 2:  # rebuild at k, valid at k and k + 1
                step = float(np.sqrt(np.max(np.sum((h[k + 1] - h[k]) ** 2, axis=1))))
                self.rv = max(float(radius[k]), float(radius[k + 1]) + 2.0 * step) + skin
                self.p0 = h[k].copy()
                self.pi, self.pj = _verlet_pairs(h[k], self.rv)
                s = _fast.valid_until(h, self.p0, radius, self.rv, k)
                if s < k + 2:  # rounding at the margin: widen and rebuild
                    self.p0 = None
                    skin *= 2.0
                    continue
            self._run(acc, tc, h, hd, speed, anrm, radius, k, s - 1, best, best_ij, scratch)
            k = s - 1
        for k in range(m + 1):
            if best_ij[k, 0] >= 0:
                acc.sample_min(float(best[k]), float(tc[k]), int(best_ij[k, 0]),
                               int(best_ij[k, 1]))
            elif n > 1 and acc.gmin[0] > ctx.r_search:
                acc.sample_min(*_split(_sample_min(h[k]), float(tc[k])))

    def _run(self, acc: _Acc, tc: np.ndarray, h: np.ndarray, hd: np.ndarray,
             speed: np.ndarray, anrm: np.ndarray, radius: np.ndarray, k0: int, k1: int,
             best: np.ndarray, best_ij: np.ndarray, scratch: np.ndarray) -> None:
        ctx = self.ctx
        av = ctx.show.controller.avoidance
        while True:
            keep = (best.copy(), best_ij.copy(), self.closing.copy(), self.closing_ij.copy())
            nlog, ncand = _fast.pair_run(
                h, hd, speed, anrm, tc, radius, k0, k1, self.pi, self.pj, ctx.thr_d,
                ctx.zone, av.enabled, TIE, best, best_ij, self.closing, self.closing_ij,
                scratch, self.log_f, self.log_i, self.cand_f, self.cand_i,
            )
            if nlog <= len(self.log_f) and ncand <= len(self.cand_f):
                break
            best[:], best_ij[:], self.closing[:], self.closing_ij[:] = keep
            if nlog > len(self.log_f):
                self.log_f = np.zeros((2 * nlog, 3))
                self.log_i = np.zeros((2 * nlog, 2), np.int64)
            if ncand > len(self.cand_f):
                self.cand_f = np.zeros((2 * ncand, 3))
                self.cand_i = np.zeros((2 * ncand, 2), np.int64)
        n = ctx.show.n
        if nlog:
            lf, li = self.log_f[:nlog], self.log_i[:nlog]
            acc.log.add(li[:, 0] * n + li[:, 1], lf[:, 0].copy(), lf[:, 1].copy(),
                        lf[:, 2].copy())
        if ncand:
            cf, ci = self.cand_f[:ncand], self.cand_i[:ncand]
            _refine_candidates(ctx, acc, cf[:, 0].copy(), cf[:, 1].copy(), cf[:, 2].copy(),
                               ci[:, 0].copy(), ci[:, 1].copy())
        acc.closing = (float(self.closing[0]), float(self.closing[1]),
                       int(self.closing_ij[0]), int(self.closing_ij[1]))


# --------------------------------------------------------------------------- the checks


def reference_checks(
    show: Show, *, dt_s: float = DT_S, exhaustive: bool = False
) -> PreflightReport:
    """Check the flown reference of a show: separation, speeds, accelerations, heights, fence.

    Parameters
    ----------
    show
        The loaded show.
    dt_s
        Sampling step, s. The result does not depend on it except for speed (the bounds make the
        checks exact to ``TOL`` whatever the step); a coarser step refines more.
    exhaustive
        Examine every pair on every interval (``O(N^2)`` per sample, numpy): the reference the
        tests hold the pair search to. Otherwise the compiled path runs when the kernel is
        numba (``SHOWCTL_KERNEL``), else numpy with a KD-tree per sample; all three report the
        same findings.

    Returns
    -------
    PreflightReport
        Findings of the checks ``min_distance``, ``horizontal_speed``, ``vertical_speed``,
        ``acceleration``, (``horizontal_accel``, ``vertical_accel``), ``altitude``,
        ``ground``, ``min_nav_altitude``, ``geofence``, ``avoidance_room``, ``closing_speed``,
        and figures ``min_distance_m`` (with its pair and time), ``max_*``, ``samples``, ...
    """
    t_wall = time.perf_counter()
    ref = show.reference
    check_supported(ref)
    n = show.n
    s = show.safety
    av = show.controller.avoidance
    lift = np.array([0.0, 0.0, float(show.altitude_m)])
    tgrid = _time_grid(show, dt_s)
    checks = _drone_checks(show)
    zone = av.d + 2.0 * s.formation_tolerance_m if av.enabled else 0.0
    ctx = _Ctx(show, checks, lift, s.min_distance_m - TOL, zone, max(s.min_distance_m, zone))
    acc = _Acc([_Worst.empty(n) for _ in checks], _PairLog([], [], [], []))
    fast = _Compiled(ctx) if use_numba() and not exhaustive else None
    nt = len(tgrid)
    c0 = 0
    while c0 < nt - 1 or (nt == 1 and c0 == 0):
        c1 = min(c0 + CHUNK, nt - 1)
        tc = np.ascontiguousarray(tgrid[c0 : c1 + 1])
        m = len(tc) - 1
        if fast is not None:
            h, hd, hdd = fast.sampler.sample(tc)
            h += lift
            A, J = fast.bounds(tc)
            fast.drones(acc, tc, h, hd, hdd, A, J)
            if m and n > 1:
                fast.pairs(acc, tc, h, hd, A)
            elif n > 1:
                acc.sample_min(*_split(_sample_min(h[0]), float(tc[0])))
        else:
            h, hd, hdd = ref.sample(tc)
            h = h + lift
            acc.peaks = np.maximum(acc.peaks, [float(_nxy(hd).max()),
                                               float(np.abs(hd[..., 2]).max()),
                                               float(_nrm(hdd).max()), float(h[..., 2].max()),
                                               -np.inf])
            acc.peaks[4] = min(acc.peaks[4], float(h[..., 2].min()))
            A = J = np.zeros((m, n, 3))
            if m:
                ta, tb = np.repeat(tc[:-1], n), np.repeat(tc[1:], n)
                di = np.tile(np.arange(n), m)
                A = deriv_bound(ref, 2, ta, tb, di).reshape(m, n, 3)
                J = deriv_bound(ref, 3, ta, tb, di).reshape(m, n, 3)
            _drone_chunk(ctx, acc, tc, h, hd, hdd, A, J, list(range(len(checks))))
            if n > 1:
                _pairs_numpy(ctx, acc, tc, h, hd, A, exhaustive)
        if m == 0:
            break
        c0 = c1
    report = PreflightReport(show=show.path)
    run: list[CheckId] = ["min_distance", *(c.name for c in checks)]
    report.checks = list(dict.fromkeys(run))
    report.findings += _pair_findings(show, acc.log, ctx.thr_d)
    for chk, w in zip(checks, acc.worst, strict=True):
        report.findings += _drone_findings(show, chk, w, lift, dt_s)
    gmin, closing = acc.gmin, acc.closing
    if av.enabled:
        report.checks += ["avoidance_room", "closing_speed"]
        report.findings += _avoidance_findings(show, gmin, closing, acc.log)
    pk = acc.peaks
    report.figures.update(
        {
            "samples": int(nt),
            "dt_s": dt_s,
            "min_distance_m": gmin[0] if n > 1 else None,
            "min_distance_t_s": gmin[1] if n > 1 else None,
            "min_distance_drones": [gmin[2] + 1, gmin[3] + 1] if n > 1 else [],
            "max_horizontal_speed_m_s": float(pk[0]),
            "max_vertical_speed_m_s": float(pk[1]),
            "max_accel_m_s2": float(pk[2]),
            "max_altitude_m": float(pk[3]),
            "min_altitude_m": float(pk[4]),
            "max_closing_speed_m_s": closing[0] if av.enabled else None,
            "refined_samples": int(acc.refined),
            "refined_pair_samples": int(acc.pair_evals),
            "unproven_pair_intervals": int(acc.unproven_pairs),
            "static_wall_s": time.perf_counter() - t_wall,
            "static_path": "exhaustive" if exhaustive else ("compiled" if fast else "numpy"),
        }
    )
    return report


def _pair_findings(show: Show, log: _PairLog, thr: float) -> list[Finding]:
    if not log.keys:
        return []
    n = show.n
    keys = np.concatenate(log.keys)
    dist = np.concatenate(log.dist)
    tt = np.concatenate(log.t)
    hh = np.concatenate(log.h)
    # per pair: the smallest distance; within TIE the earliest, then the widest interval
    order = np.lexsort((dist, keys))
    keys, dist, tt, hh = keys[order], dist[order], tt[order], hh[order]
    first = np.r_[True, keys[1:] != keys[:-1]]
    low = np.repeat(dist[first], np.diff(np.r_[np.flatnonzero(first), len(keys)]))
    near = dist <= low + TIE * np.maximum(1.0, np.abs(low))
    tmin_all = np.minimum.reduceat(tt, np.flatnonzero(first))
    tmax_all = np.maximum.reduceat(tt, np.flatnonzero(first))
    keys, dist, tt, hh = keys[near], dist[near], tt[near], hh[near]
    order = np.lexsort((-hh, tt, keys))
    keys, dist, tt, hh = keys[order], dist[order], tt[order], hh[order]
    first = np.r_[True, keys[1:] != keys[:-1]]
    starts = np.flatnonzero(first)
    tmin, tmax = tmin_all, tmax_all
    out: list[Finding] = []
    ref = show.reference
    limit = show.safety.min_distance_m
    for c, st in enumerate(starts):
        key = int(keys[st])
        i, j = divmod(key, n)
        d0, t0, h0 = float(dist[st]), float(tt[st]), float(hh[st])
        if c < MAX_POLISH and h0 > 0:
            lo = max(0.0, t0 - h0)
            hi = min(float(show.duration_s), t0 + h0)

            def f(t: float, i: int = i, j: int = j) -> float:
                r, _ = _pair_dist(ref, np.array([i]), np.array([j]), np.array([t]))
                return float(_nrm(r)[0])

            if hi > lo:
                res = minimize_scalar(f, bounds=(lo, hi), method="bounded",
                                      options={"xatol": 1e-4})
                if res.fun < d0:
                    d0, t0 = float(res.fun), float(res.x)
        span = "" if tmax[c] - tmin[c] < 1e-6 else (
            f"; closer than {limit:g} m from t = {tmin[c]:.2f} to {tmax[c]:.2f} s"
        )
        out.append(
            Finding(
                "min_distance", (i + 1, j + 1), t0, d0, limit,
                f"drones {i + 1} and {j + 1} come within {d0:.3g} m of each other "
                f"(minimum {limit:g} m, safety.min_distance_m) at t = {t0:.3f} s{span}: space "
                "the formations out, or let t: auto plan the transition",
                "m",
            )
        )
    out.sort(key=lambda f: (f.value if f.value is not None else 0.0, f.drones))
    return out


def _drone_findings(
    show: Show, chk: _DroneCheck, w: _Worst, lift: np.ndarray, dt_s: float
) -> list[Finding]:
    bad = np.flatnonzero(np.isfinite(w.q) & (w.q > -np.inf) & ~np.isnan(w.t))
    if not len(bad):
        return []
    h, hd, _ = eval_items(show.reference, bad, w.t[bad])
    h = h + lift
    # group drones whose worst moment is the same (e.g. a whole formation moving too fast)
    groups: dict[float, list[int]] = {}
    for k, di in enumerate(bad):
        groups.setdefault(round(float(w.t[di]), 3), []).append(k)
    out: list[Finding] = []
    for tkey in sorted(groups):
        ks = groups[tkey]
        kw = ks[_first_max(w.q[bad[np.array(ks)]])]
        dd = int(bad[kw])
        q0, t0 = float(w.q[dd]), float(w.t[dd])
        hk, hdk = h[kw], hd[kw]
        if not w.unproven[dd]:
            q0, t0, hk, hdk = _polish_drone(show, chk, lift, dd, q0, t0, dt_s)
        value, limit, what = chk.report(q0, hk, hdk)
        drones = tuple(int(bad[k]) + 1 for k in ks)
        who = f"drone {drones[0]}" if len(drones) == 1 else f"drones {_names(drones)}"
        proof = " (not proven safe between samples)" if w.unproven[dd] else ""
        span = ""
        if w.last[dd] - w.first[dd] > 1e-6:
            span = f"; from t = {w.first[dd]:.2f} to {w.last[dd]:.2f} s"
        out.append(
            Finding(
                chk.name, drones, t0, value, limit,
                f"{who} {what} at t = {t0:.3f} s{span}{proof}", chk.unit,
            )
        )
    return out


def _polish_drone(
    show: Show, chk: _DroneCheck, lift: np.ndarray, d: int, q0: float, t0: float, dt_s: float
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """The worst value of one drone's check near ``t0`` (bounded 1-D search, 0.1 ms)."""
    ref = show.reference

    def state(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h, hd, hdd = eval_items(ref, np.array([d]), np.array([t]))
        return h + lift, hd, hdd

    def negq(t: float) -> float:
        return -float(chk.q(*state(t))[0])

    lo, hi = max(0.0, t0 - dt_s), min(float(show.duration_s), t0 + dt_s)
    if hi > lo:
        res = minimize_scalar(negq, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
        if -res.fun > q0:
            q0, t0 = float(-res.fun), float(res.x)
    h, hd, _ = state(t0)
    return q0, t0, h[0], hd[0]


def _names(d: tuple[int, ...]) -> str:
    shown = ", ".join(str(x) for x in d[:8])
    return shown + (f" and {len(d) - 8} more" if len(d) > 8 else "")


def _avoidance_findings(
    show: Show,
    gmin: tuple[float, float, int, int],
    closing: tuple[float, float, int, int],
    log: _PairLog,
) -> list[Finding]:
    av = show.controller.avoidance
    s = show.safety
    out: list[Finding] = []
    if not log.keys and gmin[0] < av.d - TOL and show.n > 1:
        out.append(
            Finding(
                "avoidance_room", (gmin[2] + 1, gmin[3] + 1), gmin[1], gmin[0], av.d,
                f"the reference brings drones {gmin[2] + 1} and {gmin[3] + 1} to {gmin[0]:.3g} m "
                f"at t = {gmin[1]:.3f} s, inside the avoidance distance d = {av.d:g} m: the "
                "repulsion would fight the formation (widen the formation or lower "
                "controller.avoidance.d)",
                "m",
            )
        )
    room = av.d - av.rho_min
    amax = show.limits.max_accel_m_s2
    vmax = math.sqrt(4.0 * amax * max(room, 0.0))
    if closing[0] > vmax + TOL:
        need = closing[0] ** 2 / (4.0 * amax)
        zone = av.d + 2.0 * s.formation_tolerance_m
        out.append(
            Finding(
                "closing_speed", (closing[2] + 1, closing[3] + 1), closing[1], closing[0], vmax,
                f"drones {closing[2] + 1} and {closing[3] + 1} close at {closing[0]:.3g} m/s "
                f"within {zone:g} m (d + 2 x formation tolerance) at t = {closing[1]:.3f} s: "
                f"braking at {amax:g} m/s^2 each needs about {need:.3g} m beyond rho_min, "
                f"d - rho_min is {room:g} m (allows {vmax:.3g} m/s): raise "
                "controller.avoidance.d or lengthen the transition",
                "m/s",
            )
        )
    return out
