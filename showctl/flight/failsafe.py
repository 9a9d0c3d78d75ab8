"""The vehicles' own link-loss failsafe: the show's policy as firmware parameters, and its forecast.

When the ground station goes silent (fly killed, the radio down) each vehicle is on its own. The
show's ``safety.link_loss`` names what every vehicle then does by itself:

* ``rtl``: a *layered return*. After ``timeout_s`` without setpoints each vehicle climbs
  straight up to its own return height, flies home (its own takeoff spot) at that height, waits
  over home until every vehicle is home, and lands there. The return heights are designed per
  show (:func:`design_rtl`): one per vehicle, on the grid ``rtl_base_m + k rtl_step_m`` above
  home, never below the vehicle's highest point in the show (so every climb is straight up from
  where it is, in the vertical order the drones already have, and no climb crosses another
  drone), each the lowest that keeps the vehicle's whole return at least ``safety.min_distance_m``
  from every vehicle layered before it, the show's loss moments all simulated. The wait over home
  (PX4 ``RTL_LAND_DELAY``, ArduCopter ``RTL_LOIT_TIME``) is the spread of the arrivals plus a
  margin, so no vehicle descends through a layer another still flies in, and the descents end on
  the takeoff spots, which are as far apart as the show's ground grid. Safe for stacked drones
  (a sphere, a vertical picture), which ``land`` is not. Where one set of heights cannot keep
  the show's distance (stacked drones change their vertical order between formations), one set
  per *window* (a window from each formation's arrival, :class:`RtlPlan`), switched in flight by
  :class:`RtlSwitch` (PARAM_SET of the return height at each window's start; both firmwares read
  it when they enter RTL); the forecast holds each vehicle at its old or its new height while a
  switch may run (:data:`SWITCH_S`).
* ``land``: stop following the stale setpoint after ``timeout_s`` and land where it is, straight
  down. Each drone stays in its own column: for a planar show this is the shortest way down, but
  stacked drones come down in one column onto each other.

Parameters (set with PARAM_SET, verified by reading them back; PX4 v1.16 and ArduCopter 4.7
parameter references):

* PX4: ``COM_OF_LOSS_T`` (s without offboard setpoints before the failsafe acts),
  ``COM_OBL_RC_ACT`` (4 Land, 3 Return); ``rtl``: ``RTL_RETURN_ALT`` (m above home: climb to it
  if lower, return at it), ``RTL_DESCEND_ALT`` (m above home: the loiter height over home; set
  to the return height, so no descent before the wait), ``RTL_LAND_DELAY`` (s of loiter before
  landing), ``RTL_CONE_ANG`` (0: the return-altitude cone around home is off; with a cone a
  vehicle near home would return lower than its layer).
* ArduCopter: ``GUID_TIMEOUT`` (s without GUIDED targets: brake and hold), ``FS_GCS_ENABLE``
  (5 Land, 1 RTL), ``FS_GCS_TIMEOUT`` (s without a ground-station HEARTBEAT); ``rtl``:
  ``RTL_ALT`` (cm above home: climb to it if lower), ``RTL_CLIMB_MIN`` (0 cm), ``RTL_CONE_SLOPE``
  (0: cone off), ``RTL_LOIT_TIME`` (ms of loiter over home before the final descent),
  ``RTL_ALT_FINAL`` (0: land).

:func:`forecast_link_loss` simulates a total loss at every moment of a (simulated) flight and
returns the worst: the moment, the pair and the minimum distance that follows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

if TYPE_CHECKING:
    from showctl.link.params import FleetParams
    from showctl.show.model import Show
    from showctl.vehicle_status import VehicleStatus

FloatArray = npt.NDArray[np.float64]

LinkLossAction = Literal["land", "rtl"]

PX4_OFFBOARD_LOSS_EXTRA_S = 0.2
"""PX4 acts this long after ``COM_OF_LOSS_T`` (the commander's check period, as measured)."""
LAND_SPEED_HIGH_M_S = 1.5
"""Descent above :data:`LAND_ALT_LOW_M` (PX4 MPC_Z_VEL_MAX_DN, ArduCopter WPNAV_SPEED_DN), m/s."""
LAND_ALT_LOW_M = 10.0
"""Below this height the descent slows (PX4 MPC_LAND_ALT1, ArduCopter LAND_ALT_LOW), m."""
LAND_SPEED_LOW_M_S = {"px4": 0.7, "ardupilot": 0.5}
"""Final descent (PX4 MPC_LAND_SPEED, ArduCopter LAND_SPEED), m/s."""
GCS_HEARTBEAT_S = 0.25
"""fly's ground-station HEARTBEAT period, s: the link's
:data:`showctl.link.fleet.GCS_HEARTBEAT_PERIOD_S` (restated, not imported: this module plans and
opens no sockets; a test holds the two equal)."""
GCS_FAILSAFE_MIN_S = 3.0
"""The shortest FS_GCS_TIMEOUT fly sets, s: twelve HEARTBEAT periods, so that neither a lossy link
(all twelve lost in a row: 0.2^12 at 20 % loss) nor a short TCP drop and its reconnect (which
may swallow one or two) looks like a lost ground station."""
RTL_MARGIN_M = 0.5
"""The layered return keeps this much more than ``safety.min_distance_m`` (tracking error), m."""
RTL_CLIMB_MARGIN_M = 1.0
"""A return height is at least this far above the vehicle's highest point in the show, m (so
the firmware always climbs to it: a vehicle above its return height would return where it is)."""
RTL_WAIT_MARGIN_S = 5.0
"""The wait over home exceeds the forecast spread of the arrivals by this much, s."""
SWITCH_S = 4.0
"""The time a switch of return heights (one PARAM_SET and its echo per vehicle, re-sent while
unanswered) may take in flight, s: the forecast and the design hold a vehicle at its old or its
new height for this long after a window starts."""
RTL_MAX_WAIT_S = 60.0
"""Longest wait over home (ArduCopter RTL_LOIT_TIME's range is 0-60000 ms), s."""
ARRIVED_M = 1.0
"""A returning vehicle is home within this horizontal distance (the firmware's acceptance), m."""


@dataclass(frozen=True)
class FirmwareModel:
    """How one firmware carries out its failsafe, as the forecast models it.

    Attributes
    ----------
    climb_m_s
        RTL climb speed (PX4 MPC_Z_VEL_MAX_UP 3 m/s; ArduCopter WPNAV_SPEED_UP 2.5 m/s), m/s.
    cruise_m_s
        RTL return speed (PX4 MPC_XY_CRUISE 5 m/s; ArduCopter RTL_SPEED 0 -> WPNAV_SPEED
        10 m/s), m/s.
    kp_pos_per_s
        Position-loop gain: the climb slows as ``kp * distance`` near its height, 1/s.
    land_low_m_s
        Final descent below :data:`LAND_ALT_LOW_M`, m/s.
    accel_m_s2
        The return leg accelerates and stops at this (PX4 MPC_ACC_HOR_MAX, ArduCopter
        WPNAV_ACCEL, the emulator's defaults), m/s^2: a trapezoid, straight home.
    """

    climb_m_s: float
    cruise_m_s: float
    kp_pos_per_s: float
    land_low_m_s: float
    accel_m_s2: float = 5.0


FIRMWARE: dict[str, FirmwareModel] = {
    "px4": FirmwareModel(3.0, 5.0, 1.21, LAND_SPEED_LOW_M_S["px4"], 5.0),
    "ardupilot": FirmwareModel(2.5, 10.0, 0.584, LAND_SPEED_LOW_M_S["ardupilot"], 2.5),
}
"""The firmware models (position gains as fitted to the recorded traces)."""


@dataclass(frozen=True)
class LinkLossPolicy:
    """What each vehicle does by itself when the ground station is lost.

    Attributes
    ----------
    action
        ``rtl`` or ``land`` (module docstring).
    timeout_s
        Seconds without setpoints before the vehicle stops following the last one.
    rtl_base_m, rtl_step_m
        ``rtl``: the return heights are on the grid ``rtl_base_m + k rtl_step_m`` above home, m.
    """

    action: LinkLossAction = "land"
    timeout_s: float = 1.0
    rtl_base_m: float = 15.0
    rtl_step_m: float = 3.0


DEFAULT_ACTION: LinkLossAction = "rtl"
"""The policy of a show whose file names no ``safety.link_loss.action``: the layered return,
the one that keeps stacked drones apart (``land`` brings them down onto each other); for a
planar show both keep the show's distances."""


def policy_of(show: object) -> LinkLossPolicy:
    """The show's ``safety.link_loss`` as a policy (:data:`DEFAULT_ACTION` without one)."""
    spec = getattr(getattr(show, "safety", None), "link_loss", None)
    if spec is None:
        return LinkLossPolicy(action=DEFAULT_ACTION)
    if isinstance(spec, LinkLossPolicy):
        return spec
    return LinkLossPolicy(
        action=getattr(spec, "action", DEFAULT_ACTION),
        timeout_s=float(getattr(spec, "timeout_s", 1.0)),
        rtl_base_m=float(getattr(spec, "rtl_base_m", 15.0)),
        rtl_step_m=float(getattr(spec, "rtl_step_m", 3.0)),
    )


@dataclass(frozen=True)
class RtlWindow:
    """One window of a layered return: from ``start_s`` (show time, s; fly sends the heights
    then) the return height of each drone above its home, ``altitudes_m`` ``(N,)`` m."""

    start_s: float
    altitudes_m: FloatArray


@dataclass(frozen=True)
class RtlPlan:
    """The layered return of every vehicle.

    Attributes
    ----------
    altitudes_m
        ``(N,)`` return height of each drone above its home, m (show drone order): the first
        window's, set before arming.
    land_delay_s
        The wait over home before landing, s (every vehicle and window the same).
    windows
        Per-formation heights (empty: one set for the whole show): window ``w`` holds from its
        ``start_s``; fly sends its heights then (PARAM_SET), and the switch may take up to
        ``switch_s``, during which a vehicle may hold the old or the new height.
    switch_s
        The time a switch may take, s.
    """

    altitudes_m: FloatArray
    land_delay_s: float
    windows: tuple[RtlWindow, ...] = ()
    switch_s: float = 0.0

    def window_at(self, t_s: float) -> int:
        """The window in force at show time ``t_s`` (its switch begun), 0 without windows."""
        w = 0
        for k, win in enumerate(self.windows):
            if win.start_s <= t_s + 1e-9:
                w = k
        return w

    def heights_at(self, t_s: float) -> tuple[FloatArray, FloatArray | None]:
        """``(new, old)``: the heights in force at ``t_s`` and, while its switch may still run,
        the window's before (None otherwise), ``(N,)`` m."""
        if not self.windows:
            return self.altitudes_m, None
        w = self.window_at(t_s)
        new = self.windows[w].altitudes_m
        if w > 0 and t_s < self.windows[w].start_s + self.switch_s - 1e-9:
            return new, self.windows[w - 1].altitudes_m
        return new, None

    @property
    def descend_m(self) -> FloatArray:
        """``(N,)`` PX4 ``RTL_DESCEND_ALT`` per drone: its highest return height over the windows
        (set once: a vehicle never descends over home before its wait, whichever window's height
        it returned at; PX4 loiters at the lower of the two), m."""
        if not self.windows:
            return self.altitudes_m
        out: FloatArray = np.max(np.stack([w.altitudes_m for w in self.windows]), axis=0)
        return out

    def rows(self) -> list[dict[str, object]]:
        """The windows for a report: ``[{start_s, altitudes_m}]`` (one row without windows)."""
        wins = self.windows or (RtlWindow(0.0, self.altitudes_m),)
        return [{"start_s": float(w.start_s), "altitudes_m": [float(a) for a in w.altitudes_m]}
                for w in wins]


def rtl_altitudes_m(start_z_m: FloatArray, policy: LinkLossPolicy) -> FloatArray:
    """``(N,)`` return heights by rank of start height (the older, undesigned layering; fly now
    flies :func:`design_rtl`'s)."""
    rank = np.argsort(np.argsort(np.asarray(start_z_m, dtype=float), kind="stable"))
    out: FloatArray = policy.rtl_base_m + policy.rtl_step_m * rank.astype(float)
    return out


def firmware_parameters(
    autopilot: str,
    policy: LinkLossPolicy,
    rtl_altitude_m: float | None = None,
    land_delay_s: float = 0.0,
    descend_alt_m: float | None = None,
) -> dict[str, float]:
    """The parameters (name -> value, the firmware's units) that make ``autopilot`` (``px4`` or
    ``ardupilot``) carry out ``policy`` (``rtl``: this vehicle's return height above home, m, the
    wait over home, s, and PX4's loiter height over home, m: None, the return height);
    ``{}`` for an autopilot without a known failsafe."""
    rtl = policy.action == "rtl"
    out: dict[str, float]
    if autopilot == "px4":
        out = {"COM_OF_LOSS_T": policy.timeout_s, "COM_OBL_RC_ACT": 3.0 if rtl else 4.0}
        if rtl and rtl_altitude_m is not None:
            alt = float(round(rtl_altitude_m, 2))
            down = alt if descend_alt_m is None else float(round(max(descend_alt_m, alt), 2))
            out |= {"RTL_RETURN_ALT": alt, "RTL_DESCEND_ALT": down,
                    "RTL_LAND_DELAY": float(round(land_delay_s, 1)), "RTL_CONE_ANG": 0.0}
        return out
    if autopilot == "ardupilot":
        out = {
            "GUID_TIMEOUT": policy.timeout_s,
            "FS_GCS_ENABLE": 1.0 if rtl else 5.0,
            # GCS_FAILSAFE_MIN_S at least: a short TCP drop and its reconnect, or a lossy link,
            # must not look like a lost ground station (the GCS failsafe fired on a link that
            # was back, and at 1 Hz HEARTBEATs on a 20 % lossy one)
            "FS_GCS_TIMEOUT": max(policy.timeout_s, GCS_FAILSAFE_MIN_S),
        }
        if rtl and rtl_altitude_m is not None:
            out |= {"RTL_ALT": float(round(rtl_altitude_m * 100.0)), "RTL_CLIMB_MIN": 0.0,
                    "RTL_CONE_SLOPE": 0.0, "RTL_LOIT_TIME": float(round(land_delay_s * 1000.0)),
                    "RTL_ALT_FINAL": 0.0}
        return out
    return {}


def switched_parameters(autopilot: str, rtl_altitude_m: float) -> dict[str, float]:
    """The parameters a window switch sends (the return height only: the wait and PX4's
    loiter height are the same in every window), the firmware's units."""
    if autopilot == "px4":
        return {"RTL_RETURN_ALT": float(round(rtl_altitude_m, 2))}
    if autopilot == "ardupilot":
        return {"RTL_ALT": float(round(rtl_altitude_m * 100.0))}
    return {}


def plan_parameters(autopilot: str, policy: LinkLossPolicy, plan: RtlPlan | None,
                    i: int) -> dict[str, float]:
    """:func:`firmware_parameters` of drone ``i`` (0-based) before arming: the first window's
    height, the plan's wait and loiter height."""
    if plan is None:
        return firmware_parameters(autopilot, policy)
    return firmware_parameters(autopilot, policy, float(plan.altitudes_m[i]), plan.land_delay_s,
                               float(plan.descend_m[i]))


def reaction_s(autopilot: str, policy: LinkLossPolicy) -> float:
    """Seconds from the last setpoint to the vehicle's own action (land / return)."""
    params = firmware_parameters(autopilot, policy)
    if autopilot == "px4":
        return float(params["COM_OF_LOSS_T"]) + PX4_OFFBOARD_LOSS_EXTRA_S
    if autopilot == "ardupilot":
        # GUIDED brakes and holds at GUID_TIMEOUT, the GCS failsafe acts at FS_GCS_TIMEOUT
        return float(params["FS_GCS_TIMEOUT"])
    return math.inf


@dataclass(frozen=True)
class FailsafeCheck:
    """One vehicle's failsafe parameters: wanted, read back, and whether they agree."""

    vehicle: str
    wanted: dict[str, float]
    read_back: dict[str, float | None]

    @property
    def ok(self) -> bool:
        return all(
            (got := self.read_back.get(k)) is not None
            and math.isclose(got, v, rel_tol=1e-6, abs_tol=1e-3)
            for k, v in self.wanted.items()
        )

    def problem(self) -> str:
        """``sysid 3: COM_OBL_RC_ACT reads 0 (wanted 4)`` for every disagreement."""
        bad = []
        for k, v in self.wanted.items():
            got = self.read_back.get(k)
            if got is None:
                bad.append(f"{k} did not answer (wanted {v:g})")
            elif not math.isclose(got, v, rel_tol=1e-6, abs_tol=1e-3):
                bad.append(f"{k} reads {got:g} (wanted {v:g})")
        return f"{self.vehicle}: " + ", ".join(bad)


# --- the forecast ----------------------------------------------------------------------------
@dataclass(frozen=True)
class LinkLossForecast:
    """The worst total loss of the ground station over a flight.

    Attributes
    ----------
    action
        The policy simulated.
    loss_t_s
        Show time of the worst loss, s.
    min_distance_m
        The minimum distance between two vehicles after that loss (landed ones included), m.
    drones
        The pair (1-based).
    at_t_s
        When that minimum happens (show time), s.
    per_loss
        ``(K, 2)`` every loss time simulated and the minimum distance that follows it.
    rtl
        ``rtl``: the layered return simulated (None for ``land``).
    """

    action: LinkLossAction
    loss_t_s: float
    min_distance_m: float
    drones: tuple[int, int]
    at_t_s: float
    per_loss: FloatArray
    rtl: RtlPlan | None = field(default=None)

    def at(self, loss_t_s: float) -> float:
        """The forecast minimum distance after a loss at ``loss_t_s`` (nearest simulated)."""
        k = int(np.argmin(np.abs(self.per_loss[:, 0] - loss_t_s)))
        return float(self.per_loss[k, 1])


def _brake(p: FloatArray, v: FloatArray, a_m_s2: float, t: FloatArray) -> FloatArray:
    """``(S, N, 3)`` positions braking from ``(p, v)`` at ``a_m_s2`` along ``-v`` until at rest."""
    speed = np.linalg.norm(v, axis=1)
    stop_s = speed / max(a_m_s2, 1e-9)
    tt = np.minimum(t[:, None], stop_s[None, :])
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(speed[:, None] > 0, v / speed[:, None], 0.0)
    dist = speed[None, :] * tt - 0.5 * a_m_s2 * tt**2
    out: FloatArray = p[None] + dist[..., None] * u[None]
    return out


def _descent(z0: FloatArray, ground: FloatArray, t: FloatArray, low_speed: float) -> FloatArray:
    """``(S, N)`` heights descending from ``z0`` to ``ground`` (fast above LAND_ALT_LOW_M)."""
    h0 = np.maximum(z0 - ground, 0.0)
    high = np.maximum(h0 - LAND_ALT_LOW_M, 0.0)
    t_high = high / LAND_SPEED_HIGH_M_S
    tt = t[:, None]
    h_fast = h0[None] - LAND_SPEED_HIGH_M_S * np.minimum(tt, t_high[None])
    h = np.where(tt <= t_high[None], h_fast,
                 np.minimum(h0, LAND_ALT_LOW_M)[None] - low_speed * (tt - t_high[None]))
    return ground[None] + np.maximum(h, 0.0)


def _until_action(
    p: FloatArray, v: FloatArray, autopilot: str, policy: LinkLossPolicy, a_max_m_s2: float,
    dt_s: float,
) -> FloatArray:
    """``(S, N, 3)`` from the loss until every vehicle is at rest under its own action: the last
    setpoint carried on until the firmware reacts (ArduCopter brakes and holds at GUID_TIMEOUT:
    modelled as braking at once), then braking at ``a_max``."""
    react = reaction_s(autopilot, policy)
    brake_s = float(np.max(np.linalg.norm(v, axis=1))) / max(a_max_m_s2, 1e-9)
    t1 = np.arange(0.0, react + dt_s, dt_s)
    if autopilot == "ardupilot":
        q1 = _brake(p, v, a_max_m_s2, t1)
        v1 = np.zeros_like(v)
    else:
        q1 = p[None] + t1[:, None, None] * v[None]
        v1 = v
    t2 = np.arange(dt_s, brake_s + dt_s, dt_s)
    if not len(t2):
        return q1
    return np.concatenate([q1, _brake(q1[-1], v1, a_max_m_s2, t2)], axis=0)


def _land_in_place(p: FloatArray, ground: FloatArray, low: float, dt_s: float) -> FloatArray:
    """``(S, N, 3)`` straight down from ``p`` at the firmware's descent speeds."""
    fall = float(np.max(p[:, 2] - ground)) if len(p) else 0.0
    t = np.arange(dt_s, fall / low + dt_s, dt_s)
    q = np.repeat(p[None], len(t), axis=0)
    q[..., 2] = _descent(p[:, 2], ground, t, low)
    return q


def _rtl_paths(
    p0: FloatArray,
    home: FloatArray,
    ground: FloatArray,
    alt_z: FloatArray,
    fw: FirmwareModel,
    dt_s: float,
    *,
    land_delay_s: float | None,
    until_s: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``(positions (S, B, 3), arrival times (B,))`` of ``B`` vehicles in RTL from rest at
    ``p0``: climb in place to the return height ``alt_z`` (absolute, never below where it is),
    fly home level (a trapezoid at the cruise speed), wait ``land_delay_s`` after arriving (None:
    hover there), land.

    Steps until every vehicle landed, or ``until_s`` (then hovering ones stay where they are).
    """
    b = len(p0)
    xy = p0[:, :2].copy()
    z = p0[:, 2].copy()
    target = np.maximum(alt_z, z)
    phase = np.zeros(b, dtype=np.int8)  # 0 climb, 1 return, 2 wait, 3 land, 4 down
    arrived = np.full(b, np.inf)
    v_leg = np.zeros(b)
    out = []
    t = 0.0
    limit = math.inf if until_s is None else until_s
    while t < limit:
        t += dt_s
        climb = phase == 0
        if climb.any():
            vz = np.minimum(fw.climb_m_s, fw.kp_pos_per_s * (target - z) + 0.3)
            z = np.where(climb, np.minimum(z + np.maximum(vz, 0.0) * dt_s, target), z)
            phase[climb & (z >= target - 0.2)] = 1
        moving = phase >= 1
        if moving.any():
            leg = home[:, :2] - xy
            dist = np.hypot(leg[:, 0], leg[:, 1])
            speed = np.minimum(np.minimum(fw.cruise_m_s, v_leg + fw.accel_m_s2 * dt_s),
                               np.sqrt(2.0 * fw.accel_m_s2 * dist))
            v_leg = np.where(moving, speed, 0.0)
            step = np.minimum(speed * dt_s, dist)
            with np.errstate(invalid="ignore", divide="ignore"):
                unit = np.where(dist[:, None] > 1e-9, leg / dist[:, None], 0.0)
            xy = np.where(moving[:, None], xy + unit * step[:, None], xy)
            z = np.where(phase == 1, z + np.clip(target - z, -fw.climb_m_s * dt_s,
                                                 fw.climb_m_s * dt_s), z)
            now_home = (phase == 1) & (dist < ARRIVED_M)
            arrived[now_home] = t
            phase[now_home] = 2
        if land_delay_s is not None:
            phase[(phase == 2) & (t >= arrived + land_delay_s)] = 3
        landing = phase == 3
        if landing.any():
            h = z - ground
            vz = np.where(h > LAND_ALT_LOW_M, LAND_SPEED_HIGH_M_S, fw.land_low_m_s)
            z = np.where(landing, np.maximum(z - vz * dt_s, ground), z)
            phase[landing & (z <= ground + 1e-9)] = 4
        out.append(np.concatenate([xy, z[:, None]], axis=1))
        if until_s is None and bool(np.all(phase == 4)):
            break
    return np.asarray(out, dtype=np.float64).reshape(len(out), b, 3), arrived


PAIR_BLOCK_STEPS = 4
""":func:`_pair_minimum` bounds the motion over blocks of this many steps."""


def _pair_minimum(q: FloatArray, twin: int = 0) -> tuple[float, int, int, int]:
    """The closest pair over ``(S, N, 3)``: ``(distance, step, i, j)`` (0-based; of equal
    closest pairs the first by step, then ``i``, then ``j``), as :func:`_pair_minimum_all`
    finds it, without measuring every pair at every step. ``twin`` > 0: points ``i`` and
    ``i + twin`` are two versions of one vehicle (a return under its old and its new height),
    not a pair.

    The steps in blocks of :data:`PAIR_BLOCK_STEPS`; ``m_i`` how far drone ``i`` gets from
    where it is at its block's first step. A KD-tree over every block's first positions (each
    block lifted into its own slab along a fourth axis, the slabs further apart than any
    block's extent, so only pairs of one block are near) gives ``U``, the smallest distance at
    those steps, an upper bound of the minimum; a pair further apart than ``U + m_i + m_j`` at
    its block's first step is further than ``U`` at every step of the block, so only the pairs
    the tree finds within that radius are measured, at every step of their block, as the
    all-pairs computation measures them: the same minimum, pair and step.
    """
    s_n, n = q.shape[0], q.shape[1]
    if n < 2 or s_n == 0:
        return math.inf, 0, 0, 0
    q = np.asarray(q, dtype=np.float64)
    if not np.all(np.isfinite(q)) or (twin and n < 4):
        return _pair_minimum_all(q, twin)
    b_n = PAIR_BLOCK_STEPS
    nb = -(-s_n // b_n)
    if nb * b_n > s_n:  # pad with the last step (a repeat never wins a tie: it comes later)
        q = np.concatenate([q, np.repeat(q[-1:], nb * b_n - s_n, axis=0)], axis=0)
    qb = q.reshape(nb, b_n, n, 3)
    first = qb[:, 0]  # (nb, N, 3)
    m = np.sqrt(np.max(np.einsum("bsnk,bsnk->bsn", qb - first[:, None], qb - first[:, None]),
                       axis=1))  # (nb, N)
    lo = first.reshape(-1, 3).min(axis=0)
    slab = 2.0 * float(np.max(first.reshape(-1, 3).max(axis=0) - lo)) \
        + 4.0 * float(np.max(m)) + 1.0
    pts = np.concatenate([first.reshape(-1, 3) - lo,
                          np.repeat(np.arange(nb, dtype=np.float64) * slab, n)[:, None]], axis=1)
    tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
    if twin:  # the nearest neighbour that is neither the point itself nor its twin
        dist, nb = tree.query(pts, k=3)
        own = np.arange(len(pts))
        loc = own % n
        twin_of = own - loc + np.where(loc < twin, loc + twin, loc - twin)
        ok = (nb != own[:, None]) & (nb != twin_of[:, None])
        u = float(np.min(np.where(ok, dist, np.inf)))
    else:
        u = float(np.min(tree.query(pts, k=2)[0][:, 1]))
    u = u * (1.0 + 1e-9) + 1e-12
    pairs = tree.query_pairs(u + 2.0 * float(np.max(m)), output_type="ndarray")
    a, b = np.minimum(pairs[:, 0], pairs[:, 1]), np.maximum(pairs[:, 0], pairs[:, 1])
    blk, i, j = a // n, a % n, b % n
    keep = (b // n == blk)
    if twin:
        keep &= (b % n) - (a % n) != twin
    blk, i, j = blk[keep], i[keep], j[keep]
    f = first[blk, i] - first[blk, j]
    near = np.sqrt(np.einsum("pk,pk->p", f, f)) <= u + m[blk, i] + m[blk, j]
    blk, i, j = blk[near], i[near], j[near]
    diff = qb[blk, :, i] - qb[blk, :, j]  # (C, B, 3)
    d2 = np.einsum("cbk,cbk->cb", diff, diff)
    c, t = np.nonzero(d2 == d2.min())
    step = blk[c] * b_n + t
    k = np.lexsort((j[c], i[c], step))[0]
    return math.sqrt(float(d2[c[k], t[k]])), int(step[k]), int(i[c[k]]), int(j[c[k]])


def _pair_minimum_all(q: FloatArray, twin: int = 0) -> tuple[float, int, int, int]:
    """:func:`_pair_minimum` by every pair of every step (the reference; non-finite input)."""
    s_n, n = q.shape[0], q.shape[1]
    if n < 2 or s_n == 0:
        return math.inf, 0, 0, 0
    iu, ju = np.triu_indices(n, 1)
    if twin:
        iu, ju = iu[ju - iu != twin], ju[ju - iu != twin]
        if not len(iu):
            return math.inf, 0, 0, 0
    best = (math.inf, 0, 0, 0)
    chunk = max(1, 2_000_000 // len(iu))
    for s0 in range(0, s_n, chunk):
        part = q[s0:s0 + chunk]
        diff = part[:, iu] - part[:, ju]
        d2 = np.einsum("spk,spk->sp", diff, diff)
        k = int(np.argmin(d2))
        s, p = divmod(k, len(iu))
        if d2[s, p] < best[0] ** 2:
            best = (math.sqrt(float(d2[s, p])), s0 + s, int(iu[p]), int(ju[p]))
    return best


def design_rtl(
    t_s: FloatArray,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    *,
    policy: LinkLossPolicy,
    autopilot: str,
    ground_z_m: FloatArray,
    home_m: FloatArray,
    a_max_m_s2: float,
    keep_m: float,
    ceiling_m: float,
    every_s: float = 2.0,
    dt_s: float = 0.2,
    window_starts_s: Sequence[float] = (),
    switch_s: float = SWITCH_S,
    start_alt_m: FloatArray | None = None,
) -> RtlPlan:
    """The layered return of a flight (module docstring): per-vehicle return heights and the
    wait over home; with ``window_starts_s`` (show times, s) one set of heights per window.

    Greedy, lowest first: the drones in the order of their highest point in the show (in the
    window); each takes the lowest height of the grid ``rtl_base_m + k rtl_step_m`` (above home,
    at least :data:`RTL_CLIMB_MARGIN_M` above that highest point, at most ``ceiling_m`` above the
    ground) whose return (climb, leg home, hover over home), simulated for a loss every
    ``every_s``, keeps ``keep_m`` + :data:`RTL_MARGIN_M` from the returns of every drone placed
    before it; where none does, the height that keeps the most. The wait is the forecast spread
    of the arrivals plus :data:`RTL_WAIT_MARGIN_S` (at most :data:`RTL_MAX_WAIT_S`).

    Windows: window ``w`` runs from ``window_starts_s[w]`` (the first window from the flight's
    start) to the next start plus ``switch_s``, the time fly allows the switch (PARAM_SET and
    its echo) to take: for a loss while it runs each vehicle may hold its old or its new
    height. So each window is designed over its losses through the switch that ends it, and a
    drone's new height must also keep the distance from every other drone's return under its
    old height, for the losses during the switch that begins its window. ``start_alt_m``
    ``(N,)``: every window starts from these heights (e.g. the single set's) instead of the
    greedy placement.

    Then, while a pair stays closer than that, one drone of the closest pair at a time is moved
    to the height that keeps it farthest from all the others (:func:`_repair_layers`).
    """
    fw = FIRMWARE.get(autopilot, FIRMWARE["px4"])
    t_s = np.asarray(t_s, dtype=float)
    t_end = float(t_s[-1]) if len(t_s) else 0.0
    bounds = sorted({float(x) for x in window_starts_s if float(t_s[0]) < float(x) < t_end})
    idx = _loss_indices(t_s, every_s, None)
    if bounds:  # every window's first moment and its switch's end are losses too
        extra = [x + d for x in bounds for d in (0.0, switch_s)]
        idx = np.unique(np.concatenate([idx, _loss_indices(t_s, every_s, extra)]))
    starts = np.stack([
        _until_action(pos_m[k], vel_m_s[k], autopilot, policy, a_max_m_s2, dt_s)[-1]
        for k in idx.tolist()
    ])  # (K, N, 3) at rest, where the RTL starts
    ground = np.asarray(ground_z_m, dtype=float)
    home = np.asarray(home_m, dtype=float)
    top = ceiling_m - float(np.max(ground))
    step = max(policy.rtl_step_m, 0.1)
    grid = policy.rtl_base_m + step * np.arange(0, max(int((top - policy.rtl_base_m) / step), 0)
                                                + 1)
    legs = np.hypot(*(starts[..., :2] - home[None, :, :2]).transpose(2, 0, 1))
    horizon = (float(np.max(grid) - np.min(starts[..., 2] - ground)) / fw.climb_m_s
               + float(np.max(legs)) / fw.cruise_m_s + 3.0 / fw.kp_pos_per_s + 3.0)
    want = keep_m + RTL_MARGIN_M
    t_loss = t_s[idx]
    edges = [float(t_s[0])] + bounds + [math.inf]
    windows: list[RtlWindow] = []
    spread = 0.0
    prev: tuple[npt.NDArray[np.int64], FloatArray, FloatArray] | None = None  # cols, paths, arr.
    for w in range(len(edges) - 1):
        lo_t, hi_t = edges[w], edges[w + 1] + (switch_s if bounds else 0.0)
        cols = np.nonzero((t_loss >= lo_t - 1e-9) & (t_loss <= hi_t + 1e-9))[0]
        in_win = (t_s >= lo_t - 1e-9) & (t_s <= hi_t + 1e-9)
        highest = np.max(pos_m[in_win][..., 2], axis=0) - ground  # (N,) above home's ground
        floor = np.maximum(policy.rtl_base_m, highest + RTL_CLIMB_MARGIN_M)
        fixed: tuple[npt.NDArray[np.int64], FloatArray, FloatArray] | None = None
        if prev is not None:  # the switch into this window: the others' old returns
            p_cols, p_paths, p_arr = prev
            sw = np.nonzero(t_loss[cols] <= lo_t + switch_s + 1e-9)[0]
            at = np.searchsorted(p_cols, cols[sw])
            fixed = (sw, p_paths[:, at], p_arr[at])
        lay = _Layering(starts[cols], floor, grid, ground, home, fw, dt_s, horizon, want)
        alt, paths, arrivals = _place_layers(lay, fixed, start_alt_m)
        finite = np.where(np.isfinite(arrivals), arrivals, horizon)
        spread = max(spread, float(np.max(finite.max(axis=1) - finite.min(axis=1))))
        if fixed is not None:
            both = np.concatenate([finite[fixed[0]],
                                   np.where(np.isfinite(fixed[2]), fixed[2], horizon)], axis=1)
            spread = max(spread, float(np.max(both.max(axis=1) - both.min(axis=1))))
        windows.append(RtlWindow(edges[w], alt))
        prev = (cols, paths, arrivals)
    wait = min(RTL_MAX_WAIT_S, math.ceil(spread + RTL_WAIT_MARGIN_S))
    if not bounds:
        return RtlPlan(windows[0].altitudes_m, float(wait))
    return RtlPlan(windows[0].altitudes_m, float(wait), tuple(windows), float(switch_s))


@dataclass(frozen=True)
class _Layering:
    """What :func:`design_rtl`'s placement of one window works over: the losses ``starts``
    ``(K, N, 3)`` (at rest), each drone's lowest height ``floor`` ``(N,)``, the height grid, the
    ground heights and homes, the firmware, the step and horizon of the simulated returns (s),
    and the distance to keep ``want`` (m)."""

    starts: FloatArray
    floor: FloatArray
    grid: FloatArray
    ground: FloatArray
    home: FloatArray
    fw: FirmwareModel
    dt_s: float
    horizon: float
    want: float

    def candidates(self, i: int, only: FloatArray | None = None
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Drone ``i``'s heights to try (its grid from its floor; ``only``: these), their
        returns ``(S, K, C, 3)`` (hovering over home to the horizon) and arrivals ``(K, C)``."""
        cand = self.grid[self.grid >= self.floor[i] - 1e-9]
        if not len(cand):  # no room under the ceiling: a lower one (it returns where it is)
            cand = self.grid
        if only is not None:
            cand = np.asarray(only, dtype=float)
        k_n, c_n = self.starts.shape[0], len(cand)
        p0 = np.repeat(self.starts[:, i][:, None], c_n, axis=1).reshape(-1, 3)
        hz = np.repeat(self.ground[i] + cand[None], k_n, axis=0).reshape(-1)
        q, arr = _rtl_paths(p0, np.repeat(self.home[i][None], len(p0), axis=0),
                            np.full(len(p0), self.ground[i]), hz, self.fw, self.dt_s,
                            land_delay_s=None, until_s=self.horizon)
        return cand, q.reshape(len(q), k_n, c_n, 3), arr.reshape(k_n, c_n)


def _place_layers(
    lay: _Layering,
    fixed: tuple[npt.NDArray[np.int64], FloatArray, FloatArray] | None = None,
    start_alt_m: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`design_rtl`'s greedy placement over the losses ``starts`` ``(K, N, 3)`` (at rest):
    ``(heights (N,), returns (S, K, N, 3), arrival times (K, N))``. ``fixed``: ``(columns,
    returns (S, Kf, N, 3), arrivals)`` of every drone under its other height for the losses
    ``columns`` of ``starts``, which a drone's new height must keep ``want`` from too (its own
    excepted). ``start_alt_m``: each drone at this height (no search) before the repair."""
    k_n, n = lay.starts.shape[0], lay.starts.shape[1]
    want = lay.want
    order = np.argsort(lay.floor, kind="stable")
    alt = np.zeros(n)
    # others to keep away from: (owner, returns, columns or None, bounding box)
    placed: list[tuple[int, FloatArray, npt.NDArray[np.int64] | None,
                       tuple[FloatArray, FloatArray]]] = []
    if fixed is not None:
        f_cols, f_q, _ = fixed
        for j in range(n):
            qj = f_q[:, :, j, :]
            placed.append((j, qj, f_cols, (qj.min(axis=(0, 1)), qj.max(axis=(0, 1)))))
    paths = np.zeros((0, k_n, n, 3))
    arrivals = np.zeros((k_n, n))
    for i in order.tolist():
        cand, q, arr = lay.candidates(i, None if start_alt_m is None else start_alt_m[i:i + 1])
        c_n = len(cand)
        if not len(paths):
            paths = np.zeros((len(q), k_n, n, 3))
        lo, hi = q.min(axis=(0, 1, 2)), q.max(axis=(0, 1, 2))
        worst = np.full(c_n, np.inf)
        for owner, other, cols, (olo, ohi) in placed:
            if owner == i:
                continue
            gap = np.maximum(np.maximum(olo - hi, lo - ohi), 0.0)
            if float(np.linalg.norm(gap)) >= want:  # the two returns never come that close
                continue
            mine = q if cols is None else q[:, cols]
            d = np.linalg.norm(mine - other[:, :, None, :], axis=3)  # (S, K, C)
            worst = np.minimum(worst, d.min(axis=(0, 1)))
        ok = np.nonzero(worst >= want)[0]
        c = int(ok[0]) if len(ok) else int(np.argmax(worst))
        if start_alt_m is not None:
            c = 0
        alt[i] = float(cand[c])
        paths[:, :, i] = q[:, :, c, :]
        mine_q = paths[:, :, i]
        placed.append((i, mine_q, None, (mine_q.min(axis=(0, 1)), mine_q.max(axis=(0, 1)))))
        arrivals[:, i] = arr[:, c]
    if n <= REPAIR_MAX_DRONES:
        _repair_layers(lay, alt, paths, arrivals, placed)
    return alt, paths, arrivals


REPAIR_MAX_DRONES = 200
"""Above this many drones the greedy layering is not repaired (its cost grows as N^2)."""
REPAIR_ROUNDS = 60
"""At most this many re-placements of a drone of the closest pair."""


def _repair_layers(
    lay: _Layering,
    alt: FloatArray,
    paths: FloatArray,
    arrivals: FloatArray,
    placed: list[tuple[int, FloatArray, npt.NDArray[np.int64] | None,
                       tuple[FloatArray, FloatArray]]],
) -> None:
    """Where the greedy left a pair closer than ``want``, re-place one drone of the closest pair
    at a time (in place): the height of its grid that keeps it farthest from every other
    return (all of them now placed; the lowest of those keeping ``want``), kept only when its
    own closest pass grows, so the closest pass of the window never shrinks. Stops when
    neither drone of the closest pair improves, or after :data:`REPAIR_ROUNDS`."""
    n = lay.starts.shape[1]
    want = lay.want
    fixed = [(o, q, cols) for o, q, cols, _ in placed if cols is not None]

    def boxes(q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per loss (and candidate) the box a return stays in: ``(K, ..., 3)`` low, high."""
        return q.min(axis=0), q.max(axis=0)

    box = [boxes(paths[:, :, j]) for j in range(n)]  # (K, 3) each
    fixed_box = [boxes(q) for _, q, _ in fixed]

    def near(qlo: FloatArray, qhi: FloatArray, olo: FloatArray, ohi: FloatArray
             ) -> npt.NDArray[np.int64]:
        """The losses at which a candidate's box (K, C, 3) comes within ``want`` of another
        return's (K, 3): only there can the two come that close."""
        gap = np.maximum(np.maximum(olo[:, None] - qhi, qlo - ohi[:, None]), 0.0)
        return np.nonzero(np.any(np.linalg.norm(gap, axis=2) < want, axis=1))[0]

    def closest(i: int, q: FloatArray) -> FloatArray:
        """``(C, N)`` closest pass of drone ``i``'s candidate returns ``q`` (S, K, C, 3) to each
        other drone's return (under its new height, and its old one where fixed), capped at
        ``want`` (a pass that far is as good as any)."""
        out = np.full((q.shape[2], n), want)
        qlo, qhi = boxes(q)
        for j in range(n):
            if j != i:
                ks = near(qlo, qhi, *box[j])
                if len(ks):
                    d = np.linalg.norm(q[:, ks] - paths[:, ks, j, None, :], axis=3)
                    out[:, j] = np.minimum(out[:, j], d.min(axis=(0, 1)))
        for (o, other, cols), (olo, ohi) in zip(fixed, fixed_box, strict=True):
            if o != i:
                ks = near(qlo[cols], qhi[cols], olo, ohi)
                if len(ks):
                    d = np.linalg.norm(q[:, cols[ks]] - other[:, ks, None, :], axis=3)
                    out[:, o] = np.minimum(out[:, o], d.min(axis=(0, 1)))
        return out

    pair_min = np.stack([closest(i, paths[:, :, i, None, :])[0] for i in range(n)])  # (N, N)
    for _ in range(REPAIR_ROUNDS):
        own = np.minimum(pair_min.min(axis=1), pair_min.min(axis=0))
        low = float(own.min())
        if low >= want:
            return
        moved = False
        for i in np.nonzero(own <= low + 1e-9)[0][:2].tolist():
            cand, q, arr = lay.candidates(i)
            per = closest(i, q)  # (C, N)
            worst = per.min(axis=1)
            ok = np.nonzero(worst >= want)[0]
            c = int(ok[0]) if len(ok) else int(np.argmax(worst))
            if worst[c] <= own[i] + 1e-6:
                continue
            alt[i] = float(cand[c])
            paths[:, :, i] = q[:, :, c, :]
            arrivals[:, i] = arr[:, c]
            box[i] = boxes(paths[:, :, i])
            pair_min[i, :] = per[c]  # row i: i's new return against the others'
            pair_min[:, i] = want
            for o, other, cols in fixed:  # the others' new returns against i's old one
                if o == i:
                    for j in range(n):
                        if j != i:
                            d = np.linalg.norm(paths[:, cols, j] - other, axis=2)
                            pair_min[j, i] = min(want, float(d.min()))
            moved = True
            break
        if not moved:
            return


def _loss_indices(t_s: FloatArray, every_s: float, loss_times_s: Sequence[float] | None
                  ) -> npt.NDArray[np.int64]:
    if loss_times_s is None:
        step = max(1, int(round(every_s / max(float(np.median(np.diff(t_s))), 1e-9))))
        return np.arange(0, len(t_s), step, dtype=np.int64)
    return np.array([int(np.argmin(np.abs(t_s - x))) for x in loss_times_s], dtype=np.int64)


def forecast_link_loss(
    t_s: FloatArray,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    *,
    policy: LinkLossPolicy,
    autopilot: str,
    ground_z_m: FloatArray,
    home_m: FloatArray,
    a_max_m_s2: float,
    v_max_m_s: float | None = None,
    every_s: float = 0.5,
    dt_s: float = 0.1,
    loss_times_s: Sequence[float] | None = None,
    rtl: RtlPlan | None = None,
    keep_m: float = 3.0,
    ceiling_m: float = 150.0,
    window_starts_s: Sequence[float] = (),
    switch_s: float = SWITCH_S,
) -> LinkLossForecast:
    """Simulate a total loss of the ground station at every ``every_s`` of a flight.

    ``t_s`` ``(T,)`` show times, ``pos_m``/``vel_m_s`` ``(T, N, 3)`` (show frame ENU, flown
    heights), ``ground_z_m`` ``(N,)`` ground heights, ``home_m`` ``(N, 3)`` takeoff points. The
    model of each vehicle after the loss: its last setpoint carried on until the firmware reacts
    (:func:`reaction_s`; ArduCopter brakes and holds at GUID_TIMEOUT), braking at ``a_max``, then
    the policy at the firmware's speeds (:data:`FIRMWARE`): land straight down; or the layered
    return ``rtl``. Distances between every pair, landed vehicles included, sampled every
    ``dt_s``. A loss while a window's switch may still run (:meth:`RtlPlan.heights_at`) is
    forecast for every mix of old and new heights: each pair under all four combinations of
    its two vehicles' heights.

    ``rtl`` None (policy ``rtl``): designed by :func:`design_rtl` for ``keep_m`` under
    ``ceiling_m``; one set of heights for the whole show, unless its forecast comes below
    ``keep_m`` and ``window_starts_s`` are given: then also one set per window (switched in
    flight at those show times; each window starts from the single set and moves only drones of
    its closest pairs), and the plan that keeps the larger minimum is the one forecast (the
    single set unless the windows keep 1 cm more: no switch in flight without a gain).
    ``v_max_m_s`` is accepted for older callers and unused (the firmware's cruise speed flies
    the return).
    """
    del v_max_m_s
    t_s = np.asarray(t_s, dtype=float)
    ground = np.asarray(ground_z_m, dtype=float)
    home = np.asarray(home_m, dtype=float)

    def design(starts: Sequence[float], start_alt_m: FloatArray | None = None) -> RtlPlan:
        return design_rtl(t_s, pos_m, vel_m_s, policy=policy, autopilot=autopilot,
                          ground_z_m=ground, home_m=home, a_max_m_s2=a_max_m_s2, keep_m=keep_m,
                          ceiling_m=ceiling_m, window_starts_s=starts, switch_s=switch_s,
                          start_alt_m=start_alt_m)

    def forecast(plan: RtlPlan | None) -> LinkLossForecast:
        return _forecast(t_s, pos_m, vel_m_s, policy=policy, autopilot=autopilot,
                         ground_z_m=ground, home_m=home, a_max_m_s2=a_max_m_s2,
                         every_s=every_s, dt_s=dt_s, loss_times_s=loss_times_s, rtl=plan)

    if policy.action != "rtl" or rtl is not None:
        return forecast(rtl)
    static = forecast(design(()))
    starts = [x for x in window_starts_s if float(t_s[0]) < float(x) < float(t_s[-1])]
    if static.min_distance_m >= keep_m or not starts:
        return static
    assert static.rtl is not None
    windowed = forecast(design(starts, static.rtl.altitudes_m))
    return windowed if windowed.min_distance_m > static.min_distance_m + 0.01 else static


def _forecast(
    t_s: FloatArray,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    *,
    policy: LinkLossPolicy,
    autopilot: str,
    ground_z_m: FloatArray,
    home_m: FloatArray,
    a_max_m_s2: float,
    every_s: float,
    dt_s: float,
    loss_times_s: Sequence[float] | None,
    rtl: RtlPlan | None,
) -> LinkLossForecast:
    """:func:`forecast_link_loss` of a given plan (``rtl``: None for ``land``)."""
    idx = _loss_indices(t_s, every_s, loss_times_s)
    if rtl is not None and rtl.windows and loss_times_s is None:
        # every window's first moment and its switch's last are losses too
        extra = [w.start_s + d for w in rtl.windows[1:] for d in (0.0, rtl.switch_s - 1e-6)]
        if extra:
            idx = np.unique(np.concatenate([idx, _loss_indices(t_s, every_s, extra)]))
    ground, home = ground_z_m, home_m
    fw = FIRMWARE.get(autopilot, FIRMWARE["px4"])
    prefix = [_until_action(pos_m[k], vel_m_s[k], autopilot, policy, a_max_m_s2, dt_s)
              for k in idx.tolist()]
    n = pos_m.shape[1]
    k_n = len(idx)
    starts = np.concatenate([q[-1] for q in prefix], axis=0)  # (K N, 3): every loss at once
    mixed: list[int] = []  # losses while a switch may run: their old heights follow
    if policy.action == "rtl" and rtl is not None:
        heights = [rtl.heights_at(float(t_s[k])) for k in idx.tolist()]
        mixed = [c for c, (_, old) in enumerate(heights) if old is not None]
        alt = np.concatenate([h[0] for h in heights] + [heights[c][1] for c in mixed])
        p0 = np.concatenate([starts] + [starts[c * n:(c + 1) * n] for c in mixed])
        m_n = k_n + len(mixed)
        q2, _ = _rtl_paths(p0, np.tile(home, (m_n, 1)), np.tile(ground, m_n),
                           np.tile(ground, m_n) + alt, fw, dt_s, land_delay_s=rtl.land_delay_s)
        q2 = q2.reshape(len(q2), m_n, n, 3)
    else:
        q2 = _land_in_place(starts, np.tile(ground, k_n), fw.land_low_m_s, dt_s)
        q2 = q2.reshape(len(q2), k_n, n, 3)
    old_of = {c: k_n + m for m, c in enumerate(mixed)}
    rows = []
    worst: tuple[float, float, tuple[int, int], float] | None = None
    for c, k in enumerate(idx.tolist()):
        d1, s1, i1, j1 = _pair_minimum(prefix[c])
        qc = q2[:, c]
        twin = 0
        if c in old_of:  # both versions of every vehicle: all four mixes of each pair
            qc = np.concatenate([qc, q2[:, old_of[c]]], axis=1)
            twin = n
        moving = np.nonzero(np.any(qc[1:] != qc[:-1], axis=(1, 2)))[0]
        last = int(moving[-1]) + 2 if len(moving) else 1  # after that all stand still
        d2, s2, i2, j2 = _pair_minimum(qc[:last], twin)
        i2, j2 = sorted((i2 % n, j2 % n))
        d, s, i, j = (d1, s1, i1, j1) if d1 <= d2 else (d2, len(prefix[c]) + s2, i2, j2)
        rows.append((float(t_s[k]), d))
        if worst is None or d < worst[1]:
            worst = (float(t_s[k]), d, (i + 1, j + 1), float(t_s[k] + s * dt_s))
    assert worst is not None
    return LinkLossForecast(policy.action, worst[0], worst[1], worst[2], worst[3],
                            np.array(rows, dtype=float), rtl)


def apply_failsafe(
    params: FleetParams,
    keys: Sequence[tuple[int, int]],
    autopilots: Sequence[str],
    names: Sequence[str],
    policy: LinkLossPolicy,
    rtl: RtlPlan | Sequence[float] | None = None,
) -> list[FailsafeCheck]:
    """Set every vehicle's failsafe parameters (PARAM_SET), read them back, and compare.

    ``params`` is an installed :class:`showctl.link.params.FleetParams`; ``keys``, ``autopilots``
    and ``names`` are per drone, in show drone order (so is ``rtl``, the layered return).
    """
    if rtl is not None and not isinstance(rtl, RtlPlan):
        rtl = RtlPlan(np.asarray(rtl, dtype=float), 0.0)
    wanted: dict[tuple[int, int], dict[str, float]] = {}
    for i, key in enumerate(keys):
        wanted[key] = plan_parameters(autopilots[i], policy, rtl, i)
    params.read({k: list(v) for k, v in wanted.items()})  # types for PARAM_SET
    params.set(wanted)
    out = []
    for i, key in enumerate(keys):
        back: Mapping[str, float | None] = {n: params.get(key, n) for n in wanted[key]}
        out.append(FailsafeCheck(names[i], dict(wanted[key]), dict(back)))
    return out


def ceiling_of(show: object) -> float:
    """Highest height a return may climb to: the geofence ceiling less its margin, else
    ``safety.max_altitude_m`` (m above the ground)."""
    s = getattr(show, "safety", None)
    fence = getattr(s, "geofence", None)
    top = float(getattr(s, "max_altitude_m", 150.0))
    if fence is not None and getattr(fence, "ceiling_m", None) is not None:
        top = min(top, float(fence.ceiling_m) - float(getattr(fence, "margin_m", 0.0)))
    return top


@dataclass(frozen=True)
class SimulatedFlight:
    """The show as fly flies it, for the forecasts: show times ``(T,)`` s, positions and
    velocities ``(T, N, 3)`` (show frame ENU, m above the ground, m/s), homes ``(N, 3)``."""

    t_s: FloatArray
    pos_m: FloatArray
    vel_m_s: FloatArray
    home_m: FloatArray


def simulated_flight(show: object, response: object | None = None,
                     dt_s: float = 0.05) -> SimulatedFlight:
    """The closed loop simulated (anchored, ``response``: the fleet's lag and latency), lifted
    by ``altitude_m``, homes at the start slots on the ground."""
    from showctl.show.model import Show
    from showctl.sim import simulate
    from showctl.sim.plant import VehicleResponse

    assert isinstance(show, Show)
    assert response is None or isinstance(response, VehicleResponse)
    res = simulate(show, dt_s=dt_s, anchoring=True, response=response, record_every=1)
    lift = np.array([0.0, 0.0, float(show.altitude_m)])
    home = np.asarray(show.initial_enu_m, dtype=float).copy()
    return SimulatedFlight(np.asarray(res.t_s, dtype=float), res.pos_enu_m + lift,
                           np.asarray(res.vel_enu_m_s, dtype=float), home)


def link_loss_forecast(
    show: object,
    *,
    autopilot: str,
    policy: LinkLossPolicy | None = None,
    response: object | None = None,
    every_s: float = 0.5,
    dt_s: float = 0.05,
    flight: SimulatedFlight | None = None,
) -> LinkLossForecast:
    """:func:`forecast_link_loss` over the show as fly flies it (:func:`simulated_flight`, or
    ``flight``), the show's effective limits; ``rtl`` designed to keep the show's min distance
    (:func:`showctl.control.safety.safety_thresholds`) under :func:`ceiling_of`, per formation
    (:func:`window_starts_of`) where one set of heights does not keep it."""
    from showctl.control.safety import safety_thresholds
    from showctl.show.limits import effective_limits
    from showctl.show.model import Show

    assert isinstance(show, Show)
    fl = flight or simulated_flight(show, response, dt_s)
    eff = effective_limits(show)
    th = safety_thresholds(show)
    return forecast_link_loss(
        fl.t_s,
        fl.pos_m,
        fl.vel_m_s,
        policy=policy or policy_of(show),
        autopilot=autopilot,
        ground_z_m=fl.home_m[:, 2].copy(),
        home_m=fl.home_m,
        a_max_m_s2=float(eff.max_horizontal_accel_m_s2),
        every_s=every_s,
        keep_m=max(th.min_distance_m, th.rho_min_m),
        ceiling_m=ceiling_of(show),
        window_starts_s=window_starts_of(show),
    )


def window_starts_of(show: object) -> list[float]:
    """The show times a window of return heights may start: every formation's arrival after the
    first (``Keyframe.t_s``, s), where the drones stand still for its hold."""
    return [float(k.t_s) for k in getattr(show, "keyframes", ())[1:]]


def read_failsafe(
    show: Show,
    statuses: Sequence[VehicleStatus],
    vehicle_of_drone: Sequence[int],
    wanted_of: Mapping[str, Sequence[Mapping[str, float]]],
    *,
    udp: Sequence[str] = (),
    tcp: Sequence[str] = (),
    flavor: str = "auto",
    signing_key: str | None = None,
    timeout_s: float = 10.0,
) -> list[tuple[int, FailsafeCheck]]:
    """Read every assigned vehicle's failsafe parameters (PARAM_REQUEST_READ, never a
    PARAM_SET) and hold them against ``wanted_of[autopilot][drone]``
    (:func:`showctl.preflight.live.failsafe_wanted`); ``(1-based drone, check)`` per vehicle
    read. (Here, not in preflight: it opens the vehicles' links.)"""
    from showctl.errors import LinkError
    from showctl.flight.discovery import discover
    from showctl.link.fleet import open_fleet
    from showctl.link.params import FleetParams

    rows: list[tuple[int, tuple[int, int], str, dict[str, float]]] = []
    for i, k in enumerate(vehicle_of_drone):
        if k < 0 or k >= len(statuses):
            continue
        st = statuses[int(k)]
        want = wanted_of.get(st.autopilot)
        if want is None:
            continue
        name = f"drone {i + 1} (sysid {st.sysid})"
        rows.append((i + 1, (int(st.network), int(st.sysid)), name, dict(want[i])))
    if not rows:
        return []
    fleet = open_fleet(udp=udp, tcp=tcp, signing_key=signing_key, flavor=flavor)
    try:
        try:
            discover(fleet, show, timeout_s=timeout_s, abort_level=lambda: 0)
        except LinkError:  # the survey already reported who is missing: read who is there
            pass
        with FleetParams(fleet) as params:
            if not params.available:
                return []
            params.read({key: list(want) for _, key, _, want in rows})
            return [(d, FailsafeCheck(name, dict(want),
                                      {n: params.get(key, n) for n in want}))
                    for d, key, name, want in rows]
    finally:
        fleet.close()


# --- the switch in flight --------------------------------------------------------------------
SWITCH_RESEND_S = 0.3
"""An unanswered PARAM_SET of a switch is re-sent this often, s (a loopback round trip is a few
ms, a radio's 50-200 ms; 0.3 s leaves about a dozen tries within :data:`SWITCH_S`)."""


@dataclass
class SwitchRecord:
    """One switch of return heights in flight (the report's ``link_loss.switches``).

    Attributes
    ----------
    window
        The window switched into (0-based; window 0 was set before arming).
    start_s
        Its show time, s.
    sent_s
        Show time the first PARAM_SETs went out, s.
    done_s
        Show time the last vehicle echoed its new height, s (None: not all did).
    wanted
        Per drone name: the parameters sent (the firmware's units).
    confirmed
        Per drone name: the show time its echo came, s.
    sends
        PARAM_SETs sent in all (first and re-sent).
    """

    window: int
    start_s: float
    sent_s: float
    done_s: float | None = None
    wanted: dict[str, dict[str, float]] = field(default_factory=dict)
    confirmed: dict[str, float] = field(default_factory=dict)
    sends: int = 0

    @property
    def took_s(self) -> float | None:
        """From the window's start to the last echo, s."""
        return None if self.done_s is None else self.done_s - self.start_s

    def as_dict(self) -> dict[str, object]:
        return {"window": self.window, "start_s": self.start_s, "sent_s": self.sent_s,
                "done_s": self.done_s, "took_s": self.took_s, "wanted": self.wanted,
                "confirmed": self.confirmed, "sends": self.sends,
                "late": sorted(set(self.wanted) - set(self.confirmed))}


class RtlSwitcher:
    """Switches the vehicles' return heights at each window's start (:class:`RtlPlan`).

    The show loop calls :meth:`tick` once a tick with the show time; nothing blocks. At a
    window's start each vehicle whose height changes is sent one PARAM_SET of its new height
    (:func:`switched_parameters`; PX4 and ArduCopter read it when they enter RTL, so a loss after
    the echo returns at the new height), re-sent every :data:`SWITCH_RESEND_S` until the
    vehicle's PARAM_VALUE echo carries it. The forecast allowed ``plan.switch_s`` for the switch;
    one that takes longer is named by :meth:`late` (a loss then is outside the forecast).

    ``params`` is an installed :class:`showctl.link.params.FleetParams` (its ``values``, filled
    from the PARAM_VALUE hook, carry the echoes and each parameter's type); ``send(key, name,
    value)`` sends one PARAM_SET (False: the type is unknown).
    """

    def __init__(
        self,
        plan: RtlPlan,
        keys: Sequence[tuple[int, int]],
        autopilots: Sequence[str],
        names: Sequence[str],
        echo: object,
        send: object,
    ) -> None:
        self.plan = plan
        self.keys = list(keys)
        self.autopilots = list(autopilots)
        self.names = list(names)
        self._echo = echo  # (key, name) -> (value, fleet time) | None
        self._send = send  # (key, name, value) -> bool
        self.records: list[SwitchRecord] = []
        self._next = 1
        self._pending: dict[int, tuple[dict[str, float], float]] = {}  # drone -> (wanted, last)
        self._sent_at: float = -math.inf  # fleet time of this switch's first sends

    @property
    def active(self) -> bool:
        """A switch is still running or a window is still to come."""
        return bool(self._pending) or self._next < len(self.plan.windows)

    def tick(self, t_show_s: float, now_s: float) -> SwitchRecord | None:
        """Start the next window's switch when its time has come, re-send what is unanswered,
        note the echoes; the record of a switch that just completed (else None)."""
        wins = self.plan.windows
        if not self._pending and self._next < len(wins) and t_show_s >= wins[self._next].start_s:
            self._begin(self._next, t_show_s, now_s)
            self._next += 1
        if not self._pending:
            return None
        rec = self.records[-1]
        echo = self._echo
        send = self._send
        assert callable(echo) and callable(send)
        for i, (wanted, last) in list(self._pending.items()):
            key = self.keys[i]
            got = [echo(key, name) for name in wanted]
            if all(g is not None and g[1] >= self._sent_at
                   and math.isclose(g[0], v, rel_tol=1e-6, abs_tol=1e-3)
                   for g, v in zip(got, wanted.values(), strict=True)):
                rec.confirmed[self.names[i]] = t_show_s
                del self._pending[i]
                continue
            if now_s - last >= SWITCH_RESEND_S:
                for name, v in wanted.items():
                    send(key, name, v)
                    rec.sends += 1
                self._pending[i] = (wanted, now_s)
        if not self._pending:
            rec.done_s = t_show_s
            return rec
        return None

    def _begin(self, w: int, t_show_s: float, now_s: float) -> None:
        new = self.plan.windows[w].altitudes_m
        old = self.plan.windows[w - 1].altitudes_m
        rec = SwitchRecord(w, float(self.plan.windows[w].start_s), t_show_s)
        self._sent_at = now_s
        send = self._send
        assert callable(send)
        for i, key in enumerate(self.keys):
            if abs(float(new[i]) - float(old[i])) < 1e-6:
                continue
            wanted = switched_parameters(self.autopilots[i], float(new[i]))
            if not wanted:
                continue
            rec.wanted[self.names[i]] = dict(wanted)
            for name, v in wanted.items():
                send(key, name, v)
                rec.sends += 1
            self._pending[i] = (wanted, now_s)
        if not self._pending:
            rec.done_s = t_show_s
        self.records.append(rec)

    def late(self, t_show_s: float) -> list[str]:
        """The vehicles of the running switch still unanswered ``switch_s`` after its start."""
        if not self._pending or not self.records:
            return []
        rec = self.records[-1]
        if t_show_s < rec.start_s + self.plan.switch_s:
            return []
        return [self.names[i] for i in sorted(self._pending)]


def param_io(params: FleetParams) -> tuple[object, object]:
    """``(echo, send)`` for :class:`RtlSwitcher` over an installed FleetParams: ``echo(key,
    name)`` the last PARAM_VALUE ``(value, fleet time s)`` or None; ``send(key, name, value)``
    one PARAM_SET in the parameter's own type (False: never read, type unknown)."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    from showctl.link.params import encode_param

    fleet = params.fleet

    def echo(key: tuple[int, int], name: str) -> tuple[float, float] | None:
        got = params.values.get(key, {}).get(name)
        return None if got is None else (float(got.value), float(got.t_s))

    def send(key: tuple[int, int], name: str, value: float) -> bool:
        known = params.values.get(key, {}).get(name)
        if known is None:
            return False
        bytewise = fleet.vehicles[key].autopilot.name == "px4"
        wire = encode_param(value, known.param_type, bytewise)
        fleet.send(key, mav.MAVLink_param_set_message(key[1], 1, name.encode(), wire,
                                                      known.param_type))
        return True

    return echo, send


class RtlSwitch:
    """fly's side of :class:`RtlSwitcher`: the parameter hook installed from the show's start
    until the last switch is confirmed, the events, and the report's rows (``rows``, updated in
    place: one ``SwitchRecord.as_dict()`` per switch)."""

    def __init__(self, plan: RtlPlan, params: FleetParams, keys: Sequence[tuple[int, int]],
                 autopilots: Sequence[str], names: Sequence[str],
                 rows: list[dict[str, object]]) -> None:
        self.params = params
        echo, send = param_io(params)
        self.switcher = RtlSwitcher(plan, keys, autopilots, names, echo, send)
        self.rows = rows
        self._installed = False
        self._late_told: set[int] = set()

    def start(self) -> None:
        """Install the PARAM_VALUE hook (the echoes) as the show starts."""
        if not self._installed:
            self.params.__enter__()
            self._installed = True

    def tick(self, t_show_s: float, now_s: float) -> list[object]:
        """One show tick (:meth:`RtlSwitcher.tick`); the events to emit."""
        from showctl.flight import events as ev

        sw = self.switcher
        if not self._installed:
            return []
        n_before = len(sw.records)
        done = sw.tick(t_show_s, now_s)
        out: list[object] = []
        if len(sw.records) > n_before:
            self.rows.append({})
        if sw.records:
            rec = sw.records[-1]
            self.rows[-1] = rec.as_dict()
            late = sw.late(t_show_s)
            if late and rec.window not in self._late_told:
                self._late_told.add(rec.window)
                out.append(ev.RtlSwitchLate(rec.window, tuple(late), sw.plan.switch_s))
        if done is not None and done.took_s is not None:
            out.append(ev.RtlSwitched(done.window, done.start_s, done.took_s,
                                      len(done.wanted)))
        if not sw.active:
            self.params.__exit__(None, None, None)
            self._installed = False
        return out
