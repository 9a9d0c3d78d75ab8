"""RTL as both firmwares fly it: the return leg and the loiter over home before landing.

The loop (:mod:`sitl.loop`) flies RTL's climb and its landing. The return leg (a straight line
home at the cruise speed: PX4 ``MPC_XY_CRUISE``, ArduCopter ``RTL_SPEED`` or ``WPNAV_SPEED``) is
:func:`rtl_return_leg`, called by each flavour when the loop builds the command; what happens
over home is :func:`rtl_over_home`, called once a tick after the RTL phases moved on:

* PX4 v1.16 (Return mode): on arrival descend to ``RTL_DESCEND_ALT`` above home (if lower than
  the return height), wait ``RTL_LAND_DELAY`` s there (-1: loiter, never land), then land.
* ArduCopter 4.7 (RTL): on arrival loiter ``RTL_LOIT_TIME`` ms at the return height, then the
  final descent: land (``RTL_ALT_FINAL`` 0) or descend to ``RTL_ALT_FINAL`` cm and hover.

The flavour passes the per-vehicle values in SI units (:class:`RtlHome`). While a vehicle waits
its RTL phase is held at 1 ("return": hold home x-y at ``rtl_alt_m``), so the loop's command is
the hover over home and no landing is reported.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sitl.state import Behaviour

if TYPE_CHECKING:
    from sitl.emulator import Emulator
    from sitl.vehicle import Command

AT_ALTITUDE_M = 0.3
"""The wait starts once the vehicle is this close to its loiter height, m."""


@dataclass(frozen=True)
class RtlHome:
    """What each vehicle does over home (``(N,)`` arrays, SI units, world heights above home).

    Attributes
    ----------
    loiter_alt_m
        Loiter height above home (inf: at the return height), m.
    wait_s
        Loiter time before the final descent, s (inf: never descend).
    final_alt_m
        After the wait: 0 lands, a positive height above home hovers there, m.
    """

    loiter_alt_m: np.ndarray
    wait_s: np.ndarray
    final_alt_m: np.ndarray


@dataclass
class _Timers:
    arrived: np.ndarray  # vehicle reached home in this RTL
    wait_from_s: np.ndarray  # when its wait began (nan: not yet)
    final: np.ndarray  # its final descent began
    leg: np.ndarray  # on its return leg (RTL phase 1)
    carrot: np.ndarray  # (N, 2) the leg's moving target
    carrot_v: np.ndarray  # its speed, m/s


_TIMERS: weakref.WeakKeyDictionary[Emulator, _Timers] = weakref.WeakKeyDictionary()


def _timers(emu: Emulator) -> _Timers:
    got = _TIMERS.get(emu)
    if got is None or len(got.arrived) != emu.n:
        got = _Timers(np.zeros(emu.n, dtype=bool), np.full(emu.n, np.nan),
                      np.zeros(emu.n, dtype=bool), np.zeros(emu.n, dtype=bool),
                      np.zeros((emu.n, 2)), np.zeros(emu.n))
        _TIMERS[emu] = got
    return got


def rtl_over_home(emu: Emulator, t: float, home: RtlHome) -> None:
    """Hold the vehicles that reached home in RTL for their loiter, then let them land."""
    f, fl = emu.fleet, emu.flavor
    tm = _timers(emu)
    rtl = fl.behaviour_of[f.mode] == Behaviour.RTL
    reset = ~rtl | (f.rtl_phase == 0) | ~f.armed
    tm.arrived[reset] = False
    tm.wait_from_s[reset] = np.nan
    tm.final[reset] = False
    new = rtl & (f.rtl_phase == 2) & ~tm.arrived & ~tm.final
    if np.any(new):
        tm.arrived[new] = True
        loiter = f.home_enu_m[new, 2] + home.loiter_alt_m[new]
        f.rtl_alt_m[new] = np.minimum(f.rtl_alt_m[new], loiter)
    waiting = rtl & tm.arrived & ~tm.final
    if not np.any(waiting):
        return
    at_alt = waiting & np.isnan(tm.wait_from_s) & (
        np.abs(f.kin.pos_enu_m[:, 2] - f.rtl_alt_m) < AT_ALTITUDE_M)
    tm.wait_from_s[at_alt] = t
    started = waiting & ~np.isnan(tm.wait_from_s)
    done = started & (t - np.where(started, tm.wait_from_s, t) >= home.wait_s)
    hover = done & (home.final_alt_m > 0)
    if np.any(hover):  # ArduCopter RTL_ALT_FINAL: descend to it and stay
        f.rtl_alt_m[hover] = f.home_enu_m[hover, 2] + home.final_alt_m[hover]
    land = done & ~hover
    tm.final[land] = True
    hold = waiting & ~land
    f.rtl_phase[hold] = 1
    f.hold_pos_enu_m[hold, 0:2] = f.home_enu_m[hold, 0:2]
    f.rtl_phase[land] = 2


def rtl_return_leg(emu: Emulator, cmd: Command, speed_m_s: np.ndarray,
                   accel_m_s2: float) -> None:
    """The return leg as the firmwares fly it: a straight line home at the cruise speed
    (trapezoidal: accelerating and stopping at ``accel_m_s2``), not a position step. Replaces
    the loop's command of the vehicles on their leg (RTL phase 1) by a target moving home with
    its velocity as feed-forward."""
    f, fl = emu.fleet, emu.flavor
    tm = _timers(emu)
    ret = (fl.behaviour_of[f.mode] == Behaviour.RTL) & (f.rtl_phase == 1) & f.armed
    fresh = ret & ~tm.leg
    tm.carrot[fresh] = f.kin.pos_enu_m[fresh, 0:2]
    tm.carrot_v[fresh] = 0.0
    tm.leg[:] = ret
    if not np.any(ret):
        return
    dt = emu.dt_s
    leg = f.home_enu_m[:, 0:2] - tm.carrot
    dist = np.hypot(leg[:, 0], leg[:, 1])
    cruise = np.broadcast_to(speed_m_s, dist.shape)
    v = np.minimum(np.minimum(cruise, tm.carrot_v + accel_m_s2 * dt),
                   np.sqrt(2.0 * accel_m_s2 * dist))
    step = np.minimum(v * dt, dist)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(dist[:, None] > 1e-9, leg / dist[:, None], 0.0)
    tm.carrot[ret] += unit[ret] * step[ret, None]
    tm.carrot_v[ret] = v[ret]
    cmd.pos_enu_m[ret, 0:2] = tm.carrot[ret]
    cmd.use_pos[ret, 0:2] = True
    cmd.use_vel[ret, 0:2] = True
    cmd.vel_enu_m_s[ret, 0:2] = unit[ret] * v[ret, None]


def px4_rtl_home(emu: Emulator, t: float) -> RtlHome:
    """PX4's ``RTL_DESCEND_ALT`` (m) and ``RTL_LAND_DELAY`` (s; -1: never land)."""
    p = emu.params
    delay = p.column("RTL_LAND_DELAY", t)
    return RtlHome(p.column("RTL_DESCEND_ALT", t), np.where(delay < 0, np.inf, delay),
                   np.zeros(emu.n))


def ardupilot_rtl_home(emu: Emulator, t: float) -> RtlHome:
    """ArduCopter's ``RTL_LOIT_TIME`` (ms) at the return height, then ``RTL_ALT_FINAL`` (cm)."""
    p = emu.params
    return RtlHome(np.full(emu.n, np.inf), p.column("RTL_LOIT_TIME", t) / 1000.0,
                   p.column("RTL_ALT_FINAL", t) / 100.0)


__all__ = ["RtlHome", "ardupilot_rtl_home", "px4_rtl_home", "rtl_over_home", "rtl_return_leg"]
