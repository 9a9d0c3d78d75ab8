"""A Skybrush show as read from a ``.skyc`` file or Skybrush CSV, in showctl's show frame."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from showctl.frames import GeoOrigin
from showctl.skybrush.lights import LightPieces

SAMPLE_DT_S = 0.01
"""Spacing of the samples a ``.skyc`` trajectory is fitted at, s (every Bezier knot is sampled as
well, and 3 points inside every interval are checked); larger for very large shows, see
:func:`sample_spacing`."""

MAX_SAMPLE_VALUES = 4_000_000
"""Most (sample, drone) pairs a ``.skyc`` import holds at once (about 100 MB of positions)."""


def sample_spacing(n: int, duration_s: float) -> float:
    """The sample spacing of a ``.skyc`` import of ``n`` drones over ``duration_s``, s."""
    return max(SAMPLE_DT_S, n * duration_s / MAX_SAMPLE_VALUES)


@dataclass(frozen=True)
class SkybrushShow:
    """Positions sampled from a Skybrush show and its colours, show frame ENU (m) about its origin.

    Attributes
    ----------
    source
        The file or directory read.
    title
        The show's title (``meta.title``) or the file's stem.
    names
        ``(N,)`` drone names, in the file's order.
    home_enu_m
        ``(N, 3)`` takeoff positions, m.
    t_s
        ``(T,)`` sample times from the show's start, s.
    pos_enu_m
        ``(T, N, 3)`` positions at the samples, m.
    static
        ``(T - 1,)`` bool: no drone moves between samples k and k + 1.
    lights
        One :class:`~showctl.skybrush.lights.LightPieces` per drone.
    origin
        Geodetic origin and heading of the show frame, when the show gives a location.
    validation
        Skybrush's ``settings.validation`` numbers that showctl maps (``minDistance``, ...).
    duration_s
        End of the last trajectory or light program, s.
    between
        Points checked inside every sample interval when fitting (0: the samples are the data).
    exact
        ``f(t (T,)) -> (T, N, 3)`` the positions between samples too (None: only samples).
    light_frame_s
        The light programs' time step, s (1/50 for ``.skyc``: its edges may have been moved
        to that grid by the export; None: exact times, as a CSV's rows).
    """

    source: str
    title: str
    names: tuple[str, ...]
    home_enu_m: np.ndarray
    t_s: np.ndarray
    pos_enu_m: np.ndarray
    static: np.ndarray
    lights: tuple[LightPieces, ...]
    origin: GeoOrigin | None = None
    validation: dict[str, float] = field(default_factory=dict)
    duration_s: float = 0.0
    between: int = 0
    exact: Callable[[np.ndarray], np.ndarray] | None = None
    light_frame_s: float | None = None


def merge_times(times: np.ndarray, min_gap_s: float = 0.002) -> np.ndarray:
    """Sorted sample times with none closer than ``min_gap_s`` to its predecessor (ms grid)."""
    t = np.unique(np.round(np.asarray(times, dtype=float), 3))
    if len(t) < 2:
        return t
    keep = [0]
    for k in range(1, len(t)):
        if t[k] - t[keep[-1]] >= min_gap_s:
            keep.append(k)
    return t[keep]
