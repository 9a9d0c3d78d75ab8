"""Flight metrics: the seed paper's (formation error, minimum distance, time to formation, control
effort, tracking error, peak avoidance, coherence) and our safety ones, from any trajectory.

Units SI, show frame ENU. A trajectory is a sequence of frames ``(t_s, pos (N, 3))`` plus the
formation reference ``h (N, 3)`` at each frame and, when known, the commanded acceleration and
the avoidance term. :class:`FlightMonitor` consumes frames one at a time (the simulator feeds it
every step; :func:`compute_metrics` feeds it a stored trajectory), so memory does not grow with
the flight's length.

Definitions (``e_i = q_i - h_i``, ``ebar`` its mean over drones)
-----------------------------------------------------------------
formation error
    ``max_ij |e_i - e_j|`` (the seed paper's), exact: the diameter of the point set ``{e_i}``,
    via its convex hull for large N.
minimum inter-drone distance
    Over the whole flight and *within* every step: between consecutive frames each drone is
    taken to move along the chord, and the closest approach of every pair that can matter is
    computed in closed form. The true path under constant acceleration leaves the chord by at
    most ``|a| dt^2 / 8``, so the pairwise distance can be lower by at most
    ``|a_i - a_j| dt^2 / 8``: reported as ``min_distance_chord_error_bound_m``. Candidate pairs
    come from a Verlet list of radius ``max(best, rho_min) + skin`` rebuilt whenever a drone has
    moved ``skin / 2``: a pair outside it cannot come closer than the best so far, so no close
    pass is missed.
time to formation
    The first frame time after which the formation error stays below ``formation_tolerance_m``
    to the end (``None`` if it never settles). Decided at every frame: with ``r = max_i |e_i -
    ebar|``, ``r <= error <= 2 r``, so only frames where ``r <= tol < 2 r`` need the exact
    diameter (and, for large N, not even those when 48 projections bound it well enough, see
    :func:`diameter_bounds`); the stored error series itself may be decimated
    (``formation_every``).
mean control effort
    The time average (over frames, trapezoid-free: frames are uniform) of the mean ``|u_i|``
    of the commanded (saturated) acceleration, m/s^2.
tracking error
    Deviation of a drone from its slot: anchored, the slot is ``h_i(t)`` (``|e_i|``);
    consensus only, the slot is the formation translated to where consensus put it,
    ``h_i(t) + ebar`` (``|e_i - ebar|``). ``max_tracking_error_m`` is its maximum over drones and
    over the frames from the time to formation on (over the whole flight if it never settles).
formation coherence index
    Per frame ``c(t) = max(0, 1 - E(t) / S(t))`` with ``E`` the RMS over drones of
    ``|e_i - ebar|`` (how far relative positions are from the formation's) and ``S`` the RMS of
    ``|h_i - hbar|`` (the formation's radius of gyration, floored at 1 m): 1 is a perfect shape,
    0 an error as large as the shape. The index is the time average of ``c`` over the flight,
    from t = 0 (so it includes the initial assembly).
collisions
    Distinct pairs whose (within-step) distance fell below ``rho_min``; ``collision_pairs``
    lists them 1-based with the first time and the smallest distance.

Results are typed: :class:`FlightMetrics` (and :class:`SimMetrics` for a simulation), frozen
dataclasses whose field names are the metrics contract's keys (units in the names; the paper's
``mean_control_effort`` is in m/s^2). They also read as a mapping of those keys
(``m["min_inter_drone_distance_m"]``, ``dict(m)``) for callers that still treat them as dicts.
:func:`step_separation` is the sampled separation of one frame (closest pair, pairs within a
zone with their distances and closing speeds) for preflight's closed-loop checks. Every pair
computation goes through :mod:`showctl.geometry`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.spatial import ConvexHull

from showctl.geometry import (
    PairDistance,
    chord_closest_approach,
    close_pairs,
    closing_speed,
    min_pair_distance,
    pair_distances,
    pair_incidence,
)

_DENSE_DIAMETER_MAX = 256
_ALL_PAIRS_MAX = 48
_ONES3 = np.ones(3)


def max_pairwise_distance(points: np.ndarray) -> float:
    """Diameter ``max_ij |x_i - x_j|`` of ``(N, D)`` points, exact, without an N x N array.

    Small sets are compared densely; larger ones only among their convex hull's vertices (the
    diameter is attained there), computed in the points' affine hull so that planar and
    collinear sets work.
    """
    x = np.asarray(points, dtype=float)
    n = x.shape[0]
    if n < 2:
        return 0.0
    if n <= _DENSE_DIAMETER_MAX:
        return _dense_diameter(x)
    c = x - x.mean(axis=0)
    _, s, vt = np.linalg.svd(c, full_matrices=False)
    rank = int(np.count_nonzero(s > 1e-9 * max(float(s[0]), 1e-300)))
    if rank == 0:
        return 0.0
    y = c @ vt[:rank].T
    if rank == 1:
        return float(y.max() - y.min())
    try:
        verts = ConvexHull(y).vertices
    except Exception:  # qhull precision trouble: fall back to all points (still exact)
        verts = np.arange(n)
    return _dense_diameter(y[verts])


_DIRS: tuple[np.ndarray, float] | None = None


def _directions() -> tuple[np.ndarray, float]:
    """48 directions on a hemisphere and ``1 / cos`` of their exact covering radius.

    With the antipodes they cover the sphere: every unit vector is within the covering angle of
    one of them (the largest angle from a spherical Voronoi vertex to its generators, exact).
    """
    global _DIRS
    if _DIRS is None:
        from scipy.spatial import SphericalVoronoi

        m = 48
        z = (np.arange(m) + 0.5) / m
        phi = math.pi * (3.0 - math.sqrt(5.0)) * np.arange(m)
        r = np.sqrt(1.0 - z * z)
        u = np.c_[r * np.cos(phi), r * np.sin(phi), z]
        pts = np.vstack([u, -u])
        v = SphericalVoronoi(pts).vertices
        ang = float(np.arccos(np.clip((v @ pts.T).max(axis=1), -1.0, 1.0)).max())
        _DIRS = (np.ascontiguousarray(u.T), 1.0 / math.cos(ang) * (1.0 + 1e-9))
    return _DIRS


def diameter_bounds(points: np.ndarray) -> tuple[float, float]:
    """Cheap ``(lo, hi)`` with ``lo <= max_ij |x_i - x_j| <= hi`` for ``(N, 3)`` points.

    ``lo`` is the largest extent along 48 fixed directions; the diameter's own direction is
    within the covering angle theta of one of them, so ``diameter <= lo / cos(theta)`` (about
    1.048 lo).
    """
    u, factor = _directions()
    proj = points @ u
    lo = float((proj.max(axis=0) - proj.min(axis=0)).max())
    return lo, lo * factor


def _dense_diameter(x: np.ndarray, chunk: int = 512) -> float:
    best = 0.0
    for s in range(0, x.shape[0], chunk):
        d = x[s : s + chunk, None, :] - x[None, :, :]
        best = max(best, float(np.einsum("ijk,ijk->ij", d, d).max()))
    return math.sqrt(best)


@dataclass
class FlightMonitor:
    """Streaming metrics of one flight; feed it every frame with :meth:`update`.

    Parameters
    ----------
    n
        Number of drones.
    rho_min_m
        Collision distance, m.
    formation_tolerance_m
        Tolerance for the time to formation, m.
    anchored
        Whether the flight is anchored to the absolute reference (tracking error definition).
    formation_every
        Compute the (hull-based) formation error every this many frames (always on the last).
    skin_m
        Verlet-list skin for the minimum distance, m.
    """

    n: int
    rho_min_m: float
    formation_tolerance_m: float = 0.5
    anchored: bool = False
    formation_every: int = 1
    skin_m: float = 1.0
    t_s: list[float] = field(default_factory=list)
    step_min_distance_m: list[float] = field(default_factory=list)
    formation_t_s: list[float] = field(default_factory=list)
    formation_error_m: list[float] = field(default_factory=list)
    tracking_error_m: list[float] = field(default_factory=list)
    coherence: list[float] = field(default_factory=list)
    mean_u_m_s2: list[float] = field(default_factory=list)
    max_u_m_s2: list[float] = field(default_factory=list)
    peak_avoid_m_s2: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._prev: np.ndarray | None = None
        self._best = math.inf
        self._pairs: np.ndarray = np.zeros((0, 2), dtype=np.int64)
        self._diff: sp.csr_matrix | None = None
        self._r_prev: np.ndarray | None = None  # diff @ previous positions (same list)
        self._list_pos: np.ndarray | None = None
        self._last_above_t: float | None = None
        self._last_frame_above = True
        self._radius = math.inf
        self._collisions: dict[tuple[int, int], list[float]] = {}
        self._max_rel_accel = 0.0
        self._dt_max = 0.0
        self._last_e: np.ndarray | None = None
        self._last_h: np.ndarray | None = None
        self._frames = 0

    # -- minimum distance ------------------------------------------------------------------
    def _rebuild(self, pos: np.ndarray, hint: float) -> None:
        if self.n <= _ALL_PAIRS_MAX:  # few drones: every pair, every step, never rebuilt
            if self._list_pos is None:
                iu = np.triu_indices(self.n, k=1)
                self._set_pairs(np.stack(iu, axis=1).astype(np.int64))
                self._radius = math.inf
                self._list_pos = pos.copy()
            return
        if not math.isfinite(self._best):
            closest = min_pair_distance(pos)
            self._best = math.inf if closest is None else closest.distance_m
        base = max(self._best, self.rho_min_m, hint if math.isfinite(hint) else 0.0)
        step = 0.0
        if self._prev is not None:
            mv = pos - self._prev
            step = math.sqrt(float((np.square(mv) @ _ONES3).max()))
        # exact for this step's chords (2 step) and while drones stay within skin / 2
        self._radius = base + self.skin_m
        self._set_pairs(close_pairs(pos, self._radius + 2.0 * step))
        self._list_pos = pos.copy()

    def _set_pairs(self, pairs: np.ndarray) -> None:
        self._pairs = pairs
        self._diff = pair_incidence(pairs, self.n)
        self._r_prev = None

    def _pair_distances(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(i, j, distance within the step)`` of the listed pairs that can matter.

        A pair's chord minimum is at least ``d1 - D`` (``d1`` its distance now, ``D`` twice the
        largest displacement of any drone this step). Only pairs with ``d1 < T + D``, ``T =
        max(min d1, rho_min)``, can be the step's minimum or a collision, so the closest approach
        is computed for those alone.
        """
        assert self._diff is not None
        r1 = np.asarray(self._diff @ pos)  # q_i - q_j for every listed pair
        r0 = self._r_prev
        if r0 is None and self._prev is not None:
            r0 = np.asarray(self._diff @ self._prev)
        self._r_prev = r1
        d1sq = np.square(r1) @ _ONES3
        if d1sq.size == 0:
            return self._pairs[:0, 0], self._pairs[:0, 1], d1sq
        if r0 is None or self._prev is None:
            return self._pairs[:, 0], self._pairs[:, 1], np.sqrt(d1sq)
        mv = pos - self._prev
        big_d = 2.0 * math.sqrt(float((np.square(mv) @ _ONES3).max()))
        thr = max(math.sqrt(float(d1sq.min())), self.rho_min_m) + big_d
        sel = np.flatnonzero(d1sq <= thr * thr)  # <=: the minimum pair itself when nobody moves
        dist = chord_closest_approach(np.take(r0, sel, axis=0), np.take(r1, sel, axis=0))
        return np.take(self._pairs[:, 0], sel), np.take(self._pairs[:, 1], sel), dist

    def _distances(self, t_s: float, pos: np.ndarray) -> float:
        """Smallest pair distance within the step ending at this frame (exact)."""
        if self.n < 2:
            return math.inf
        last = self.step_min_distance_m[-1] if self.step_min_distance_m else math.inf
        if self._list_pos is None:
            self._rebuild(pos, last)
        elif self.n > _ALL_PAIRS_MAX:
            mv = pos - self._list_pos
            if float((np.square(mv) @ _ONES3).max()) > (0.5 * self.skin_m) ** 2:
                self._rebuild(pos, last)
        i, j, dist = self._pair_distances(pos)
        step_min = float(dist.min()) if dist.size else math.inf
        if step_min > self._radius - self.skin_m:
            # Pairs outside the list are only known to be farther than radius - skin: widen it
            # so that the per-step minimum (the plotted curve) is exact, not just the global one.
            self._rebuild(pos, 2.0 * step_min)  # geometric: O(log) rebuilds while spreading
            self._r_prev = None
            i, j, dist = self._pair_distances(pos)
            step_min = float(dist.min()) if dist.size else math.inf
        self._best = min(self._best, step_min)
        hit = np.nonzero(dist < self.rho_min_m)[0]
        for idx in hit.tolist():
            key = (int(i[idx]), int(j[idx]))
            rec = self._collisions.get(key)
            if rec is None:
                self._collisions[key] = [t_s, float(dist[idx])]
            else:
                rec[1] = min(rec[1], float(dist[idx]))
        return step_min

    # -- per frame ---------------------------------------------------------------------------
    def update(
        self,
        t_s: float,
        pos_enu_m: np.ndarray,
        h_enu_m: np.ndarray,
        accel_enu_m_s2: np.ndarray | None = None,
        avoid_accel_m_s2: np.ndarray | None = None,
    ) -> None:
        """Add one frame.

        Parameters
        ----------
        t_s
            Frame time, s.
        pos_enu_m
            ``(N, 3)`` positions, m.
        h_enu_m
            ``(N, 3)`` reference offsets at ``t_s``, m.
        accel_enu_m_s2
            ``(N, 3)`` commanded acceleration applied from this frame on (for effort), or None.
        avoid_accel_m_s2
            ``(N, 3)`` avoidance term of the law at this frame, or None.
        """
        pos = np.asarray(pos_enu_m, dtype=float)
        if self._prev is not None and self.t_s:
            self._dt_max = max(self._dt_max, t_s - self.t_s[-1])
        self.t_s.append(float(t_s))
        self.step_min_distance_m.append(self._distances(t_s, pos))
        e = pos - h_enu_m
        ebar = e.mean(axis=0)
        dev = e - ebar
        dev2 = np.square(dev) @ _ONES3
        rmax = math.sqrt(float(dev2.max()))
        if self.anchored:
            self.tracking_error_m.append(math.sqrt(float((np.square(e) @ _ONES3).max())))
        else:
            self.tracking_error_m.append(rmax)
        hc = h_enu_m - h_enu_m.mean(axis=0)
        s = max(math.sqrt(float(np.square(hc).sum()) / self.n), 1.0)
        self.coherence.append(max(0.0, 1.0 - math.sqrt(float(dev2.mean())) / s))
        # The formation error D = max_ij |e_i - e_j| satisfies rmax <= D <= 2 rmax: the
        # tolerance test is decided by these bounds except near the crossing, where the exact
        # diameter is computed; so the time to formation is exact to the frame.
        exact: float | None = None
        if self._frames % max(1, self.formation_every) == 0:
            exact = max_pairwise_distance(e)
            self.formation_t_s.append(float(t_s))
            self.formation_error_m.append(exact)
        tol = self.formation_tolerance_m
        if exact is not None:
            above = exact > tol
        elif rmax > tol:
            above = True
        elif 2.0 * rmax <= tol:
            above = False
        else:
            lo, hi = diameter_bounds(e) if self.n > _DENSE_DIAMETER_MAX else (0.0, math.inf)
            if lo > tol:
                above = True
            elif hi <= tol:
                above = False
            else:
                above = max_pairwise_distance(e) > tol
        if above:
            self._last_above_t = float(t_s)
        self._last_frame_above = above
        if accel_enu_m_s2 is not None:
            un = np.sqrt(np.square(accel_enu_m_s2) @ _ONES3)
            self.mean_u_m_s2.append(float(un.mean()))
            self.max_u_m_s2.append(float(un.max()))
            self._max_rel_accel = max(self._max_rel_accel, 2.0 * float(un.max()))
        if avoid_accel_m_s2 is not None:
            an = np.sqrt(np.square(avoid_accel_m_s2) @ _ONES3)
            self.peak_avoid_m_s2.append(float(an.max()))
        self._prev = pos.copy()
        self._last_e = e
        self._frames += 1

    def result(self) -> FlightMetrics:
        """The metrics (the contract's keys, SI units; None where undefined)."""
        if self._last_e is not None and (
            not self.formation_t_s or self.formation_t_s[-1] != self.t_s[-1]
        ):
            self.formation_t_s.append(self.t_s[-1])
            self.formation_error_m.append(max_pairwise_distance(self._last_e))
        fe = np.asarray(self.formation_error_m)
        tt = np.asarray(self.t_s)
        t_form: float | None
        if tt.size == 0 or self._last_frame_above:
            t_form = None
        elif self._last_above_t is None:
            t_form = float(tt[0])
        else:
            t_form = float(tt[np.searchsorted(tt, self._last_above_t, side="right")])
        track = np.asarray(self.tracking_error_m)
        max_track: float | None
        if t_form is not None and track.size:
            max_track = float(track[tt >= t_form].max())
        else:
            max_track = float(track.max()) if track.size else None
        min_d = min(self.step_min_distance_m) if self.step_min_distance_m else math.inf
        bound = self._max_rel_accel * self._dt_max**2 / 8.0
        pairs = sorted(self._collisions.items(), key=lambda kv: kv[1][0])
        return FlightMetrics(
            final_formation_error_m=float(fe[-1]) if fe.size else None,
            min_inter_drone_distance_m=_finite(min_d),
            min_distance_chord_error_bound_m=bound,
            time_to_formation_s=t_form,
            formation_tolerance_m=self.formation_tolerance_m,
            mean_control_effort=float(np.mean(self.mean_u_m_s2)) if self.mean_u_m_s2 else None,
            max_control_accel_m_s2=max(self.max_u_m_s2) if self.max_u_m_s2 else None,
            max_tracking_error_m=max_track,
            peak_avoidance_accel_m_s2=(
                max(self.peak_avoid_m_s2) if self.peak_avoid_m_s2 else 0.0
            ),
            formation_coherence=float(np.mean(self.coherence)) if self.coherence else None,
            collisions=len(pairs),
            collision_pairs=tuple(
                CollisionPair(i=a + 1, j=b + 1, t_s=v[0], min_distance_m=v[1])
                for (a, b), v in pairs
            ),
            rho_min_m=self.rho_min_m,
            anchored=self.anchored,
            drones=self.n,
            steps=max(self._frames - 1, 0),
        )


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class CollisionPair:
    """A pair that came closer than ``rho_min``: 1-based drones ``i < j``, the first time (s)
    and the smallest (within-step) distance (m)."""

    i: int
    j: int
    t_s: float
    min_distance_m: float


