"""A :class:`SkybrushShow` -> a showctl show file v1 (a mapping ready for YAML), and its check.

* ``drones``: a list, one per Skybrush drone in file order, ``start`` its home (show frame);
* ``formations``: keyframes of offsets fitted to the sampled trajectories (see
  :mod:`showctl.skybrush.keyframes`); ``altitude_m`` is 0 (the offsets are the heights flown)
  unless every drone starts above its home: then the lowest first position is lifted by
  ``altitude_m`` and the offsets start at z = 0 there, as in showctl's own shows;
* ``lights``: keys with one colour per drone where drones differ (see
  :func:`showctl.skybrush.lights.keys_from_pieces`), periodic on/off runs as blink keys (see
  :mod:`showctl.skybrush.blinks`);
* ``origin``: the Skybrush location, ``heading_deg`` its orientation (see
  :mod:`showctl.skybrush.frames`);
* ``graph``: ``knn`` (k = 6, undirected); ``controller``: gains designed (``gains: auto``),
  avoidance on inside the minimum distance, anchoring on for every drone, so the show is flown
  along its absolute reference;
* ``safety``: Skybrush's validation settings where given (``minDistance``, ``maxAltitude``,
  ``maxVelocityXY``, ``maxVelocityZ``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from showctl.show import Show, load_show_dict
from showctl.skybrush.blinks import keys_with_blinks
from showctl.skybrush.keyframes import fit_keyframes
from showctl.skybrush.model import SkybrushShow

DEFAULT_TOL_M = 0.005
"""Largest distance allowed between the imported keyframes' reference and the Skybrush
trajectory at any sample, m."""

_SAFETY = {
    "minDistance": "min_distance_m",
    "maxAltitude": "max_altitude_m",
    "maxVelocityXY": "allowed_horizontal_speed_m_s",
    "maxVelocityZ": "allowed_vertical_speed_m_s",
}


@dataclass(frozen=True)
class Imported:
    """The show file mapping of an import and what it measured.

    Attributes
    ----------
    data
        The show file v1 mapping.
    show
        ``data`` validated.
    keyframes
        Number of formation keyframes.
    light_keys
        Number of light keys.
    max_error_m
        Largest distance between the show's reference and the Skybrush positions at the samples,
        m (measured on the validated show).
    samples
        Number of sample times checked.
    blinks
        Light keys written as blinks (recognised in the light programs, see
        :mod:`showctl.skybrush.blinks`).
    """

    data: dict[str, Any]
    show: Show
    keyframes: int
    light_keys: int
    max_error_m: float
    samples: int
    blinks: int = 0


def _rows(a: np.ndarray, nd: int = 4) -> list[list[float]]:
    return [[round(float(v), nd) + 0.0 for v in row] for row in a]


def _rgb(rows: np.ndarray) -> list[int] | list[list[int]]:
    r = np.clip(np.rint(rows), 0, 255).astype(int)
    if np.all(r == r[0]):
        return [int(v) for v in r[0]]
    return [[int(v) for v in row] for row in r]


def to_show_file(sb: SkybrushShow, *, tol_m: float = DEFAULT_TOL_M) -> Imported:
    """The show file v1 of a Skybrush show, validated by showctl's loader.

    Raises
    ------
    showctl.errors.ShowFileError
        Only if the mapping fails validation (a bug of this module).
    """
    n = len(sb.names)
    kf = fit_keyframes(sb.t_s, sb.pos_enu_m, sb.static, tol_m, between=sb.between)
    duration = max(float(sb.duration_s), float(kf.t_s[-1]))
    # A show that starts in the air (every drone above its start) keeps showctl's convention:
    # the lowest first position is lifted by altitude_m, the offsets start at z = 0 there.
    first_z = kf.pos_m[0][:, 2]
    above = float(np.min(first_z - sb.home_enu_m[:, 2]))
    lift = round(max(0.0, float(np.min(first_z))), 4) if above > 0 else 0.0
    offsets = kf.pos_m - np.array([0.0, 0.0, lift])
    formations: list[dict[str, Any]] = []
    for k in range(len(kf.t_s)):
        entry: dict[str, Any] = {"t": round(float(kf.t_s[k]), 6)}
        if kf.hold_s[k] > 0:
            entry["hold_s"] = round(float(kf.hold_s[k]), 6)
        entry["offsets"] = _rows(offsets[k])
        formations.append(entry)
    keys, blinks = keys_with_blinks(list(sb.lights), duration, sb.light_frame_s)
    lights = []
    for key in keys:
        if key.t_s > duration + 1e-9:
            break
        e: dict[str, Any] = {"t": round(float(key.t_s), 6), "rgb": _rgb(key.rgb)}
        if key.fade_s > 0:
            e["fade_s"] = round(float(key.fade_s), 6)
        if key.blink_period_s > 0:
            e["blink"] = {"period_s": round(float(key.blink_period_s), 6),
                          "on_s": round(float(key.blink_on_s), 6)}
        lights.append(e)
    safety: dict[str, Any] = {}
    for name, value in sb.validation.items():
        if name in _SAFETY and value > 0:
            safety[_SAFETY[name]] = float(value)
    min_d = float(safety.get("min_distance_m", 3.0))
    d = round(min(3.0, 0.9 * min_d), 3)
    data: dict[str, Any] = {
        "version": 1,
        "name": sb.title,
        "drones": [{"id": i + 1, "start": _rows(sb.home_enu_m[i : i + 1])[0]} for i in range(n)],
        "graph": {"kind": "knn", "k": 6} if n > 1 else {"kind": "complete"},
        "controller": {
            "gains": "auto",
            "avoidance": {"enabled": True, "b": 10.0, "rho_min": round(d / 3.0, 3), "d": d,
                          "delta": 1.0},
            "anchoring": {"enabled": True, "k_p": 1.0, "pinned": "all"},
        },
        "altitude_m": lift,
        "formations": formations,
        "lights": lights,
        "duration_s": round(duration, 6),
    }
    if sb.origin is not None:
        o = sb.origin
        data["origin"] = {"lat": o.lat_deg, "lon": o.lon_deg, "alt_m": o.alt_m,
                          "heading_deg": o.heading_deg}
    if safety:
        data["safety"] = safety
    show = load_show_dict(data, sb.source)
    up = np.array([0.0, 0.0, lift])
    h, _, _ = show.reference.sample(sb.t_s)
    err = float(np.max(np.linalg.norm(h + up - sb.pos_enu_m, axis=-1)))
    checked = len(sb.t_s)
    if sb.exact is not None:  # also between the samples, on a grid twice as fine
        fine = np.linspace(0.0, duration, 2 * len(sb.t_s) + 1)
        for chunk in np.array_split(fine, max(1, len(fine) * n // 2_000_000)):
            hc, _, _ = show.reference.sample(chunk)
            err = max(err, float(np.max(np.linalg.norm(hc + up - sb.exact(chunk), axis=-1))))
        checked += len(fine)
    return Imported(data, show, len(formations), len(lights), err, checked, blinks)
