"""Blinks recognised in decoded light programs and written back as showctl's blink effect.

A Skybrush light program has no blink command: a blink is a run of ``SET_COLOR`` steps to black
and back (every showctl export writes its blinks so). Read as plain keys, an imported blink would
be one step key per edge, which an author cannot edit as a blink and which exports again as a
different list. :func:`keys_with_blinks` finds the blinks instead:

1. **Dark gaps.** On the union of every drone's piece boundaries, the stretches in which every
   drone is black (a showctl blink darkens the whole swarm).
2. **Runs.** At least :data:`MIN_PERIODS` consecutive gaps that start one period apart and last
   the same time (the dark part), to within :data:`TOL_S`; the blink starts ``on_s`` before the
   first gap (where the lit stretch before it has at least that length). The last gap may be
   shorter (the next key cut the blink in its dark part); the run ends where its last gap ends,
   or, when a fade is still running in the lit part after it, where that fade ends (within
   ``on_s``).
3. **The colour under the blink**, as a showctl key gives it: the colour lit at the start (the
   key), then a step into the colour of the key that ends the run, or where the lit parts
   change, a linear fade into it, starting at the first lit boundary where the colour leaves
   the key's (or, when that is inside a dark gap, where the fade's line meets the key's colour,
   on the 20 ms frame grid). In a ``.skyc``, times half a frame from the programs' boundaries
   are tried too (the export moves a 10 ms time, e.g. of ``t: auto``, to a frame), and the
   period and lit time written are the roundest whose every edge the export writes at the
   programs' frames (0.25 s rather than the 0.24 s a 12.5-frame lit time plays as).
4. **Checked** against the decoded programs, each run on its own and then all together: the same
   bytes at every 0.25 s sample, dark exactly where the programs are dark at every piece boundary
   and between them, and within one byte at every boundary (a fade's ends are bytes). A run that
   does not pass stays plain step keys.

A chain of short fades that one fade plays (what the export writes for a fade it had to pin) is
written back as that fade (:func:`merge_fades`), checked the same way.

Blinks whose edges the export had to move to the 20 ms frame grid by different amounts (a period
off the grid whose edges meet the 0.25 s samples differently from one period to the next) are
not periodic in the file and stay step keys, as do blinks of fewer than three periods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from showctl.show import Lights
from showctl.skybrush.lights import (
    FPS,
    SAMPLE_S,
    LightKey,
    LightPieces,
    frame_of,
    keys_from_pieces,
    lights_from_keys,
)

MIN_PERIODS = 3
"""Fewest dark gaps, evenly spaced and of one length, taken as a blink."""

TOL_S = 1e-6
"""Tolerance on the spacing and length of the dark gaps, s (the programs' edges are on 20 ms
frames, a CSV's on milliseconds: a real blink is periodic exactly)."""

_R = 6  # decimals of times written (the importer's)


@dataclass(frozen=True)
class BlinkRun:
    """One blink found in the programs, as a showctl key and the key that ends it.

    Attributes
    ----------
    t0_s, period_s, on_s
        The blinking key's time, its blink period and lit time as the programs play them, s.
    end_s
        The next key's time, s (``inf``: the blink lasts to the end of the show).
    c0, c1
        ``(N, 3)`` the blinking key's colours and the next key's, 0..255.
    fade_start_s
        Where the fade into ``c1`` starts, s (None: ``c0`` throughout).
    cover_s
        The keys of the programs up to this time are the run's (``end_s``, or the boundary of
        the programs that ``end_s`` stands for, a half frame away).
    written_period_s, written_on_s
        The period and lit time written (:func:`_snap`: the roundest values whose every edge the
        export writes at the programs' frames; else as played).
    """

    t0_s: float
    period_s: float
    on_s: float
    end_s: float
    c0: np.ndarray
    c1: np.ndarray
    fade_start_s: float | None
    cover_s: float
    written_period_s: float = 0.0
    written_on_s: float = 0.0

    def tolerance(self, hold_s: float) -> float:
        """Bytes a program may be off the run's fade at a boundary or between: one, plus what
        the fade moves in ``hold_s`` (a pinned frame of the export, a CSV row's hold)."""
        if self.fade_start_s is None or not math.isfinite(self.end_s):
            return 1.0
        slope = float(np.max(np.abs(self.c1 - self.c0))) / max(self.end_s - self.fade_start_s,
                                                               1e-9)
        return 1.0 + hold_s * slope

    def lights(self) -> Lights:
        """The run alone as :class:`Lights` (its keys only, as played)."""
        if not math.isfinite(self.end_s):
            return Lights(np.array([self.t0_s]), np.zeros(1), self.c0[None].astype(float),
                          np.array([self.period_s]), np.array([self.on_s]))
        fade = 0.0 if self.fade_start_s is None else round(self.end_s - self.fade_start_s, _R)
        return Lights(np.array([self.t0_s, self.end_s]), np.array([0.0, fade]),
                      np.stack([self.c0, self.c1]).astype(float),
                      np.array([self.period_s, 0.0]), np.array([self.on_s, 0.0]))


class _Timeline:
    """Every drone's pieces on the union of their boundaries ``b``: left and right limits."""

    def __init__(self, pieces: list[LightPieces]) -> None:
        bounds = {0.0}
        for p in pieces:
            bounds.update(np.round(p.start_s, _R).tolist())
            bounds.update(np.round(p.end_s, _R).tolist())
        self.pieces = pieces
        self.b = np.asarray(sorted(bounds))
        lim = [p.limits(self.b) for p in pieces]
        self.left = np.stack([x[0] for x in lim], axis=1)  # (B, N, 3)
        self.right = np.stack([x[1] for x in lim], axis=1)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """``(T, N, 3)`` the colour from each instant on (right limits), rounded to bytes."""
        t = np.asarray(t_s, dtype=float)
        return np.rint(np.stack([p.limits(t)[1] for p in self.pieces], axis=1))

    def dark_gaps(self) -> list[tuple[float, float]]:
        """Maximal stretches ``[start, end)`` in which every drone is black (``end`` inf: to the
        end of the programs)."""
        dark_r = np.all(self.right == 0, axis=(1, 2))
        dark_l = np.all(self.left == 0, axis=(1, 2))
        gaps: list[tuple[float, float]] = []
        start: float | None = None
        n = len(self.b)
        for j in range(n):
            dark = bool(dark_r[j]) and (bool(dark_l[j + 1]) if j + 1 < n else True)
            if dark and start is None:
                start = float(self.b[j])
            elif not dark and start is not None:
                gaps.append((start, float(self.b[j])))
                start = None
        if start is not None:
            gaps.append((start, math.inf))
        return gaps


def _runs(tl: _Timeline) -> list[tuple[float, float, float, float, bool]]:
    """``(t0, period, on, end, cut)`` of every periodic run of dark gaps (``cut``: its last gap
    is shorter, the next key ended the blink there)."""
    gaps = tl.dark_gaps()
    out = []
    i = 0
    while i + 1 < len(gaps):
        (d0, e0), (d1, _) = gaps[i], gaps[i + 1]
        p, dark = d1 - d0, e0 - d0
        on = p - dark
        t0 = d0 - on
        prev_end = gaps[i - 1][1] if i else 0.0
        if not (math.isfinite(e0) and on > TOL_S and dark > TOL_S and t0 >= prev_end - TOL_S):
            i += 1
            continue
        j, cut = i, False
        while j + 1 < len(gaps):
            dn, en = gaps[j + 1]
            if abs(dn - gaps[j][0] - p) > TOL_S:
                break
            if abs(en - dn - dark) <= TOL_S:
                j += 1
                continue
            if en - dn < dark - TOL_S:
                j, cut = j + 1, True
            break
        if j - i + 1 < MIN_PERIODS:
            i += 1
            continue
        out.append((round(t0, _R), round(p, _R), round(on, _R), gaps[j][1], cut))
        i = j + 1
    return out


def _samples(lo: float, hi: float) -> np.ndarray:
    k0 = math.ceil(lo / SAMPLE_S - 1e-9)
    k1 = math.ceil(hi / SAMPLE_S - 1e-9)
    return np.arange(k0, k1) * SAMPLE_S


def _instants(tl: _Timeline, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """``(samples, structure)`` in ``[lo, hi)``: the 0.25 s samples, and the piece boundaries
    with the midpoints between them."""
    b = tl.b[(tl.b >= lo - 1e-9) & (tl.b < hi - 1e-9)]
    edges = np.append(b, min(hi, float(tl.b[-1]) + 1.0))
    mids = 0.5 * (edges[:-1] + edges[1:])
    return _samples(lo, hi), np.concatenate([b, mids])


def _agrees(lights: Lights, tl: _Timeline, lo: float, hi: float, tol: float = 1.0
            ) -> np.ndarray:
    """Instants in ``[lo, hi)`` where ``lights`` disagrees with the programs (see the module
    docstring, step 4; ``tol``: the bytes allowed at a boundary or between)."""
    samples, structure = _instants(tl, lo, hi)
    bad: list[float] = []
    if len(samples):
        want = tl.at(samples)
        got = np.stack([lights.rgb(float(t)) for t in samples]).astype(float)
        bad += samples[np.any(got != want, axis=(1, 2))].tolist()
    if len(structure):
        want = tl.at(structure)
        got = np.stack([lights.rgb(float(t)) for t in structure]).astype(float)
        dark_w = np.all(want == 0, axis=(1, 2))
        dark_g = np.all(got == 0, axis=(1, 2))
        off = np.any(np.abs(got - want) > tol, axis=(1, 2)) | (dark_w != dark_g)
        bad += structure[off].tolist()
    return np.asarray(sorted(bad))


def _shifted(t: float, half_s: float) -> list[float]:
    """``t`` and, where the programs are on frames, the instants half a frame either side (a
    boundary the export moved from a 10 ms time)."""
    if half_s <= 0:
        return [t]
    return [t, round(t - half_s, _R), round(t + half_s, _R)]


def _hold(tl: _Timeline, lo: float, hi: float, half_s: float) -> float:
    """How long a program holds a colour that should fade: a frame (``.skyc``), else (CSV) the
    longest stretch between boundaries in ``[lo, hi)``."""
    if half_s > 0:
        return 2.0 * half_s
    b = tl.b[(tl.b >= lo - 1e-9) & (tl.b <= hi + 1e-9)]
    return float(np.max(np.diff(b))) if len(b) > 1 else SAMPLE_S


def _fade_candidates(tl: _Timeline, t0: float, end: float, c0: np.ndarray, c1: np.ndarray,
                     gaps: list[tuple[float, float]], half_s: float) -> list[float]:
    """Where the fade into ``c1`` may start: the first lit boundary of the run where the colour
    leaves ``c0``, or (when it has left already there) where the fade's line meets ``c0``."""
    idx = np.flatnonzero((tl.b >= t0 - 1e-9) & (tl.b < end - 1e-9))
    for j in idx.tolist():
        a = float(tl.b[j])
        if any(g0 - 1e-9 <= a < g1 - 1e-9 for g0, g1 in gaps):
            continue  # dark
        r = tl.right[j]
        nxt = tl.left[j + 1] if j + 1 < len(tl.b) else r
        if np.all(np.abs(r - c0) <= 0.5) and np.all(np.abs(nxt - c0) <= 0.5):
            continue
        if np.all(np.abs(r - c0) <= 0.5):
            cands = _shifted(a, half_s)
        else:
            span = np.abs(c1 - c0)
            i, ch = np.unravel_index(int(np.argmax(span)), span.shape)
            w = float((r[i, ch] - c0[i, ch]) / (c1[i, ch] - c0[i, ch]))
            if not 0.0 < w < 1.0:
                return []
            est = (a - w * end) / (1.0 - w)
            prev = max([g0 for g0, _ in gaps if g0 < a] + [t0])
            frame = round(est * FPS) / FPS
            # fade times written by hand are round: the fade's length to the coarsest grid
            # within 50 ms of the estimate (the estimate is off by a byte's rounding)
            rounds = [end - round(round((end - est) / g) * g, _R) for g in SNAP_GRIDS_S]
            cands = [*(c for c in rounds if abs(c - est) < 0.05), frame,
                     *_shifted(frame, half_s)[1:], round(est, 3), est, prev]
        return list(dict.fromkeys(round(min(max(c, t0), end), _R) for c in cands))
    return []


def _end_candidates(tl: _Timeline, end0: float, on: float, cut: bool,
                    gaps: list[tuple[float, float]]) -> list[float]:
    """Program boundaries the blink may end at: where its last gap ends, or (latest first) a
    boundary within ``on`` after it, before the next dark gap: a fade still running in the lit
    part after the last gap ends the blink where it ends."""
    if cut or not math.isfinite(end0):
        return [end0]
    nxt_gap = min([g0 for g0, _ in gaps if g0 > end0 + 1e-9] + [math.inf])
    later = tl.b[(tl.b > end0 + 1e-9) & (tl.b <= min(end0 + on, nxt_gap) + 1e-9)]
    return [float(x) for x in later[::-1]] + [end0]


def _edge_frames(t0: float, p: float, on: float, end: float) -> list[int]:
    """The frames the export writes every edge of a blink at (:func:`frame_of`)."""
    out: list[int] = []
    m = 0
    while t0 + m * p < end - 1e-9:
        if m:
            out.append(frame_of(t0 + m * p))
        if t0 + m * p + on < end - 1e-9:
            out.append(frame_of(t0 + m * p + on))
        m += 1
    return out


SNAP_GRIDS_S = (1.0, 0.5, 0.25, 0.1, 0.05, 0.01, 0.005, 0.001)
"""Grids tried, coarsest first, for the blink period and lit time written, s."""


def _snap(t0: float, p: float, on: float, end: float) -> tuple[float, float]:
    """The period and lit time to write for a blink the programs play with ``p``, ``on`` (on
    20 ms frames): the roundest values within a frame of them whose every edge the export writes
    at the same frame (so the colours at every 0.25 s sample, and the file exported again, are
    the same); ``(p, on)`` when no rounder one does."""
    frame = 1.0 / FPS
    hi = end if math.isfinite(end) else t0 + 50 * p
    want = _edge_frames(t0, p, on, hi)

    def cands(v: float) -> list[tuple[int, float]]:
        out = [(k, round(round(v / g) * g, _R)) for k, g in enumerate(SNAP_GRIDS_S)]
        out = [(k, c) for k, c in out if c > 0 and abs(c - v) < frame - 1e-9]
        return [*out, (len(SNAP_GRIDS_S), v)]

    pairs = sorted(((max(kp, ko), kp + ko, cp, co) for kp, cp in cands(p) for ko, co in cands(on)
                    if 0 < co < cp), key=lambda x: (x[0], x[1]))
    for _, _, cp, co in pairs:
        if (cp, co) == (p, on) or _edge_frames(t0, cp, co, hi) == want:
            return cp, co
    return p, on


def find_blinks(pieces: list[LightPieces], duration_s: float, frame_s: float | None = None
                ) -> list[BlinkRun]:
    """Every blink of the programs that passes its own check (module docstring, steps 1-4);
    ``frame_s``: the programs' frame (1/50 s for ``.skyc``: boundaries a half frame off and
    rounder periods are tried), None for CSV."""
    if not pieces:
        return []
    tl = _Timeline(pieces)
    gaps = tl.dark_gaps()
    half = 0.5 * frame_s if frame_s else 0.0
    found: list[BlinkRun] = []
    for t0, p, on, end0, cut in _runs(tl):
        run = _first_passing(tl, gaps, t0, p, on, end0, cut, duration_s, half)
        if run is None:
            continue
        if frame_s:
            wp, wo = _snap(t0, p, on, run.end_s)
        else:
            wp, wo = p, on
        found.append(replace(run, written_period_s=wp, written_on_s=wo))
    return found


def _first_passing(tl: _Timeline, gaps: list[tuple[float, float]], t0: float, p: float,
                   on: float, end0: float, cut: bool, duration_s: float, half: float
                   ) -> BlinkRun | None:
    """The first candidate end and fade of a run that agrees with the programs."""
    c0 = tl.at(np.array([t0]))[0]
    for b in _end_candidates(tl, end0, on, cut, gaps):
        for end in _shifted(b, half) if b != end0 else [b]:
            if end >= duration_s - 1e-9:
                end = math.inf
            end = round(end, _R) if math.isfinite(end) else end
            c1 = tl.at(np.array([b]))[0] if math.isfinite(end) else c0
            if b != end0 and half > 0:  # a fade's end: the colour reached there (a CSV row
                j = int(np.searchsorted(tl.b, b - 1e-9))  # holds it from there on)
                c1 = np.rint(tl.left[j])
            fades: list[float | None] = [None]
            if math.isfinite(end) and np.any(c1 != c0):
                fades += list(_fade_candidates(tl, t0, end, c0, c1, gaps, half))
            hi = min(end, duration_s + 1e-6)
            for s in fades:
                run = BlinkRun(t0, p, on, end, c0, c1, s, max(b, end) if math.isfinite(end)
                               else end)
                if len(_agrees(run.lights(), tl, t0, hi, run.tolerance(_hold(tl, t0, hi, half))
                               )) == 0:
                    return run
    return None


def _merge(base: list[LightKey], runs: list[BlinkRun], written: bool) -> list[LightKey]:
    """``base`` (the step keys of the programs) with each run's keys in place of the steps
    inside it (``written``: with the periods written, else as played)."""
    keys = {round(k.t_s, _R): k for k in base}
    for r in runs:
        for t in [t for t in keys if r.t0_s + 1e-9 < t <= r.cover_s + 1e-9]:
            del keys[t]
    for r in runs:
        if math.isfinite(r.end_s):
            fade = 0.0 if r.fade_start_s is None else round(r.end_s - r.fade_start_s, _R)
            keys[round(r.end_s, _R)] = LightKey(r.end_s, r.c1, fade)
    for r in runs:
        t = round(r.t0_s, _R)
        k = keys.get(t)
        p, on = (r.written_period_s, r.written_on_s) if written else (r.period_s, r.on_s)
        keys[t] = replace(k, rgb=r.c0, blink_period_s=p, blink_on_s=on) \
            if k is not None else LightKey(r.t0_s, r.c0, 0.0, p, on)
    return [keys[t] for t in sorted(keys)]


def _valid(keys: list[LightKey]) -> bool:
    """Keys a show file accepts: strictly increasing, each fade within the time since the
    previous key."""
    for a, b in zip(keys[:-1], keys[1:], strict=True):
        if round(b.t_s, _R) <= round(a.t_s, _R) or b.fade_s > b.t_s - a.t_s + 1e-9:
            return False
    return True


def keys_with_blinks(pieces: list[LightPieces], duration_s: float,
                     frame_s: float | None = None) -> tuple[list[LightKey], int]:
    """showctl keys of every drone's pieces (:func:`~showctl.skybrush.lights.keys_from_pieces`)
    with the blinks found (:func:`find_blinks`) written as blink keys; ``(keys, blinks)``. The
    keys are checked together against the programs (as each run is on its own); a run that
    disagrees there, or whose keys the show file would refuse, is left as step keys."""
    base = keys_from_pieces(pieces)
    runs = find_blinks(pieces, duration_s, frame_s)
    half = 0.5 * frame_s if frame_s else 0.0
    if not runs:
        return merge_fades(base, pieces, duration_s, frame_s)[0], 0
    tl = _Timeline(pieces)
    while runs:
        keys = _merge(base, runs, written=False)
        if not _valid(keys):
            bad = next(i for i, (a, b) in enumerate(zip(keys[:-1], keys[1:], strict=True))
                       if round(b.t_s, _R) <= round(a.t_s, _R) or b.fade_s > b.t_s - a.t_s + 1e-9)
            t_bad = keys[bad + 1].t_s
            near = min(range(len(runs)), key=lambda i: min(abs(runs[i].t0_s - t_bad),
                                                           abs(runs[i].cover_s - t_bad)))
            runs = [r for i, r in enumerate(runs) if i != near]
            continue
        lights = lights_from_keys(keys)
        drop = set()
        for i, r in enumerate(runs):
            hi = min(r.end_s, duration_s + 1e-6)
            if len(_agrees(lights, tl, r.t0_s, hi, r.tolerance(_hold(tl, r.t0_s, hi, half)))):
                drop.add(i)
        if not drop:
            return merge_fades(_merge(base, runs, written=True), pieces, duration_s,
                               frame_s)[0], len(runs)
        runs = [r for i, r in enumerate(runs) if i not in drop]
    return merge_fades(base, pieces, duration_s, frame_s)[0], 0


def _chains(keys: list[LightKey], gap_s: float) -> list[tuple[int, int]]:
    """``(a, b)`` index ranges of at least two consecutive fade keys, each fading from the key
    before it or at most ``gap_s`` after it (the export's pinned fades: a byte held for a frame
    at every 0.25 s sample, linear fades between), none blinking; the fade key before ``a``
    (fading from further back) starts the chain too (:func:`merge_fades`)."""
    out = []
    a = None
    for k in range(1, len(keys)):
        kk, prev = keys[k], keys[k - 1]
        ok = kk.fade_s > 0 and kk.blink_period_s == 0 and prev.blink_period_s == 0 \
            and kk.t_s - kk.fade_s - prev.t_s <= gap_s + 1e-9
        if ok and a is None:
            a = k
        elif not ok and a is not None:
            if k - a >= 2:
                out.append((a, k - 1))
            a = None
    if a is not None and len(keys) - a >= 2:
        out.append((a, len(keys) - 1))
    return out


def merge_fades(keys: list[LightKey], pieces: list[LightPieces], duration_s: float,
                frame_s: float | None = None) -> tuple[list[LightKey], int]:
    """``keys`` with each chain of fade keys that one fade plays (:func:`_chains`: what the
    export writes for a fade it had to pin) written as that one fade: from where the chain
    starts to where it ends (a half frame either side tried on ``.skyc``, and fade lengths round
    first), kept only where it agrees with the programs as a blink's colours must (same bytes at
    every 0.25 s sample, within a byte plus a frame's change between); ``(keys, merged)``."""
    if len(keys) < 3:
        return keys, 0
    if frame_s is None:
        return merge_staircases(keys, pieces, duration_s)
    tl = _Timeline(pieces)
    half = 0.5 * frame_s
    merged = 0
    for a0, b in reversed(_chains(keys, frame_s)):
        firsts = [a0 - 1, a0] if a0 >= 2 and keys[a0 - 1].blink_period_s == 0 else [a0]
        c1 = np.asarray(keys[b].rgb, dtype=float)
        hi = keys[b + 1].t_s if b + 1 < len(keys) else duration_s + 1e-6
        done = False
        for a in firsts:  # the key before the chain may start it (a fade, or a pinned step)
            start = keys[a].t_s - keys[a].fade_s if keys[a].fade_s > 0 or a == a0 \
                else keys[a].t_s
            lo = keys[a - 1].t_s
            before = np.asarray(keys[a - 1].rgb, dtype=float)
            for e in _shifted(keys[b].t_s, half):
                if not lo < e < hi + 1e-9 or e > duration_s + 1e-9:
                    continue
                rounds = [e - round(round((e - start) / g) * g, _R) for g in SNAP_GRIDS_S]
                cands = [*(r for r in rounds if abs(r - start) < 1.5 * frame_s),
                         *_shifted(start, half)]
                for s in dict.fromkeys(round(c, _R) for c in cands):
                    if not lo - 1e-9 <= s < e:
                        continue
                    cand = [*keys[:a], LightKey(round(e, _R), c1, round(e - s, _R)),
                            *keys[b + 1:]]
                    if not _valid(cand):
                        continue
                    span = float(np.max(np.abs(c1 - before)))
                    tol = 1.0 + frame_s * span / max(e - s, 1e-9)
                    # the chain and a little after it (a merged chain after it has its own)
                    if len(_agrees(lights_from_keys(cand), tl, lo,
                                   min(hi, e + 2 * SAMPLE_S, duration_s + 1e-6), tol)) == 0:
                        keys, done = cand, True
                        break
                if done:
                    break
            if done:
                merged += 1
                break
    return keys, merged


def _staircases(keys: list[LightKey], max_step_s: float) -> list[tuple[int, int]]:
    """``(a, b)`` index ranges of at least three consecutive step keys at most ``max_step_s``
    apart, none blinking: a fade sampled by a CSV's rows (each row's colour held to the next)."""
    out = []
    a = None
    for k in range(1, len(keys)):
        kk, prev = keys[k], keys[k - 1]
        ok = kk.fade_s == 0 and kk.blink_period_s == 0 and prev.blink_period_s == 0 \
            and kk.t_s - prev.t_s <= max_step_s + 1e-9 and (a is not None or prev.fade_s == 0)
        if ok and a is None:
            a = k - 1 if k >= 2 else k
        elif not ok and a is not None:
            # a blinking step key may end the staircase (the fade into a blink)
            last = k if (kk.fade_s == 0 and kk.blink_period_s > 0
                         and kk.t_s - prev.t_s <= max_step_s + 1e-9) else k - 1
            if last - a >= 2:
                out.append((a, last))
            a = None
    if a is not None and len(keys) - a >= 3:
        out.append((a, len(keys) - 1))
    return out


def merge_staircases(keys: list[LightKey], pieces: list[LightPieces], duration_s: float,
                     max_step_s: float = SAMPLE_S) -> tuple[list[LightKey], int]:
    """``keys`` (of CSV rows) with each staircase of step keys that a linear fade's samples make
    (:func:`_staircases`) written as that fade: its start and end where the line through the
    steps meets the colours before and after (round fade lengths first), kept only where it
    agrees with the rows (the same bytes at every 0.25 s sample, within a byte plus what the
    fade moves in a row's hold between); ``(keys, merged)``."""
    tl = _Timeline(pieces)
    merged = 0
    for a, b in reversed(_staircases(keys, max_step_s)):
        if a < 1:
            continue
        c0 = np.asarray(keys[a - 1].rgb, dtype=float)
        c1 = np.asarray(keys[b].rgb, dtype=float)
        span = np.abs(c1 - c0)
        if float(np.max(span)) < 2:
            continue
        i, ch = np.unravel_index(int(np.argmax(span)), span.shape)
        t = np.array([k.t_s for k in keys[a:b + 1]])
        v = np.array([float(k.rgb[i, ch]) for k in keys[a:b + 1]])
        inner = (v != c1[i, ch])  # the last rows hold the end colour already
        if np.count_nonzero(inner) < 2:
            continue
        beta, alpha = np.polyfit(t[inner], v[inner], 1)
        if beta == 0:
            continue
        s_est = float((c0[i, ch] - alpha) / beta)
        e_est = float((c1[i, ch] - alpha) / beta)
        lo = keys[a - 1].t_s
        hi = keys[b + 1].t_s if b + 1 < len(keys) else duration_s + 1e-6
        done = False
        # the row where the end colour appears (the key's own time when it is a row), then
        # where the line meets it
        ends = [round(keys[b].t_s, _R)]
        if keys[b].blink_period_s == 0:
            ends += [round(e_est, 2), round(e_est, 3), round(e_est, 6)]
        for e in dict.fromkeys(ends):
            if not float(t[-2]) < e <= keys[b].t_s + 1e-9:
                continue
            rounds = [e - round(round((e - s_est) / g) * g, _R) for g in SNAP_GRIDS_S]
            for s in dict.fromkeys(round(c, _R) for c in
                                   [*(r for r in rounds if abs(r - s_est) < max_step_s),
                                    round(s_est, 2), round(s_est, 3)]):
                if not lo - 1e-9 <= s < min(e, t[0] + 1e-9):
                    continue
                key = replace(keys[b], t_s=round(e, _R), rgb=c1, fade_s=round(e - s, _R))
                cand = [*keys[:a], key, *keys[b + 1:]]
                if not _valid(cand):
                    continue
                tol = 1.0 + max_step_s * float(np.max(span)) / max(e - s, 1e-9)
                if len(_agrees(lights_from_keys(cand), tl, lo,
                               min(hi, duration_s + 1e-6), tol)) == 0:
                    keys, done = cand, True
                    break
            if done:
                merged += 1
                break
    return keys, merged
