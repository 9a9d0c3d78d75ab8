"""Plan checks: what the show asks of the controller and the vehicles, before any flight.

* ``graph``: information reaches every drone (strongly connected, or with anchoring every drone
  reaches a pinned one), rechecked cheaply with :mod:`showctl.show.graph`.
* ``gains``: the gains (from the file, or designed for ``gains: auto``) make every consensus mode
  Hurwitz, also sampled at the loop period, with margin: the slowest mode decays at least at
  ``MIN_DECAY_RATE_S`` (:func:`showctl.control.adapter.gain_report_for_show`).
* ``avoidance``: ``0 < rho_min < d``, ``rho_min >= 2 x safety.vehicle_radius_m`` (two airframes
  touch at twice their radius). That the reference keeps pairs outside ``d`` and that ``d -
  rho_min`` leaves room to brake from the closing speeds are measured on the reference
  (:mod:`showctl.preflight.static`: ``avoidance_room``, ``closing_speed``).
* ``takeoff``: every drone climbs vertically from its start slot; slots closer than
  ``min_distance_m`` side by side would climb too close; a drone whose first show position is
  away from its slot (more than ``slot_tolerance_m``) has to move sideways at its takeoff height
  ``altitude_m + h_z(0)``, which must then be at least ``min_nav_altitude_m``.
* ``landing``: with ``safety.landing: land`` every drone descends vertically at the end, all at
  once, from its last show position ``h_i(duration_s)``: last positions closer than
  ``min_distance_m`` side by side would descend too close (a show must end spread out).
* ``battery``: climb + show + descent (at the vertical speed limit) within
  ``battery_flight_time_s``.
* ``continuity``: an un-ramped sinusoid (``ramp_s: 0``) makes the reference jump in position or
  velocity where it starts or ends; no vehicle can follow a jump.
"""

from __future__ import annotations

import numpy as np

from showctl.geometry import close_pairs, pair_distances
from showctl.preflight.report import Finding, PreflightReport
from showctl.preflight.static import TOL
from showctl.show.graph import is_strongly_connected, unreached_from
from showctl.show.limits import effective_limits
from showctl.show.model import Show

MIN_DECAY_RATE_S = 0.05
"""The slowest consensus mode must decay at least this fast, 1/s (2 % settling within 78 s)."""
LOOP_DT_S = 0.05
"""Loop period the sampled-mode gain check assumes, s (fly's default rate is 20 Hz)."""


def _names(idx: np.ndarray) -> str:
    shown = ", ".join(str(int(i) + 1) for i in idx[:10])
    return shown + (f" and {len(idx) - 10} more" if len(idx) > 10 else "")


def graph_check(show: Show) -> list[Finding]:
    """Findings of the ``graph`` check."""
    n = show.n
    an = show.controller.anchoring
    e = np.asarray(show.edges0, dtype=np.int64).reshape(-1, 2)
    if an.enabled:
        lost = unreached_from(e, n, np.flatnonzero(an.pin_mask(n)))
        if len(lost):
            return [
                Finding(
                    "graph", tuple(int(i) + 1 for i in lost), None, float(len(lost)), 0.0,
                    f"drones {_names(lost)} receive nothing from any pinned drone",
                    "drones",
                )
            ]
        return []
    if is_strongly_connected(e, n):
        return []
    lost = unreached_from(e, n, np.array([0]))
    return [
        Finding(
            "graph", tuple(int(i) + 1 for i in lost), None, float(len(lost)), 0.0,
            "the graph is not strongly connected"
            + (f": drones {_names(lost)} cannot be reached from drone 1" if len(lost) else ""),
            "drones",
        )
    ]


