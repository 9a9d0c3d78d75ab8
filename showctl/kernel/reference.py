"""The show's reference ``h(t)``, ``hdot``, ``hddot`` sampled on a block of times, compiled.

The same formulas as :meth:`showctl.show.reference.Reference.sample` (minimum-jerk segments
between keyframes after each hold, plus sinusoids under a minimum-jerk ramped envelope), written
straight into ``(N, 3)`` arrays at one time (:func:`ref_into`, what ``simulate``'s compiled ticks
call) or ``(T, N, 3)`` arrays at a block of times (:func:`sample_into`, preflight's, which calls
:func:`ref_into` at each time), instead of through full-size temporaries. Show frame ENU: m, m/s,
m/s^2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from showctl.kernel._jit import njit


@njit
def _min_jerk(tau: float) -> tuple[float, float, float]:
    x = min(max(tau, 0.0), 1.0)
    s = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
    ds = 30.0 * x * x * (1.0 - x) * (1.0 - x)
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


@njit
def ref_into(tq: float, kt: np.ndarray, hold: np.ndarray, off: np.ndarray, mot: np.ndarray,
             amp: np.ndarray, cph: np.ndarray, sph: np.ndarray,
             h: np.ndarray, hd: np.ndarray, hdd: np.ndarray) -> None:
    """The reference at one time ``tq`` (s) into ``(N, 3)`` ``h``, ``hd``, ``hdd`` (ENU m, m/s,
    m/s^2): the one piece of arithmetic of the compiled reference, which :func:`sample_into`
    (preflight, blocks of times) and :mod:`showctl.kernel.loop`'s ticks both call.

    ``kt``, ``hold`` ``(K,)`` and ``off`` ``(K, N, 3)``: the keyframes; ``mot`` ``(M, 5)`` rows
    ``[period_s, t_start_s, t_end_s, ramp_s, 0]``, ``amp`` ``(M, N, 3)``: the sinusoids;
    ``cph``, ``sph`` ``(M, N)``: ``cos`` and ``sin`` of each drone's phase (rad).

    :meth:`showctl.show.reference.Reference.sample`'s formulas, with the per-segment and
    per-motion scalars computed once per time: a sinusoid's ``sin(w (t - t0) + phase_i)`` by
    the angle sum ``sin(w (t - t0)) cos(phase_i) + cos(w (t - t0)) sin(phase_i)`` (one
    ``sin``/``cos`` per motion, not per drone). It differs from numpy's ``sin`` of the summed
    argument by the rounding of that argument, about ``1e-16 |w (t - t0)|`` (1e-13 at 600 s).
    """
    n = off.shape[1]
    nk = kt.shape[0]
    # the keyframe part over the flat (3 N,) rows (C order): loops the compiler vectorises
    hf = h.reshape(-1)
    hdf = hd.reshape(-1)
    hddf = hdd.reshape(-1)
    if nk == 1:
        o0 = off[0].reshape(-1)
        for q in range(3 * n):
            hf[q] = o0[q]
            hdf[q] = 0.0
            hddf[q] = 0.0
    else:
        k = np.searchsorted(kt, tq, side="right") - 1
        k = min(max(k, 0), nk - 2)
        t0 = kt[k] + hold[k]
        span = kt[k + 1] - t0
        s, ds, dds = _min_jerk((tq - t0) / span)
        g1 = ds / span
        g2 = dds / (span * span)
        o0 = off[k].reshape(-1)
        o1 = off[k + 1].reshape(-1)
        for q in range(3 * n):
            dl = o1[q] - o0[q]
            hf[q] = o0[q] + s * dl
            hdf[q] = g1 * dl
            hddf[q] = g2 * dl
    for mi in range(mot.shape[0]):
        period, ts0, ts1, ramp = mot[mi, 0], mot[mi, 1], mot[mi, 2], mot[mi, 3]
        w = 2.0 * np.pi / period
        inside = 1.0 if (tq >= ts0 and tq <= ts1) else 0.0
        e = inside
        de = 0.0
        dde = 0.0
        if ramp > 0.0:
            s1, d1, dd1 = _min_jerk((tq - ts0) / ramp)
            if np.isfinite(ts1):
                s2, d2, dd2 = _min_jerk((ts1 - tq) / ramp)
            else:
                s2, d2, dd2 = 1.0, 0.0, 0.0
            e = inside * s1 * s2
            de = inside * (d1 / ramp * s2 - s1 * d2 / ramp)
            r2 = ramp * ramp
            dde = inside * (dd1 / r2 * s2 - 2.0 * d1 * d2 / r2 + s1 * dd2 / r2)
        if e == 0.0 and de == 0.0 and dde == 0.0:
            continue
        a_t = w * (tq - ts0)
        sa = math.sin(a_t)
        ca = math.cos(a_t)
        w2 = -(w * w)
        for r in range(n):
            sn = sa * cph[mi, r] + ca * sph[mi, r]
            cs = ca * cph[mi, r] - sa * sph[mi, r]
            for ax in range(3):
                a = amp[mi, r, ax]
                f = sn * a
                df = (w * cs) * a
                ddf = (w2 * sn) * a
                h[r, ax] += e * f
                hd[r, ax] += de * f + e * df
                hdd[r, ax] += dde * f + 2.0 * de * df + e * ddf


@njit
def sample_into(t: np.ndarray, kt: np.ndarray, hold: np.ndarray, off: np.ndarray,
                mot: np.ndarray, amp: np.ndarray, cph: np.ndarray, sph: np.ndarray,
                h: np.ndarray, hd: np.ndarray, hdd: np.ndarray) -> None:
    """Fill ``h``, ``hd``, ``hdd`` ``(T, N, 3)`` at times ``t (T,)``: :func:`ref_into` at each
    time (the arrays as there)."""
    for q in range(t.shape[0]):
        ref_into(t[q], kt, hold, off, mot, amp, cph, sph, h[q], hd[q], hdd[q])


class CompiledSampler:
    """``sample(ts) -> (h, hdot, hddot)`` of a :class:`showctl.show.reference.Reference`
    through :func:`sample_into`; :meth:`of` returns None for any other reference."""

    def __init__(self, ref: Any) -> None:
        f64 = np.float64
        self.kt = np.ascontiguousarray(ref.keyframe_times_s, dtype=f64)
        self.hold = np.ascontiguousarray(ref.hold_s, dtype=f64)
        self.off = np.ascontiguousarray(ref.offsets_enu_m, dtype=f64)
        n = self.off.shape[1]
        ms = list(ref.motions)
        self.mot = np.array([[m.period_s, m.t_start_s, m.t_end_s, m.ramp_s, 0.0] for m in ms],
                            dtype=f64).reshape(len(ms), 5)
        self.amp = np.ascontiguousarray(
            np.stack([np.broadcast_to(m.amplitude_m, (n, 3)) for m in ms]) if ms
            else np.zeros((0, n, 3)), dtype=f64)
        self.phase = np.ascontiguousarray(
            np.stack([np.broadcast_to(m.phase_rad, (n,)) for m in ms]) if ms
            else np.zeros((0, n)), dtype=f64)
        self.cph = np.ascontiguousarray(np.cos(self.phase))
        self.sph = np.ascontiguousarray(np.sin(self.phase))

    @classmethod
    def of(cls, ref: Any) -> CompiledSampler | None:
        """A sampler for ``ref`` when it is a plain keyframes + sinusoids reference."""
        from showctl.show.reference import Reference, Sinusoid

        if type(ref) is not Reference or not all(type(m) is Sinusoid for m in ref.motions):
            return None
        return cls(ref)

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h, hdot, hddot)``, each ``(T, N, 3)``, at times ``t_s (T,)``."""
        t = np.ascontiguousarray(np.atleast_1d(t_s), dtype=np.float64)
        shape = (t.shape[0], self.off.shape[1], 3)
        h, hd, hdd = np.empty(shape), np.empty(shape), np.empty(shape)
        sample_into(t, self.kt, self.hold, self.off, self.mot, self.amp, self.cph,
                    self.sph, h, hd, hdd)
        return h, hd, hdd
