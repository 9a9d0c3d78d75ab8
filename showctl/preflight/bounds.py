"""Rigorous bounds on the show reference between samples, and its evaluation item by item.

The reference ``h_i(t)`` (:class:`showctl.show.reference.Reference`) is a sum of minimum-jerk
keyframe moves and sinusoids (with minimum-jerk envelope ramps). Its derivatives are bounded in
closed form on any time interval, which is what makes the sampled checks of
:mod:`showctl.preflight.static` guarantees rather than spot checks:

* minimum-jerk ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``: ``max |s'| = 15/8``,
  ``max |s''| = 10 / sqrt(3)``, ``max |s'''| = 60`` on [0, 1], so a move of ``delta`` (m) over
  ``span`` (s) has ``|h^(m)| <= c_m |delta| / span^m`` per axis, and 0 outside its move window;
* a sinusoid ``e(t) A sin(w t + phi)`` with envelope ``e`` (1, or a minimum-jerk ramp of ``r`` s):
  ``|d^m/dt^m| <= |A| sum_j C(m, j) |e^(j)| w^(m-j)`` with ``|e^(j)| <= c_j / r^j`` inside a ramp
  and 0 elsewhere;
* the difference of two drones' references (relative motion) is bounded the same way with
  ``delta_i - delta_j`` and, for a sinusoid, the amplitude of the difference of two phasors
  ``|A_i e^{i phi_i} - A_j e^{i phi_j}|``, so a rigid formation moving as one has a zero relative
  bound.

Sums of components are bounded by the sum of their bounds (triangle inequality). Bounds are per
axis ``(P, 3)``; the bound of a vector's norm is the norm of the per-axis bounds.

Everything here is show frame ENU: m, m/s, m/s^2, m/s^3.
"""

from __future__ import annotations

from math import comb

import numpy as np

from showctl.show.reference import Reference, Sinusoid, min_jerk

MJ_DERIV_MAX = (1.0, 15.0 / 8.0, 10.0 / np.sqrt(3.0), 60.0)
"""``max |s^(m)|`` of the minimum-jerk blend on [0, 1], m = 0..3."""


def check_supported(ref: Reference) -> None:
    """Raise ``TypeError`` if the reference has a motion these bounds do not know."""
    for m in ref.motions:
        if type(m) is not Sinusoid:
            raise TypeError(f"preflight bounds do not know motions of type {type(m).__name__}")


def _mj_segments(ref: Reference) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    kt = ref.keyframe_times_s
    t0 = kt[:-1] + ref.hold_s[:-1]
    t1 = kt[1:]
    return t0, t1, t1 - t0


def deriv_bound(
    ref: Reference,
    order: int,
    a_s: np.ndarray,
    b_s: np.ndarray,
    i: np.ndarray,
    j: np.ndarray | None = None,
) -> np.ndarray:
    """Upper bound per axis of ``|d^order/dt^order (h_i - h_j)|`` on ``[a_s, b_s]``.

    Parameters
    ----------
    ref
        The show reference.
    order
        1 (velocity), 2 (acceleration) or 3 (jerk).
    a_s, b_s
        ``(P,)`` interval ends, s.
    i, j
        ``(P,)`` 0-based drone indices; ``j`` None bounds ``h_i`` itself.

    Returns
    -------
    numpy.ndarray
        ``(P, 3)`` bounds, m/s^order.
    """
    a = np.asarray(a_s, dtype=float)
    b = np.asarray(b_s, dtype=float)
    i = np.asarray(i, dtype=np.int64)
    out = np.zeros((len(a), 3))
    off = ref.offsets_enu_m
    if len(ref.keyframe_times_s) > 1 and len(a):
        t0, t1, span = _mj_segments(ref)
        nseg = len(span)
        lo = np.searchsorted(t1, a, side="right")  # first segment ending after a
        hi = np.searchsorted(t0, b, side="left")  # segments starting before b
        count = hi - lo
        cmax = MJ_DERIV_MAX[order]
        for q in range(int(count.max(initial=0))):
            k = lo + q
            valid = k < hi
            kk = np.minimum(k, nseg - 1)
            d = off[kk + 1, i] - off[kk, i]
            if j is not None:
                d = d - (off[kk + 1, j] - off[kk, j])
            val = cmax * np.abs(d) / span[kk][:, None] ** order
            out = np.maximum(out, np.where(valid[:, None], val, 0.0))
    for m in ref.motions:
        out += _sinusoid_bound(m, order, a, b, i, j)
    return out


