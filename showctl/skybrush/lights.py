"""Skybrush LED light programs: the bytecode, and its exact mapping to showctl's keyed colours.

Bytecode (Skybrush's ``lights.json``: ``{"version": 1, "data": base64}``, as Skybrush's own player
executes it): one opcode byte, then its arguments; colours are 3 bytes r, g, b; durations and
timestamps are unsigned LEB128 varints counted in frames of 20 ms (50 fps).

=====  ===============  =====================================================
code   command          arguments
=====  ===============  =====================================================
0x00   END
0x01   NOP
0x02   SLEEP            duration
0x03   WAIT_UNTIL       timestamp (from the program's start)
0x04   SET_COLOR        r g b duration
0x05   SET_GRAY         gray duration
0x06   SET_BLACK        duration
0x07   SET_WHITE        duration
0x08   FADE_TO_COLOR    r g b duration (linear, from the current colour)
0x09   FADE_TO_GRAY     gray duration
0x0A   FADE_TO_BLACK    duration
0x0B   FADE_TO_WHITE    duration
0x0C   LOOP_BEGIN       iterations (one byte, 0: forever)
0x0D   LOOP_END
0x14   SET_PYRO         channel (ignored here)
0x15   SET_PYRO_ALL     channel (ignored here)
=====  ===============  =====================================================

The program starts black at t = 0 and holds its last colour after it ends.

A drone's colours are held as :class:`LightPieces`: contiguous pieces over which the colour is
constant or a linear fade. showctl's ``lights:`` keys (a colour per key, the same times and fades
for every drone, and blinks: lit for ``on_s`` at the start of every ``period_s`` from the key to
the next, black for the rest, also through a fade) give such pieces exactly: every blink edge is a
piece boundary, a fade that blinks is cut into its lit parts. Pieces give keys exactly whenever
all drones change at the same instants (always so for programs written by :func:`encode`).

Export resolution
-----------------
Durations are whole 20 ms frames. A boundary off the frame grid is moved to the frame on the side
that keeps every 0.25 s sample (the interchange's comparison grid) on the side it was on, so the
colour at every such sample is unchanged; boundaries on the grid stay exactly where they are.
Colours are bytes: a fade's ends are the bytes nearest the show's fade at its frames, chosen so
that it plays the show's byte colour at the 0.25 s samples it spans and at its start.
:func:`encode_show` then reads every program back as the importer does and compares it with
the show at every 0.25 s sample and every boundary on the grid; a fade that still reads a byte
off somewhere (its ends off the grid, cut by a blink between bytes, or ending in a jump, which
the import writes as a 1 ms ramp) is written *pinned*: the show's colour held for the frame of
each sample, linear fades between.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from showctl.show import Lights
from showctl.skybrush.errors import InterchangeError

FPS = 50
"""Frames per second of Skybrush light program durations (one frame is 20 ms)."""

END, NOP, SLEEP, WAIT_UNTIL = 0x00, 0x01, 0x02, 0x03
SET_COLOR, SET_GRAY, SET_BLACK, SET_WHITE = 0x04, 0x05, 0x06, 0x07
FADE_TO_COLOR, FADE_TO_GRAY, FADE_TO_BLACK, FADE_TO_WHITE = 0x08, 0x09, 0x0A, 0x0B
LOOP_BEGIN, LOOP_END, SET_PYRO, SET_PYRO_ALL = 0x0C, 0x0D, 0x14, 0x15

ColourAt = Callable[[float], np.ndarray]
"""``f(t_s) -> (3,)`` one drone's byte colour in the show at time ``t_s``."""

SAMPLE_S = 0.25
"""The comparison grid the frame rounding keeps every sample of (see the module docstring), s."""

MAX_STEPS = 5_000_000
"""Most commands one program may execute (a guard against endless loops)."""

JUMP_S = 1e-3
"""Length of the ramp that stands for an instantaneous jump of one drone while another fades
through the same instant (showctl keys share one fade per key), s."""