def gains_check(show: Show) -> tuple[list[Finding], dict[str, object]]:
    """Findings of the ``gains`` check and its figures."""
    from showctl.control.adapter import gain_report_for_show

    try:
        rep = gain_report_for_show(show, dt_s=LOOP_DT_S)
    except ValueError as exc:  # a spectrum that cannot be computed
        return [Finding("gains", (), None, None, None, f"gains cannot be verified: {exc}")], {}
    figs: dict[str, object] = {
        "alpha": rep.alpha,
        "k1": rep.k1,
        "k2": rep.k2,
        "k3": rep.k3,
        "gains_source": rep.source,
        "slowest_decay_rate_s": rep.slowest_decay_rate_s,
        "settling_time_s": rep.settling_time_s,
    }
    if not rep.stable:
        why = "; ".join(rep.notes) if rep.notes else "a mode is not Hurwitz"
        return [
            Finding(
                "gains", (), None, rep.slowest_decay_rate_s, 0.0,
                f"gains k1 = {rep.k1:g}, k2 = {rep.k2:g} ({rep.source}) do not stabilise the "
                f"graph (alpha = {rep.alpha:.4g}): {why}",
                "1/s",
            )
        ], figs
    if rep.slowest_decay_rate_s < MIN_DECAY_RATE_S:
        return [
            Finding(
                "gains", (), None, rep.slowest_decay_rate_s, MIN_DECAY_RATE_S,
                f"the slowest consensus mode decays at {rep.slowest_decay_rate_s:.3g} 1/s "
                f"(settling in {rep.settling_time_s:.3g} s), below the margin "
                f"{MIN_DECAY_RATE_S:g} 1/s",
                "1/s",
            )
        ], figs
    return [], figs


def avoidance_check(show: Show) -> list[Finding]:
    """Findings of the ``avoidance`` parameter check (consistency of rho_min, d, sizes)."""
    av = show.controller.avoidance
    s = show.safety
    out: list[Finding] = []
    if not av.enabled:
        return out
    if not 0.0 < av.rho_min < av.d:
        out.append(
            Finding("avoidance", (), None, av.rho_min, av.d,
                    f"expected 0 < rho_min < d, got rho_min = {av.rho_min:g} m, d = {av.d:g} m",
                    "m")
        )
    size = 2.0 * s.vehicle_radius_m
    if av.rho_min < size - TOL:
        out.append(
            Finding("avoidance", (), None, av.rho_min, size,
                    f"rho_min = {av.rho_min:g} m is below two vehicle radii ({size:g} m): "
                    "airframes would touch before the repulsion bounds the distance",
                    "m")
        )
    return out


def takeoff_check(show: Show) -> list[Finding]:
    """Findings of the ``takeoff`` check (start slots and the first sideways move)."""
    s = show.safety
    out: list[Finding] = []
    start = np.asarray(show.initial_enu_m, dtype=float)
    if show.n > 1:
        pr = close_pairs(start[:, :2], s.min_distance_m - TOL)[:20]
        for (i, j), d in zip(pr.tolist(), pair_distances(start[:, :2], pr).tolist(), strict=True):
            out.append(
                Finding(
                    "takeoff", (int(i) + 1, int(j) + 1), 0.0, d, s.min_distance_m,
                    f"start slots of drones {i + 1} and {j + 1} are {d:.3g} m apart side by side "
                    f"(minimum {s.min_distance_m:g} m, safety.min_distance_m): their vertical "
                    "climbs come too close: space the start slots (the first formation) out",
                    "m",
                )
            )
    h0 = show.reference.h(0.0)
    z_to = float(show.altitude_m) + h0[:, 2]
    away = np.hypot(*(h0[:, :2] - start[:, :2]).T) > s.slot_tolerance_m
    low = away & (z_to < s.min_nav_altitude_m)
    if low.any():
        idx = np.flatnonzero(low)
        k = int(idx[np.argmin(z_to[idx])])
        out.append(
            Finding(
                "takeoff", tuple(int(i) + 1 for i in idx), 0.0, float(z_to[k]),
                s.min_nav_altitude_m,
                f"drones {_names(idx)} start away from their first show position and would move "
                f"sideways at {z_to[k]:.3g} m, below the minimum navigation altitude "
                f"{s.min_nav_altitude_m:g} m (safety.min_nav_altitude_m): raise altitude_m, or "
                "start them below their first show position",
                "m",
            )
        )
    return out


