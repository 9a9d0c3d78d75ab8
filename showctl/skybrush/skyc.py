"""Skybrush compiled shows (``.skyc``): read into a :class:`SkybrushShow`, written from a show.

Layout (as Skybrush Studio for Blender writes it and Skybrush's own loaders read it): a ZIP
archive whose ``show.json`` is ``{"version": 1, "environment": {"type": "outdoor", "location":
{"origin": [lat, lon(, amsl)], "orientation": deg}}, "settings": {"validation": {...}}, "swarm":
{"drones": [{"type": "generic", "settings": {"name", "home": [x, y, z], "landAt": [x, y, z],
"trajectory": ..., "lights": ...}}]}, "meta": {"title": ...}}``. The swarm, the settings, the
environment and each drone's settings, trajectory and lights may instead be a JSON reference
``{"$ref": "./drones/<name>/trajectory.json"}`` to another member of the archive.

* ``trajectory``: ``{"version": 1, "points": [[t, [x, y, z], [controls]], ...], "takeoffTime":
  s}``; the point times count from ``takeoffTime``; every point ends a Bezier segment (see
  :mod:`showctl.skybrush.bezier`).
* ``lights``: ``{"version": 1, "data": base64 LED bytecode}`` (see :mod:`showctl.skybrush.lights`).
* ``location.origin``: latitude and longitude (Skybrush Studio writes them as integers in 1e-7
  degrees and the altitude in mm; plain degrees and metres are read too); ``orientation``: the
  show's +X axis, degrees clockwise from north (see :mod:`showctl.skybrush.frames`).
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import math
import os
import posixpath
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from showctl.frames import GeoOrigin
from showctl.outputs import atomic_output
from showctl.show import Show
from showctl.skybrush import lights as L
from showctl.skybrush.bezier import (
    BezierTrajectory,
    Sampler,
    elevate,
    fit_cubic,
    trajectory,
)
from showctl.skybrush.errors import InterchangeError
from showctl.skybrush.frames import (
    heading_from_orientation,
    orientation_from_heading,
    show_to_skybrush,
    skybrush_to_show,
)
from showctl.skybrush.model import SkybrushShow, merge_times, sample_spacing

VALIDATION_KEYS = ("minDistance", "maxAltitude", "maxVelocityXY", "maxVelocityZ")
"""The ``settings.validation`` numbers showctl maps to its ``safety`` thresholds."""


# ---------------------------------------------------------------- reading


class _Archive:
    """A ``.skyc`` ZIP with JSON members resolved on demand (``$ref`` objects)."""

    def __init__(self, path: str) -> None:
        self.path = path
        try:
            self.zip = zipfile.ZipFile(path)
            self.names = set(self.zip.namelist())
        except (zipfile.BadZipFile, OSError, ValueError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise InterchangeError(
                f"{path}: expected a Skybrush .skyc file (a ZIP archive), got {reason.lower()}"
            ) from None

    def json(self, member: str) -> Any:
        if member not in self.names:
            raise InterchangeError(
                f"{self.path}: {member}: expected this member in the archive, it is missing"
            )
        try:
            raw = self.zip.read(member)
        except (zipfile.BadZipFile, OSError, ValueError, RuntimeError) as exc:
            raise InterchangeError(f"{self.path}: {member}: unreadable ({exc})") from None
        try:
            return json.loads(raw.decode("utf-8"))
        except UnicodeDecodeError:
            raise InterchangeError(f"{self.path}: {member}: expected UTF-8 JSON text") from None
        except json.JSONDecodeError as exc:
            raise InterchangeError(
                f"{self.path}: {member}:{exc.lineno}:{exc.colno}: expected JSON, got {exc.msg}"
            ) from None

    def resolve(self, obj: Any, base: str, where: str) -> Any:
        """``obj``, or the member it references when it is ``{"$ref": ...}``."""
        if isinstance(obj, dict) and "$ref" in obj:
            ref = obj["$ref"]
            if not isinstance(ref, str):
                raise InterchangeError(f"{self.path}: {where}.$ref: expected a path, got {ref!r}")
            member = posixpath.normpath(posixpath.join(posixpath.dirname(base), ref))
            return self.json(member)
        return obj


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InterchangeError(f"{where}: expected a number, got {json.dumps(v)[:40]}")
    return float(v)


def _vec(v: Any, where: str) -> np.ndarray:
    if not isinstance(v, list) or len(v) != 3:
        raise InterchangeError(f"{where}: expected [x, y, z], got {json.dumps(v)[:60]}")
    return np.array([_num(x, f"{where}[{k}]") for k, x in enumerate(v)])


def _trajectory(data: Any, where: str) -> BezierTrajectory:
    """A Skybrush trajectory object -> cubic segments, Skybrush frame, times from the show start."""
    if not isinstance(data, dict):
        raise InterchangeError(f"{where}: expected a trajectory object, got {type(data).__name__}")
    if data.get("version") != 1:
        raise InterchangeError(f"{where}.version: expected 1, got {data.get('version')!r}")
    pts = data.get("points")
    if not isinstance(pts, list) or not pts:
        raise InterchangeError(f"{where}.points: expected a non-empty list of points")
    t0 = _num(data.get("takeoffTime", 0.0), f"{where}.takeoffTime")
    times: list[float] = []
    points: list[np.ndarray] = []
    ctrl: list[np.ndarray] = []
    for k, pt in enumerate(pts):
        w = f"{where}.points[{k}]"
        if not isinstance(pt, list) or len(pt) not in (2, 3):
            raise InterchangeError(f"{w}: expected [t, [x, y, z], [controls]], got "
                                   f"{json.dumps(pt)[:60]}")
        t = _num(pt[0], f"{w}[0]") + t0
        p = _vec(pt[1], f"{w}[1]")
        cs = pt[2] if len(pt) == 3 else []
        if not isinstance(cs, list) or len(cs) > 2:
            raise InterchangeError(f"{w}[2]: expected 0, 1 or 2 control points, got "
                                   f"{json.dumps(cs)[:60]}")
        c = [_vec(x, f"{w}[2][{j}]") for j, x in enumerate(cs)]
        if k == 0:
            if c:
                raise InterchangeError(f"{w}[2]: expected no control points on the first point")
        else:
            if t <= times[-1]:
                raise InterchangeError(
                    f"{w}[0]: expected times strictly increasing, got {t - t0:g} after "
                    f"{times[-1] - t0:g}"
                )
            ctrl.append(elevate(points[-1], c, p))
        times.append(t)
        points.append(p)
    return trajectory(np.asarray(times), np.stack(points), np.stack(ctrl) if ctrl else None)


def _lights(data: Any, where: str, horizon_s: float) -> L.LightPieces:
    if data is None:
        white = np.full(3, 255.0)
        return L.LightPieces(np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), white)
    if not isinstance(data, dict) or data.get("version") != 1 or not isinstance(
        data.get("data"), str
    ):
        raise InterchangeError(f"{where}: expected {{\"version\": 1, \"data\": base64}}")
    try:
        raw = base64.b64decode(data["data"], validate=True)
    except (binascii.Error, ValueError):
        raise InterchangeError(f"{where}.data: expected base64 LED bytecode") from None
    return L.decode(raw, f"{where}.data", horizon_s)


def _origin(env: Any, where: str) -> GeoOrigin | None:
    loc = env.get("location") if isinstance(env, dict) else None
    if not isinstance(loc, dict):
        return None
    o = loc.get("origin")
    if not isinstance(o, list) or len(o) not in (2, 3):
        raise InterchangeError(f"{where}.location.origin: expected [lat, lon(, amsl)]")
    vals = [_num(v, f"{where}.location.origin[{k}]") if v is not None else None
            for k, v in enumerate(o)]
    lat, lon = vals[0], vals[1]
    assert lat is not None and lon is not None
    alt = vals[2] if len(vals) == 3 and vals[2] is not None else 0.0
    if abs(lat) > 90 or abs(lon) > 180:  # Skybrush Studio: 1e-7 degrees and mm
        lat, lon, alt = lat * 1e-7, lon * 1e-7, alt * 1e-3
    if abs(lat) > 90 or abs(lon) > 180:
        raise InterchangeError(f"{where}.location.origin: expected a latitude and a longitude")
    heading = _num(loc.get("orientation", 0.0), f"{where}.location.orientation")
    return GeoOrigin(lat, lon, alt, heading_from_orientation(heading))


def read_skyc(path: str | os.PathLike[str]) -> SkybrushShow:
    """Read a ``.skyc`` file into showctl's show frame.

    Raises
    ------
    InterchangeError
        ``FILE: member: place: expected ...`` for a file that is no ZIP, lacks ``show.json`` or
        holds malformed JSON, trajectories or bytecode.
    """
    name = os.fspath(path)
    ar = _Archive(name)
    doc = ar.json("show.json")
    w = f"{name}: show.json"
    if not isinstance(doc, dict):
        raise InterchangeError(f"{w}: expected an object at the top level")
    if doc.get("version") != 1:
        raise InterchangeError(f"{w}: version: expected 1, got {doc.get('version')!r}")
    swarm = ar.resolve(doc.get("swarm"), "show.json", "swarm")
    drones = swarm.get("drones") if isinstance(swarm, dict) else None
    if not isinstance(drones, list) or not drones:
        raise InterchangeError(f"{w}: swarm.drones: expected a non-empty list of drones")
    trajs: list[BezierTrajectory] = []
    homes: list[np.ndarray | None] = []
    names: list[str] = []
    light_data: list[tuple[Any, str]] = []
    for i, d in enumerate(drones):
        wd = f"{w}: swarm.drones[{i}]"
        st = ar.resolve(d.get("settings") if isinstance(d, dict) else None, "show.json", wd)
        if not isinstance(st, dict):
            raise InterchangeError(f"{wd}.settings: expected an object")
        names.append(str(st.get("name") or f"drone {i + 1}"))
        tr = ar.resolve(st.get("trajectory"), "show.json", f"{wd}.settings.trajectory")
        trajs.append(_trajectory(tr, f"{wd}.settings.trajectory"))
        home = st.get("home")
        homes.append(_vec(home, f"{wd}.settings.home") if home is not None else None)
        li = ar.resolve(st.get("lights"), "show.json", f"{wd}.settings.lights")
        light_data.append((li, f"{wd}.settings.lights"))
    end = max(float(tr.knots_s[-1]) for tr in trajs)
    pieces = [_lights(li, wl, max(end, 1.0)) for li, wl in light_data]
    light_end = max((float(p.end_s[-1]) for p in pieces if len(p.end_s)), default=0.0)
    duration = max(end, light_end)
    if duration <= 0:
        duration = 1.0
    knots = np.concatenate([tr.knots_s for tr in trajs])
    dt = sample_spacing(len(trajs), duration)
    t = merge_times(np.concatenate([np.arange(0.0, duration, dt), knots[knots >= 0],
                                    [0.0, duration]]))
    t = t[t <= duration + 1e-9]
    pos_sb = np.stack([tr.positions(t) for tr in trajs], axis=1)  # (T, N, 3)
    mids = 0.5 * (t[:-1] + t[1:])
    static = np.all(np.abs(np.diff(pos_sb, axis=0)) <= 1e-9, axis=(1, 2))
    for tr in trajs:
        if len(tr.ctrl_m) == 0:
            continue
        seg = np.searchsorted(tr.knots_s, mids, side="right") - 1
        inside = (seg >= 0) & (seg < len(tr.ctrl_m))
        st_seg = tr.static_segments()[np.clip(seg, 0, len(tr.ctrl_m) - 1)]
        static &= ~inside | st_seg
    home_sb = np.stack([h if h is not None else pos_sb[0, i] for i, h in enumerate(homes)])
    settings = ar.resolve(doc.get("settings"), "show.json", "settings")
    val = (
        ar.resolve(settings.get("validation"), "show.json", "settings.validation")
        if isinstance(settings, dict) else None
    )
    validation = {}
    if isinstance(val, dict):
        for k in VALIDATION_KEYS:
            if val.get(k) is not None:
                validation[k] = _num(val[k], f"{w}: settings.validation.{k}")
    meta: dict[str, Any] = doc["meta"] if isinstance(doc.get("meta"), dict) else {}
    title = str(meta.get("title") or Path(name).stem)
    return SkybrushShow(
        source=name, title=title, names=tuple(names), home_enu_m=skybrush_to_show(home_sb),
        t_s=t, pos_enu_m=skybrush_to_show(pos_sb), static=static, lights=tuple(pieces),
        origin=_origin(ar.resolve(doc.get("environment"), "show.json", "environment"),
                       f"{w}: environment"),
        validation=validation, duration_s=float(duration), between=3, light_frame_s=1.0 / L.FPS,
        exact=lambda tt: skybrush_to_show(np.stack([tr.positions(tt) for tr in trajs], axis=1)),
    )


# ---------------------------------------------------------------- writing


@dataclass(frozen=True)
class SkycExport:
    """What :func:`write_skyc` wrote.

    Attributes
    ----------
    path
        The ``.skyc`` file.
    drones
        Number of drones.
    segments
        Bezier segments per drone.
    max_fit_error_m
        Largest distance between the Bezier segments and the show's
        planned positions at the checked points, m.
    light_checks, light_mismatches
        Instants at which the exported colours were read back and compared with the show's
        (every 0.25 s sample and every light boundary on the 20 ms grid), and the (instant,
        drone) pairs that differ (see :func:`showctl.skybrush.lights.encode_show`).
    """

    path: str
    drones: int
    segments: int
    max_fit_error_m: float
    light_checks: int = 0
    light_mismatches: int = 0


def structural_times(show: Show) -> np.ndarray:
    """Where the show's reference changes form: 0, the duration, every keyframe and hold end,
    every motion's start, end and ramp ends (s, rounded to 1 ms, within ``[0, duration]``)."""
    ref = show.reference
    d = float(show.duration_s)
    ts = [0.0, d]
    ts += ref.keyframe_times_s.tolist()
    ts += (ref.keyframe_times_s + ref.hold_s).tolist()
    for m in ref.motions:
        ts += [m.t_start_s, m.t_end_s, m.t_start_s + m.ramp_s, m.t_end_s - m.ramp_s]
    arr = np.asarray([x for x in ts if np.isfinite(x)])
    return merge_times(np.clip(arr, 0.0, d))