@dataclass(frozen=True)
class LightPieces:
    """One drone's colours: contiguous pieces from t = 0, constant or linear fades.

    Attributes
    ----------
    start_s, end_s
        ``(P,)`` piece boundaries, s (``end_s[k] == start_s[k + 1]``).
    rgb0, rgb1
        ``(P, 3)`` colour at the start and at the end of each piece, 0..255.
    final_rgb
        ``(3,)`` the colour after the last piece (and before any, when there are none).
    """

    start_s: np.ndarray
    end_s: np.ndarray
    rgb0: np.ndarray
    rgb1: np.ndarray
    final_rgb: np.ndarray

    def limits(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(left, right)`` limits of the colour ``(T, 3)`` at times ``t_s (T,)``."""
        t = np.asarray(t_s, dtype=float)
        right = np.broadcast_to(self.final_rgb.astype(float), (len(t), 3)).copy()
        left = right.copy()
        s, e = self.start_s, self.end_s
        if len(s) == 0:
            return left, right
        k = np.searchsorted(s, t, side="right") - 1
        ok = (k >= 0) & (t < e[np.clip(k, 0, None)])
        kk = k[ok]
        right[ok] = self._at(kk, t[ok])
        k2 = np.searchsorted(e, t, side="left")
        ok2 = (k2 < len(e)) & (s[np.clip(k2, None, len(e) - 1)] < t)
        kk2 = k2[ok2]
        left[ok2] = self._at(kk2, t[ok2])
        first = t <= s[0]
        left[first] = right[first]
        return left, right

    def _at(self, k: np.ndarray, t: np.ndarray) -> np.ndarray:
        span = self.end_s[k] - self.start_s[k]
        w = np.where(span > 0, (t - self.start_s[k]) / np.where(span > 0, span, 1.0), 1.0)
        out: np.ndarray = self.rgb0[k] + w[:, None] * (self.rgb1[k] - self.rgb0[k])
        return out


def _pieces(rows: list[tuple[float, float, np.ndarray, np.ndarray]], final: np.ndarray
            ) -> LightPieces:
    if not rows:
        z = np.zeros(0)
        return LightPieces(z, z.copy(), np.zeros((0, 3)), np.zeros((0, 3)), final.astype(float))
    a = np.asarray([r[0] for r in rows])
    b = np.asarray([r[1] for r in rows])
    return LightPieces(a, b, np.stack([r[2] for r in rows]).astype(float),
                       np.stack([r[3] for r in rows]).astype(float), final.astype(float))


# ---------------------------------------------------------------- bytecode


def _varuint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def frame_of(t_s: float) -> int:
    """The frame (20 ms) a piece boundary at ``t_s`` is written at: the nearest one on the grid,
    else the neighbour that keeps every :data:`SAMPLE_S` sample on its side of the boundary,
    else the nearest, a boundary half-way (to 1e-6 frame) going to the later frame, so that the
    edges of a blink whose times are all half-way (10 ms times: ``t: auto``) move alike and stay
    periodic in the file."""
    f = float(t_s) * FPS
    r = round(f)
    if abs(f - r) < 1e-6:
        return int(r)
    lo, hi = math.floor(f), math.ceil(f)
    step = SAMPLE_S * FPS
    s = math.ceil(lo / step - 1e-9) * step  # the first sample at or after frame lo
    if s <= hi + 1e-9:  # a sample in [lo, hi]: before the boundary it must stay before
        return int(hi if s < f else lo)
    return int(math.floor(f + 0.5 + 1e-6))


TIE_MARGIN = 0.05
"""A played fade's value must be this far inside its byte's rounding interval at the checked
instants, so that the importer's arithmetic (another order of the same float operations) rounds
it to the same byte (a value at .5 goes either way)."""


def _byte_ends(t0: float, t1: float, f0: int, f1: int, c0: np.ndarray, c1: np.ndarray,
               colour_at: ColourAt | None) -> tuple[np.ndarray, np.ndarray]:
    """Byte colours ``(a, b)`` of a fade from ``c0`` at ``t0`` to ``c1`` at ``t1`` (s), written
    over frames ``[f0, f1]``: per channel, about the show's fade at the frames, the pair within one
    byte whose played fade stays closest to the show's byte colour (``colour_at``, else the
    rounded fade) at its start and at the 0.25 s samples it spans."""
    lo, hi = f0 / FPS, f1 / FPS
    slope = (c1 - c0) / (t1 - t0)
    a0 = np.clip(np.rint(c0 + (lo - t0) * slope), 0, 255)
    b0 = np.clip(np.rint(c0 + (hi - t0) * slope), 0, 255)
    if f1 <= f0:
        return a0.astype(int), b0.astype(int)
    first = math.ceil(max(t0, lo) / SAMPLE_S - 1e-9) * SAMPLE_S
    ts = np.arange(first, min(t1, hi) - 1e-9, SAMPLE_S).tolist()
    if lo <= t0 < hi:
        ts.append(t0)
    if not ts:
        return a0.astype(int), b0.astype(int)
    t = np.asarray(ts)
    if colour_at is not None:
        want = np.stack([np.asarray(colour_at(float(x)), dtype=float) for x in ts])
    else:
        want = np.rint(c0[None, :] + (t - t0)[:, None] * slope[None, :])
    w = (t - lo) / (hi - lo)
    a, b = a0.copy(), b0.copy()
    for ch in range(3):
        best: tuple[float, float, float] | None = None
        for da in (0, -1, 1):
            for db in (0, -1, 1):
                x, y = a0[ch] + da, b0[ch] + db
                if not (0 <= x <= 255 and 0 <= y <= 255):
                    continue
                worst = float(np.max(np.abs((1.0 - w) * x + w * y - want[:, ch])))
                if best is None or worst < best[0] - 1e-9:
                    best = (worst, x, y)
        assert best is not None
        a[ch], b[ch] = best[1], best[2]
    return a.astype(int), b.astype(int)


def _pinned(out: bytearray, t0: float, t1: float, f0: int, f1: int, a: np.ndarray,
            b: np.ndarray, colour_at: ColourAt | None, c0: np.ndarray, c1: np.ndarray) -> None:
    """A fade written pinned: the show's byte colour held for the frame of each 0.25 s sample
    (and of its start when that is on the grid), linear fades between, so it reads back exactly
    at those instants whatever the rounding of frames and bytes."""
    pins: list[tuple[int, np.ndarray]] = []
    first = math.ceil(t0 / SAMPLE_S - 1e-9) * SAMPLE_S
    times = np.arange(first, t1 - 1e-9, SAMPLE_S).tolist()
    if abs(t0 * FPS - round(t0 * FPS)) < 1e-6 and (not times or times[0] > t0 + 1e-9):
        times.insert(0, t0)
    for t in times:
        k = math.floor(t * FPS + 1e-6)
        if not f0 <= k < f1 or (pins and pins[-1][0] >= k):
            continue
        if colour_at is not None:
            v = np.asarray(colour_at(float(t)), dtype=float)
        else:
            v = np.rint(c0 + (t - t0) / (t1 - t0) * (c1 - c0))
        pins.append((k, np.clip(v, 0, 255).astype(int)))
    pos = f0
    cur = a
    if not pins or pins[0][0] > f0:
        out += bytes([SET_COLOR, *a.tolist()]) + _varuint(0)
    for k, v in pins:
        if k > pos:
            out += bytes([FADE_TO_COLOR, *v.tolist()]) + _varuint(k - pos)
        out += bytes([SET_COLOR, *v.tolist()]) + _varuint(1)
        pos, cur = k + 1, v
    if f1 > pos:
        out += bytes([FADE_TO_COLOR, *b.tolist()]) + _varuint(f1 - pos)
        cur = b
    if not np.array_equal(cur, b):
        out += bytes([SET_COLOR, *b.tolist()]) + _varuint(0)


def encode(p: LightPieces, colour_at: ColourAt | None = None,
           pinned: frozenset[float] = frozenset()) -> bytes:
    """Bytecode of one drone's pieces (boundaries on 20 ms frames, see :func:`frame_of`; fades
    between bytes by :func:`_byte_ends`, checked against ``colour_at(t_s)``, the drone's byte
    colour in the show, when given; the fades starting at a time in ``pinned`` written by
    :func:`_pinned`); ends with END."""
    out = bytearray()
    cur: np.ndarray | None = None
    for t0, t1, c0, c1 in zip(p.start_s, p.end_s, p.rgb0, p.rgb1, strict=True):
        f0, f1 = frame_of(float(t0)), frame_of(float(t1))
        if np.array_equal(c0, c1):
            a = b = np.clip(np.rint(c0), 0, 255).astype(int)
        else:
            a, b = _byte_ends(float(t0), float(t1), f0, f1, c0, c1, colour_at)
            if round(float(t0), 9) in pinned and f1 > f0:
                _pinned(out, float(t0), float(t1), f0, f1, a, b, colour_at, c0, c1)
                cur = b
                continue
        if np.array_equal(a, b):
            out += bytes([SET_COLOR, *a.tolist()]) + _varuint(max(f1 - f0, 0))
        else:
            if cur is None or not np.array_equal(cur, a):
                out += bytes([SET_COLOR, *a.tolist()]) + _varuint(0)
            out += bytes([FADE_TO_COLOR, *b.tolist()]) + _varuint(max(f1 - f0, 0))
        cur = b
    fin = np.clip(np.rint(p.final_rgb), 0, 255).astype(int)
    if cur is None or not np.array_equal(cur, fin):
        out += bytes([SET_COLOR, *fin.tolist()]) + _varuint(0)
    out.append(END)
    return bytes(out)


def lights_from_keys(keys: list[LightKey]) -> Lights:
    """The :class:`Lights` an imported show gets from ``keys`` (times, fades and blinks to 1 us,
    as the importer writes them)."""
    blinks = any(k.blink_period_s > 0 for k in keys)
    return Lights(
        np.asarray([round(k.t_s, 6) for k in keys]),
        np.asarray([round(k.fade_s, 6) for k in keys]),
        np.stack([np.asarray(k.rgb, dtype=float) for k in keys]),
        np.asarray([round(k.blink_period_s, 6) for k in keys]) if blinks else None,
        np.asarray([round(k.blink_on_s, 6) for k in keys]) if blinks else None,
    )


@dataclass(frozen=True)
class EncodedLights:
    """Every drone's program, and how its import compares with the show.

    Attributes
    ----------
    programs
        One bytecode per drone.
    checked
        Instants compared (every 0.25 s sample and every piece boundary on the frame grid).
    mismatches
        (instant, drone) pairs whose imported colour still differs from the show's.
    """

    programs: tuple[bytes, ...]
    checked: int
    mismatches: int


def encode_show(pieces: list[LightPieces], lights: Lights | None, duration_s: float,
                *, rounds: int = 4) -> EncodedLights:
    """Every drone's program (:func:`encode`), verified the way it will be read back: decoded,
    turned into showctl keys (:func:`keys_from_pieces`) and compared with ``lights.rgb`` at every
    0.25 s sample and every piece boundary on the frame grid. A fade that reads back a byte off
    at such an instant (its ends off the 20 ms grid, cut by a blink between bytes, or ending in a
    jump the import turns into a 1 ms ramp, :data:`JUMP_S`) is written pinned (:func:`_pinned`)
    for every drone, for at most ``rounds`` rounds."""
    colour_of = show_colours(lights)
    progs = [encode(p, colour_of(i)) for i, p in enumerate(pieces)]
    if lights is None or not pieces:
        return EncodedLights(tuple(progs), 0, 0)
    bounds = np.unique(np.concatenate([p.start_s for p in pieces] + [np.zeros(1)]))
    # boundaries on the grid, at their frame's exact time (an edge accumulated as
    # 180 + 3 * 0.4 + 0.1 = 181.29999999999998 is the frame at 181.3, where the program changes)
    on_grid = np.rint(bounds[np.abs(bounds * FPS - np.rint(bounds * FPS)) < 1e-6] * FPS) / FPS
    grid = np.arange(0.0, duration_s + 1e-9, SAMPLE_S)
    checks = np.unique(np.concatenate([grid, on_grid[on_grid <= duration_s]]))
    truth = np.stack([np.asarray(lights.rgb(float(t)), dtype=int) for t in checks])
    horizon = max(duration_s, 1.0)
    pinned: set[float] = set()
    bad = np.zeros((0, 2), dtype=np.int64)
    for _ in range(rounds + 1):
        back = lights_from_keys(keys_from_pieces(
            [decode(prog, "export", horizon) for prog in progs]))
        got = np.stack([np.asarray(back.rgb(float(t)), dtype=int) for t in checks])
        bad = np.argwhere(np.any(truth != got, axis=-1))
        new: set[float] = set()
        for k, i in bad.tolist():
            p = pieces[i]
            j = int(np.searchsorted(p.start_s, float(checks[k]), side="right")) - 1
            if j >= 0 and not np.array_equal(p.rgb0[j], p.rgb1[j]):
                new.add(round(float(p.start_s[j]), 9))  # a fade (a steady colour: see frame_of)
        new -= pinned
        if not new:
            break
        pinned |= new
        frozen = frozenset(pinned)
        progs = [encode(p, colour_of(i), frozen) for i, p in enumerate(pieces)]
    return EncodedLights(tuple(progs), len(checks), len(bad))


def decode(data: bytes, where: str, horizon_s: float) -> LightPieces:
    """One drone's pieces from its bytecode, executed as Skybrush's player does (a program that
    loops forever is cut at ``horizon_s``).

    Raises
    ------
    InterchangeError
        ``where: byte I: ...`` for an unknown opcode, a truncated argument or a loop error.
    """
    pos = 0
    frame = 0
    cur = np.zeros(3)
    rows: list[tuple[float, float, np.ndarray, np.ndarray]] = []
    loops: list[list[int]] = []
    horizon = int(np.ceil(horizon_s * FPS))
    steps = 0

    def byte() -> int:
        nonlocal pos
        if pos >= len(data):
            raise InterchangeError(f"{where}: byte {pos}: expected an argument, got the end")
        v = data[pos]
        pos += 1
        return v

    def varuint() -> int:
        value, shift = 0, 0
        while True:
            b = byte()
            value |= (b & 0x7F) << shift
            shift += 7
            if b < 0x80:
                return value
            if shift > 63:
                raise InterchangeError(
                    f"{where}: byte {pos}: expected a varint, got too many bytes"
                )

    def hold(frames: int, c0: np.ndarray, c1: np.ndarray) -> None:
        nonlocal frame
        if frames > 0:
            rows.append((frame / FPS, (frame + frames) / FPS, c0.copy(), c1.copy()))
            frame += frames

    while pos < len(data) and frame < horizon + FPS and steps < MAX_STEPS:
        steps += 1
        at = pos
        op = byte()
        if op == END:
            break
        if op == NOP:
            continue
        if op == SLEEP:
            hold(varuint(), cur, cur)
        elif op == WAIT_UNTIL:
            hold(max(varuint() - frame, 0), cur, cur)
        elif op in (SET_COLOR, SET_GRAY, SET_BLACK, SET_WHITE):
            if op == SET_COLOR:
                c = np.array([byte(), byte(), byte()], dtype=float)
            elif op == SET_GRAY:
                c = np.full(3, float(byte()))
            else:
                c = np.full(3, 0.0 if op == SET_BLACK else 255.0)
            cur = c
            hold(varuint(), cur, cur)
        elif op in (FADE_TO_COLOR, FADE_TO_GRAY, FADE_TO_BLACK, FADE_TO_WHITE):
            if op == FADE_TO_COLOR:
                c = np.array([byte(), byte(), byte()], dtype=float)
            elif op == FADE_TO_GRAY:
                c = np.full(3, float(byte()))
            else:
                c = np.full(3, 0.0 if op == FADE_TO_BLACK else 255.0)
            hold(varuint(), cur, c)
            cur = c
        elif op == LOOP_BEGIN:
            n = byte()
            loops.append([pos, n if n > 0 else -1])
        elif op == LOOP_END:
            if not loops:
                raise InterchangeError(f"{where}: byte {at}: expected LOOP_BEGIN before LOOP_END")
            top = loops[-1]
            if top[1] > 0:
                top[1] -= 1
            if top[1] != 0:
                pos = top[0]
            else:
                loops.pop()
        elif op in (SET_PYRO, SET_PYRO_ALL):
            byte()
        else:
            raise InterchangeError(
                f"{where}: byte {at}: expected a light command 0x00-0x0D or 0x14-0x15, "
                f"got 0x{op:02X}"
            )
    return _pieces(rows, cur)


# ---------------------------------------------------------------- showctl keys <-> pieces


def pieces_from_lights(lights: Lights | None, n: int, duration_s: float) -> list[LightPieces]:
    """Each drone's pieces of showctl's keyed colours on ``[0, duration_s]`` (white without
    lights, as Skybrush's player shows a drone without a program)."""
    if lights is None:
        white = np.full(3, 255.0)
        return [_pieces([(0.0, duration_s, white, white)], white) for _ in range(n)]
    t, f, keys = lights.times_s, lights.fade_s, lights.rgb_keys
    edges, off = _blink_edges(lights, duration_s)
    final = np.asarray(lights.rgb(duration_s), dtype=float)
    out = []
    for i in range(n):
        rows: list[tuple[float, float, np.ndarray, np.ndarray]] = []
        cur_t = 0.0
        for k in range(1, len(t)):
            s = float(t[k] - f[k])
            if s > cur_t:
                rows.append((cur_t, s, keys[k - 1, i], keys[k - 1, i]))
            if f[k] > 0:
                rows.append((s, float(t[k]), keys[k - 1, i], keys[k, i]))
            cur_t = float(t[k])
        if duration_s > cur_t:
            rows.append((cur_t, duration_s, keys[-1, i], keys[-1, i]))
        if len(edges):
            rows = _blinked(rows, edges, off)
        out.append(_pieces(rows, final[i] if len(edges) else keys[-1, i]))
    return out


def _blink_edges(lights: Lights, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Every blink edge before ``duration_s`` (sorted, s) and, for each, whether the LEDs are
    off from it on (until the next edge)."""
    period, on = lights.blink_period_s, lights.blink_on_s
    if period is None or on is None or not np.any(period > 0):
        return np.zeros(0), np.zeros(0, dtype=bool)
    kt = lights.times_s
    marks: dict[float, bool] = {}
    for k in np.flatnonzero(period > 0).tolist():
        t0 = float(kt[k])
        t1 = float(kt[k + 1]) if k + 1 < len(kt) else float(duration_s)
        p, lit = float(period[k]), float(on[k])
        m = 0
        while True:
            start = t0 + m * p
            if start >= min(t1, duration_s):
                break
            marks[start] = False
            if start + lit < min(t1, duration_s):
                marks[start + lit] = True
            m += 1
        if t1 < duration_s:
            marks.setdefault(t1, False)  # the blink ends with its key's interval
    times = np.asarray(sorted(marks))
    return times, np.asarray([marks[x] for x in times.tolist()], dtype=bool)


def _blinked(rows: list[tuple[float, float, np.ndarray, np.ndarray]], edges: np.ndarray,
             off: np.ndarray) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
    """``rows`` (contiguous pieces) cut at the blink ``edges``, black where ``off``."""
    black = np.zeros(3)
    out: list[tuple[float, float, np.ndarray, np.ndarray]] = []
    for a, b, c0, c1 in rows:
        inner = edges[(edges > a) & (edges < b)].tolist()
        cuts = [a, *inner, b]
        c0f, c1f = np.asarray(c0, dtype=float), np.asarray(c1, dtype=float)
        for x, y in zip(cuts[:-1], cuts[1:], strict=True):
            j = int(np.searchsorted(edges, x, side="right")) - 1
            if j >= 0 and off[j]:
                out.append((x, y, black, black))
                continue
            wx, wy = (x - a) / (b - a), (y - a) / (b - a)
            out.append((x, y, c0f + wx * (c1f - c0f), c0f + wy * (c1f - c0f)))
    return out


def pieces_from_samples(t_s: np.ndarray, rgb: np.ndarray) -> LightPieces:
    """Pieces of colour samples ``rgb (T, 3)`` at ``t_s (T,)``, each held until the next (as
    Skybrush Studio reads a Skybrush CSV file's colours)."""
    rows = [(float(a), float(b), c, c) for a, b, c in zip(t_s[:-1], t_s[1:], rgb[:-1], strict=True)]
    if len(t_s) and t_s[0] > 0:
        rows.insert(0, (0.0, float(t_s[0]), rgb[0], rgb[0]))
    return _pieces(rows, rgb[-1] if len(rgb) else np.full(3, 255.0))


@dataclass(frozen=True)
class LightKey:
    """One showctl ``lights:`` key: colours ``rgb (N, 3)`` reached at ``t_s`` after a linear
    fade of ``fade_s``; blinking from it until the next key when ``blink_period_s`` > 0 (lit
    ``blink_on_s`` at the start of every period, black for the rest; s)."""

    t_s: float
    rgb: np.ndarray
    fade_s: float
    blink_period_s: float = 0.0
    blink_on_s: float = 0.0


def keys_from_pieces(pieces: list[LightPieces]) -> list[LightKey]:
    """showctl keys reproducing every drone's pieces.

    At the union of all drones' piece boundaries, a key that ramps (a fade ending there) or
    steps (a jump there) is written. Exact when no drone jumps at an instant another drone fades
    through (then the jump becomes a ramp of :data:`JUMP_S`) and no boundary of one drone cuts
    another's fade (then that colour is rounded to an integer).
    """
    bounds = {0.0}
    for p in pieces:
        bounds.update(np.round(p.start_s, 6).tolist())
        bounds.update(np.round(p.end_s, 6).tolist())
    b = np.asarray(sorted(bounds))
    lim = [p.limits(b) for p in pieces]
    left = np.stack([x[0] for x in lim], axis=1)  # (B, N, 3)
    right = np.stack([x[1] for x in lim], axis=1)
    keys = [LightKey(0.0, np.rint(right[0]), 0.0)]
    eps = 1e-6
    for j in range(1, len(b)):
        prev, lo, hi = right[j - 1], left[j], right[j]
        ramp = bool(np.any(np.abs(lo - prev) > eps))
        jump = bool(np.any(np.abs(hi - lo) > eps))
        span = float(b[j] - b[j - 1])
        if ramp and jump and span > 2 * JUMP_S:
            mid = float(b[j]) - JUMP_S
            w = (mid - float(b[j - 1])) / span
            keys.append(LightKey(mid, np.rint(prev + w * (lo - prev)), mid - float(b[j - 1])))
            keys.append(LightKey(float(b[j]), np.rint(hi), JUMP_S))
        elif ramp:
            keys.append(LightKey(float(b[j]), np.rint(hi if jump else lo), span))
        elif jump:
            keys.append(LightKey(float(b[j]), np.rint(hi), 0.0))
    return keys


def show_colours(lights: Lights | None) -> Callable[[int], ColourAt | None]:
    """``f(i)``: drone ``i``'s :data:`ColourAt` from the show's own ``lights.rgb`` (each instant
    evaluated once for all drones); None without lights."""
    cache: dict[float, np.ndarray] = {}

    def of(i: int) -> ColourAt | None:
        if lights is None:
            return None

        def at(t_s: float) -> np.ndarray:
            rgb = cache.get(t_s)
            if rgb is None:
                rgb = cache[t_s] = np.asarray(lights.rgb(t_s), dtype=float)
            return rgb[i]

        return at

    return of