@dataclass(frozen=True, eq=True)
class FlightMetrics(Mapping[str, Any]):
    """The metrics of one flight (definitions in the module docstring; SI units).

    Field names are the metrics contract's keys; ``mean_control_effort`` is in m/s^2,
    ``collision_pairs`` is ordered by first time, ``steps`` is the number of steps (frames - 1).
    As a mapping it reads those keys, with ``collision_pairs`` as a list of dicts (the JSON form).
    """

    final_formation_error_m: float | None
    min_inter_drone_distance_m: float | None
    min_distance_chord_error_bound_m: float
    time_to_formation_s: float | None
    formation_tolerance_m: float
    mean_control_effort: float | None
    max_control_accel_m_s2: float | None
    max_tracking_error_m: float | None
    peak_avoidance_accel_m_s2: float
    formation_coherence: float | None
    collisions: int
    collision_pairs: tuple[CollisionPair, ...]
    rho_min_m: float
    anchored: bool
    drones: int
    steps: int

    def __getitem__(self, key: str) -> Any:
        if key not in self._keys():
            raise KeyError(key)
        value = getattr(self, key)
        if key == "collision_pairs":
            return [asdict(c) for c in value]
        return value

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())

    def _keys(self) -> tuple[str, ...]:
        return tuple(f.name for f in fields(self))

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a plain dict (the JSON document's keys, in field order)."""
        return {k: self[k] for k in self}


@dataclass(frozen=True, eq=True)
class SimMetrics(FlightMetrics):
    """:class:`FlightMetrics` of a simulation, plus its step (s), wall time (s), simulated
    duration (s) and whether avoidance was on."""

    dt_s: float
    wall_s: float
    duration_s: float
    avoidance: bool

    @classmethod
    def of(cls, m: FlightMetrics, *, dt_s: float, wall_s: float, duration_s: float,
           avoidance: bool) -> SimMetrics:
        """``m`` with the simulation's figures added."""
        base = {f.name: getattr(m, f.name) for f in fields(FlightMetrics)}
        return cls(**base, dt_s=dt_s, wall_s=wall_s, duration_s=duration_s, avoidance=avoidance)


@dataclass(frozen=True)
class StepSeparation:
    """Sampled separation of one frame (0-based drones).

    Attributes
    ----------
    closest
        The closest pair (None with fewer than two drones).
    pairs
        ``(P, 2)`` pairs at most ``zone_m`` apart (empty when the closest pair is farther).
    distance_m
        ``(P,)`` their distances, m.
    closing_speed_m_s
        ``(P,)`` their closing speeds ``-d|r|/dt``, m/s (> 0: approaching).
    """

    closest: PairDistance | None
    pairs: npt.NDArray[np.int64]
    distance_m: npt.NDArray[np.float64]
    closing_speed_m_s: npt.NDArray[np.float64]


def step_separation(
    pos_enu_m: np.ndarray, vel_enu_m_s: np.ndarray, zone_m: float
) -> StepSeparation:
    """The closest pair of a frame and the pairs within ``zone_m`` (m) of each other.

    With the numba kernel (:func:`showctl.kernel.kernel_name`) both come from the compiled
    cell grid (:func:`showctl.kernel.separation.closest_and_zone`), else, and for a domain too
    sparse for the grid, from the KD-tree (:func:`showctl.geometry.min_pair_distance`,
    :func:`showctl.geometry.close_pairs`): the same pairs and distances; of equally close
    pairs the grid names the lowest ``(i, j)``.
    """
    pos = np.asarray(pos_enu_m, dtype=float)
    none = np.zeros(0)
    found = _separation_compiled(pos, zone_m)
    if found is not None:
        closest, pr = found
    else:
        closest = min_pair_distance(pos)
        pr = None
    if closest is None or closest.distance_m > zone_m:
        return StepSeparation(closest, np.zeros((0, 2), dtype=np.int64), none, none)
    if pr is None:
        pr = close_pairs(pos, zone_m)
    vel = np.asarray(vel_enu_m_s, dtype=float)
    dist = pair_distances(pos, pr)
    vc = closing_speed(pos[pr[:, 0]] - pos[pr[:, 1]], vel[pr[:, 0]] - vel[pr[:, 1]])
    return StepSeparation(closest, pr, dist, vc)


def _separation_compiled(pos: np.ndarray, zone_m: float
                         ) -> tuple[PairDistance | None, np.ndarray] | None:
    """``(closest, pairs within zone_m, sorted)`` from the compiled grid, or None when the
    kernel is numpy or the grid declines (a sparse domain, a zone that is not a positive
    finite distance, positions that are not ``(N, 3)``)."""
    from showctl.kernel import use_numba

    if pos.ndim != 2 or pos.shape[1] != 3 or not use_numba():
        return None
    n = pos.shape[0]
    if n < 2:
        return None, np.zeros((0, 2), dtype=np.int64)
    from showctl.kernel.separation import closest_and_zone

    dist, i, j, zi, zj, ok = closest_and_zone(np.ascontiguousarray(pos), float(zone_m))
    if not ok:
        return None
    pr = np.stack([zi, zj], axis=1)
    if len(pr) > 1:
        pr = pr[np.lexsort((zj, zi))]  # close_pairs' order
    return PairDistance(distance_m=float(dist), i=int(i), j=int(j)), pr


def compute_metrics(
    t_s: np.ndarray,
    pos_enu_m: np.ndarray,
    h_enu_m: np.ndarray,
    *,
    rho_min_m: float,
    accel_enu_m_s2: np.ndarray | None = None,
    avoid_accel_m_s2: np.ndarray | None = None,
    formation_tolerance_m: float = 0.5,
    anchored: bool = False,
) -> FlightMetrics:
    """Metrics of a stored trajectory (simulated or flown).

    Parameters
    ----------
    t_s
        ``(T,)`` frame times, s.
    pos_enu_m, h_enu_m
        ``(T, N, 3)`` positions and reference offsets, m.
    rho_min_m
        Collision distance, m.
    accel_enu_m_s2, avoid_accel_m_s2
        Optional ``(T, N, 3)`` commanded acceleration and avoidance term.
    formation_tolerance_m
        Tolerance for the time to formation, m.
    anchored
        Tracking error relative to the absolute reference (else the translated formation).

    Returns
    -------
    FlightMetrics
        See the module docstring.
    """
    pos = np.asarray(pos_enu_m, dtype=float)
    mon = FlightMonitor(pos.shape[1], rho_min_m, formation_tolerance_m, anchored)
    for k in range(pos.shape[0]):
        mon.update(
            float(t_s[k]),
            pos[k],
            h_enu_m[k],
            None if accel_enu_m_s2 is None else accel_enu_m_s2[k],
            None if avoid_accel_m_s2 is None else avoid_accel_m_s2[k],
        )
    return mon.result()
