"""The show clock and setpoint generation (pure: no sockets; the clock's readings are passed in).

* :class:`TickClock`: fixed-rate ticks that never try to catch up after an overrun, and the
  measured periods and work per tick.
* :func:`show_setpoints`: the formation controller's setpoints for the drones in consensus, zero
  for stale ones (told to stop where they are, not to go on at their last velocity), the show's
  LED colours.
* :func:`full_state_setpoints`: ``--setpoint full-state``: the law on the measured states
  (predicted by their telemetry age) integrated into the commanded state of
  :mod:`showctl.flight.commanded`, streamed ahead by each vehicle's response lag.
* :func:`steer_setpoints`: the takeoff's velocity setpoints towards the start positions, straight
  up below ``safety.min_nav_altitude_m``.

All positions are show frame ENU, m (lifted by ``altitude_m``); velocities m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from showctl.control import FormationController
from showctl.flight.commanded import CommandedState, FullStateSetpoints, predict_measured
from showctl.show.model import Show
from showctl.sim.backend import Setpoints

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

STEER_GAIN_1_S = 0.8
"""Horizontal velocity per metre of error while steering to the start, 1/s."""
STEER_MAX_HORIZONTAL_M_S = 2.0
"""Horizontal speed cap while steering to the start, m/s."""
CLIMB_GAIN_1_S = 1.0
"""Vertical velocity per metre of height error, 1/s."""


@dataclass
class TickClock:
    """Ticks every ``dt_s`` from ``start_s``; an overrun restarts the schedule (no catch-up).

    Attributes
    ----------
    periods_s
        Measured time between consecutive ticks, s.
    work_s
        Time from a tick's start to the end of its work, s.
    """

    dt_s: float
    start_s: float
    next_s: float = 0.0
    last_s: float | None = None
    periods_s: list[float] = field(default_factory=list)
    work_s: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.next_s = self.start_s

    def tick(self, now_s: float) -> float:
        """Record a tick at ``now_s``; returns the time since ``start_s``, s."""
        if self.last_s is not None:
            self.periods_s.append(now_s - self.last_s)
        self.last_s = now_s
        return now_s - self.start_s

    def done(self, tick_s: float, now_s: float) -> float:
        """The tick that began at ``tick_s`` finished its work at ``now_s``; returns when the
        next one is due (clock s)."""
        self.work_s.append(now_s - tick_s)
        self.next_s += self.dt_s
        if self.next_s < now_s - self.dt_s:  # overrun: do not try to catch up
            self.next_s = now_s
        return self.next_s


def show_setpoints(
    controller: FormationController,
    show: Show,
    t_s: float,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    dt_s: float,
    *,
    lift_m: FloatArray,
    active: BoolArray,
    stale: BoolArray,
) -> Setpoints:
    """The show's setpoints at show time ``t_s``.

    Parameters
    ----------
    pos_m, vel_m_s
        ``(N, 3)`` measured (stale rows predicted) positions, lifted, and velocities.
    lift_m
        ``(3,)`` the show's lift ``(0, 0, altitude_m)`` (the controller works unlifted).
    active
        ``(N,)`` drones in consensus (flying the show and fresh).
    stale
        ``(N,)`` drones told to stop (zero velocity and acceleration).
    """
    sp = controller.step(t_s, pos_m - lift_m, vel_m_s, dt_s, active=active)
    if stale.any():
        hold = stale[:, None]
        sp = Setpoints(
            np.where(hold, 0.0, sp.accel_enu_m_s2),
            np.where(hold, 0.0, sp.vel_enu_m_s),
            sp.rgb,
        )
    if sp.rgb is None and show.lights is not None:
        sp = Setpoints(sp.accel_enu_m_s2, sp.vel_enu_m_s, show.lights.rgb(t_s))
    return sp


def full_state_setpoints(
    commanded: CommandedState,
    controller: FormationController,
    show: Show,
    t_s: float,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    age_s: FloatArray,
    dt_s: float,
    *,
    lift_m: FloatArray,
    active: BoolArray,
    stale: BoolArray,
) -> FullStateSetpoints:
    """The show's full-state setpoints at show time ``t_s`` (see :mod:`showctl.flight.commanded`).

    Parameters
    ----------
    pos_m, vel_m_s
        ``(N, 3)`` measured positions (lifted; stale rows predicted) and velocities.
    dt_s
        The loop period, s (the commanded state integrates over the show time since its last
        tick, :attr:`CommandedState.step_s`).
    age_s
        ``(N,)`` telemetry age of each position, s (compensated up to 0.5 s; with ``method:
        barrier`` the measured states' filter predicts each one to now by its age itself).
    active, stale
        ``(N,)`` drones in consensus / told to stop (they get a zero velocity).
    """
    x = predict_measured(pos_m, vel_m_s, age_s, stale)
    law_p, law_v, resynced = commanded.sync(x, vel_m_s, active, t_s)
    # the law over the tick's actual step: a late tick (an overrun, a loaded machine) must not
    # leave the commanded state behind the show clock
    sp = show_setpoints(controller, show, t_s, law_p, law_v, commanded.step_s, lift_m=lift_m,
                        active=active, stale=stale)
    if commanded.filter is not None:  # the barrier predicts each measured state by its age
        commanded.filter.age_s = np.where(stale, 0.0, np.nan_to_num(age_s, nan=np.inf))
    acc = commanded.advance(sp.accel_enu_m_s2, pos_m, vel_m_s, lift_m)
    pos_s, vel_s = commanded.lead(acc)
    live = commanded.live
    return FullStateSetpoints(
        np.where(live[:, None], pos_s, np.nan),
        np.where(live[:, None], vel_s, 0.0),
        acc,
        commanded.pos_m.copy(),
        np.where(live[:, None], commanded.vel_m_s, 0.0),
        live.copy(),
        resynced,
        sp.rgb,
    )


def steer_setpoints(
    pos_m: FloatArray,
    targets_m: FloatArray,
    ground_z_m: FloatArray,
    climbing: BoolArray,
    *,
    climb_speed_m_s: float,
    max_horizontal_speed_m_s: float,
    min_nav_altitude_m: float,
    bias_m_s: FloatArray | None = None,
) -> Setpoints:
    """Velocity setpoints steering ``(N, 3)`` positions to ``targets_m`` (show frame, lifted).

    ``climbing`` drones lower than ``min_nav_altitude_m`` above ``ground_z_m`` get no sideways
    motion; the vertical speed is capped at ``climb_speed_m_s``, the horizontal one at
    ``min(2 m/s, max_horizontal_speed_m_s)``. Unknown positions give zero. ``bias_m_s``
    ``(N, 3)``: each vehicle's velocity-estimate bias
    (:class:`~showctl.flight.commanded.VelocityBias`), added so that a vehicle flying on a biased
    estimate still settles on its start (without it PX4 SIH holds ``b / 0.8`` off: 0.3 m for its
    0.22 m/s walk).
    """
    n = len(pos_m)
    err = targets_m - pos_m
    v_xy_max = min(STEER_MAX_HORIZONTAL_M_S, max_horizontal_speed_m_s)
    v = np.zeros((n, 3))
    v[:, :2] = STEER_GAIN_1_S * err[:, :2]
    nrm = np.linalg.norm(v[:, :2], axis=1, keepdims=True)
    v[:, :2] *= np.minimum(1.0, v_xy_max / np.maximum(nrm, 1e-9))
    low = (pos_m[:, 2] - ground_z_m) < min_nav_altitude_m
    v[low & climbing, :2] = 0.0  # no sideways motion close to the ground while climbing
    v[:, 2] = np.clip(CLIMB_GAIN_1_S * err[:, 2], -climb_speed_m_s, climb_speed_m_s)
    if bias_m_s is not None:
        v = v + np.nan_to_num(bias_m_s)
    return Setpoints(np.zeros((n, 3)), np.nan_to_num(v), None)
