"""The compiled path of :func:`showctl.sim.simulate`: runs of up to 4096 ticks in
:func:`showctl.kernel.loop.run_ticks`, the rare ticks in the reference's Python.

Used when the kernel is numba (:func:`showctl.kernel.kernel_name`), the plant is the ideal
double integrator, there is no safety filter (``method: apf``) and the reference is a plain
keyframes + sinusoids one (:class:`showctl.kernel.reference.CompiledSampler`). The kernel
evaluates the reference in place, keeps its own pair list for the law and the monitor, and
computes the first and the last frames too. Every tick it declines (a grid too sparse for
cells, a non-finite state, a full buffer) is run by the reference code itself
(``FormationController.step``, ``FlightMonitor.update``, the plant) on the same state, after
which the reference rebuilds its own lists; the two paths differ only by rounding (tests hold
them to 1e-9)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from showctl.sim.blockref import BlockReference
from showctl.sim.metrics import FlightMonitor
from showctl.sim.plant import DoubleIntegratorBackend

if TYPE_CHECKING:
    from showctl.control.law import FormationController

_HITS_CAP = 4096

Tick = Callable[[int], None]
"""Run tick ``k`` in Python (controller, observer, plant)."""


def _absorb(mon: FlightMonitor, ts: list[float], s: dict[str, np.ndarray], hi: int,
            avoid_on: bool, hits: np.ndarray, hit_d: np.ndarray, nh: int,
            t_of: Callable[[int], float], start: int) -> None:
    """Add the kernel's frames ``0 .. hi - 1`` (local; global ``start + m``) to the monitor's
    series and state."""
    if hi <= 0:
        return
    sl = slice(0, hi)
    if mon.t_s:
        mon._dt_max = max(mon._dt_max, ts[0] - mon.t_s[-1])
    if len(ts) > 1:
        mon._dt_max = max(mon._dt_max, float(np.diff(np.asarray(ts)).max()))
    mon.t_s.extend(ts)
    smin = s["min"][sl]
    mon.step_min_distance_m.extend(smin.tolist())
    mon.tracking_error_m.extend(s["track"][sl].tolist())
    mon.coherence.extend(s["coh"][sl].tolist())
    maxu = s["maxu"][sl]
    mon.mean_u_m_s2.extend(s["meanu"][sl].tolist())
    mon.max_u_m_s2.extend(maxu.tolist())
    mon._max_rel_accel = max(mon._max_rel_accel, 2.0 * float(maxu.max()))
    if avoid_on:
        mon.peak_avoid_m_s2.extend(s["peak"][sl].tolist())
    fe = s["fe"][sl]
    above = s["above"][sl]
    every = max(1, mon.formation_every)
    due = np.flatnonzero((mon._frames + np.arange(hi)) % every == 0)
    tsa = np.asarray(ts)
    mon.formation_t_s.extend(tsa[due].tolist())
    mon.formation_error_m.extend(fe[due].tolist())
    up = np.flatnonzero(above == 1)
    if up.size:
        mon._last_above_t = float(tsa[up[-1]])
    mon._last_frame_above = bool(above[-1] == 1)
    mon._frames += hi
    mon._best = min(mon._best, float(smin.min()))
    # the reference meets a frame's pairs in sorted order: so are they recorded
    order = np.lexsort((hits[:nh, 2], hits[:nh, 1], hits[:nh, 0]))
    for h in order.tolist():
        key = (int(hits[h, 1]), int(hits[h, 2]))
        t, d = t_of(start + int(hits[h, 0])), float(hit_d[h])
        rec = mon._collisions.get(key)
        if rec is None:
            mon._collisions[key] = [t, d]
        else:
            rec[1] = min(rec[1], d)


_CHUNK = 4096
"""Ticks per kernel call (bounds the per-step series' memory; progress between calls)."""


def run_fused(
    ctrl: FormationController,
    backend: DoubleIntegratorBackend,
    mon: FlightMonitor,
    bref: BlockReference,
    *,
    t0_s: float,
    dt_s: float,
    steps: int,
    rec: int,
    outs: dict[str, np.ndarray],
    avoid_on: bool,
    py_tick: Tick,
    after: Callable[[int, int], None],
) -> FusedLists:
    """Run ``steps`` ticks of ``simulate`` through the kernel (see the module docstring).

    ``outs`` are the recording arrays (``t``, ``pos``, ``vel``, ``acc``, ``h``, ``av``);
    ``py_tick(k)`` runs tick ``k`` the reference way; ``after(lo, hi)`` is called for ticks
    ``lo .. hi - 1`` done by the kernel (progress).
    """
    from showctl.control.law import csr_arrays, law_arrays
    from showctl.kernel.loop import (
        ALL_PAIRS_MAX,
        DONE,
        F_BEST,
        F_LAST,
        F_RADIUS,
        F_SIZE,
        STOP_HITS_FULL,
        all_pairs_list,
        run_ticks,
    )

    p = ctrl.params
    n = p.n
    sampler = bref._sampler
    kt, hold, off, mot, amp = sampler.kt, sampler.hold, sampler.off, sampler.mot, sampler.amp
    cph, sph = sampler.cph, sampler.sph
    indptr, indices, data = csr_arrays(ctrl._m_full)
    avr, limr = law_arrays(p)
    has_k3 = p.k3 is not None
    gains = np.array([p.k1, p.k2, p.k3 or 0.0], dtype=np.float64)
    all_pairs = n <= ALL_PAIRS_MAX
    skin = max(float(p.skin_m), float(mon.skin_m))
    hits = np.zeros((_HITS_CAP, 3), dtype=np.int64)
    hit_d = np.zeros(_HITS_CAP)
    e_out = np.zeros((n, 3))
    chunk = max(1, min(_CHUNK, steps))
    s: dict[str, np.ndarray] = {
        k: np.zeros(chunk) for k in ("min", "track", "coh", "meanu", "maxu", "peak", "fe")}
    s["above"] = np.zeros(chunk, dtype=np.int8)
    fs = np.zeros(F_SIZE)
    if all_pairs:
        pi, pj = all_pairs_list(n)
        fs[F_RADIUS] = math.inf
    else:
        pi = pj = np.zeros(0, dtype=np.int64)
        fs[F_RADIUS] = -math.inf
    lpos: np.ndarray | None = None
    rebuilds = 0

    def t_of(k: int) -> float:
        return t0_s + k * dt_s

    k = 0
    while k < steps:
        if n < 2:
            py_tick(k)
            k += 1
            continue
        pos = np.array(backend.pos, dtype=np.float64, order="C")
        vel = np.array(backend.vel, dtype=np.float64, order="C")
        # the first frame: no motion yet, the chords are the distances (the reference's rule)
        first = mon._prev is None
        prev = np.array(pos if first else mon._prev, dtype=np.float64, order="C")
        if lpos is None:
            lpos = pos.copy()
        z = ctrl._z if has_k3 else np.zeros((n, 3))
        fs[F_BEST] = float(mon._best)
        fs[F_LAST] = mon.step_min_distance_m[-1] if mon.step_min_distance_m else math.inf
        nsteps = min(chunk, steps - k)
        m_stop, reason, nh, pi, pj, lpos, nreb = run_ticks(
            k, nsteps, float(t0_s), float(dt_s), kt, hold, off, mot, amp, cph, sph,
            pos, vel, prev, z, has_k3, indptr, indices, data, gains, bool(p.feedforward),
            avoid_on, avr, limr, pi, pj, lpos, fs, skin, all_pairs, float(mon.rho_min_m),
            bool(mon.anchored), float(mon.formation_tolerance_m),
            max(1, int(mon.formation_every)), int(mon._frames),
            int(rec), outs["pos"], outs["vel"], outs["acc"], outs["h"], outs["av"],
            s["min"], s["track"], s["coh"], s["meanu"], s["maxu"], s["peak"], s["above"],
            s["fe"], hits, hit_d, e_out, first)
        rebuilds += nreb
        if m_stop > 0:
            backend.pos, backend.vel = pos, vel
            ks = range(k, k + m_stop)
            ts = [t_of(kk) for kk in ks]
            for kk in range(k + (-k) % rec, k + m_stop, rec):
                outs["t"][kk // rec] = t_of(kk)
            _absorb(mon, ts, s, m_stop, avoid_on, hits, hit_d, nh, t_of, k)
            mon._prev = prev
            mon._last_e = e_out.copy()
            # the reference's lists are rebuilt by its next tick (the same exact figures)
            mon._list_pos = None
            mon._r_prev = None
            ctrl._pairs = None
            ctrl._pairs_pos = None
            after(k, k + m_stop)
        k += m_stop
        if reason == DONE:
            continue
        if reason == STOP_HITS_FULL and nh > 0:
            continue  # flushed: go on
        if k < steps:
            py_tick(k)  # the reference runs this tick (a sparse grid, or not finite)
            k += 1
            lpos = None
            if not all_pairs:
                fs[F_RADIUS] = -math.inf
    ctrl.pair_rebuilds += rebuilds
    return FusedLists(pi=pi, pj=pj, lpos=lpos, fs=fs, skin=skin, all_pairs=all_pairs)


@dataclass
class FusedLists:
    """The kernel's pair list after :func:`run_fused` (for :func:`final_frame`)."""

    pi: np.ndarray
    pj: np.ndarray
    lpos: np.ndarray | None
    fs: np.ndarray
    skin: float
    all_pairs: bool


def final_frame(mon: FlightMonitor, lists: FusedLists, t_s: float, pos_enu_m: np.ndarray,
                h_enu_m: np.ndarray) -> None:
    """The monitor's last frame (no command), compiled: what ``mon.update(t_s, pos, h)`` and
    then :meth:`FlightMonitor.result`'s closing formation error add, without the reference's
    KD-tree and dense diameter. Falls back to ``mon.update`` when no list covers the frame."""
    from showctl.kernel.loop import F_BEST, monitor_frame

    n = mon.n
    pos = np.ascontiguousarray(pos_enu_m, dtype=np.float64)
    h = np.ascontiguousarray(h_enu_m, dtype=np.float64)
    if mon._prev is None or n < 2 or lists.lpos is None:
        mon.update(t_s, pos, h, None, None)
        return
    prev = np.ascontiguousarray(mon._prev, dtype=np.float64)
    e = np.zeros((n, 3))
    hits = np.zeros((_HITS_CAP, 3), dtype=np.int64)
    hit_d = np.zeros(_HITS_CAP)
    out = np.zeros(5)
    lists.fs[F_BEST] = mon._best
    nh = monitor_frame(pos, prev, lists.pi, lists.pj, lists.lpos, lists.fs, lists.skin,
                       lists.all_pairs, float(mon.rho_min_m), h, bool(mon.anchored), e, hits,
                       hit_d, out)
    if nh < 0 or nh >= _HITS_CAP:
        mon.update(t_s, pos, h, None, None)
        return
    if mon.t_s:
        mon._dt_max = max(mon._dt_max, t_s - mon.t_s[-1])
    mon.t_s.append(float(t_s))
    step_min, rmax, track, coh, exact = (float(v) for v in out)
    mon.step_min_distance_m.append(step_min)
    mon._best = min(mon._best, step_min)
    for q in np.lexsort((hits[:nh, 2], hits[:nh, 1])).tolist():
        key = (int(hits[q, 1]), int(hits[q, 2]))
        rec = mon._collisions.get(key)
        if rec is None:
            mon._collisions[key] = [float(t_s), float(hit_d[q])]
        else:
            rec[1] = min(rec[1], float(hit_d[q]))
    mon.tracking_error_m.append(track)
    mon.coherence.append(coh)
    # the last frame's exact formation error: due here, or added by result() anyway
    mon.formation_t_s.append(float(t_s))
    mon.formation_error_m.append(exact)
    above = exact > mon.formation_tolerance_m
    if above:
        mon._last_above_t = float(t_s)
    mon._last_frame_above = above
    mon._prev = pos.copy()
    mon._last_e = e
    mon._frames += 1
    _ = rmax


def fused_supported(ctrl: FormationController, backend: Any, reference: Any) -> bool:
    """Whether :func:`run_fused` can run this simulation."""

    return (ctrl.safety_filter is None and type(backend) is DoubleIntegratorBackend
            and isinstance(reference, BlockReference) and ctrl.kernel == "numba"
            and type(reference._sampler).__name__ == "CompiledSampler")
