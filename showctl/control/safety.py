"""Collision-avoidance safety filter with a guarantee under limits, lag and latency.

``controller.avoidance.method: barrier`` sends the consensus + APF command of
:mod:`showctl.control.law` through :class:`BarrierFilter`; ``method: apf`` (the default) is the
seed paper's law alone. :class:`SafetyThresholds` / :func:`safety_thresholds` name the distances
that preflight's closed-loop findings, fly's refusal and fly's outcome all use.

The method: a backup-controller barrier
---------------------------------------
Wang, Ames and Egerstedt's safety barrier certificates ("Safety barrier certificates for
collisions-free multirobot systems") use ``h_ij = sqrt(4 a_max (|dp| - Ds)) + dp.dv / |dp|``:
the pair can stop its *relative* motion if both drones push apart along ``dp`` at ``a_max``.
With more than two drones that push is not always available (a drone between two neighbours
cannot push away from both; a chain compressed uniformly needs relative accelerations that add
up along the chain), so the pairwise constraints can be jointly infeasible and the guarantee is
conditional. We use instead the *backup* form of a barrier (in the manner of the backup control
barrier functions of Gurriet, Ames et al.): the safe set is implicit,

    S = { x : if every drone brakes from x, every pair stays >= D apart for all future time },

with a backup (braking) policy that is the *same* for every pair a drone belongs to, so it is
always jointly feasible. The barrier of a pair is ``h_ij(x) = min_t |q_i(t) - q_j(t)| - D`` over
the predicted braking trajectories. Each tick the filter keeps the nominal command of a drone
if, with it held for one tick and braking after, every pair it belongs to still has
``h_ij >= 0``; otherwise it tries the nominal turned 90 degrees right (seen from above: a
consistent right-hand rule that resolves head-on jams, as the paper's tangential term does),
and otherwise the drone brakes. Choices only escalate and are settled to a fixed point (a
drone's pairs are checked again with its new trajectory), so every pair is checked with the
commands actually sent.

The vehicle model (:class:`showctl.sim.plant.VehicleResponse`) is in the prediction, not
guessed as an inflation: the setpoint acts after the latency ``L``, the vehicle's acceleration
follows the command with the first-order lag ``tau`` (``a' = (u(t - L) - a) / tau``), and the
commands already sent but not yet acting are known (the filter keeps them). The braking policy
is "cancel the eventual velocity": the velocity the vehicle would reach if no further command
were sent is ``v_eff = v + tau a + (integral of the pending commands)``; the brake commands
``-a_b v_eff / |v_eff|`` at the largest acceleration ``a_b`` the limits allow in that direction
(horizontal, vertical, total) until ``v_eff = 0`` (a last partial tick), then zero. The lag
cannot make a vehicle deliver more than it is commanded (``|a| <= max |u|``: the lag is an
average of past commands), so the braking acceleration that is *really delivered* is the lagged
response to that plan, which is exactly what the prediction integrates (closed forms
:func:`showctl.sim.plant.ramp_response`, :func:`showctl.sim.plant.free_response`). The plan is
time-consistent: recomputed a tick later from the predicted state it is the same plan, one tick
shorter. That is the induction step of the guarantee (see ``BarrierFilter``).

Continuous time: trajectories are sampled every ``sample_s``; the
minimum between samples is the exact closest approach of the chord
(:func:`showctl.geometry.chord_closest_approach`) less the chord's error bound ``2 a_max s^2 /
8`` (``|a_i - a_j| <= 2 a_max``); the tail after the horizon (the lag's decay, less than
``a_max tau^2 e^-7`` per drone) is added to the margin too.

Pairs come from the KD-tree only (:func:`showctl.geometry.close_pairs` on the centres of the
bounding boxes of the drones' predicted paths, radius ``D + 2 r_max`` with ``r_max`` the largest
half-diagonal, then the pairs whose boxes are closer than ``D``), so the
cost grows like the law's: the trajectories are one small dense product per tick plus ``O(N S)``
closed forms, the pair test ``O(P S)``. A closed form, not a QP: the filter's choice per drone
is among three candidates (nominal, turned, brake) each checked with braking after, which is
what makes the multi-drone guarantee unconditional; a QP over the pairwise constraints would be
smoother but is not always feasible (see above).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from showctl.geometry import chord_closest_approach, close_pairs
from showctl.sim.plant import (
    VehicleResponse,
    advance,
    advance_each,
    free_response,
    loss_run_ticks,
    ramp_response,
)

if TYPE_CHECKING:
    from showctl.show.model import Show

# u @ _TURN_RIGHT = [u_y, -u_x, u_z]: the horizontal part turned 90 degrees clockwise from above
_TURN_RIGHT = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

AvoidanceMethod = Literal["apf", "barrier"]
"""``apf``: the seed paper's law alone; ``barrier``: the law through :class:`BarrierFilter`."""

DEFAULT_LAG_S = 0.5
"""Velocity-loop lag the barrier assumes when the show gives none, s (PX4's is about 0.5 s)."""

