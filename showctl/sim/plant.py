"""The in-process plant: one double integrator per drone (``q' = v``, ``v' = a``).

Two models, show frame ENU (m, m/s, m/s^2):

* :class:`DoubleIntegratorBackend` (the default, the seed paper's): ``a = u``, the commanded
  acceleration held over each step (zero-order hold), integrated exactly; this is what the gains'
  discrete-time check assumes.
* :class:`LaggedDoubleIntegratorBackend`: the same double integrator behind a *vehicle response*
  (:class:`VehicleResponse`): a transport latency ``L`` (the setpoint sent at ``t`` acts from
  ``t + L``) and a first-order velocity-loop lag ``tau``. A velocity loop ``v' = (v_sp - v) / tau``
  tracking a setpoint whose rate is the commanded acceleration ``u`` is, for the acceleration,
  ``a' = (u(t - L) - a) / tau``; that is what is integrated, exactly, for piecewise-constant
  commands (the closed forms :func:`ramp_response` and :func:`free_response`). ``tau = 0`` and
  ``L = 0`` give back the ideal plant exactly. Built ``lossy`` with a loss rate
  (``VehicleResponse.loss``) it also models a lossy link: each observation and each command is
  lost with that probability (independent seeded draws); a vehicle whose command is lost keeps
  the last one it received (the next one received makes up the velocity the lost ones owed),
  and ``states()`` returns each vehicle's last delivered observation, its age in ``age_s``
  (``true_states()``: the truth).

The closed forms are the one copy of the vehicle model: the safety filter
(:mod:`showctl.control.safety`) predicts with the same functions.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from showctl.sim.backend import Setpoints


@dataclass(frozen=True)
class VehicleResponse:
    """How a vehicle carries out an acceleration command.

    Attributes
    ----------
    lag_s
        Time constant ``tau`` of the first-order velocity loop, s (0: none). PX4's multicopter
        velocity loop lags about 0.5 s.
    latency_s
        Transport latency ``L``, s: the loop delay from a measurement to the vehicle acting on
        the setpoint computed from it (downlink + uplink + autopilot), the time since the last
        sample not included (that is each vehicle's telemetry age, known per tick).
    loss
        Probability that one observation, and independently one command, is lost (the link's
        measured loss rate; 0: none). The lagged plant draws the losses (seeded by ``seed``);
        the safety barrier predicts each state forward by its age and adds the longest run of
        lost commands it allows for (:func:`loss_run_ticks`) to ``L``.
    seed
        Seed of the loss draws.
    """

    lag_s: float = 0.0
    latency_s: float = 0.0
    loss: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.lag_s >= 0.0 and math.isfinite(self.lag_s)):
            raise ValueError(f"lag_s: expected a finite number >= 0, got {self.lag_s}")
        if not (self.latency_s >= 0.0 and math.isfinite(self.latency_s)):
            raise ValueError(f"latency_s: expected a finite number >= 0, got {self.latency_s}")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss: expected a number in [0, 1), got {self.loss}")

    @property
    def ideal(self) -> bool:
        """True when the vehicle is the ideal double integrator (no lag, latency or loss)."""
        return self.lag_s == 0.0 and self.latency_s == 0.0 and self.loss == 0.0

    def schedule(self, dt_s: float) -> tuple[int, float]:
        """``(n, f)`` with ``L = n dt + f``, ``0 <= f < dt``: during each tick the command sent
        ``n + 1`` ticks ago acts for ``f`` s, then the one sent ``n`` ticks ago."""
        n = int(math.floor(self.latency_s / dt_s + 1e-9))
        f = max(0.0, self.latency_s - n * dt_s)
        if f < 1e-12:
            f = 0.0
        return n, f


LOSS_QUANTILE = 1e-3
"""Probability a run of lost packets may exceed the bound :func:`loss_run_ticks` gives (p99.9)."""


def loss_run_ticks(loss: float, quantile: float = LOSS_QUANTILE) -> int:
    """Longest run of consecutive lost packets at the ``1 - quantile`` level, i.i.d. loss: the
    smallest ``m >= 0`` with ``loss^(m + 1) <= quantile`` (a run of ``m + 1`` or more follows a
    delivered packet with probability ``loss^(m + 1)``). 20 % loss: 4 (p99.9 inter-arrival gap
    5 periods); no loss: 0."""
    if loss <= 0.0:
        return 0
    return max(0, math.ceil(math.log(quantile) / math.log(loss) - 1e-12) - 1)


def ramp_response(t_s: np.ndarray, lag_s: float) -> np.ndarray:
    """Position response to a unit acceleration command switched on at ``t = 0`` (at rest):
    ``t^2/2 - tau t + tau^2 (1 - exp(-t/tau))`` for ``t > 0``, 0 before (m per m/s^2)."""
    t: np.ndarray = np.maximum(np.asarray(t_s, dtype=float), 0.0)
    if lag_s <= 0.0:
        out: np.ndarray = 0.5 * t * t
        return out
    tau = lag_s
    res: np.ndarray = 0.5 * t * t - tau * t + tau * tau * (-np.expm1(-t / tau))
    return res


def free_response(t_s: np.ndarray, lag_s: float) -> np.ndarray:
    """Position response to an initial acceleration ``a0 = 1`` with no command (it decays
    with ``tau``): ``tau t - tau^2 (1 - exp(-t/tau))`` (0 without lag), m per m/s^2."""
    t: np.ndarray = np.maximum(np.asarray(t_s, dtype=float), 0.0)
    if lag_s <= 0.0:
        return np.zeros_like(t)
    tau = lag_s
    out: np.ndarray = tau * t - tau * tau * (-np.expm1(-t / tau))
    return out


def advance(
    pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, cmd: np.ndarray, h_s: float, lag_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact state after ``h_s`` seconds of a constant command ``cmd`` (``(N, 3)`` each).

    ``a' = (cmd - a) / tau`` (``a = cmd`` at once without lag), ``v' = a``, ``q' = v``.
    """
    if h_s <= 0.0:
        return pos, vel, acc
    if lag_s <= 0.0:
        return pos + vel * h_s + (0.5 * h_s * h_s) * cmd, vel + cmd * h_s, cmd
    tau = lag_s
    e = -math.expm1(-h_s / tau)  # 1 - exp(-h/tau)
    d = acc - cmd
    acc2 = cmd + d * (1.0 - e)
    vel2 = vel + cmd * h_s + d * (tau * e)
    pos2 = pos + vel * h_s + (0.5 * h_s * h_s) * cmd + d * (tau * (h_s - tau * e))
    return pos2, vel2, acc2


def advance_each(
    pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, cmd: np.ndarray, h_s: np.ndarray,
    lag_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`advance` with one duration per row: ``h_s`` ``(N,)`` s (``>= 0``)."""
    h = np.maximum(np.asarray(h_s, dtype=float), 0.0)[:, None]
    if lag_s <= 0.0:
        return pos + vel * h + (0.5 * h * h) * cmd, vel + cmd * h, np.where(h > 0, cmd, acc)
    tau = lag_s
    e = -np.expm1(-h / tau)
    d = acc - cmd
    return (pos + vel * h + (0.5 * h * h) * cmd + d * (tau * (h - tau * e)),
            vel + cmd * h + d * (tau * e), cmd + d * (1.0 - e))


class DoubleIntegratorBackend:
    """In-process double integrators, one per drone.

    Parameters
    ----------
    pos_enu_m
        ``(N, 3)`` initial positions, m.
    vel_enu_m_s
        ``(N, 3)`` initial velocities, m/s (zeros when None).
    dt_s
        Step, s: each :meth:`send` advances the state by ``dt_s`` with the acceleration held.
    """

    def __init__(
        self, pos_enu_m: np.ndarray, vel_enu_m_s: np.ndarray | None = None, *, dt_s: float
    ) -> None:
        self.pos = np.array(pos_enu_m, dtype=float)
        self.vel = np.zeros_like(self.pos) if vel_enu_m_s is None else np.array(vel_enu_m_s,
                                                                                   dtype=float)
        self.dt_s = float(dt_s)

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """``(pos_enu_m, vel_enu_m_s)``, each ``(N, 3)`` (fresh arrays every step)."""
        return self.pos, self.vel

    def send(self, setpoints: Setpoints) -> None:
        """Hold ``setpoints.accel_enu_m_s2`` over one step (exact integration)."""
        a = setpoints.accel_enu_m_s2
        dt = self.dt_s
        self.pos = self.pos + self.vel * dt + (0.5 * dt * dt) * a
        self.vel = self.vel + a * dt


class LaggedDoubleIntegratorBackend:
    """Double integrators behind a :class:`VehicleResponse` (latency, first-order lag).

    Each :meth:`send` queues the commanded acceleration and advances the vehicles by one step:
    the command sent ``n + 1`` steps ago acts for the first ``f`` s of the step, the one sent
    ``n`` steps ago for the rest (``L = n dt + f``); before any command has arrived the command
    is zero (hover). Integrated exactly (:func:`advance`).

    With ``lossy`` and ``response.loss > 0``, each step every vehicle's command is lost with
    that probability
    (it keeps the last command it received, and the next one it receives also makes up the
    velocity the lost ones would have changed, as a full-state setpoint carrying the commanded
    velocity does) and so is its new observation: :meth:`states`
    returns the last delivered one and ``age_s`` its age (s, 0 when fresh), :meth:`true_states`
    the truth; the draws are seeded with ``response.seed``.

    Parameters
    ----------
    pos_enu_m, vel_enu_m_s
        ``(N, 3)`` initial state (velocities zero when None).
    dt_s
        Step, s.
    response
        The vehicle response.
    lossy
        Drop observations and commands at ``response.loss`` (else the link is perfect).
    """

    def __init__(
        self,
        pos_enu_m: np.ndarray,
        vel_enu_m_s: np.ndarray | None = None,
        *,
        dt_s: float,
        response: VehicleResponse,
        lossy: bool = False,
    ) -> None:
        self.pos = np.array(pos_enu_m, dtype=float)
        self.vel = np.zeros_like(self.pos) if vel_enu_m_s is None else np.array(vel_enu_m_s,
                                                                                   dtype=float)
        self.acc = np.zeros_like(self.pos)
        self.dt_s = float(dt_s)
        self.response = response
        self._n, self._f = response.schedule(self.dt_s)
        zero = np.zeros_like(self.pos)
        self._queue: deque[np.ndarray] = deque([zero] * (self._n + 1), maxlen=self._n + 2)
        self.loss = float(response.loss) if lossy else 0.0
        self._rng = np.random.default_rng(response.seed)
        self._received = zero.copy()
        self._owed = zero.copy()
        self._obs_pos, self._obs_vel = self.pos, self.vel
        self.age_s = np.zeros(len(self.pos))
        """``(N,)`` age of each observation :meth:`states` returns, s."""
        self.commands_lost = 0
        self.observations_lost = 0

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """``(pos_enu_m, vel_enu_m_s)``, each ``(N, 3)``: the last delivered observations."""
        return self._obs_pos, self._obs_vel

    def true_states(self) -> tuple[np.ndarray, np.ndarray]:
        """``(pos_enu_m, vel_enu_m_s)``, each ``(N, 3)``: the truth (what :meth:`states` gives
        without loss)."""
        return self.pos, self.vel

    def send(self, setpoints: Setpoints) -> None:
        """Queue ``setpoints.accel_enu_m_s2`` and advance one step."""
        cmd = np.array(setpoints.accel_enu_m_s2, dtype=float)
        if self.loss > 0.0:  # a lost command: the vehicle keeps the last one it received
            lost = self._rng.random(len(cmd)) < self.loss
            self.commands_lost += int(lost.sum())
            # the next one received carries what the lost ones changed (a full-state setpoint
            # carries the commanded velocity): the velocity they owed is made up in one step
            act = np.where(lost[:, None], self._received, cmd + self._owed)
            self._owed = np.where(lost[:, None], self._owed + cmd - act, 0.0)
            self._received = np.where(lost[:, None], self._received, cmd)
            cmd = act
        self._queue.append(cmd)
        # queue[-1] was sent now, queue[-1 - n] n steps ago, queue[-2 - n] n + 1 steps ago
        old, cur = self._queue[-2 - self._n], self._queue[-1 - self._n]
        tau, f, dt = self.response.lag_s, self._f, self.dt_s
        p, v, a = self.pos, self.vel, self.acc
        if f > 0.0:
            p, v, a = advance(p, v, a, old, f, tau)
        self.pos, self.vel, self.acc = advance(p, v, a, cur, dt - f, tau)
        if self.loss > 0.0:  # a lost observation: the last delivered one ages
            got = self._rng.random(len(self.pos)) >= self.loss
            self.observations_lost += int(np.count_nonzero(~got))
            self._obs_pos = np.where(got[:, None], self.pos, self._obs_pos)
            self._obs_vel = np.where(got[:, None], self.vel, self._obs_vel)
            self.age_s = np.where(got, 0.0, self.age_s + dt)
        else:
            self._obs_pos, self._obs_vel = self.pos, self.vel


def make_plant(
    pos_enu_m: np.ndarray, *, dt_s: float, response: VehicleResponse | None = None,
    lossy: bool = False,
) -> DoubleIntegratorBackend | LaggedDoubleIntegratorBackend:
    """The ideal plant when ``response`` is None or ideal (its loss counted only if ``lossy``),
    else the lagged one (dropping observations and commands at ``response.loss`` if
    ``lossy``)."""
    if response is None or (response.lag_s == 0.0 and response.latency_s == 0.0
                            and not (lossy and response.loss > 0.0)):
        return DoubleIntegratorBackend(pos_enu_m, dt_s=dt_s)
    return LaggedDoubleIntegratorBackend(pos_enu_m, dt_s=dt_s, response=response, lossy=lossy)