def flight_time_s(show: Show) -> float:
    """Estimated flight time, s: climb to the first position, the show, descent from the last,
    both at the vertical speed limit."""
    v = effective_limits(show).climb_speed_m_s
    z0 = float(show.altitude_m) + show.reference.h(0.0)[:, 2] - show.initial_enu_m[:, 2]
    z1 = float(show.altitude_m) + show.reference.h(float(show.duration_s))[:, 2]
    return float(show.duration_s) + float(np.max(np.abs(z0))) / v + float(np.max(z1)) / v


def battery_check(show: Show) -> list[Finding]:
    """Findings of the ``battery`` check."""
    ft = flight_time_s(show)
    budget = show.safety.battery_flight_time_s
    if ft > budget + TOL:
        return [
            Finding(
                "battery", (), None, ft, budget,
                f"the flight takes about {ft:.4g} s (climb, {show.duration_s:g} s show, "
                f"descent), more than the battery's {budget:g} s "
                "(safety.battery_flight_time_s): shorten the show",
                "s",
            )
        ]
    return []


def continuity_check(show: Show) -> list[Finding]:
    """Findings of the ``continuity`` check (jumps of un-ramped sinusoids)."""
    out: list[Finding] = []
    dur = float(show.duration_s)
    for m in show.reference.motions:
        if m.ramp_s > 0.0:
            continue
        for t in (m.t_start_s, m.t_end_s):
            if not (np.isfinite(t) and 0.0 <= t < dur):  # an end at the show's end is not flown
                continue
            f, df, _ = m.sample(np.array([t]))
            jp = np.linalg.norm(f[0], axis=-1)
            jv = np.linalg.norm(df[0], axis=-1)
            bad = np.flatnonzero((jp > TOL) | (jv > TOL))
            if not len(bad):
                continue
            k = int(bad[np.argmax(jp[bad] + jv[bad])])
            what = (
                f"its position jumps by {jp[k]:.3g} m" if jp[k] > TOL
                else f"its velocity jumps by {jv[k]:.3g} m/s"
            )
            out.append(
                Finding(
                    "continuity", tuple(int(i) + 1 for i in bad), float(t),
                    float(jp[k] if jp[k] > TOL else jv[k]), 0.0,
                    f"a sinusoid without ramp {'starts' if t == m.t_start_s else 'ends'} at "
                    f"t = {t:g} s: {what} (drone {k + 1}); give it ramp_s > 0",
                    "m" if jp[k] > TOL else "m/s",
                )
            )
    return out


def landing_check(show: Show) -> list[Finding]:
    """Findings of the ``landing`` check (last positions side by side, for vertical landing)."""
    s = show.safety
    if s.landing != "land" or show.n < 2:
        return []
    t_end = float(show.duration_s)
    end = show.reference.h(t_end)
    pr = close_pairs(end[:, :2], s.min_distance_m - TOL)[:20]
    out: list[Finding] = []
    for (i, j), d in zip(pr.tolist(), pair_distances(end[:, :2], pr).tolist(), strict=True):
        out.append(
            Finding(
                "landing", (int(i) + 1, int(j) + 1), t_end, d, s.min_distance_m,
                f"drones {i + 1} and {j + 1} end the show {d:.3g} m apart side by side "
                f"(minimum {s.min_distance_m:g} m, safety.min_distance_m): their vertical "
                "landings come too close: end on a formation spaced like the ground slots",
                "m",
            )
        )
    return out


def plan_checks(show: Show) -> PreflightReport:
    """Run the plan checks: graph, gains, avoidance, takeoff, landing, battery, continuity."""
    rep = PreflightReport(show=show.path)
    rep.checks += ["graph", "gains", "avoidance", "takeoff", "landing", "battery", "continuity"]
    rep.findings += graph_check(show)
    gf, figs = gains_check(show)
    rep.findings += gf
    rep.figures.update(figs)
    rep.findings += avoidance_check(show)
    rep.findings += takeoff_check(show)
    rep.findings += landing_check(show)
    rep.findings += battery_check(show)
    rep.findings += continuity_check(show)
    rep.figures["flight_time_s"] = flight_time_s(show)
    return rep