DEFAULT_LATENCY_S = 0.1
"""Loop latency the barrier assumes when the show gives none, s (telemetry + link + autopilot)."""

DEFAULT_MAX_AGE_S = 0.5
"""Oldest state the barrier predicts forward by its age (the model's history it keeps), s;
an older one is a stale obstacle (fly's ``stale_s`` is the same)."""


@dataclass(frozen=True)
class SafetyThresholds:
    """The distances every safety verdict is measured against (m), with their names.

    Attributes
    ----------
    rho_min_m
        ``controller.avoidance.rho_min``: a pair closer than this *collides* (preflight's
        ``sim_collision``/``mc_collision``, fly's outcome "collision").
    min_distance_m
        ``safety.min_distance_m``: a pair closer than this is *below min distance* (preflight's
        ``sim_min_distance``/``mc_min_distance``, fly's outcome ``degraded``).
    method
        ``controller.avoidance.method``.
    guaranteed_m
        The distance the controller guarantees under its assumptions (the barrier's ``keep_m``,
        at least ``rho_min_m``), or None (``apf``: no guarantee).
    """

    rho_min_m: float
    min_distance_m: float
    method: AvoidanceMethod = "apf"
    guaranteed_m: float | None = None

    RHO_MIN_NAME = "controller.avoidance.rho_min"
    MIN_DISTANCE_NAME = "safety.min_distance_m"

    def rho_min_label(self) -> str:
        """``"rho_min 1 m (controller.avoidance.rho_min)"``: how findings name it."""
        return f"rho_min {self.rho_min_m:g} m ({self.RHO_MIN_NAME})"

    def min_distance_label(self) -> str:
        """``"min distance 3 m (safety.min_distance_m)"``: how findings name it."""
        return f"min distance {self.min_distance_m:g} m ({self.MIN_DISTANCE_NAME})"

    def classify(self, distance_m: float) -> Literal["collision", "below_min_distance", "ok"]:
        """Which threshold a distance breaks: ``collision`` (< rho_min), ``below_min_distance``
        (< min_distance), else ``ok``."""
        if distance_m < self.rho_min_m:
            return "collision"
        if distance_m < self.min_distance_m:
            return "below_min_distance"
        return "ok"


def safety_thresholds(show: Show) -> SafetyThresholds:
    """The thresholds of a show: the one function preflight and fly name distances with."""
    av = show.controller.avoidance
    method: AvoidanceMethod = getattr(av, "method", "apf")
    guaranteed = None
    if method == "barrier" and av.enabled:
        keep = getattr(av, "keep_m", None)
        guaranteed = float(av.rho_min if keep is None else max(keep, av.rho_min))
    return SafetyThresholds(float(av.rho_min), float(show.safety.min_distance_m), method,
                            guaranteed)


@dataclass(frozen=True)
class BarrierParams:
    """What the filter assumes and keeps.

    Attributes
    ----------
    keep_m
        Distance kept between every pair, m (``rho_min``, or more).
    max_accel_m_s2, max_horizontal_accel_m_s2, max_vertical_accel_m_s2
        The vehicles' acceleration limits (total norm, horizontal norm, vertical), m/s^2: the
        brake uses the largest acceleration they allow along its direction, and ``|a|`` is
        bounded by them in the error bounds.
    response
        The vehicle response assumed (lag, latency).
    margin_m
        Extra distance added to ``keep_m`` (for model error, e.g. position noise), m.
    sample_s
        Prediction sampling period, s (the chord's error bound is ``a_max sample_s^2 / 4``).
    max_age_s
        Oldest state predicted forward by its age, s; a drone whose state is older is a stale
        obstacle (not commanded).
    """

    keep_m: float
    max_accel_m_s2: float
    max_horizontal_accel_m_s2: float = math.inf
    max_vertical_accel_m_s2: float = math.inf
    response: VehicleResponse = field(default_factory=VehicleResponse)
    margin_m: float = 0.0
    sample_s: float = 0.1
    max_age_s: float = DEFAULT_MAX_AGE_S

    def __post_init__(self) -> None:
        if not self.keep_m > 0:
            raise ValueError(f"keep_m: expected > 0, got {self.keep_m}")
        a = min(self.max_accel_m_s2, math.hypot(self.max_horizontal_accel_m_s2,
                                                self.max_vertical_accel_m_s2))
        if not (a > 0 and math.isfinite(a)):
            raise ValueError("the barrier needs a finite acceleration limit > 0")

    def hold_s(self, dt_s: float) -> float:
        """How long each candidate command is checked as held before braking, s: one loop
        period ``dt_s``, plus the longest run of lost commands allowed for
        (:func:`showctl.sim.plant.loss_run_ticks` of ``response.loss``) times ``dt_s`` (a
        vehicle keeps the last command it received, so a brake can be that late)."""
        return (1 + loss_run_ticks(self.response.loss)) * dt_s

    def loss_margin_m(self, dt_s: float) -> float:
        """Distance added to ``keep_m`` under loss, m: a vehicle whose setpoints stop for the
        p99.9 inter-arrival gap ``T = (1 + loss_run_ticks(loss)) dt_s`` and whose acceleration
        then differs from the planned one by at most ``2 a_max`` strays at most ``a_max T^2``
        from the prediction; both drones of a pair may (0 without loss)."""
        m = loss_run_ticks(self.response.loss)
        t = (1 + m) * dt_s if m > 0 else 0.0
        return 2.0 * self.accel_bound_m_s2 * t * t

    @property
    def accel_bound_m_s2(self) -> float:
        """Bound of ``|a|`` of any command (and so of any lagged vehicle), m/s^2."""
        return min(self.max_accel_m_s2, math.hypot(self.max_horizontal_accel_m_s2,
                                                   self.max_vertical_accel_m_s2))


