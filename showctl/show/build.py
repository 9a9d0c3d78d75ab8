"""From the schema-checked model to the validated :class:`~showctl.show.model.Show`.

The cross checks pydantic cannot do (row counts against the drone count, keyframe order and gaps,
coordinates within bounds, edges, pinned drones, graph connectivity, light fades, the geofence) run
here, each recording its problem at its data path in an :class:`~showctl.show.errors.ErrorLog`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from showctl.frames import GeoOrigin
from showctl.show import schema as S
from showctl.show.assign import MAX_ASSIGN_DRONES, assign_slots
from showctl.show.authoring import (
    CONTENT_KINDS,
    build_lights,
    content_offsets,
    plan_keyframes,
    resolved_duration,
)
from showctl.show.errors import ErrorLog, drones_text, short
from showctl.show.graph import (
    build_edges,
    is_strongly_connected,
    unreached_from,
    unreaching_to,
)
from showctl.show.limits import limits_of
from showctl.show.model import (
    AnchoringSpec,
    AvoidanceSpec,
    ControllerSpec,
    DroneSpec,
    GeofenceSpec,
    GraphSpec,
    Keyframe,
    LimitsSpec,
    LinkLossSpec,
    SafetySpec,
    Show,
)
from showctl.show.read import Path
from showctl.show.reference import Reference, Sinusoid
from showctl.show.shapes import shape_offsets

MAX_COORD_M = 1.0e6
"""Largest |coordinate| accepted in the show frame, m (1000 km: beyond it a show is a typo)."""
MIN_INTERVAL_S = 1e-3
"""Shortest keyframe move, sinusoid period or ramp, s: the reference divides by these (a move of
1e-300 s would make hdot and hddot overflow to inf and nan)."""
MAX_DURATION_S = 3600.0
"""Longest show, s (an hour: longer than any battery lasts). It bounds duration x rate: every
time grid of a show (simulation steps, preflight samples, fly ticks) is its duration divided by a
step, so a typo such as ``duration_s: 1e9`` is refused here, not as an allocation of gigabytes."""
MAX_COMPLETE_DRONES = 2000
"""Largest swarm for ``graph: {kind: complete}`` (N^2 edges); larger swarms should use knn."""


def _rows(
    value: list[list[float]], n: int | None, path: Path, errs: ErrorLog, what: str
) -> np.ndarray | None:
    """Rows of 2 or 3 coordinates -> (len, 3) array with z = 0 for 2D rows; None on error."""
    ok = True
    if n is not None and len(value) != n:
        errs.add(path, f"expected {n} row{'s' if n != 1 else ''} ({what}), got {len(value)}")
        ok = False
    lengths = {len(row) for row in value}
    if not lengths <= {2, 3}:
        for i, row in enumerate(value):
            if len(row) not in (2, 3):
                errs.add(path + (i,), f"expected 2 or 3 coordinates [x, y(, z)], got {len(row)}")
        ok = False
    if not ok:
        return None
    if lengths == {3}:  # the common case, in one conversion
        arr = np.array(value, dtype=float).reshape(len(value), 3)
    else:
        arr = np.zeros((len(value), 3))
        for i, row in enumerate(value):
            arr[i, : len(row)] = row
    far = np.flatnonzero(np.any(np.abs(arr) > MAX_COORD_M, axis=1))
    if len(far):
        i = int(far[0])
        errs.add(path + (i,), _too_far(arr[i]))
        return None
    return arr


def _too_far(p: np.ndarray) -> str:
    big = float(np.max(np.abs(p)))
    return f"expected coordinates within {MAX_COORD_M:g} m of the show origin, got {big:g}"


def _point(value: list[float], path: Path, errs: ErrorLog) -> np.ndarray | None:
    if len(value) not in (2, 3):
        errs.add(path, f"expected 2 or 3 coordinates [x, y(, z)], got {len(value)}")
        return None
    p = np.zeros(3)
    p[: len(value)] = value
    if np.any(np.abs(p) > MAX_COORD_M):
        errs.add(path, _too_far(p))
        return None
    return p


def _increasing(
    times: list[float],
    base: Path,
    errs: ErrorLog,
    duration: float,
    what: str,
    min_gap_s: float = 0.0,
) -> bool:
    ok = True
    for i, t in enumerate(times):
        if i and t <= times[i - 1]:
            errs.add(
                base + (i, "t"),
                f"expected {what} times strictly increasing, got {t:g} after {times[i - 1]:g}",
            )
            ok = False
        elif i and t - times[i - 1] < min_gap_s * (1 - 1e-9):  # 1.001 - 1 is 0.000999...
            errs.add(
                base + (i, "t"),
                f"expected {what} times at least {min_gap_s:g} s apart, "
                f"got {t:g} after {times[i - 1]:g}",
            )
            ok = False
        if t > duration:
            errs.add(base + (i, "t"), f"expected a time <= duration_s ({duration:g}), got {t:g}")
            ok = False
    return ok


def _check_times(times: list[float], m: S.ShowFile, duration: float, errs: ErrorLog) -> None:
    """Keyframe times increasing, within the duration, and each hold shorter than its gap."""
    _increasing(times, ("formations",), errs, duration, "keyframe", MIN_INTERVAL_S)
    for i, k in enumerate(m.formations):
        gap = times[i + 1] - times[i] if i + 1 < len(times) else 0.0
        if gap >= MIN_INTERVAL_S * (1 - 1e-9) and k.hold_s > gap - MIN_INTERVAL_S * (1 - 1e-9):
            errs.add(
                ("formations", i, "hold_s"),
                f"expected hold_s < {gap:g} (time to the next keyframe) by at least "
                f"{MIN_INTERVAL_S:g} s, got {k.hold_s:g}",
            )


def build_show(m: S.ShowFile, data: dict[str, Any], fname: str, errs: ErrorLog) -> Show | None:
    """The :class:`Show` of a schema-checked model, or None when a cross check failed (in ``errs``).

    ``data`` is the mapping ``m`` was validated from (kept as ``Show.raw``); ``fname`` names it.
    """
    # ---- drones
    drones: list[DroneSpec] = []
    if isinstance(m.drones, int):
        n = m.drones
        drones = [DroneSpec(id=i + 1) for i in range(n)]
    else:
        n = len(m.drones)
        if n == 0:
            errs.add(("drones",), "expected at least one drone, got an empty list")
            return None
        seen: dict[tuple[int, int], int] = {}
        for i, d in enumerate(m.drones):
            p: Path = ("drones", i)
            if d.id != i + 1:
                errs.add(
                    p + ("id",),
                    f"expected id {i + 1} (drones are numbered 1..N in order), got {d.id}",
                )
            start = _point(d.start, p + ("start",), errs) if d.start is not None else None
            if d.sysid is not None:
                key = (d.network, d.sysid)
                if key in seen:
                    errs.add(
                        p + ("sysid",),
                        f"expected a unique sysid per network, {d.sysid} is also drone {seen[key]}",
                    )
                seen[key] = i + 1
            drones.append(DroneSpec(id=i + 1, sysid=d.sysid, network=d.network, start_enu_m=start))
    # ---- keyframes
    written = all(k.t != "auto" for k in m.formations) and m.duration_s != "auto"
    if written:  # checked here, in the order the messages have always come
        _check_times([float(k.t) for k in m.formations], m, float(m.duration_s), errs)
    offsets: list[np.ndarray] = []
    content_rgb: list[np.ndarray | None] = []
    for i, k in enumerate(m.formations):
        p = ("formations", i)
        if (k.offsets is None) == (k.shape is None):
            errs.add(p, "expected exactly one of 'offsets' or 'shape'")
            continue
        rgb = None
        if k.offsets is not None:
            arr = _rows(k.offsets, n, p + ("offsets",), errs, "one per drone")
        elif k.shape is not None and k.shape.kind in CONTENT_KINDS:
            center = _point(k.shape.center, p + ("shape", "center"), errs)
            got = None if center is None else content_offsets(
                k.shape, n, center, fname, m.safety.min_distance_m, p + ("shape",), errs)
            arr, rgb = (None, None) if got is None else got
        else:
            assert k.shape is not None
            arr = _shape(k.shape, n, p + ("shape",), errs)
        if arr is not None:
            offsets.append(arr)
            content_rgb.append(rgb)
    # ---- initial positions
    starts = [d.start_enu_m for d in drones]
    # whether a start was written (a malformed one is already an error of its own)
    given = [d.start is not None for d in m.drones] if isinstance(m.drones, list) else []
    initial: np.ndarray | None = None
    if m.initial is not None:
        if any(given):
            errs.add(
                ("initial",), "expected start positions in 'initial' or in drones[].start, not both"
            )
        initial = _rows(m.initial, n, ("initial",), errs, "one per drone")
    elif given and all(given):
        if all(s is not None for s in starts):
            initial = np.stack([s for s in starts if s is not None])
    elif any(given):
        missing = np.flatnonzero(~np.asarray(given))
        errs.add(
            ("drones",),
            f"expected a start for every drone or for none, missing for {drones_text(missing)}",
        )
    # ---- assignment and timing (t: auto, duration_s: auto), before what depends on the times
    complete = not errs.items and offsets and len(offsets) == len(m.formations)
    if complete:
        if initial is None:
            initial = offsets[0].copy()
            initial[:, 2] = 0.0
            # the derived start is the first formation on the ground: drone i under slot i
            offsets, content_rgb = _assigned(m, offsets, content_rgb, None, errs)
        else:
            offsets, content_rgb = _assigned(m, offsets, content_rgb, initial, errs)
    lim = m.limits
    limits = LimitsSpec(
        max_speed_m_s=lim.max_speed_m_s,
        max_accel_m_s2=lim.max_accel_m_s2,
        max_horizontal_speed_m_s=lim.max_horizontal_speed_m_s or lim.max_speed_m_s,
        max_vertical_speed_m_s=lim.max_vertical_speed_m_s or lim.max_speed_m_s,
        max_horizontal_accel_m_s2=lim.max_horizontal_accel_m_s2 or lim.max_accel_m_s2,
        max_vertical_accel_m_s2=lim.max_vertical_accel_m_s2 or lim.max_accel_m_s2,
    )
    s = m.safety
    safety = SafetySpec(
        min_distance_m=s.min_distance_m,
        max_altitude_m=s.max_altitude_m,
        allowed_horizontal_speed_m_s=s.allowed_horizontal_speed_m_s,
        allowed_vertical_speed_m_s=s.allowed_vertical_speed_m_s,
        allowed_accel_m_s2=s.allowed_accel_m_s2,
        min_nav_altitude_m=s.min_nav_altitude_m,
        geofence=None,
        geofence_action=s.geofence_action,
        battery_flight_time_s=s.battery_flight_time_s,
        min_battery_pct=s.min_battery_pct,
        slot_tolerance_m=s.slot_tolerance_m,
        formation_tolerance_m=s.formation_tolerance_m,
        vehicle_radius_m=s.vehicle_radius_m,
        landing=s.landing,
        link_loss=LinkLossSpec(
            action=s.link_loss.action,
            timeout_s=s.link_loss.timeout_s,
            rtl_base_m=s.link_loss.rtl_base_m,
            rtl_step_m=s.link_loss.rtl_step_m,
        ),
    )
    timing = None
    if complete and not errs.items:
        timing = plan_keyframes(m, offsets, limits_of(safety, limits), s.min_distance_m, errs)
    if timing is not None:
        times = timing.times_s
    else:  # the checks below still run on the times written (auto: not yet known)
        times = [float(k.t) if k.t != "auto" else 0.0 for k in m.formations]
    duration = resolved_duration(m, times)
    if duration > MAX_DURATION_S:
        errs.add(("duration_s",), f"expected a show of at most {MAX_DURATION_S:g} s, "
                 f"got {duration:g}")
        duration = MAX_DURATION_S  # the checks below still run, on a bounded time line
    if timing is not None and not written:
        _check_times(times, m, duration, errs)
    # ---- motions
    motions: list[Sinusoid] = []
    for i, mo in enumerate(m.motions):
        p = ("motions", i)
        amp = _amplitude(mo.amplitude_m, n, p + ("amplitude_m",), errs)
        if isinstance(mo.phase_deg, list):
            if len(mo.phase_deg) != n:
                errs.add(
                    p + ("phase_deg",),
                    f"expected {n} phases (one per drone), got {len(mo.phase_deg)}",
                )
                continue
            phase = np.deg2rad(np.asarray(mo.phase_deg, dtype=float))
        else:
            phase = np.full(n, np.deg2rad(mo.phase_deg))
        t_end = mo.t_end_s if mo.t_end_s is not None else duration
        if mo.t_end_s is None and t_end <= mo.t_start_s:
            errs.add(
                p + ("t_start_s",),
                f"expected t_start_s < duration_s ({duration:g}), got {mo.t_start_s:g}",
            )
            continue
        if t_end <= mo.t_start_s:
            errs.add(
                p + ("t_end_s",), f"expected t_end_s > t_start_s ({mo.t_start_s:g}), got {t_end:g}"
            )
            continue
        if mo.period_s < MIN_INTERVAL_S:
            errs.add(
                p + ("period_s",),
                f"expected period_s >= {MIN_INTERVAL_S:g}, got {mo.period_s:g}",
            )
            continue
        if 0 < mo.ramp_s < MIN_INTERVAL_S:
            errs.add(
                p + ("ramp_s",),
                f"expected ramp_s 0 (abrupt) or >= {MIN_INTERVAL_S:g}, got {mo.ramp_s:g}",
            )
            continue
        if 2 * mo.ramp_s > t_end - mo.t_start_s:
            errs.add(
                p + ("ramp_s",),
                f"expected ramp_s <= {(t_end - mo.t_start_s) / 2:g} (half the active time), "
                f"got {mo.ramp_s:g}",
            )
            continue
        if amp is not None:
            motions.append(Sinusoid(amp, mo.period_s, phase, mo.t_start_s, t_end, mo.ramp_s))
    # ---- graph
    g = m.graph
    explicit = None
    if g.kind == "explicit":
        if g.edges is None or (not g.edges and n > 1):
            errs.add(
                ("graph",), "expected 'edges: [[i, j], ...]' for kind explicit (i receives from j)"
            )
        else:
            explicit = _edges(g.edges, n, errs)
    elif g.edges is not None:
        errs.add(
            ("graph", "edges"),
            f"expected no edges for graph kind {g.kind} (edges are for kind explicit)",
        )
    if g.kind == "complete" and n > MAX_COMPLETE_DRONES:
        errs.add(
            ("graph", "kind"),
            f"expected at most {MAX_COMPLETE_DRONES} drones for a complete graph (N^2 edges), "
            f"got {n}: use kind knn",
        )
    ctrl = _controller(m, n, errs)
    geofence = _geofence(m, errs)
    if errs.items or timing is None or initial is None:
        if timing is not None or all(k.t != "auto" for k in m.formations):
            build_lights(m, n, duration, times, None, [None] * len(m.formations), errs)
        return None
    if g.kind == "explicit" and explicit is None:
        return None
    edges0 = build_edges(g.kind, n, k=g.k, points_m=offsets[0], explicit=explicit)
    assert ctrl is not None
    _connectivity(edges0, n, ctrl.anchoring, errs)
    ref = Reference(
        keyframe_times_s=np.asarray(timing.expanded_times_s, dtype=float),
        hold_s=np.asarray(timing.expanded_hold_s, dtype=float),
        offsets_enu_m=np.stack(timing.expanded_offsets),
        motions=tuple(motions),
    )
    lights = build_lights(m, n, duration, times, ref, content_rgb, errs)
    safety = dataclasses.replace(safety, geofence=geofence)
    origin = None
    if m.origin is not None:
        origin = GeoOrigin(m.origin.lat, m.origin.lon, m.origin.alt_m, m.origin.heading_deg)
    if errs.items:
        return None
    return Show(
        path=fname,
        name=m.name,
        n=n,
        drones=tuple(drones),
        initial_enu_m=initial,
        duration_s=duration,
        altitude_m=m.altitude_m,
        graph=GraphSpec(
            kind=g.kind,
            k=min(g.k, max(n - 1, 1)),
            edges=tuple((int(a), int(b)) for a, b in (g.edges or [])),
        ),
        edges0=edges0,
        controller=ctrl,
        limits=limits,
        safety=safety,
        origin=origin,
        keyframes=tuple(
            Keyframe(t_s=t, offsets_enu_m=o, hold_s=h)
            for t, o, h in zip(timing.expanded_times_s, timing.expanded_offsets,
                               timing.expanded_hold_s, strict=True)
        ),
        reference=ref,
        lights=lights,
        raw=data,
    )


def _assigned(
    m: S.ShowFile, offsets: list[np.ndarray], colours: list[np.ndarray | None],
    initial: np.ndarray | None, errs: ErrorLog,
) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """The keyframes' offsets with ``assign: auto`` applied: each such keyframe's slots reordered
    so that drone i flies to the slot :func:`~showctl.show.assign.assign_slots` gives it from
    where it was (the previous keyframe, or ``initial`` for the first; None: no move); the slots'
    content colours follow their slots."""
    out: list[np.ndarray] = []
    cols: list[np.ndarray | None] = []
    for i, (k, slots) in enumerate(zip(m.formations, offsets, strict=True)):
        prev = out[i - 1] if i else initial
        if k.assign != "auto" or prev is None:
            out.append(slots)
            cols.append(colours[i])
            continue
        if len(slots) > MAX_ASSIGN_DRONES:
            errs.add(
                ("formations", i, "assign"),
                f"expected at most {MAX_ASSIGN_DRONES} drones for assign: auto, got {len(slots)}",
            )
            out.append(slots)
            cols.append(colours[i])
            continue
        order = assign_slots(prev, slots).slot_of_drone
        out.append(slots[order])
        c = colours[i]
        cols.append(None if c is None else c[order])
    return out, cols


def _shape(sh: S.ShapeModel, n: int, p: Path, errs: ErrorLog) -> np.ndarray | None:
    center = _point(sh.center, p + ("center",), errs)
    need = {"circle": "radius_m", "sphere": "radius_m", "grid": "spacing_m", "line": "spacing_m"}[
        sh.kind
    ]
    if getattr(sh, need) is None:
        errs.add(p, f"expected '{need}' for shape {sh.kind}")
        return None
    if center is None:
        return None
    with np.errstate(over="ignore", invalid="ignore"):
        arr = shape_offsets(
            sh.kind,
            n,
            center_m=center,
            radius_m=sh.radius_m,
            spacing_m=sh.spacing_m,
            columns=sh.columns,
            phase_deg=sh.phase_deg,
            plane=sh.plane,
        )
    if not np.all(np.abs(arr) <= MAX_COORD_M):  # also catches inf/nan from overflow
        size = sh.radius_m if need == "radius_m" else sh.spacing_m
        errs.add(
            p + (need,),
            f"expected a shape within {MAX_COORD_M:g} m of the show origin, "
            f"{need} {size:g} puts drones beyond it",
        )
        return None
    return arr


def _amplitude(value: Any, n: int, p: Path, errs: ErrorLog) -> np.ndarray | None:
    if value and isinstance(value[0], list):
        return _rows(value, n, p, errs, "one per drone")
    pt = _point(value, p, errs)
    return None if pt is None else np.tile(pt, (n, 1))


def _edges(edges: list[list[int]], n: int, errs: ErrorLog) -> np.ndarray | None:
    out: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    ok = True
    for i, e in enumerate(edges):
        p: Path = ("graph", "edges", i)
        if len(e) != 2:
            errs.add(p, f"expected an edge [i, j] (i receives from j), got {len(e)} numbers")
            ok = False
            continue
        a, b = e
        for v in (a, b):
            if not 1 <= v <= n:
                errs.add(p, f"expected drone numbers 1..{n}, got {v}")
                ok = False
        if a == b:
            errs.add(p, f"expected two different drones, got a self-loop [{a}, {b}]")
            ok = False
        if (a, b) in seen:
            errs.add(p, f"expected each edge once, got [{a}, {b}] again")
            ok = False
        seen.add((a, b))
        out.append((a - 1, b - 1))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2) if ok else None


def _controller(m: S.ShowFile, n: int, errs: ErrorLog) -> ControllerSpec | None:
    c = m.controller
    p: Path = ("controller",)
    gains = c.gains
    if gains is None:
        gains = "auto" if (c.k1 is None and c.k2 is None) else "manual"
    if gains == "manual" and (c.k1 is None or c.k2 is None):
        missing = "k1" if c.k1 is None else "k2"
        errs.add(p, f"expected both k1 and k2 (or gains: auto), '{missing}' is missing")
    if gains == "auto" and (c.k1 is not None or c.k2 is not None):
        errs.add(p + ("gains",), "expected no k1/k2 with gains: auto (or gains: manual)")
    a = c.avoidance
    if a.rho_min >= a.d:
        errs.add(p + ("avoidance", "d"), f"expected d > rho_min ({a.rho_min:g}), got {a.d:g}")
    if a.keep_m is not None and a.keep_m < a.rho_min:
        errs.add(p + ("avoidance", "keep_m"),
                 f"expected keep_m >= rho_min ({a.rho_min:g}), got {a.keep_m:g}")
    an = c.anchoring
    pinned: Any = "all"
    if an.pinned != "all":
        bad = [v for v in an.pinned if not 1 <= v <= n]
        if bad:
            errs.add(p + ("anchoring", "pinned"), f"expected drone numbers 1..{n}, got {bad[0]}")
        elif not an.pinned:
            errs.add(p + ("anchoring", "pinned"), "expected at least one pinned drone (or 'all')")
        pinned = tuple(sorted(set(an.pinned)))
    return ControllerSpec(
        gains=gains,
        k1=c.k1,
        k2=c.k2,
        k3=c.k3,
        avoidance=AvoidanceSpec(a.enabled, a.b, a.rho_min, a.d, a.delta, method=a.method,
                                keep_m=a.keep_m, lag_s=a.lag_s, latency_s=a.latency_s,
                                margin_m=a.margin_m),
        anchoring=AnchoringSpec(an.enabled, an.k_p, pinned),
    )


def _connectivity(edges0: np.ndarray, n: int, an: AnchoringSpec, errs: ErrorLog) -> None:
    if an.enabled:
        pins = np.flatnonzero(an.pin_mask(n))
        lost = unreached_from(edges0, n, pins)
        if len(lost):
            verb = "receives" if len(lost) == 1 else "receive"
            errs.add(
                ("graph",),
                f"expected every drone to reach a pinned drone: {drones_text(lost)} "
                f"{verb} nothing from any pinned drone",
            )
        return
    if is_strongly_connected(edges0, n):
        return
    lost = unreached_from(edges0, n, np.array([0]))
    if len(lost):
        errs.add(
            ("graph",),
            f"expected a strongly connected graph: {drones_text(lost)} "
            "cannot be reached from drone 1",
        )
    else:
        lost = unreaching_to(edges0, n, 0)
        errs.add(
            ("graph",),
            f"expected a strongly connected graph: drone 1 cannot be reached "
            f"from {drones_text(lost)}",
        )


def _geofence(m: S.ShowFile, errs: ErrorLog) -> GeofenceSpec | None:
    gf = m.safety.geofence
    if gf is None:
        return None
    p: Path = ("safety", "geofence")
    if (gf.polygon is None) == (gf.polygon_latlon is None) and gf.ceiling_m is None:
        errs.add(p, "expected a polygon, a polygon_latlon or a ceiling_m")
        return None
    if gf.polygon is not None and gf.polygon_latlon is not None:
        errs.add(p, "expected one of polygon or polygon_latlon, not both")
        return None
    poly = None
    src = "polygon" if gf.polygon is not None else "polygon_latlon"
    pts = gf.polygon if gf.polygon is not None else gf.polygon_latlon
    if pts is not None:
        if len(pts) < 3:
            errs.add(p + (src,), f"expected at least 3 vertices, got {len(pts)}")
            return None
        bad = [i for i, r in enumerate(pts) if len(r) != 2]
        if bad:
            errs.add(p + (src, bad[0]), f"expected 2 numbers per vertex, got {len(pts[bad[0]])}")
            return None
        if src == "polygon":
            far = [i for i, r in enumerate(pts) if max(abs(v) for v in r) > MAX_COORD_M]
            if far:
                errs.add(p + (src, far[0]), _too_far(np.asarray(pts[far[0]], dtype=float)))
                return None
        arr = np.asarray(pts, dtype=float)
        if src == "polygon_latlon":
            off = np.flatnonzero((np.abs(arr[:, 0]) > 90) | (np.abs(arr[:, 1]) > 180))
            if len(off):
                i = int(off[0])
                errs.add(
                    p + (src, i),
                    f"expected [lat, lon] degrees within +-90, +-180, got {short(pts[i])}",
                )
                return None
            if m.origin is None:
                errs.add(p + (src,), "expected an 'origin' in the show to place a lat/lon geofence")
                return None
            o = GeoOrigin(m.origin.lat, m.origin.lon, m.origin.alt_m, m.origin.heading_deg)
            arr = o.geodetic_to_show(arr[:, 0], arr[:, 1], np.full(len(arr), m.origin.alt_m))[:, :2]
        poly = arr
    return GeofenceSpec(polygon_enu_m=poly, ceiling_m=gf.ceiling_m, margin_m=gf.margin_m)
