"""The closed loop, simulated: the show flown by its controller on simulated vehicles.

The same loop as ``simulate`` and ``fly`` (:func:`showctl.sim.closed_loop` driving a
:class:`showctl.control.FormationController`) runs on the exact double integrators of
:class:`showctl.sim.DoubleIntegratorBackend`, at fly's loop period (``DT_S``).

What is simulated is the **show** phase, from where fly starts the show clock
(:func:`hold_positions_m`): each drone held over its start slot (``initial``, x and y) at the first
formation's height ``h_z(0)``, at rest. The takeoff before it is not the controller's: every
autopilot flies its own takeoff (``fly`` sends each vehicle's takeoff command in waves of slots
at least ``2 rho_min`` apart, :func:`showctl.flight.placement.takeoff_waves`, climbing at most
``min(1.5 m/s, effective climb speed)``, then steers it over its slot,
:mod:`showctl.flight.sequence`); it is checked by the plan check ``takeoff`` (start slots side by
side, sideways moves below ``safety.min_nav_altitude_m``) and the climb time by ``battery``
(:mod:`showctl.preflight.plan`). The figures say so (``sim.phase``, :data:`PHASE`) and every
finding names it.

Measured on the *true* states after every step: the minimum distance between any two drones
(with the pair and the time), collisions (pairs closer than ``rho_min``), peak horizontal
and vertical speed, peak commanded acceleration, and the largest closing speed of two drones
inside the avoidance distance ``d``.

Monte Carlo (``trials``): each trial perturbs the flight through :class:`PerturbedBackend`, a
Backend wrapper (the simulator itself is untouched): Gaussian position and velocity measurement
noise, a steady horizontal wind (an acceleration disturbance of random direction) plus
Ornstein-Uhlenbeck gusts, a setpoint latency of a whole number of loop periods, and initial
placement errors. Each trial draws from ``numpy.random.default_rng([seed, trial])``, so any trial
can be replayed alone. Trials are numbered from 0 everywhere: in the findings ("Monte Carlo
trial 0"), in the figures (``"trial": 0``) and in the progress callback (``progress(0, trials)``
when trial 0 is done). Trials may run on dask.distributed (``cluster``, see
:mod:`showctl.dist`); they are aggregated in trial order, so the report is the same for any
number of workers. The report gives the worst case of each metric and the trial that
produced it.

The pair figures (closest pair, collisions, closing speeds) come from
:func:`showctl.sim.metrics.step_separation`; the limits from
:func:`showctl.show.limits.effective_limits`; the distance thresholds (``rho_min`` for the
collision checks, ``safety.min_distance_m`` for the min-distance checks) from
:func:`showctl.control.safety.safety_thresholds`, and every finding names the one it uses. With
``controller.avoidance.method: barrier`` the simulated vehicles have the velocity-loop lag and
latency the barrier assumes (:class:`showctl.sim.LaggedDoubleIntegratorBackend`); ``plant``
separates the vehicles the law's loop acts through from the response the controller (its
barrier) assumes (fly's gate: :mod:`showctl.flight.gate`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from showctl.control.safety import barrier_filter, safety_thresholds
from showctl.dist import Cluster, run_jobs
from showctl.preflight.report import CheckId, Finding, PreflightReport
from showctl.show.limits import binding_key, effective_limits
from showctl.show.model import Show
from showctl.sim.backend import Setpoints
from showctl.sim.metrics import step_separation
from showctl.sim.plant import VehicleResponse, make_plant

DT_S = 0.05
"""Loop period of the simulated flight, s (fly's default 20 Hz)."""
PHASE = ("show, from the start positions at show height (each drone over its start slot at the "
         "first formation's height, at rest); the takeoff is the autopilots' own, checked by "
         "'takeoff'")
"""What the closed loop simulates (``sim.phase`` of the figures)."""
SIMULATED = "show (from the start positions at show height)"
"""How every closed-loop finding names what was simulated."""


def hold_positions_m(show: Show) -> np.ndarray:
    """``(N, 3)`` where fly holds the drones when the show clock starts (show frame ENU, m,
    before ``altitude_m``, which ``simulate`` and preflight leave out): over each start slot
    (``initial_enu_m`` x, y) at the first formation's height ``h_z(0)``, as
    :func:`showctl.flight.placement.start_positions_m` (which adds ``altitude_m``)."""
    start = np.array(show.initial_enu_m, dtype=float)
    start[:, 2] = np.asarray(show.reference.h(0.0), dtype=float)[:, 2]
    return start


@dataclass(frozen=True)
class Perturbation:
    """What one Monte Carlo trial does to the flight (all show frame ENU).

    Attributes
    ----------
    pos_noise_m, vel_noise_m_s
        Standard deviation per axis of the measurement noise on positions (m) and velocities
        (m/s) that the controller sees.
    wind_m_s2
        ``(3,)`` steady disturbance acceleration, m/s^2.
    gust_m_s2, gust_tau_s
        Stationary standard deviation (m/s^2) and correlation time (s) of the gusts, per axis,
        horizontal only.
    latency_steps
        Setpoints take effect this many loop periods late.
    placement_m
        ``(N, 3)`` error added to the initial positions, m (None: none).
    """

    pos_noise_m: float = 0.0
    vel_noise_m_s: float = 0.0
    wind_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gust_m_s2: float = 0.0
    gust_tau_s: float = 2.0
    latency_steps: int = 0
    placement_m: np.ndarray | None = None


@dataclass(frozen=True)
class MonteCarloSpec:
    """Ranges the trials draw from.

    Attributes
    ----------
    pos_noise_m, vel_noise_m_s
        Measurement noise standard deviations (every trial), m and m/s.
    max_wind_m_s2
        Steady wind disturbance, uniform in ``[0, max]`` with a uniform horizontal direction.
    gust_m_s2
        Gust standard deviation, m/s^2.
    max_latency_steps
        Latency uniform in ``0..max`` loop periods.
    placement_m
        Standard deviation of the horizontal placement error per axis, m, clipped to the
        show's slot tolerance (the live checks refuse vehicles farther off their slots).
    """

    pos_noise_m: float = 0.1
    vel_noise_m_s: float = 0.05
    max_wind_m_s2: float = 0.5
    gust_m_s2: float = 0.2
    max_latency_steps: int = 3
    placement_m: float = 0.3

    def draw(self, show: Show, rng: np.random.Generator) -> Perturbation:
        """One trial's perturbation."""
        ang = rng.uniform(0.0, 2.0 * np.pi)
        mag = rng.uniform(0.0, self.max_wind_m_s2)
        wind = np.array([mag * np.cos(ang), mag * np.sin(ang), 0.0])
        lat = int(rng.integers(0, self.max_latency_steps + 1))
        place = np.zeros((show.n, 3))
        place[:, :2] = rng.normal(0.0, self.placement_m, size=(show.n, 2))
        norm = np.linalg.norm(place, axis=1, keepdims=True)
        tol = show.safety.slot_tolerance_m
        place *= np.minimum(1.0, tol / np.maximum(norm, 1e-12))
        return Perturbation(self.pos_noise_m, self.vel_noise_m_s, wind, self.gust_m_s2, 2.0,
                            lat, place)


class PerturbedBackend:
    """A Backend around a plant: noisy, late, windy.

    Parameters
    ----------
    plant
        The true vehicles (``states()``/``send()``), e.g. a ``DoubleIntegratorBackend``.
    pert
        The perturbation.
    rng
        Random generator (noise and gusts).
    dt_s
        Loop period, s.
    on_step
        Called after every plant step with the true ``(pos, vel, accel_cmd)``.
    """

    def __init__(
        self,
        plant: Any,
        pert: Perturbation,
        rng: np.random.Generator,
        dt_s: float,
        on_step: Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None = None,
    ) -> None:
        self.plant = plant
        self.pert = pert
        self.rng = rng
        self.dt_s = float(dt_s)
        self.on_step = on_step
        pos, _ = plant.states()
        self._gust = np.zeros_like(pos)
        self._queue: deque[np.ndarray] = deque()

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured ``(pos_enu_m, vel_enu_m_s)``: the truth plus noise."""
        pos, vel = self.plant.states()
        p = self.pert
        if p.pos_noise_m > 0:
            pos = pos + self.rng.normal(0.0, p.pos_noise_m, size=pos.shape)
        if p.vel_noise_m_s > 0:
            vel = vel + self.rng.normal(0.0, p.vel_noise_m_s, size=vel.shape)
        return pos, vel

    def send(self, setpoints: Setpoints) -> None:
        """Queue the setpoints; apply the one due now plus the wind to the plant."""
        p = self.pert
        self._queue.append(np.asarray(setpoints.accel_enu_m_s2, dtype=float))
        if len(self._queue) > p.latency_steps:
            cmd = self._queue.popleft()
        else:
            cmd = np.zeros_like(self._queue[0])  # nothing has arrived yet: hover
        dist = np.broadcast_to(p.wind_m_s2, cmd.shape)
        if p.gust_m_s2 > 0:
            a = math.exp(-self.dt_s / p.gust_tau_s)
            noise = self.rng.normal(0.0, p.gust_m_s2 * math.sqrt(1 - a * a), size=cmd.shape)
            self._gust = a * self._gust + noise
            self._gust[:, 2] = 0.0
            dist = dist + self._gust
        self.plant.send(replace(setpoints, accel_enu_m_s2=cmd + dist))
        if self.on_step is not None:
            pos, vel = self.plant.states()
            self.on_step(pos, vel, cmd)


@dataclass
class FlightStats:
    """Worst cases of one simulated flight (show frame, SI units; drones 0-based)."""

    min_distance_m: float = math.inf
    min_distance_t_s: float = math.nan
    min_distance_pair: tuple[int, int] = (-1, -1)
    collisions: dict[tuple[int, int], tuple[float, float]] = field(default_factory=dict)
    max_horizontal_speed_m_s: float = 0.0
    max_horizontal_speed_at: tuple[float, int] = (math.nan, -1)
    max_vertical_speed_m_s: float = 0.0
    max_vertical_speed_at: tuple[float, int] = (math.nan, -1)
    max_accel_m_s2: float = 0.0
    max_accel_at: tuple[float, int] = (math.nan, -1)
    max_closing_speed_m_s: float = 0.0
    max_closing_at: tuple[float, int, int] = (math.nan, -1, -1)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly figures (drones 1-based)."""
        return {
            "min_distance_m": self.min_distance_m,
            "min_distance_t_s": self.min_distance_t_s,
            "min_distance_drones": [self.min_distance_pair[0] + 1, self.min_distance_pair[1] + 1],
            "collisions": len(self.collisions),
            "max_horizontal_speed_m_s": self.max_horizontal_speed_m_s,
            "max_vertical_speed_m_s": self.max_vertical_speed_m_s,
            "max_accel_m_s2": self.max_accel_m_s2,
            "max_closing_speed_m_s": self.max_closing_speed_m_s,
        }


class _Tracker:
    """Feeds :class:`FlightStats` from the true states after every plant step."""

    def __init__(self, n: int, rho_min: float, d: float, dt_s: float) -> None:
        self.n, self.rho_min, self.d, self.dt = n, rho_min, d, dt_s
        self.k = 0
        self.s = FlightStats()

    def __call__(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:
        self.k += 1
        t = self.k * self.dt
        s = self.s
        vh = np.hypot(vel[:, 0], vel[:, 1])
        i = int(np.argmax(vh))
        if vh[i] > s.max_horizontal_speed_m_s:
            s.max_horizontal_speed_m_s, s.max_horizontal_speed_at = float(vh[i]), (t, i)
        vz = np.abs(vel[:, 2])
        i = int(np.argmax(vz))
        if vz[i] > s.max_vertical_speed_m_s:
            s.max_vertical_speed_m_s, s.max_vertical_speed_at = float(vz[i]), (t, i)
        an = np.linalg.norm(acc, axis=1)
        i = int(np.argmax(an))
        if an[i] > s.max_accel_m_s2:
            s.max_accel_m_s2, s.max_accel_at = float(an[i]), (t - self.dt, i)
        sep = step_separation(pos, vel, self.d)
        c = sep.closest
        if c is None:
            return
        if c.distance_m < s.min_distance_m:
            s.min_distance_m, s.min_distance_t_s = c.distance_m, t
            s.min_distance_pair = (c.i, c.j)
        pr = sep.pairs
        if not len(pr):
            return
        j = int(np.argmax(sep.closing_speed_m_s))
        if sep.closing_speed_m_s[j] > s.max_closing_speed_m_s:
            s.max_closing_speed_m_s = float(sep.closing_speed_m_s[j])
            s.max_closing_at = (t, int(pr[j, 0]), int(pr[j, 1]))
        for k in np.flatnonzero(sep.distance_m < self.rho_min):
            key = (int(pr[k, 0]), int(pr[k, 1]))
            dist = float(sep.distance_m[k])
            old = s.collisions.get(key)
            if old is None or dist < old[1]:
                s.collisions[key] = (old[0] if old else t, dist)


def fly_simulated(
    show: Show,
    pert: Perturbation | None = None,
    rng: np.random.Generator | None = None,
    *,
    dt_s: float = DT_S,
    duration_s: float | None = None,
    response: VehicleResponse | None = None,
    plant: VehicleResponse | None = None,
    start_enu_m: np.ndarray | None = None,
) -> FlightStats:
    """Simulate the show's closed loop (perturbed or not) and return its worst cases.

    ``response`` is the simulated vehicles' lag and latency (default: none for ``method: apf``,
    the barrier's assumed ones for ``method: barrier``); the barrier assumes the same. ``plant``
    (default: ``response``) replaces what the simulated vehicles do, the barrier still assuming
    ``response``. ``start_enu_m`` ``(N, 3)`` (default :func:`hold_positions_m`: the show phase)
    is where the drones start, at rest.

    Raises
    ------
    showctl.errors.GainError
        When the gains do not stabilise the show's graph.
    """
    from showctl.control.adapter import controller_from_show, response_for_show
    from showctl.sim import closed_loop

    pert = pert or Perturbation()
    rng = rng or np.random.default_rng(0)
    if response is None:
        response = response_for_show(show)
    ctrl = controller_from_show(show, dt_s=dt_s, response=response)
    if ctrl.safety_filter is not None:  # method: barrier: compiled with numba (same commands)
        ctrl.safety_filter = barrier_filter(ctrl.safety_filter.params, ctrl.safety_filter.n,
                                            kernel=ctrl.kernel)
    start = hold_positions_m(show) if start_enu_m is None else np.asarray(start_enu_m, float)
    if pert.placement_m is not None:
        start = start + pert.placement_m
    av = show.controller.avoidance
    tracker = _Tracker(show.n, safety_thresholds(show).rho_min_m, av.d, dt_s)
    vehicles = make_plant(start, dt_s=dt_s, response=response if plant is None else plant)
    backend = PerturbedBackend(vehicles, pert, rng, dt_s, on_step=tracker)
    dur = float(show.duration_s if duration_s is None else duration_s)
    steps = max(1, int(round(dur / dt_s)))
    closed_loop(ctrl, backend, t0_s=0.0, dt_s=dt_s, steps=steps)
    return tracker.s


def run_trial(show: Show, spec: MonteCarloSpec, seed: int, dt_s: float,
              response: VehicleResponse | None, trial: int,
              plant: VehicleResponse | None = None) -> FlightStats:
    """Monte Carlo trial ``trial``: its perturbation and noise from
    ``numpy.random.default_rng([seed, trial])`` alone (a job for :func:`showctl.dist.run_jobs`).
    """
    rng = np.random.default_rng([seed, trial])
    pert = spec.draw(show, rng)
    return fly_simulated(show, pert, rng, dt_s=dt_s, response=response, plant=plant)


WorstKey = Literal[
    "min_distance_m", "collisions", "max_horizontal_speed_m_s", "max_vertical_speed_m_s",
    "max_accel_m_s2", "max_closing_speed_m_s",
]
"""The figures whose worst Monte Carlo trial is reported."""


def _findings(
    show: Show, st: FlightStats, trial: int | None, where: str
) -> list[tuple[Finding, WorstKey]]:
    """Findings of one simulated flight, each with the figure it is about (``sim_*`` checks
    for the nominal flight, ``trial`` None; ``mc_*`` for a Monte Carlo trial)."""
    mc = trial is not None
    lim, av = show.limits, show.controller.avoidance
    eff = effective_limits(show)
    th = safety_thresholds(show)

    def check(name: str) -> CheckId:
        ids: dict[str, tuple[CheckId, CheckId]] = {
            "collision": ("sim_collision", "mc_collision"),
            "min_distance": ("sim_min_distance", "mc_min_distance"),
            "speed": ("sim_speed", "mc_speed"),
            "accel": ("sim_accel", "mc_accel"),
            "closing_speed": ("sim_closing_speed", "mc_closing_speed"),
        }
        return ids[name][1 if mc else 0]

    out: list[tuple[Finding, WorstKey]] = []

    def add(f: Finding, key: WorstKey) -> None:
        out.append((replace(f, trial=trial), key))

    for (i, j), (t, dmin) in sorted(st.collisions.items(), key=lambda kv: kv[1][0]):
        add(
            Finding(check("collision"), (i + 1, j + 1), t, dmin, th.rho_min_m,
                    f"{where}: drones {i + 1} and {j + 1} collide (closer than "
                    f"{th.rho_min_label()}, {dmin:.3g} m) at t = {t:.2f} s", "m"),
            "collisions",
        )
    if st.min_distance_m < th.min_distance_m - 1e-3:
        i, j = st.min_distance_pair
        add(
            Finding(check("min_distance"), (i + 1, j + 1), st.min_distance_t_s,
                    st.min_distance_m, th.min_distance_m,
                    f"{where}: drones {i + 1} and {j + 1} come within {st.min_distance_m:.3g} m "
                    f"at t = {st.min_distance_t_s:.2f} s (below {th.min_distance_label()})",
                    "m"),
            "min_distance_m",
        )
    speeds: tuple[tuple[float, tuple[float, int], float, str, WorstKey, str], ...] = (
        (st.max_horizontal_speed_m_s, st.max_horizontal_speed_at, eff.max_horizontal_speed_m_s,
         "horizontal speed", "max_horizontal_speed_m_s", "horizontal_speed"),
        (st.max_vertical_speed_m_s, st.max_vertical_speed_at, eff.max_vertical_speed_m_s,
         "vertical speed", "max_vertical_speed_m_s", "vertical_speed"),
    )
    for val, at, limit, what, key, quantity in speeds:
        if val > limit + 1e-3:
            add(
                Finding(check("speed"), (at[1] + 1,), at[0], val, limit,
                        f"{where}: drone {at[1] + 1} {what} {val:.3g} m/s at t = {at[0]:.2f} s "
                        f"above the limit {limit:g} m/s of {binding_key(show, quantity)}: "
                        "raise it or slow the show", "m/s"),
                key,
            )
    la = eff.max_accel_m_s2
    if st.max_accel_m_s2 > la + 1e-3:
        t, i = st.max_accel_at
        add(
            Finding(check("accel"), (i + 1,), t, st.max_accel_m_s2, la,
                    f"{where}: drone {i + 1} commanded {st.max_accel_m_s2:.3g} m/s^2 at "
                    f"t = {t:.2f} s above the limit {la:g} m/s^2 of "
                    f"{binding_key(show, 'acceleration')}: raise it or slow the show", "m/s^2"),
            "max_accel_m_s2",
        )
    if av.enabled and th.method != "barrier":  # APF's room; the barrier needs none
        room = av.d - av.rho_min
        vmax = math.sqrt(4.0 * lim.max_accel_m_s2 * max(room, 0.0))
        if st.max_closing_speed_m_s > vmax + 1e-3:
            t, i, j = st.max_closing_at
            add(
                Finding(check("closing_speed"), (i + 1, j + 1), t, st.max_closing_speed_m_s,
                        vmax,
                        f"{where}: drones {i + 1} and {j + 1} close at "
                        f"{st.max_closing_speed_m_s:.3g} m/s inside d = {av.d:g} m at "
                        f"t = {t:.2f} s; d - rho_min = {room:g} m allows {vmax:.3g} m/s", "m/s"),
                "max_closing_speed_m_s",
            )
    return out


def closed_loop_checks(
    show: Show,
    *,
    trials: int = 0,
    seed: int = 0,
    spec: MonteCarloSpec | None = None,
    dt_s: float = DT_S,
    progress: Callable[[int, int], None] | None = None,
    response: VehicleResponse | None = None,
    cluster: Cluster | None = None,
    plant: VehicleResponse | None = None,
) -> PreflightReport:
    """The nominal simulated flight, and ``trials`` perturbed ones.

    Parameters
    ----------
    show
        The loaded show.
    trials
        Monte Carlo trials (0: the nominal flight only).
    seed
        Seed of the trials: trial ``k`` uses ``numpy.random.default_rng([seed, k])``.
    spec
        What the trials perturb (default :class:`MonteCarloSpec`).
    dt_s
        Loop period, s.
    progress
        Called as ``progress(trial, trials)`` as each trial finishes (in finishing order when
        they run in parallel), ``trial`` 0-based (the number the findings and figures give
        it); :class:`showctl.dist.JobDone` events are logged too.
    response
        The vehicles' lag and latency, simulated and assumed by the barrier (e.g. the fleet's
        measured ones); default: none for ``method: apf``, the show's ``lag_s``/``latency_s``
        for ``method: barrier``.
    cluster
        Where the trials run (:class:`showctl.dist.Cluster`: in process by default, an
        embedded LocalCluster of worker processes, or an existing scheduler). The findings do
        not depend on it: trial ``k`` depends on ``(seed, k)`` alone.
    plant
        What the simulated vehicles do in the loop the law closes, when it differs from
        ``response`` (which the barrier still assumes): e.g. fly's full-state setpoints, whose
        model of the vehicle takes the lag out of the law's loop (:mod:`showctl.flight.gate`).

    The flight simulated is the show phase from :func:`hold_positions_m` (module docstring).

    Returns
    -------
    PreflightReport
        Checks ``sim_*`` (nominal) and ``mc_*`` (worst over the trials, naming the trial);
        figures ``sim`` (with ``phase``: :data:`PHASE`, and ``plant``: the vehicle response
        simulated in the law's loop, None: ideal) and ``monte_carlo`` (worst of each metric with
        its trial).
    """
    from showctl.errors import GainError

    rep = PreflightReport(show=show.path)
    rep.checks += ["sim_collision", "sim_min_distance", "sim_speed", "sim_accel",
                   "sim_closing_speed"]
    w0 = time.perf_counter()
    try:
        nominal = fly_simulated(show, dt_s=dt_s, response=response, plant=plant)
    except GainError as exc:
        rep.findings.append(Finding("sim_collision", (), None, None, None,
                                    f"the closed loop cannot be simulated: {exc}"))
        return rep
    rep.findings += [f for f, _ in _findings(show, nominal, None, f"simulated {SIMULATED}")]
    rep.figures["sim"] = nominal.as_dict() | {
        "phase": PHASE, "plant": response if plant is None else plant,
        "dt_s": dt_s, "wall_s": time.perf_counter() - w0,
        "thresholds": safety_thresholds(show)}
    if trials <= 0:
        return rep
    spec = spec or MonteCarloSpec()
    rep.checks += ["mc_collision", "mc_min_distance", "mc_speed", "mc_accel", "mc_closing_speed"]
    worst: dict[WorstKey, tuple[float, int]] = {}
    stats = run_jobs(
        run_trial, [(k, plant) for k in range(trials)],
        common=(show, spec, seed, dt_s, response),
        cluster=cluster, what="Monte Carlo trial",
        on_done=None if progress is None else (lambda k, _: progress(k, trials)))
    for k, st in enumerate(stats):  # in trial order, whatever order they finished in
        figures: tuple[tuple[WorstKey, float, Callable[[float, float], bool]], ...] = (
            ("min_distance_m", st.min_distance_m, lambda a, b: a < b),
            ("collisions", float(len(st.collisions)), lambda a, b: a > b),
            ("max_horizontal_speed_m_s", st.max_horizontal_speed_m_s, lambda a, b: a > b),
            ("max_vertical_speed_m_s", st.max_vertical_speed_m_s, lambda a, b: a > b),
            ("max_accel_m_s2", st.max_accel_m_s2, lambda a, b: a > b),
            ("max_closing_speed_m_s", st.max_closing_speed_m_s, lambda a, b: a > b),
        )
        for key, val, better in figures:
            if key not in worst or better(val, worst[key][0]):
                worst[key] = (val, k)
    seen: set[tuple[CheckId, tuple[int, ...], WorstKey]] = set()
    for k in sorted({tr for _, tr in worst.values()}):
        for f, wkey in _findings(show, stats[k], k,
                                 f"Monte Carlo trial {k} (seed {seed}) of the {SIMULATED}"):
            if worst[wkey][1] != k:  # keep each figure's worst trial only
                continue
            tag = (f.check, f.drones, wkey)
            if tag not in seen:
                seen.add(tag)
                rep.findings.append(f)
    rep.figures["monte_carlo"] = {
        "trials": trials,
        "seed": seed,
        "spec": {k: getattr(spec, k) for k in spec.__dataclass_fields__},
        "worst": {key: {"value": val, "trial": tr} for key, (val, tr) in worst.items()},
        "wall_s": time.perf_counter() - w0,
    }
    return rep