@dataclass(frozen=True)
class BarrierStep:
    """What the filter did at one tick.

    Attributes
    ----------
    braking
        ``(N,)`` bool: drones whose nominal command was replaced by the brake.
    turned
        ``(N,)`` bool: drones whose nominal command was replaced by the nominal turned 90
        degrees right (seen from above), the candidate tried before braking.
    pairs_checked
        Candidate pairs (from the KD-tree) tested this tick.
    unresolved_pairs
        Pairs whose all-brake prediction is below ``keep_m`` (0 whenever the assumptions hold;
        more after a model error, a stale vehicle, or a start closer than ``keep_m``).
    min_predicted_m
        Smallest predicted distance (continuous-time lower bound) of the commands sent, m
        (``inf`` when no pair was a candidate).
    """

    braking: np.ndarray
    turned: np.ndarray
    pairs_checked: int
    unresolved_pairs: int
    min_predicted_m: float


@dataclass(frozen=True, eq=False)
class BarrierInputs:
    """One tick's inputs to the decision (:meth:`BarrierFilter._inputs`), show frame ENU.

    Attributes
    ----------
    dt, tau, lat, hold
        The tick's period, the lag, the latency, how long a candidate is held before braking, s.
    pos, vel
        ``(N, 3)`` the states predicted to now by their ages (0 where not finite), m, m/s.
    a0
        ``(N, 3)`` the model's acceleration now (the lag's state), m/s^2.
    u_nom, u_alt
        ``(N, 3)`` the nominal commands and the nominal turned 90 degrees right, m/s^2.
    finite, fr, stale
        ``(N,)`` rows with a state; drones the filter may command; finite drones it may not
        (obstacles).
    pend, starts, ends
        The commands in flight (newest last) and, for ``pend[-1 - m]``, the window
        ``[starts[m], ends[m])`` s from now on which it acts.
    v_eff
        ``(N, 3)`` the eventual velocities (the velocity reached if no further command were
        sent), m/s.
    theta
        ``(S,)`` the prediction's sample times from now, s.
    need
        The distance every checked chord must keep: ``keep_m`` plus the margins, m.
    tol
        The resampling tolerance of a fallback verified a tick ago (0 at the first tick), m.
    first_tick
        True at the first tick (the start's unsafe pairs are counted).
    aged_out
        Drones older than the age bound this tick (counted by the commit).
    """

    dt: float
    tau: float
    lat: float
    hold: float
    pos: np.ndarray
    vel: np.ndarray
    a0: np.ndarray
    u_nom: np.ndarray
    u_alt: np.ndarray
    finite: np.ndarray
    fr: np.ndarray
    stale: np.ndarray
    pend: list[np.ndarray]
    starts: list[float]
    ends: list[float]
    v_eff: np.ndarray
    theta: np.ndarray
    need: float
    tol: float
    first_tick: bool
    aged_out: int


@dataclass(frozen=True, eq=False)
class BarrierDecision:
    """What :meth:`BarrierFilter._decide` chose.

    Attributes
    ----------
    level
        ``(N,)`` per drone: 0 the nominal, 1 the nominal turned right, 2 the brake.
    u_brk
        ``(N, 3)`` each drone's brake command (the first of its plan), m/s^2.
    pairs_checked, unresolved_pairs, min_sent_m
        As :class:`BarrierStep` (``min_sent_m``: its ``min_predicted_m``).
    initial_unsafe_pairs
        Pairs whose all-brake prediction is below ``need`` (first tick; else 0).
    """

    level: np.ndarray
    u_brk: np.ndarray
    pairs_checked: int
    unresolved_pairs: int
    min_sent_m: float
    initial_unsafe_pairs: int


def _pulse(theta: np.ndarray, start: np.ndarray | float, length: np.ndarray | float,
           tau: float) -> np.ndarray:
    """Position response at ``theta`` to a unit command acting on ``[start, start + length)``."""
    out: np.ndarray = ramp_response(theta - start, tau) - ramp_response(theta - start - length,
                                                                       tau)
    return out


