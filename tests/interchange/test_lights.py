"""LED bytecode: encode/decode, Skybrush's semantics, and colours as showctl keys."""

from __future__ import annotations

import numpy as np
import pytest

from showctl.skybrush.errors import InterchangeError
from showctl.skybrush.lights import (
    FPS,
    LightPieces,
    decode,
    encode,
    keys_from_pieces,
    pieces_from_samples,
)


def _colour(p: LightPieces, t: float) -> np.ndarray:
    return p.limits(np.array([t]))[1][0]


def test_varint_and_fade_semantics() -> None:
    # fade from black to (200, 100, 0) over 300 frames (6 s): varint 300 = 0xAC 0x02
    p = decode(bytes([0x08, 200, 100, 0, 0xAC, 0x02, 0x00]), "x", 10.0)
    np.testing.assert_allclose(_colour(p, 3.0), [100, 50, 0])
    np.testing.assert_allclose(_colour(p, 7.0), [200, 100, 0])  # holds after the end


def test_encode_decode_roundtrip() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.integers(1, 40, 30)) / FPS
    rgb = rng.integers(0, 256, (30, 3)).astype(float)
    p = pieces_from_samples(t, rgb)
    q = decode(encode(p), "x", float(t[-1]) + 1)
    grid = np.arange(0, t[-1] + 0.5, 1 / FPS)
    np.testing.assert_allclose(q.limits(grid)[1], p.limits(grid)[1])


@pytest.mark.parametrize("data,place", [
    (bytes([0x04, 255, 0]), "byte 3"),          # truncated SET_COLOR
    (bytes([0x0E, 1, 0x00]), "byte 0"),         # RESET_TIMER: not played by Skybrush's player
    (bytes([0x0D, 0x00]), "byte 0"),            # LOOP_END without LOOP_BEGIN
])
def test_bad_bytecode(data: bytes, place: str) -> None:
    with pytest.raises(InterchangeError, match=place):
        decode(data, "lights.json", 10.0)


def test_keys_from_staggered_drones() -> None:
    """Drone 0 fades over [0, 2] while drone 1 jumps at 1: keys reproduce both at every frame
    (to one unit where the jump cuts the fade)."""
    a = decode(bytes([0x08, 250, 0, 0, 100, 0x00]), "a", 4.0)
    b = decode(bytes([0x04, 0, 0, 0, 50, 0x04, 0, 255, 0, 50, 0x00]), "b", 4.0)
    keys = keys_from_pieces([a, b])
    times = np.array([k.t_s for k in keys])
    assert np.all(np.diff(times) > 0)
    from showctl.show.reference import Lights

    lights = Lights(times, np.array([k.fade_s for k in keys]), np.stack([k.rgb for k in keys]))
    for t in np.arange(0, 4.0, 1 / FPS):
        got = lights.rgb(float(t)).astype(int)
        want = np.rint([_colour(a, t), _colour(b, t)]).astype(int)
        assert np.max(np.abs(got - want)) <= 1, (t, got, want)


def _steps(rows: list[tuple[float, list[int]]], end_s: float) -> LightPieces:
    """One drone's steady colours: each ``(from, rgb)`` held until the next (or ``end_s``)."""
    t = np.array([r[0] for r in rows] + [end_s])
    rgb = np.array([r[1] for r in rows] + [rows[-1][1]], dtype=float)
    return pieces_from_samples(t, rgb)


def _blink_rows(t0: float, period: float, on: float, count: int, rgb: list[int]
                ) -> list[tuple[float, list[int]]]:
    rows: list[tuple[float, list[int]]] = []
    for m in range(count):
        rows += [(t0 + m * period, rgb), (t0 + m * period + on, [0, 0, 0])]
    return rows


def test_blinks_found_exactly_on_a_millisecond_grid() -> None:
    """A CSV-like program (exact ms edges, no frame grid): 3 periods of 0.4 s lit 0.15 s after a
    white second, then steady red: one blink key at 1 s, ended by the red key at 2.2 s."""
    from showctl.skybrush.blinks import keys_with_blinks

    white, yellow, red = [255, 255, 255], [255, 200, 0], [255, 0, 0]
    rows = [(0.0, white), *_blink_rows(1.0, 0.4, 0.15, 3, yellow), (2.2, red)]
    keys, blinks = keys_with_blinks([_steps(rows, 4.0)], 4.0)
    assert blinks == 1
    got = [(k.t_s, k.fade_s, k.blink_period_s, k.blink_on_s, k.rgb[0].tolist()) for k in keys]
    assert got == [(0.0, 0.0, 0.0, 0.0, white), (1.0, 0.0, 0.4, 0.15, yellow),
                   (2.2, 0.0, 0.0, 0.0, red)]


@pytest.mark.parametrize("rows", [
    _blink_rows(1.0, 0.4, 0.15, 2, [255, 200, 0]),                      # two periods only
    [(1.0, [9, 9, 9]), (1.15, [0, 0, 0]), (1.4, [9, 9, 9]), (1.55, [0, 0, 0]),
     (1.85, [9, 9, 9]), (2.0, [0, 0, 0]), (2.2, [9, 9, 9]), (2.35, [0, 0, 0])],  # irregular
])
def test_no_blink_without_a_regular_run(rows) -> None:
    """Fewer than three periods, or dark gaps not evenly spaced: plain step keys."""
    from showctl.skybrush.blinks import keys_with_blinks

    p = _steps([(0.0, [255, 255, 255]), *rows, (3.0, [1, 2, 3])], 4.0)
    keys, blinks = keys_with_blinks([p], 4.0)
    assert blinks == 0
    assert [k.t_s for k in keys] == [k.t_s for k in keys_from_pieces([p])]
    assert all(k.blink_period_s == 0 for k in keys)


def test_export_check_reads_edges_at_their_frames() -> None:
    """A blink whose edges accumulate float noise (180 + 3 x 0.4 + 0.1 = 181.29999999999998):
    the export's read-back compares at the frame the program changes at, so it reports no
    mismatch where there is none (it reported 33 instants on a 400-drone show)."""
    from showctl.show.reference import Lights
    from showctl.skybrush.lights import encode_show, pieces_from_lights

    lights = Lights(np.array([0.0, 180.0]), np.zeros(2),
                    np.array([[[255, 255, 255]] * 2, [[255, 200, 0], [0, 0, 255]]], dtype=float),
                    np.array([0.0, 0.4]), np.array([0.0, 0.1]))
    enc = encode_show(pieces_from_lights(lights, 2, 190.0), lights, 190.0)
    assert enc.checked > 4 * 190 and enc.mismatches == 0