def _sinusoid_bound(
    m: Sinusoid, order: int, a: np.ndarray, b: np.ndarray, i: np.ndarray, j: np.ndarray | None
) -> np.ndarray:
    w = 2.0 * np.pi / m.period_s
    if j is None:
        amp = np.abs(m.amplitude_m[i])
    else:
        # |A_i e^{i phi_i} - A_j e^{i phi_j}| per axis, with signed real amplitudes
        ai, aj = m.amplitude_m[i], m.amplitude_m[j]
        cosd = np.cos(m.phase_rad[i] - m.phase_rad[j])[:, None]
        amp = np.sqrt(np.maximum(ai**2 + aj**2 - 2.0 * ai * aj * cosd, 0.0))
    overlap = (a <= m.t_end_s) & (b >= m.t_start_s)
    plain = w**order  # envelope constant 1
    if m.ramp_s > 0.0:
        r = m.ramp_s
        ramp = overlap & ((a < m.t_start_s + r) | (b > m.t_end_s - r))
        e = [MJ_DERIV_MAX[q] / r**q if q else 1.0 for q in range(order + 1)]
        ramped = sum(comb(order, q) * e[q] * w ** (order - q) for q in range(order + 1))
        fac = np.where(ramp, ramped, plain)
    else:
        fac = np.full(len(a), plain)
    return np.where(overlap[:, None], amp * fac[:, None], 0.0)


def jump_times(ref: Reference, t_end_s: float) -> list[float]:
    """Times in ``[0, t_end_s)`` where the reference may jump: ends of un-ramped sinusoids (an
    end at the show's end is not flown)."""
    out: list[float] = []
    for m in ref.motions:
        if m.ramp_s > 0.0:
            continue
        for t in (m.t_start_s, m.t_end_s):
            if np.isfinite(t) and 0.0 <= t < t_end_s:
                out.append(float(t))
    return sorted(set(out))


def subset(ref: Reference, idx: np.ndarray) -> Reference:
    """The reference of drones ``idx`` (0-based) only."""
    idx = np.asarray(idx, dtype=np.int64)
    motions = tuple(
        Sinusoid(
            m.amplitude_m[idx], m.period_s, m.phase_rad[idx], m.t_start_s, m.t_end_s, m.ramp_s
        )
        for m in ref.motions
    )
    return Reference(ref.keyframe_times_s, ref.hold_s, ref.offsets_enu_m[:, idx], motions)


def eval_items(
    ref: Reference, drone: np.ndarray, t_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(h, hdot, hddot)`` of drone ``drone[p]`` at time ``t_s[p]``, each ``(P, 3)``.

    The same closed form as :meth:`Reference.sample`, evaluated item by item (a test checks the
    two agree), so refinement costs O(items), not O(items x N).
    """
    t = np.asarray(t_s, dtype=float).ravel()
    d = np.asarray(drone, dtype=np.int64).ravel()
    kt = ref.keyframe_times_s
    off = ref.offsets_enu_m
    if len(kt) == 1:
        h = off[0, d].copy()
        hd = np.zeros_like(h)
        hdd = np.zeros_like(h)
    else:
        k = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 2)
        t0 = kt[k] + ref.hold_s[k]
        span = kt[k + 1] - t0
        s, ds, dds = min_jerk((t - t0) / span)
        delta = off[k + 1, d] - off[k, d]
        h = off[k, d] + s[:, None] * delta
        hd = (ds / span)[:, None] * delta
        hdd = (dds / span**2)[:, None] * delta
    for m in ref.motions:
        w = 2.0 * np.pi / m.period_s
        arg = w * (t - m.t_start_s) + m.phase_rad[d]
        sn, cs = np.sin(arg), np.cos(arg)
        e, de, dde = m._envelope(t)
        amp = m.amplitude_m[d]
        f = sn[:, None] * amp
        df = (w * cs)[:, None] * amp
        ddf = (-(w**2) * sn)[:, None] * amp
        h = h + e[:, None] * f
        hd = hd + de[:, None] * f + e[:, None] * df
        hdd = hdd + dde[:, None] * f + 2.0 * de[:, None] * df + e[:, None] * ddf
    return h, hd, hdd