def _sample_times(t_end_s: float, step_s: float, tau_s: float) -> np.ndarray:
    """Prediction times: every ``step_s`` until every plan has ended (``t_end_s``), then
    spaced by ``step_s exp((t - t_end) / (2 tau))`` until ``t_end + 7 tau``: after the plans the
    accelerations decay as ``exp(-(t - t_end) / tau)``, so every chord keeps the error bound of
    the first ones (``|a_i - a_j| step^2 / 8``) with far fewer samples."""
    head = step_s * np.arange(max(2, math.ceil(t_end_s / step_s)) + 1)
    if tau_s <= 0.0:
        return head
    tail = []
    t, stop = float(head[-1]), float(head[-1]) + 7.0 * tau_s
    while t < stop:
        t += step_s * math.exp((t - head[-1]) / (2.0 * tau_s))
        tail.append(t)
    return np.concatenate([head, np.asarray(tail)])


class BarrierFilter:
    """The safety filter (stateful: it keeps the commands in flight and the lag's state).

    Parameters
    ----------
    params
        :class:`BarrierParams`.
    n
        Number of drones.

    Guarantee (proof by induction on ticks). Assume: every vehicle follows the model (double
    integrator behind latency ``<= L`` taken as ``L`` and lag ``tau``), carries out every command
    the filter outputs, every command respects the acceleration limits, positions and velocities
    are measured exactly at every tick for every drone (all fresh), and at the first tick the
    all-brake prediction keeps every pair ``>= keep_m`` (e.g. drones at rest that far apart).
    Claim: at every tick ``k`` the all-brake prediction from the state at ``k`` keeps every pair
    ``>= keep_m`` (``x_k in S``), and so the true distance of every pair stays ``>= keep_m`` at
    all times. Step: a pair with both drones braking at ``k`` follows the all-brake prediction
    from ``k`` (time-consistent plan), which from ``k + 1`` is the all-brake prediction from
    ``k + 1``: safe because ``x_k in S``. Any other pair was checked with the commands sent at
    ``k`` and braking from ``k + 1`` on, i.e. exactly the all-brake prediction from ``k + 1``,
    over the whole horizon including the step from ``k`` to ``k + 1``. Pairs whose predicted
    paths' bounding boxes are ``keep_m`` apart cannot meet. So ``x_{k+1} in
    S``, and the true trajectory between ``k`` and ``k + 1`` is part of a checked prediction.

    Under loss (telemetry ages): a state measured ``a_i`` seconds ago (``age_s``, at most
    ``max_age_s``) is predicted to now with the model: ``p + v a_i`` plus the displacement and
    velocity change the model's own acceleration (the lag's state and the commands that acted)
    made over those ``a_i`` seconds, kept per tick (:meth:`_predict_by_age`). Under the model that
    is the state now, exactly, so the induction above holds with every vehicle's state known up
    to ``max_age_s`` old instead of fresh. Lost commands: the latency predicted with is
    :meth:`BarrierParams.command_latency_s` (the run of lost commands is a delay, assumed, not
    proven: a vehicle that keeps its last command acts on it longer than the delay model says).
    """

    def __init__(self, params: BarrierParams, n: int) -> None:
        self.params = params
        self.n = int(n)
        self.last: BarrierStep | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the commands in flight, the lag's state and the statistics."""
        self._dt: float | None = None
        self._acc = np.zeros((self.n, 3))
        self._sent: deque[np.ndarray] = deque()
        self._lat = self.params.response.latency_s
        self._ghost = (np.zeros((self.n, 3)), np.zeros((self.n, 3)), np.zeros((self.n, 3)))
        self._hist: deque[tuple[np.ndarray, ...]] = deque()
        self.age_s: np.ndarray | None = None
        """``(N,)`` ages of the states of the next :meth:`filter` call, s, for a caller that
        cannot pass ``age_s`` (a simulation loop sets it from a lossy plant); None: fresh."""
        self.aged_out_drone_ticks = 0
        self.ticks = 0
        self.braking_drone_ticks = 0
        self.unresolved_pair_ticks = 0
        self.initial_unsafe_pairs = 0
        self.min_predicted_m = math.inf
        self.last = None

    def _setup(self, dt_s: float) -> None:
        """The period's derived quantities for ``dt_s`` s. A change of period (a real-time loop
        hands each tick's own step, never twice the same) keeps what the model knows: the
        commands in flight (the newest ones) and the ghost's history, so ages stay known and
        the pending commands keep acting; only the first call starts from nothing."""
        self._dt = float(dt_s)
        self._lat = self.params.response.latency_s
        self._hold = self.params.hold_s(self._dt)
        self._margin = self.params.margin_m + self.params.loss_margin_m(self._dt)
        self._nl, self._f = self.params.response.schedule(self._dt)
        zero = np.zeros((self.n, 3))
        kept = list(self._sent)  # empty after reset()
        self._sent = deque([zero] * (self._nl + 1), maxlen=self._nl + 1)
        self._sent.extend(kept)
        depth = math.ceil(self.params.max_age_s / self._dt - 1e-9) + 1
        self._hist = deque(self._hist, maxlen=max(1, depth))

    def _predict_by_age(self, pos: np.ndarray, vel: np.ndarray, age: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States measured ``age`` ``(N,)`` s ago predicted to now with the model: ``p + v a``
        plus what the model's acceleration (the *ghost*: the lag's state and the commands acting,
        integrated from zero every tick) changed over those ``a`` s. Returns ``(pos, vel,
        known)``; ``known`` is False where the age is beyond the history kept (predicted at
        constant velocity then)."""
        dt = self._dt
        assert dt is not None
        tau = self.params.response.lag_s
        a = np.nan_to_num(np.asarray(age, dtype=float), nan=np.inf, posinf=np.inf)
        a = np.maximum(a, 0.0)
        j = np.ceil(a / dt - 1e-9)
        known = j <= len(self._hist)
        gp, gv, _ = self._ghost
        if len(self._hist) == 0 or not np.any(known & (a > 0)):
            return pos + vel * np.where(np.isfinite(a), a, 0.0)[:, None], vel, known
        jj = np.where(known, j, 0).astype(np.intp)
        # the ghost at each tick start, newest first (index 0 is now)
        hp = np.stack([gp] + [h[0] for h in reversed(self._hist)])
        hv = np.stack([gv] + [h[1] for h in reversed(self._hist)])
        ha = np.stack([self._ghost[2]] + [h[2] for h in reversed(self._hist)])
        old = np.stack([gp] + [h[3] for h in reversed(self._hist)])
        cur = np.stack([gp] + [h[4] for h in reversed(self._hist)])
        rows = np.arange(self.n)
        s = np.where(known, jj * dt - a, 0.0)  # from that tick's start to the measurement
        f = self._f
        p0, v0, a0 = advance_each(hp[jj, rows], hv[jj, rows], ha[jj, rows], old[jj, rows],
                                  np.minimum(s, f), tau)
        p0, v0, _ = advance_each(p0, v0, a0, cur[jj, rows], np.maximum(s - f, 0.0), tau)
        hh = np.where(known, a, np.where(np.isfinite(a), a, 0.0))[:, None]
        dv = np.where(known[:, None], gv - v0, 0.0)
        dp = np.where(known[:, None], gp - p0 - v0 * hh, 0.0)
        return pos + vel * hh + dp, vel + dv, known

    def _brake_accel_limit(self, d: np.ndarray) -> np.ndarray:
        """Largest acceleration magnitude the limits allow along unit rows ``d``, m/s^2."""
        p = self.params
        h = np.hypot(d[:, 0], d[:, 1])
        z = np.abs(d[:, 2])
        with np.errstate(divide="ignore"):
            lim = np.minimum(p.max_accel_m_s2,
                             np.minimum(p.max_horizontal_accel_m_s2 / h,
                                        p.max_vertical_accel_m_s2 / z))
        out: np.ndarray = lim * (1.0 - 1e-9)
        return out

    def _plan(self, v_eff: np.ndarray, start_s: float, theta: np.ndarray, dt: float
              ) -> tuple[np.ndarray, np.ndarray]:
        """The brake plan cancelling ``v_eff`` ``(N, 3)`` from ``start_s``: its position
        contribution ``(S, N, 3)`` and its first command ``(N, 3)``."""
        tau = self.params.response.lag_s
        vm = np.sqrt(np.square(v_eff) @ np.ones(3))
        moving = vm > 1e-12
        d = np.where(moving[:, None], -v_eff / np.where(moving, vm, 1.0)[:, None], 0.0)
        ab = np.where(moving, self._brake_accel_limit(np.where(moving[:, None], d, 1.0)), 1.0)
        nfull = np.floor(vm / (ab * dt))
        rem = vm - nfull * ab * dt
        th = theta[:, None]
        t1 = (start_s + nfull * dt)[None, :]
        r0 = ramp_response(theta - start_s, tau)[:, None]  # (S, 1): the same for every drone
        r1 = ramp_response(th - t1, tau)  # (S, N)
        r2 = ramp_response(th - t1 - dt, tau)
        g = ab[None, :] * (r0 - r1) + (rem / dt)[None, :] * (r1 - r2)
        first = d * np.minimum(ab, vm / dt)[:, None]
        return d[None, :, :] * g[:, :, None], first

    def filter(
        self,
        pos_enu_m: np.ndarray,
        vel_enu_m_s: np.ndarray,
        accel_enu_m_s2: np.ndarray,
        dt_s: float,
        fresh: np.ndarray | None = None,
        age_s: np.ndarray | None = None,
    ) -> np.ndarray:
        """Filter one tick of commands; returns the accelerations to send ``(N, 3)`` m/s^2.

        Three steps, each overridable: :meth:`_inputs` (the states predicted to now, the
        commands in flight, the horizon and the distance needed), :meth:`_decide` (the
        candidate paths, the pairs and the escalation to the fixed point: what a compiled
        implementation replaces) and :meth:`_commit` (the commands sent, the lag's state, the
        ghost and the statistics).

        Parameters
        ----------
        pos_enu_m, vel_enu_m_s
            ``(N, 3)`` measured state (finite rows; others are ignored), ENU.
        accel_enu_m_s2
            ``(N, 3)`` nominal commands (already within the limits).
        dt_s
            Loop period, s.
        fresh
            ``(N,)`` bool: drones with a fresh state that the filter may command. The others
            (stale, inactive) are obstacles predicted forward with the commands already sent
            and none after (they drift); rows that are not finite are no obstacles at all.
        age_s
            ``(N,)`` age of each state, s (telemetry age: the time since its sample; default
            the attribute ``age_s``, else all fresh). Each state is predicted to now with the
            model (:meth:`_predict_by_age`); a drone older than ``max_age_s`` is a stale
            obstacle.
        """
        x = self._inputs(pos_enu_m, vel_enu_m_s, accel_enu_m_s2, dt_s, fresh, age_s)
        return self._commit(x, self._decide(x))

    def _inputs(self, pos_enu_m: np.ndarray, vel_enu_m_s: np.ndarray,
                accel_enu_m_s2: np.ndarray, dt_s: float, fresh: np.ndarray | None,
                age_s: np.ndarray | None) -> BarrierInputs:
        """Everything up to the candidates (arguments as :meth:`filter`): the states predicted
        to now by their ages, who is fresh, the commands in flight and their windows, the
        eventual velocities, the prediction's sample times and the distance needed."""
        if self._dt is None or abs(dt_s - self._dt) > 1e-12:
            self._setup(dt_s)
        p = self.params
        dt = float(dt_s)
        tau, lat = p.response.lag_s, self._lat
        pos = np.asarray(pos_enu_m, dtype=float)
        vel = np.asarray(vel_enu_m_s, dtype=float)
        u_nom = np.asarray(accel_enu_m_s2, dtype=float)
        finite = np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
        fr = finite if fresh is None else (np.asarray(fresh, dtype=bool) & finite)
        pos = np.where(finite[:, None], pos, 0.0)
        vel = np.where(finite[:, None], vel, 0.0)
        ages = self.age_s if age_s is None else age_s
        aged_out = 0
        if ages is not None:  # telemetry ages: the states predicted to now (the model's)
            age = np.asarray(ages, dtype=float)
            pos, vel, known = self._predict_by_age(pos, vel, age)
            old_ = finite & ~(known & (age <= p.max_age_s))
            aged_out = int(np.count_nonzero(old_ & fr))
            fr = fr & ~old_
        a0 = self._acc
        # commands in flight: sent[-1 - m] (sent m + 1 ticks ago) acts on
        # [L - (m + 1) dt, L - m dt), clipped to the future
        pend = list(self._sent)
        starts = [max(0.0, lat - (m + 1) * dt) for m in range(len(pend))]
        ends = [lat - m * dt for m in range(len(pend))]
        v_eff = vel + tau * a0
        for m, (s, e) in enumerate(zip(starts, ends, strict=True)):
            v_eff = v_eff + pend[-1 - m] * max(0.0, e - s)
        # horizon: both plans must have ended, then the lag's decay
        vm_max = float(np.sqrt(np.square(v_eff).sum(axis=1)).max(initial=0.0))
        a_b_min = float(self._brake_accel_limit(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))
                        .min())
        hold = self._hold  # dt, or longer under loss (BarrierParams.hold_s)
        t_end = (lat + 2.0 * dt + (hold - dt) + (vm_max + p.accel_bound_m_s2 * hold) / a_b_min
                 + dt)
        step = p.sample_s  # chord error bound a_max step^2 / 4, the same every tick
        a_bound = p.accel_bound_m_s2
        chord_err = 2.0 * a_bound * step * step / 8.0  # |a_i - a_j| <= 2 a_max
        need = p.keep_m + self._margin + chord_err + 2.0 * a_bound * tau * tau * math.exp(-7.0)
        # The fallback (both brake) was verified a tick ago (chord >= need); sampled again
        # from a later start its chord can read up to 2 chord_err lower (both chords are within
        # chord_err of the truth). Only a larger shortfall is real (a start closer than keep_m,
        # a model error, a stale obstacle): then a command must do no worse than the fallback.
        tol = 0.0 if self.ticks == 0 else 2.0 * chord_err
        return BarrierInputs(
            dt=dt, tau=tau, lat=lat, hold=hold, pos=pos, vel=vel, a0=a0, u_nom=u_nom,
            u_alt=u_nom @ _TURN_RIGHT, finite=finite, fr=fr, stale=finite & ~fr,
            pend=pend, starts=starts, ends=ends, v_eff=v_eff,
            theta=_sample_times(t_end, step, tau), need=need, tol=tol,
            first_tick=self.ticks == 0, aged_out=aged_out)

    def _decide(self, x: BarrierInputs) -> BarrierDecision:
        """The decision (numpy, the reference): every drone's three candidate paths (nominal
        then brake, turned then brake, brake now), the candidate pairs from the KD-tree and
        their boxes, the escalation to the fixed point."""
        dt, tau, lat, hold = x.dt, x.tau, x.lat, x.hold
        n = self.n
        pos, vel, a0, u_nom, u_alt = x.pos, x.vel, x.a0, x.u_nom, x.u_alt
        theta = x.theta
        ns = len(theta)
        finite, fr, stale, need = x.finite, x.fr, x.stale, x.need
        # the linear part, one dense product: [1, theta, F, pulses of the pending, candidate]
        cols = [np.ones(ns), theta, free_response(theta, tau)]
        xs = [pos, vel, a0]
        for m, (s, e) in enumerate(zip(x.starts, x.ends, strict=True)):
            if e > s:
                cols.append(_pulse(theta, s, e - s, tau))
                xs.append(x.pend[-1 - m])
        base_c = np.stack(cols, axis=1)  # (S, m)
        base = (base_c @ np.stack(xs).reshape(len(xs), -1)).reshape(ns, n, 3)  # (S, N, 3)
        cand = _pulse(theta, lat, hold, tau)  # (S,)
        plan_n, _ = self._plan(x.v_eff + u_nom * hold, lat + hold, theta, dt)
        own = cand[:, None, None] * u_nom[None, :, :]
        plan_a, _ = self._plan(x.v_eff + u_alt * hold, lat + hold, theta, dt)
        traj = np.empty((3, ns, n, 3))  # [nominal then brake, turned then brake, brake now]
        np.add(base, own, out=traj[0])
        traj[0] += plan_n
        np.add(base, cand[:, None, None] * u_alt[None, :, :], out=traj[1])
        traj[1] += plan_a
        plan_b, u_brk = self._plan(x.v_eff, lat, theta, dt)
        np.add(base, plan_b, out=traj[2])
        if stale.any():  # obstacles: pending commands, then none; they drift
            traj[0][:, stale] = base[:, stale] + own[:, stale]
            traj[1][:, stale] = traj[0][:, stale]
            traj[2][:, stale] = traj[0][:, stale]
        # candidate pairs: the KD-tree on the centres of each drone's bounding box (all its
        # candidate paths) at the radius that can hold two boxes within need
        lo = traj.min(axis=(0, 1))
        hi = traj.max(axis=(0, 1))
        ctr = 0.5 * (lo + hi)
        rad = 0.5 * np.sqrt(np.square(hi - lo) @ np.ones(3))
        r_max = float(rad[finite].max(initial=0.0))
        pairs = close_pairs(ctr, need + 2.0 * r_max, mask=finite)
        if len(pairs):  # then the boxes themselves: a pair whose boxes are need apart cannot meet
            a_, b_ = pairs[:, 0], pairs[:, 1]
            sep = np.maximum(np.maximum(lo[b_] - hi[a_], lo[a_] - hi[b_]), 0.0)
            pairs = pairs[np.square(sep) @ np.ones(3) < need * need]
        level = np.zeros(n, dtype=np.intp)  # 0 nominal, 1 turned right, 2 brake
        i, j = (pairs[:, 0], pairs[:, 1]) if len(pairs) else (np.zeros(0, int), np.zeros(0, int))
        npairs = len(pairs)

        def dmin(sel: np.ndarray, li: np.ndarray, lj: np.ndarray) -> np.ndarray:
            """Chord minimum over the horizon of pairs ``sel`` with the choices given."""
            rel = traj[li, :, i[sel]] - traj[lj, :, j[sel]]
            out: np.ndarray = chord_closest_approach(rel[:, :-1], rel[:, 1:]).min(
                axis=1, initial=math.inf)
            return out

        # the fallback (both brake), computed only where a pair fails (or both brake)
        d_bb = np.full(npairs, np.nan)
        tol = x.tol

        def fallback(sel: np.ndarray) -> np.ndarray:
            miss = sel[np.isnan(d_bb[sel])]
            if len(miss):
                two = np.full(len(miss), 2, dtype=np.intp)
                d_bb[miss] = dmin(miss, two, two)
            out: np.ndarray = d_bb[sel]
            return out

        initial = 0
        if x.first_tick:
            initial = int(np.count_nonzero(fallback(np.arange(npairs)) < need))
        allp = np.arange(npairs)
        fixed = stale
        level[stale] = 2  # (their three predictions are the same)
        todo = allp[~(fixed[i] & fixed[j])] if npairs else allp
        d_sent = np.full(npairs, math.inf)
        for _ in range(2 * n + 2):
            if not len(todo):
                break
            dd = dmin(todo, level[i[todo]], level[j[todo]])
            d_sent[todo] = dd
            fail = dd < need - 1e-9
            bad = todo[fail]
            if len(bad):
                fb = fallback(bad)
                thr = np.where(fb < need - tol, fb, need)
                bad = bad[dd[fail] < thr - 1e-9]
            new = np.zeros(n, dtype=bool)
            new[i[bad]] = True
            new[j[bad]] = True
            new &= fr & (level < 2)
            if not new.any():
                break
            level[new] += 1  # escalate: nominal -> turned right -> brake
            touched = new[i] | new[j]
            todo = allp[touched & ~((level[i] == 2) & (level[j] == 2))]
        both = allp[(level[i] == 2) & (level[j] == 2)]
        d_sent[both] = fallback(both)
        known = d_bb[~np.isnan(d_bb)]
        unresolved = int(np.count_nonzero(known < need - tol))
        return BarrierDecision(level, u_brk, npairs, unresolved,
                               float(d_sent.min(initial=math.inf)), initial)

    def _commit(self, x: BarrierInputs, d: BarrierDecision) -> np.ndarray:
        """The commands sent (the brake, the turned nominal or the nominal per drone; stale
        drones keep what they were sent: they are not commanded), the lag's state advanced over
        the tick, the ghost and its history, the statistics; returns the commands."""
        level, fr = d.level, x.fr
        brake = (level == 2) & fr
        turned = (level == 1) & fr
        out = np.where(brake[:, None], d.u_brk, np.where(turned[:, None], x.u_alt, x.u_nom))
        # record what is sent and advance the lag's state over this tick
        tau, dt = x.tau, x.dt
        seq = [*self._sent, out]
        old, cur = seq[0], seq[1]
        a = x.a0
        if tau > 0.0:
            f = self._f
            if f > 0.0:
                a = old + (a - old) * math.exp(-f / tau)
            a = cur + (a - cur) * math.exp(-(dt - f) / tau)
            self._acc = np.where(x.finite[:, None], a, 0.0)
        self._sent.append(out)
        # the ghost (the model's acceleration integrated from zero) over this tick
        gp, gv, ga = self._ghost
        old, cur = np.nan_to_num(old), np.nan_to_num(cur)
        self._hist.append((gp, gv, ga, old, cur))
        if self._f > 0.0:
            gp, gv, ga = advance(gp, gv, ga, old, self._f, tau)
        self._ghost = advance(gp, gv, ga, cur, dt - self._f, tau)
        if x.first_tick:
            self.initial_unsafe_pairs = d.initial_unsafe_pairs
        self.aged_out_drone_ticks += x.aged_out
        self.ticks += 1
        self.braking_drone_ticks += int(brake.sum())
        self.unresolved_pair_ticks += d.unresolved_pairs
        self.min_predicted_m = min(self.min_predicted_m, d.min_sent_m)
        self.last = BarrierStep(brake, turned, d.pairs_checked, d.unresolved_pairs,
                                d.min_sent_m)
        return out


