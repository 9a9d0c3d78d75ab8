"""RTL over home, as both firmwares do it: the loiter before landing.

The loop (:mod:`sitl.loop`) flies RTL's climb, its return leg and its landing; what happens in
between, over home, is here, called by each flavour once a tick after the RTL phases moved on:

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


_TIMERS: weakref.WeakKeyDictionary[Emulator, _Timers] = weakref.WeakKeyDictionary()


def _timers(emu: Emulator) -> _Timers:
    got = _TIMERS.get(emu)
    if got is None or len(got.arrived) != emu.n:
        got = _Timers(np.zeros(emu.n, dtype=bool), np.full(emu.n, np.nan),
                      np.zeros(emu.n, dtype=bool))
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


__all__ = ["RtlHome", "ardupilot_rtl_home", "px4_rtl_home", "rtl_over_home"]