def flown_sampler(show: Show) -> Sampler:
    """``f(t) -> (positions, velocities)`` of the show's flown reference ``h(t) + (0, 0,
    altitude_m)`` in Skybrush's frame (``(T, N, 3)`` m and m/s)."""
    lift = np.array([0.0, 0.0, float(show.altitude_m)])

    def sample(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, hd, _ = show.reference.sample(np.asarray(t, dtype=float))
        return show_to_skybrush(h + lift), show_to_skybrush(hd)

    return sample


def drone_names(n: int) -> list[str]:
    """``drone_001``, ``drone_002``, ... (zero-padded to the count's width, at least 3)."""
    w = max(3, len(str(n)))
    return [f"drone_{i + 1:0{w}d}" for i in range(n)]


def _r(x: np.ndarray) -> list[float]:
    return [round(float(v), 6) + 0.0 for v in x]


def write_skyc(path: str | os.PathLike[str], show: Show, *, tol_m: float = 5e-4) -> SkycExport:
    """Write ``show``'s flown positions and colours as a Skybrush ``.skyc`` file, atomically.

    Positions: the planned reference ``h_i(t) + (0, 0, altitude_m)`` on ``[0, duration_s]``,
    fitted with cubic Bezier segments within ``tol_m`` (written to 1 um); home: the start
    positions; landAt: below the last position at the start height. Colours: the keyed colours as
    bytecode, blinks included (boundaries on 20 ms frames, read back and compared with the show's
    colours: :func:`showctl.skybrush.lights.encode_show`).
    """
    fit = fit_cubic(flown_sampler(show), structural_times(show), tol_m)
    n = show.n
    names = drone_names(n)
    pieces = L.pieces_from_lights(show.lights, n, float(show.duration_s))
    encoded = L.encode_show(pieces, show.lights, float(show.duration_s))
    home = show_to_skybrush(show.initial_enu_m)
    buf = io.BytesIO()
    drones = []
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for i, nm in enumerate(names):
            c = fit.ctrl_m[:, i]
            pts: list[list[Any]] = [[round(float(fit.knots_s[0]), 3), _r(c[0, 0]), []]]
            for m in range(len(c)):
                moves = np.any(np.abs(c[m] - c[m, :1]) > 1e-6)
                ctrl = [_r(c[m, 1]), _r(c[m, 2])] if moves else []
                pts.append([round(float(fit.knots_s[m + 1]), 3), _r(c[m, 3]), ctrl])
            traj = {"version": 1, "points": pts, "takeoffTime": 0.0}
            data = base64.b64encode(encoded.programs[i]).decode("ascii")
            z.writestr(f"drones/{nm}/trajectory.json", json.dumps(traj, separators=(",", ":")))
            z.writestr(f"drones/{nm}/lights.json", json.dumps({"version": 1, "data": data}))
            land = c[-1, 3].copy()
            land[2] = home[i, 2]
            drones.append({"type": "generic", "settings": {
                "name": nm, "home": _r(home[i]), "landAt": _r(land),
                "trajectory": {"$ref": f"./drones/{nm}/trajectory.json"},
                "lights": {"$ref": f"./drones/{nm}/lights.json"},
            }})
        s = show.safety
        doc: dict[str, Any] = {
            "version": 1,
            "environment": {"type": "outdoor"},
            "settings": {"validation": {
                "minDistance": s.min_distance_m, "maxAltitude": s.max_altitude_m,
                "maxVelocityXY": s.allowed_horizontal_speed_m_s,
                "maxVelocityZ": s.allowed_vertical_speed_m_s,
            }},
            "swarm": {"drones": drones},
            "meta": {"title": show.name},
            "media": {},
        }
        o = show.origin
        if o is not None:
            doc["environment"]["location"] = {
                "origin": [round(o.lat_deg * 1e7), round(o.lon_deg * 1e7), round(o.alt_m * 1e3)],
                "orientation": orientation_from_heading(o.heading_deg),
            }
        z.writestr("show.json", json.dumps(doc, indent=2))
    with atomic_output(path, "wb") as fh:
        fh.write(buf.getvalue())
    return SkycExport(os.fspath(path), n, len(fit.knots_s) - 1, fit.max_error_m,
                      encoded.checked, encoded.mismatches)