class CompiledBarrierFilter(BarrierFilter):
    """:class:`BarrierFilter` whose decision (:meth:`_decide`: the candidate paths, their
    boxes, the candidate pairs and the escalation) is compiled by numba
    (:func:`showctl.kernel.barrier.decide`, in numpy's order of operations); the inputs and the
    commit are the reference's own. The same commands, statistics and state, bit for bit
    (``tests/kernel/test_barrier_kernel.py``)."""

    def _decide(self, x: BarrierInputs) -> BarrierDecision:
        from showctl.kernel.barrier import decide

        p = self.params
        level, u_brk, npairs, unresolved, low, initial = decide(
            x, float(p.max_accel_m_s2), float(p.max_horizontal_accel_m_s2),
            float(p.max_vertical_accel_m_s2))
        return BarrierDecision(level, u_brk, npairs, unresolved, low, initial)


def barrier_filter(params: BarrierParams, n: int, kernel: str | None = None) -> BarrierFilter:
    """The barrier filter for ``n`` drones: :class:`CompiledBarrierFilter` when the compiled
    kernels are in use (``kernel``, else ``$SHOWCTL_KERNEL``, else numba when installed:
    :func:`showctl.kernel.use_numba`), else the numpy :class:`BarrierFilter`. Both give the
    same commands."""
    from showctl.kernel import use_numba

    cls = CompiledBarrierFilter if use_numba(kernel) else BarrierFilter
    return cls(params, n)


def barrier_params(
    *,
    keep_m: float,
    max_accel_m_s2: float,
    max_horizontal_accel_m_s2: float = math.inf,
    max_vertical_accel_m_s2: float = math.inf,
    lag_s: float = DEFAULT_LAG_S,
    latency_s: float = DEFAULT_LATENCY_S,
    margin_m: float = 0.0,
) -> BarrierParams:
    """:class:`BarrierParams` from plain numbers (m, m/s^2, s)."""
    return BarrierParams(keep_m, max_accel_m_s2, max_horizontal_accel_m_s2,
                         max_vertical_accel_m_s2, VehicleResponse(lag_s, latency_s), margin_m)
